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
The benchmark's own logic.

No speed is asserted here: the figures are ratios that the bench prints, never timed asserts.
"""

import json

from ismc_controller.bench import suite as bench
from ismc_controller.tools import bench as bench_tool
import pytest

ISSUE_FIGURES = ['lockstep_in_process', 'lockstep_processes', 'lockstep_processes_recorded',
                 'run_overhead', 'realtime_latency_1khz', 'recorder', 'checker_vs_raw',
                 'checker_vs_decoder', 'control_step', 'memory_slope']
ROW_FIELDS = {'figure', 'value', 'unit', 'baseline', 'baseline_value', 'ratio', 'target',
              'met', 'machine'}


def test_every_figure_of_the_issue_is_registered():
    assert set(ISSUE_FIGURES) <= set(bench.FIGURES)


def test_a_row_says_whether_its_target_is_met():
    assert bench.row('f', 90.0, 'steps/s', 'b', 100.0, ('ratio', '>=', 0.9)).met is True
    low = bench.row('f', 80.0, 'steps/s', 'b', 100.0, ('ratio', '>=', 0.9))
    assert low.met is False and low.ratio == pytest.approx(0.8)
    assert low.target == 'ratio >= 0.9'
    assert bench.row('f', 3.5, 's', 'b', 7.0, ('value', '<=', 3.0)).met is False
    assert bench.row('f', 0.5, 'ms', 'b', None, ('value', '<', 1.0)).met is True
    assert bench.row('f', None, 'ms', 'b', 1.0, ('value', '<', 1.0)).met is False
    context = bench.row('f', 2.0, 'x', 'b', 4.0)
    assert context.met is None and context.target is None and context.ratio == 0.5


def test_the_inlined_baseline_computes_the_ismc_step():
    from ismc_controller.core.control_law import IsmcController
    scenario, inputs = bench.control_inputs(400)
    p = scenario.controller
    law, state = IsmcController(p), [False] * 9
    for pose, sample, dt in inputs:
        out = law.step(pose, sample, dt)
        bare = bench.inlined_step(state, pose, tuple(sample), dt, p.kx, p.ky, p.k_theta,
                                  p.m1, p.m2, p.tau, p.theta_e_tan_limit)
        assert bare == pytest.approx((out.v, out.w, *out.surface), abs=1e-12)


def test_bench_writes_the_rows_and_exits_zero_when_a_target_is_missed(
        tmp_path, monkeypatch, capsys):
    # A figure that misses its target and one that fails outright: both are reported.
    def missed(_bench):
        return [bench.row('missed', 1.0, 'x', 'baseline', 10.0, ('ratio', '>=', 0.9))]

    def broken(_bench):
        raise RuntimeError('no such thing')
    monkeypatch.setattr(bench, 'FIGURES', {'control_step': bench.FIGURES['control_step'],
                                           'missed': missed, 'broken': broken})
    out = tmp_path / 'bench.json'
    assert bench_tool.main(['--quick', '--json', str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [r['figure'] for r in rows] == ['control_step', 'missed', 'broken']
    for r in rows:
        assert set(r) == ROW_FIELDS
        assert {'cores', 'cpu_model', 'python', 'rclpy', 'fast_dds'} <= set(r['machine'])
    step = rows[0]
    assert step['unit'] == 'us/step' and step['baseline'] == 'inlined_bare_function'
    assert step['value'] > 0 and step['baseline_value'] > 0
    assert step['ratio'] == pytest.approx(step['value'] / step['baseline_value'])
    assert rows[1]['met'] is False and rows[2]['met'] is False
    printed = capsys.readouterr()
    not_met = [line for line in printed.out.splitlines() if 'not met:' in line]
    assert not_met and 'broken' in not_met[0] and 'missed' in not_met[0]
    assert 'no such thing' in printed.err


def test_cpu_steal_is_read_from_proc_stat():
    before = bench.cpu_counters('cpu  100 0 50 800 10 0 5 40 0 0\ncpu0 1 2 3\n')
    after = bench.cpu_counters('cpu  150 0 70 900 10 0 5 60 0 0\n')
    assert before == (40, 1005) and after == (60, 1195)
    assert bench.steal_percent(before, after) == pytest.approx(100 * 20 / 190)
    assert bench.steal_percent(None, after) is None
    assert bench.steal_percent(after, after) is None
    assert bench.cpu_counters('garbage') is None
    live = bench.cpu_counters()
    assert live is None or (0 <= live[0] <= live[1])


def test_the_timer_floor_counts_its_periods_in_a_process_of_its_own():
    from ismc_controller.bench import graph as bench_graph
    result = bench_graph.timer_loop(200.0, 0.25)
    assert result.get('error') is None, result
    assert result['periods'] == 50
    assert 0.0 <= result['late_percent'] <= 100.0
    assert result['worst_ms'] >= 0.0


def test_the_timer_floor_counts_an_interval_off_by_more_than_a_tenth(monkeypatch):
    # A clock that falls half a period behind once (from the third tick on): that one
    # interval is off by more than a tenth, the others are on time after it.
    from ismc_controller.bench import graph as bench_graph
    times = iter([0] + [i * 10_000_000 + (5_000_000 if i >= 3 else 0) for i in range(1, 11)
                        for _ in range(2)])
    monkeypatch.setattr(bench_graph.time, 'monotonic_ns', lambda: next(times))
    monkeypatch.setattr(bench_graph.time, 'sleep', lambda seconds: None)
    result = bench_graph.timer_role(100.0, 0.1)
    assert result['periods'] == 10
    assert result['late_percent'] == pytest.approx(10.0)
    assert result['worst_ms'] == pytest.approx(5.0)


def test_the_law_figure_times_every_law_against_the_ismc_step():
    from ismc_controller.bench import laws
    from ismc_controller.core.peer_laws import LAWS
    assert bench.FIGURES['law_steps'] is laws.law_steps
    times = laws.step_times(40, 1, 3)
    assert list(times) == list(LAWS)
    assert all(0.0 < value < 1e7 for value in times.values())
    # MPPI samples 1000 sequences of 56 steps: far dearer than the ISMC step
    assert times['mppi'] > 20 * times['ismc']
