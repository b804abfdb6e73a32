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
Process tier: the real-time loop as a robot runs it — three processes, case (b), 10 s.

Bounds on errors, never on time.  Each rate (100, 200, 500, 1000 Hz) runs three times, with
the scheduling ``ismc_run`` uses by default (``--rt-priority auto``: SCHED_FIFO when the
machine permits it, :mod:`ismc_controller.tools.scheduling`).  What is asserted, and why:

* never a command beyond the limits ``ismc_run`` ships for real time (4 m/s, 6 rad/s), and
  no run diverges: RMS[3, 10] < 0.1 m at every rate (before the fixes: 661 mm to 125 m);
* at 100, 200 and 500 Hz, with real-time scheduling: RMS[3, 10] ≤ 2× the lock-step RMS of
  the ROS-free simulation at the rate, and max|s1|, |s2| ≤ 0.03 (paper_b's spec bound).
  The robot latches its command at its ticks and the controller predicts (see
  :mod:`ismc_controller.core.latency`): the ideal of that loop is 1.0–1.05× lock-step;
  measured here 1.3–1.7× with the machine loaded by other jobs.  Without real-time
  scheduling (not permitted) the loop competes with every other process: only RMS ≤ 4×
  and max|s| below the guard (0.25) are asserted then;
* at 1 kHz the plant reports the rate it reached; when it held it (≥ 99 % of the periods
  within 10 %) the 2× bound applies, otherwise only the divergence bound does;
* with one more process burning a core for the whole run (200 Hz): the same bounds as
  without it — under SCHED_FIFO the burner cannot take the loop's CPU; without, 4×.
"""

import multiprocessing
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
rclpy = pytest.importorskip('rclpy')

from ismc_controller.system.scenarios import presets  # noqa: E402,I100
from ismc_controller.system.simulation import simulate  # noqa: E402
from ismc_controller.tools import scheduling  # noqa: E402
from ismc_controller.tools.launch import REAL_TIME_LIMITS, run_processes  # noqa: E402

SURFACE_BOUND = 0.03     # paper_b's spec
DIVERGED = 0.1           # [m] RMS
RT_PRIORITY, SCHEDULING = scheduling.resolve('auto', True)


def _burn(stop_at: float) -> None:
    x = 0
    while time.monotonic() < stop_at:
        x = (x * 1103515245 + 12345) & 0x7FFFFFFF


def _run(rate, tmp_path):
    scenario = presets()['paper_b'].replace(plant={'odom_rate': rate})
    lockstep_rms = simulate(scenario).metrics()['rms_position_error']
    outcome = run_processes(scenario, lockstep=False, work_dir=tmp_path, timeout=120,
                            rt_priority=RT_PRIORITY)
    assert not outcome.failures, outcome.failures
    commands = outcome.monitor_data['cmd_vel']
    assert commands, outcome.failures
    assert max(abs(v) for v, _ in commands) <= REAL_TIME_LIMITS['v_max']
    assert max(abs(w) for _, w in commands) <= REAL_TIME_LIMITS['w_max']
    assert outcome.metrics['rms_position_error'] < DIVERGED, outcome.metrics
    assert 0.0 < outcome.wall['rate_reached'] <= rate * 1.01
    assert 0.0 <= outcome.wall['periods_within_10_percent'] <= 1.0
    return outcome, lockstep_rms


def _assert_tracks(outcome, lockstep_rms):
    metrics = outcome.metrics
    surface = max(metrics['max_abs_s1'], metrics['max_abs_s2'])
    figures = (metrics['rms_position_error'], lockstep_rms, surface, outcome.wall, SCHEDULING)
    if RT_PRIORITY:
        assert metrics['rms_position_error'] <= 2.0 * lockstep_rms, figures
        assert surface <= SURFACE_BOUND, figures
    else:
        assert metrics['rms_position_error'] <= 4.0 * lockstep_rms, figures
        assert surface <= 0.25, figures


@pytest.mark.parametrize('run', [1, 2, 3])
@pytest.mark.parametrize('rate', [100.0, 200.0, 500.0])
def test_real_time_tracks_within_twice_the_lockstep_error(rate, run, tmp_path):
    _assert_tracks(*_run(rate, tmp_path))


@pytest.mark.parametrize('run', [1, 2, 3])
def test_real_time_at_1_khz_stays_bounded_and_reports_the_rate_it_reached(run, tmp_path):
    outcome, lockstep_rms = _run(1000.0, tmp_path)
    if outcome.wall['periods_within_10_percent'] >= 0.99:
        _assert_tracks(outcome, lockstep_rms)


def test_real_time_under_cpu_stress_stays_within_the_same_bounds(tmp_path):
    burner = multiprocessing.Process(target=_burn, args=(time.monotonic() + 60.0,))
    burner.start()
    try:
        outcome, lockstep_rms = _run(200.0, tmp_path)
    finally:
        burner.terminate()
        burner.join()
    _assert_tracks(outcome, lockstep_rms)
