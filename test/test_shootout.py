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
The shoot-out (issue 27): the any-law loop against ``simulate``, metrics, tuning, a tiny run.

The any-law loop against ``simulate``, the metrics on known geometry, the tuning score, and a
tiny shoot-out's table and summary, reproducible by seed.

All fast (short runs, MPPI with a small batch); ``make shootout`` runs the real thing.
"""

import dataclasses
import json
import math

from ismc_controller.core.faults import FaultParams
from ismc_controller.core.trajectories import TrajectoryParams
from ismc_controller.shootout import conditions, report, runner, tuning
from ismc_controller.shootout.metrics import (METRICS, run_metrics, signal_figures,
                                              TIMING_COLUMNS)
from ismc_controller.system.law_simulation import controller_table, LawRun, simulate_law
from ismc_controller.system.scenarios import on_path, presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pyarrow.parquet as pq
import pytest


def _short(name, **plant):
    return presets()[name].replace(plant=dict({'duration': 1.5}, **plant))


@pytest.mark.parametrize('preset', ['paper_c', 'diff_drive_slip'])
def test_the_ismc_law_in_the_any_law_loop_is_simulate(preset):
    scenario = _short(preset)
    expected = simulate(scenario)
    run = simulate_law(scenario, 'ismc')
    for mine, theirs in ((run.q, expected.q), (run.u, expected.u), (run.qr, expected.qr),
                         (run.q_odometry, expected.q_measured),
                         (run.wheel_speeds, expected.wheel_speeds), (run.p, expected.p)):
        np.testing.assert_allclose(mine, theirs, rtol=0.0, atol=1e-9)
    assert run.stepped.all() and (run.compute_ns > 0).all()


def test_kanayama_in_the_any_law_loop_is_simulate_in_nominal_mode():
    scenario = _short('paper_a')
    expected = simulate(dataclasses.replace(scenario,
                                            controller=controller_table('kanayama', scenario)))
    run = simulate_law(scenario, 'kanayama')
    np.testing.assert_allclose(run.q, expected.q, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(run.u, expected.u, rtol=0.0, atol=1e-9)
    # and it is not the ISMC loop: the disturbance of case (a) separates them
    assert np.max(np.abs(simulate_law(scenario, 'ismc').u - run.u)) > 0.1


def test_a_path_run_is_supervised_as_in_simulate():
    scenario = on_path('config/paths/paper_circle_timed.csv', presets()['paper_b']).replace(
        plant={'odom_rate': 50.0})
    expected = simulate(scenario)
    run = simulate_law(scenario, 'ismc')
    np.testing.assert_allclose(run.q, expected.q, rtol=0.0, atol=1e-9)
    np.testing.assert_array_equal(run.path_state, expected.path_state)
    assert run.goal_time is not None and run.goal is not None


def test_odometry_latency_delays_what_the_law_sees_by_whole_periods():
    scenario = _short('paper_b', odom_rate=50.0)
    run = simulate_law(scenario, 'ismc', faults=FaultParams(odom_delay=2))
    assert not run.stepped[:2].any() and run.stepped[2:].all()
    np.testing.assert_array_equal(run.u[:2], 0.0)
    np.testing.assert_allclose(run.q_seen[2:, :2], run.q_odometry[:-2, :2], atol=1e-12)


def test_odometry_noise_is_seeded_and_has_its_sigma():
    scenario = _short('paper_b', odom_rate=200.0)
    faults = FaultParams(seed=3, position_noise=0.01, heading_noise=0.0)
    first = simulate_law(scenario, 'kanayama', faults=faults)
    again = simulate_law(scenario, 'kanayama', faults=faults)
    other = simulate_law(scenario, 'kanayama', faults=dataclasses.replace(faults, seed=4))
    np.testing.assert_array_equal(first.u, again.u)
    assert np.max(np.abs(first.u - other.u)) > 1e-3
    offset = first.q_seen[:, 0] - first.q_odometry[:, 0]
    assert 0.007 < float(np.std(offset)) < 0.013


def _line_run(y_offset, v, duration=2.0, rate=10.0):
    """Return a hand-made run along the line y = 0 (speed 1 m/s): the robot at a fixed offset."""
    scenario = presets()['paper_d'].replace(
        trajectory=dataclasses.asdict(TrajectoryParams(kind='line', speed=1.0)),
        plant={'odom_rate': rate, 'duration': duration})
    t = np.arange(int(round(duration * rate)) + 1) / rate
    q = np.column_stack([t, np.full_like(t, y_offset), np.zeros_like(t)])
    qr = np.column_stack([t, np.zeros_like(t), np.zeros_like(t)])
    u = np.column_stack([v, np.zeros_like(t)])
    zeros3 = np.zeros((len(t), 3))
    return LawRun(scenario=scenario, law='hand', params=None, t=t, q=q, qr=qr,
                  ur=np.column_stack([np.ones_like(t), np.zeros_like(t)]), u=u,
                  q_odometry=q, q_seen=q, p=zeros3, wheel_speeds=zeros3[:, :2],
                  compute_ns=np.full(len(t), 1000, dtype=np.int64),
                  stepped=np.ones(len(t), dtype=bool))


@pytest.mark.parametrize('offset', [0.1, -0.05])
def test_cross_track_is_the_signed_offset_from_the_reference_path(offset):
    t = np.arange(21) / 10.0
    figures = run_metrics(_line_run(offset, np.ones_like(t)), 0.0)
    assert figures['cross_track_rms'] == pytest.approx(abs(offset), abs=1e-9)
    assert figures['cross_track_max'] == pytest.approx(abs(offset), abs=1e-9)
    assert figures['cross_track_mean'] == pytest.approx(offset, abs=1e-9)  # + = left
    assert figures['heading_rms'] == pytest.approx(0.0, abs=1e-12)
    assert figures['along_track_rms'] == pytest.approx(0.0, abs=1e-9)
    assert figures['success'] == 1.0
    assert figures['step_us_mean'] == pytest.approx(1.0)


def test_a_robot_behind_its_reference_has_the_along_track_error():
    run = _line_run(0.0, np.ones(21))
    run.q[:, 0] -= 0.3
    figures = run_metrics(run, 0.0)
    assert figures['along_track_rms'] == pytest.approx(0.3, abs=1e-9)
    assert figures['cross_track_rms'] == pytest.approx(0.0, abs=1e-9)
    assert figures['position_rms'] == pytest.approx(0.3, abs=1e-9)


def test_total_variation_jerk_and_chattering_of_a_known_signal():
    t = np.arange(5) * 0.5                          # 2 s at 2 Hz
    v = np.array([0.0, 1.0, 0.0, 1.0, 1.0])
    u = np.column_stack([v, np.zeros(5)])
    figures = signal_figures(t, u)
    assert figures['tv_v'] == pytest.approx(3.0)
    # increments +1, -1, +1, 0: two reversals (the zero increment does not count) in 2 s
    assert figures['chatter_v'] == pytest.approx(1.0)
    second = np.array([-2.0, 2.0, -1.0]) / 0.25
    assert figures['jerk_v_rms'] == pytest.approx(float(np.sqrt(np.mean(second ** 2))))
    assert figures['effort_v'] == pytest.approx(math.sqrt(3.0 / 5.0))
    assert figures['tv_w'] == 0.0 and figures['chatter_w'] == 0.0


def test_a_run_far_from_its_path_fails():
    figures = run_metrics(_line_run(0.5, np.ones(21)), 0.0)
    assert figures['success'] == 0.0


def test_the_tuning_score_and_choice():
    good = {'cross_track_rms': 0.01, 'heading_rms': 0.1, 'success': 1.0}
    bad = {'cross_track_rms': 0.01, 'heading_rms': 0.1, 'success': 0.0}
    assert tuning.score([good, good]) == pytest.approx(0.02)
    assert tuning.score([good, bad]) == pytest.approx(0.52)
    assert tuning.score([dict(good, cross_track_rms=math.inf)]) == math.inf
    assert tuning.choose([{}, {}, {}], [0.3, 0.1, 0.1]) == 1
    for law, points in tuning.grids().items():
        assert 2 <= len(points) <= 27, law


def test_the_tuning_set_shares_nothing_with_the_test_set():
    for quick in (True, False):
        tests = conditions.test_cases(quick)
        tunes = conditions.tuning_cases(quick)
        assert not {c.scenario for c in tests} & {c.scenario for c in tunes}
        assert not {c.condition for c in tests} & {c.condition for c in tunes}
        assert not {c.seed for c in tests} & {c.seed for c in tunes}


def _tiny(out):
    cases = [conditions.Case('circle', 'matched_sine', 20.0, 0, 0.6)]
    tune = [conditions.Case('tune_circle', 'tune_matched', 20.0, conditions.TUNING_SEED, 0.6)]
    grid = {'ismc': [{'m1': 3.0, 'm2': 3.0}, {'m1': 6.0, 'm2': 6.0}],
            'mppi': [{'temperature': 0.3}, {'temperature': 0.1}]}
    return runner.run_shootout(out, quick=True, laws=('ismc', 'mppi'), cases=cases,
                               tuning_set=tune, grid=grid, mppi_batch=16, commit='c0ffee1')


def test_a_tiny_shootout_writes_its_table_and_summary_reproducibly(tmp_path):
    summary = _tiny(tmp_path / 'a')
    _tiny(tmp_path / 'b')
    first = pq.read_table(tmp_path / 'a' / runner.RESULTS).to_pylist()
    second = pq.read_table(tmp_path / 'b' / runner.RESULTS).to_pylist()
    assert len(first) == 4                           # 2 laws x 1 case x (default, tuned)
    for column in ('law', 'odom_rate', 'condition', 'scenario', 'seed', 'variant',
                   'mppi_batch', *METRICS):
        assert column in first[0]
    assert {row['law'] for row in first} == {'ismc', 'mppi'}
    assert {row['odom_rate'] for row in first} == {20.0}
    assert all(row['mppi_batch'] == 16 and row['reduced_batch']
               for row in first if row['law'] == 'mppi')
    for mine, theirs in zip(first, second):
        for key in mine:
            if key not in TIMING_COLUMNS:
                assert mine[key] == theirs[key] or (
                    isinstance(mine[key], float) and math.isnan(mine[key])
                    and math.isnan(theirs[key])), key
    written = json.loads((tmp_path / 'a' / runner.SUMMARY).read_text(encoding='utf-8'))
    assert written['commit'] == 'c0ffee1'
    assert set(written['tuned']) == {'ismc', 'mppi'}
    assert written['tuned']['mppi']['chosen'] in ({'temperature': 0.3}, {'temperature': 0.1})
    cell = written['aggregates']['ismc']['matched_sine@20Hz']
    assert set(cell) == {'default', 'tuned'} and cell['default']['runs'] == 1
    assert summary['runs'] == 4
    page = report.render(written)
    assert page.count('c0ffee1') == 1                # stamped once
    assert '| matched_sine@20Hz |' in page and 'ISMC has the lowest cross-track RMS' in page
