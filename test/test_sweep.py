# Copyright 2026 ismc_controller contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.


"""
``ismc_sweep``: the spec, the table, resume, the shipped sweeps (each a test) and the engines.

The shipped specs run here at a reduced size (fewer grid points, shorter runs, fewer
samples); ``make sweep-demo`` runs ``matched_boundary`` at its own size.
"""

import json
import math
from pathlib import Path

from ismc_controller.bag.check.spec import load_spec
from ismc_controller.sweep import engine as sweep
from ismc_controller.sweep.spec import (load_sweep_spec, parse_sweep_spec, scenario_columns,
                                        sweep_directories, SweepSpecError)
from ismc_controller.system.batch import scenario_from_row
from ismc_controller.system.scenarios import on_path
from ismc_controller.system.simulation import simulate
from ismc_controller.tools import run as run_tool
from ismc_controller.tools import sweep as sweep_tool
import numpy as np
import pytest
import yaml

pq = pytest.importorskip('pyarrow.parquet')

SHIPPED = Path(__file__).resolve().parents[1] / 'config' / 'sweeps'
SMALL = """
name: small
base: paper_c
seed: 11
samples: 3
set: {plant.duration: 1.0, controller.phi: 0.05}
axes:
  controller.m1: {values: [2.0, 3.0]}
  control_rate: {values: [100, 200]}
  plant.initial_theta: {uniform: [0.0, 0.5]}
  disturbance.p1.sine_phase: {normal: [0.0, 0.5]}
  controller.tau: {log-uniform: [0.005, 0.03]}
check: {metrics: {rms_position_error: {max: 0.5}}, invariants: {surface_bound: 0.2}}
"""


def _spec(text=SMALL, path=None):
    return parse_sweep_spec(yaml.safe_load(text), path, text)


def _table(out):
    return pq.read_table(Path(out) / sweep.RESULTS)


def _shipped(name, **changes):
    """Return a shipped spec with some top-level keys replaced (to make it small)."""
    path = SHIPPED / f'{name}.yaml'
    data = yaml.safe_load(path.read_text(encoding='utf-8'))
    for key, value in changes.items():
        data[key] = value
    return parse_sweep_spec(data, path, yaml.safe_dump(data))


@pytest.mark.parametrize('text, message', [
    ('{axes: {controller.gain: {values: [1]}}}', 'controller.gain: not a simulated parameter'),
    ('{axes: {controller.m1: {linspace: [0, 1]}}}', 'expected 3 finite numbers'),
    ('{axes: {controller.m1: {values: [-1.0]}}}', 'below the minimum'),
    ('{axes: {controller.m1: {poisson: [1, 2]}}}', 'unknown kind'),
    ('{axes: {controller.mode: {uniform: [0, 1]}}}', 'is not a real number'),
    ('{axes: {controller.tau: {log-uniform: [0.0, 1.0]}}}', 'log-uniform needs low > 0'),
    ('{samples: 0}', 'samples must be an integer >= 1'),
    ('{colour: red}', 'unknown key(s) colour'),
    ('{base: paper_z}', 'base:'),
    ('{check: no_such_spec}', 'check:'),
    ('{set: {controller.mode: sliding}}', "is not one of 'ismc', 'nominal'"),
    ('{parts: [{name: a}, {name: a}]}', 'names must differ'),
    ('{axes: {controller.m1: {values: [1]}}, plots: {heatmaps: [{x: controller.m1, '
     'y: controller.m2, metric: max_abs_s1}]}}', 'not a grid axis'),
])
def test_bad_specs_are_refused_with_the_key(text, message):
    with pytest.raises(SweepSpecError, match=None) as error:
        _spec(text)
    assert message in str(error.value)


def test_unknown_spec_names_the_shipped_ones():
    with pytest.raises(SweepSpecError, match='matched_boundary'):
        load_sweep_spec('no_such_sweep')
    assert SHIPPED in sweep_directories()


def test_draws_depend_on_the_index_only():
    spec = _spec()
    whole = scenario_columns(spec, 0, spec.size)
    for start, stop in ((0, 5), (5, 6), (6, spec.size)):
        piece = scenario_columns(spec, start, stop)
        for key, values in piece.items():
            assert values.tolist() == whole[key][start:stop].tolist(), key
    assert spec.size == 2 * 2 * 3
    assert len(set(whole['plant.initial_theta'].tolist())) == spec.size
    assert np.all((whole['controller.tau'] >= 0.005) & (whole['controller.tau'] <= 0.03))
    assert whole['controller.m1'].tolist()[:6] == [2.0] * 6    # first axis slowest


def test_same_seed_same_table_whatever_the_chunks(tmp_path):
    spec = _spec()
    sweep.run_sweep(spec, tmp_path / 'a', scheduler='synchronous', chunk_size=5,
                    plots=False, progress=False)
    sweep.run_sweep(spec, tmp_path / 'b', scheduler='synchronous', chunk_size=12,
                    plots=False, progress=False)
    first, second = _table(tmp_path / 'a'), _table(tmp_path / 'b')
    assert first.num_rows == spec.size
    assert first.equals(second)
    assert first.column('index').to_pylist() == list(range(spec.size))
    assert set(first.column('verdict').to_pylist()) <= {'pass', 'fail'}


def test_an_interrupted_sweep_resumes_where_it_stopped(tmp_path):
    spec = _spec()
    out = tmp_path / 'run'
    sweep.run_sweep(spec, out, scheduler='synchronous', chunk_size=4, plots=False,
                    progress=False)
    whole = _table(out)
    chunks = sorted((out / 'chunks').glob('*.parquet'))
    assert len(chunks) == 3
    chunks[1].unlink()                       # as if killed before the second chunk was written
    (out / sweep.RESULTS).unlink()
    summary = sweep.run_sweep(spec, out, scheduler='synchronous', plots=False, progress=False)
    assert summary['engine']['chunks_run'] == 1
    assert summary['engine']['chunks_resumed'] == 2
    assert _table(out).equals(whole)
    with pytest.raises(SweepSpecError, match='chunk-size 4'):
        sweep.run_sweep(spec, out, scheduler='synchronous', chunk_size=6, plots=False,
                        progress=False)
    other = _spec(SMALL.replace('seed: 11', 'seed: 12'))
    with pytest.raises(SweepSpecError, match='holds another sweep'):
        sweep.run_sweep(other, out, scheduler='synchronous', plots=False, progress=False)


def test_rows_equal_the_scalar_simulation_of_their_parameters(tmp_path):
    spec = _spec()
    sweep.run_sweep(spec, tmp_path, scheduler='synchronous', plots=False, progress=False)
    rows = _table(tmp_path).to_pylist()
    for row in (rows[0], rows[7]):           # φ = 0.05: smooth, so equal to 1e-9
        scenario = scenario_from_row(row, base=spec.base)
        metrics = simulate(scenario).metrics()
        assert row['rms_position_error'] == pytest.approx(metrics['rms_position_error'],
                                                          rel=1e-9)
        assert row['max_abs_s2'] == pytest.approx(metrics['max_abs_s2'], rel=1e-9, abs=1e-12)


def test_the_cli_writes_table_summary_and_plots(tmp_path, capsys):
    spec_file = tmp_path / 'small.yaml'
    spec_file.write_text(SMALL.replace('samples: 3', 'samples: 1') + """
plots:
  distributions: [rms_position_error]
  heatmaps: [{x: controller.m1, y: plant.odom_rate, metric: max_abs_s1, boundary: true}]
""", encoding='utf-8')
    out = tmp_path / 'out'
    assert sweep_tool.main([str(spec_file), '--out', str(out), '--scheduler', 'synchronous',
                            '--no-progress']) == 0
    summary = json.loads((out / sweep.SUMMARY).read_text(encoding='utf-8'))
    assert summary['scenarios'] == 4 and 0.0 <= summary['pass_fraction'] <= 1.0
    assert summary['metrics']['rms_position_error']['count'] == 4
    for plot in summary['plots']:
        assert (out / plot).stat().st_size > 1000
    assert 'pass fraction' in capsys.readouterr().out
    assert sweep_tool.main([str(spec_file), '--out', str(out), '--scheduler', 'synchronous',
                            '--set', 'controller.gain=3']) == 2
    assert sweep_tool.main([str(tmp_path / 'missing.yaml'), '--out', str(out)]) == 2


def test_matched_boundary_lies_between_the_static_and_the_lagged_bound(tmp_path):
    """
    The shipped ``matched_boundary``, coarser and shorter: where sliding breaks.

    Theory: matched rejection holds while M exceeds the disturbance bound, with the filter's
    lag roughly A·(1 + τω) (τ = 0.02 s; ω = 20 for p1, 8 for p3).  The sweep must find, for
    every amplitude A, a boundary M*(A) between 0.8·A (below the static bound the relay cannot
    hold) and A·(1 + τω) plus one grid step (above the lagged bound it always holds).  Below
    A ≈ 1 the disturbance is too small to push |s| past the verdict's 0.05 even with M ≈ 0
    (the nominal law takes part of it), so the lower side is asserted from A = 1 on.
    """
    spec = sweep_tool.apply_overrides(load_sweep_spec('matched_boundary'),
                                      ['plant.duration=4'], 8, None)
    summary = sweep.run_sweep(spec, tmp_path, scheduler='synchronous', progress=False)
    table = _table(tmp_path)
    for item, lag in zip(summary['heatmaps'], (1.0 + 0.02 * 20.0, 1.0 + 0.02 * 8.0)):
        xv, yv, _, fraction = sweep.heatmap_grid(table, item['part'], item['x'], item['y'],
                                                 'pass')
        step = yv[1] - yv[0]
        for column, (amplitude, boundary) in enumerate(item['boundary']):
            if amplitude < 1.0:
                continue
            assert boundary is not None, (item['part'], amplitude)
            assert 0.8 * amplitude <= boundary <= lag * amplitude + step, \
                (item['part'], amplitude, boundary)
            assert np.all(fraction[yv >= lag * amplitude, column] == 1.0)
            assert np.all(fraction[yv <= 0.8 * amplitude, column] == 0.0)
    assert (tmp_path / 'plots' / 'matched_boundary_p1.png').is_file()


def test_rate_and_filter_shows_the_tau_cliff(tmp_path):
    spec = _shipped('rate_and_filter', set={'plant.duration': 4.0},
                    axes={'plant.odom_rate': {'values': [50, 100, 200]},
                          'controller.tau': {'values': [0.02, 0.05, 0.08]}})
    sweep.run_sweep(spec, tmp_path, scheduler='synchronous', plots=False, progress=False)
    rows = {(r['plant.odom_rate'], r['controller.tau']): r for r in _table(tmp_path).to_pylist()}
    for rate in (50.0, 100.0):
        assert rows[(rate, 0.05)]['verdict'] == 'fail'          # the cliff at <= 100 Hz
    for rate in (100.0, 200.0):
        assert rows[(rate, 0.02)]['verdict'] == 'pass'
    assert rows[(200.0, 0.05)]['verdict'] == 'pass'              # a faster loop tolerates more
    assert all(rows[(rate, 0.08)]['verdict'] == 'fail' for rate in (50.0, 100.0, 200.0))


def test_monte_carlo_paper_against_the_paper_case_spec(tmp_path):
    spec = _shipped('monte_carlo_paper', samples=24)
    summary = sweep.run_sweep(spec, tmp_path, scheduler='synchronous', plots=False,
                              progress=False)
    rows = _table(tmp_path).to_pylist()
    paper_c = load_spec('paper_c')
    for row in rows:
        holds = all(b.holds(None if row[b.metric] is None or math.isnan(row[b.metric])
                            else row[b.metric]) for b in paper_c.bounds) \
            and max(row['max_abs_s1'], row['max_abs_s2']) <= 0.03
        assert (row['verdict'] == 'pass') == holds, row['failed_checks']
    assert summary['pass_fraction'] > 0.5
    assert 0.0328 <= summary['metrics']['rms_position_error']['p50'] <= 0.0401
    # φ = 0: the relay's paths are chaotic in the last bits; the RMS agrees within 5 %.
    scenario = scenario_from_row(rows[3], base=spec.base)
    assert rows[3]['rms_position_error'] == pytest.approx(
        simulate(scenario).metrics()['rms_position_error'], rel=0.05)


def test_path_speed_rows_start_on_the_slalom_and_equal_the_scalar_runs(tmp_path, monkeypatch):
    """
    The shipped ``path_speed``, two speeds and 1 s: its rows are placed on the path.

    The spec sets the duration here, so that is kept; the start pose is not set, so every row
    starts on the slalom's first pose heading along it (place_on_path).  φ = 0.05: a smooth
    loop, so a row equals the scalar run of its scenario to 1e-9 (test_batch's tolerance).
    """
    spec = _shipped('path_speed', set={'trajectory.kind': 'path',
                                       'trajectory.path_file': 'paths/slalom.csv',
                                       'plant.duration': 1.0, 'controller.phi': 0.05},
                    axes={'trajectory.path.v_max': {'values': [0.3, 0.8]},
                          'disturbance.p1.sine_amplitude': {'values': [2.0]}})
    sweep.run_sweep(spec, tmp_path, scheduler='synchronous', plots=False, progress=False)
    rows = _table(tmp_path).to_pylist()
    start = on_path('paths/slalom.csv').plant
    for row in rows:
        assert (row['plant.initial_x'], row['plant.initial_y'], row['plant.initial_theta'],
                row['plant.duration']) == (start.initial_x, start.initial_y,
                                           start.initial_theta, 1.0)
        metrics = simulate(scenario_from_row(row, base=spec.base)).metrics(
            window=tuple(spec.check.window))        # the whole path: [0, 100] s
        for key in ('rms_position_error', 'max_abs_s1', 'max_abs_s2'):
            assert row[key] == pytest.approx(metrics[key], rel=1e-9, abs=1e-12), key
    assert rows[0]['rms_position_error'] != rows[1]['rms_position_error']
    # a replay keeps the row's duration (ismc_run would run the whole path)
    started = []
    monkeypatch.setattr(run_tool, 'main', lambda argv: started.append(argv) or 0)
    sweep_tool.replay(tmp_path, 1)
    assert started[0][started[0].index('--duration') + 1] == '1.0'


def test_a_chunk_stays_within_its_memory_budget():
    """The chunk size follows the budget, and a chunk's peak allocation is what it assumes."""
    import tracemalloc
    assert sweep.chunk_size_for(10 ** 6, 2, None, 64.0) == 64 * 1024 * 1024 \
        // sweep.BYTES_PER_SCENARIO
    assert sweep.chunk_size_for(10 ** 6, 2, 50_000, 1.0) == 1024 * 1024 \
        // sweep.BYTES_PER_SCENARIO
    with pytest.raises(ValueError, match='does not hold one scenario'):
        sweep.chunk_size_for(10, 1, None, 0.001)
    spec = _shipped('monte_carlo_paper', set={'plant.duration': 0.2})
    tracemalloc.start()
    try:
        sweep.run_chunk(spec, 0, 2000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= 2000 * sweep.BYTES_PER_SCENARIO
