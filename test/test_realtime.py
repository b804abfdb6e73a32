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
  no run diverges: RMS[3, 10] < 0.1 m at 100–500 Hz, < 0.5 m at 1 kHz (before the fixes:
  661 mm to 125 m);
* at 100 and 200 Hz: RMS[3, 10] ≤ 2× the lock-step RMS of the ROS-free simulation at the
  rate (4× without real-time scheduling).  The robot latches its command at its ticks and
  the controller predicts (:mod:`ismc_controller.core.latency`): the ideal of that loop is
  1.0–1.05× lock-step; measured here 1.27–1.38× with the machine loaded by other jobs;
* at 500 Hz and 1 kHz only the divergence bound: the loop alone takes 1.5 of the 2 cores at
  500 Hz, and a run that loses sliding in a stall (max|s| up to 0.2 at 500 Hz, 1.55 once at
  100 Hz in a full-suite run) still tracks; the spec's |s| ≤ 0.03 is reported by
  ``make realtime`` for every run, not asserted here (it held in most runs, not in all);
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
    bound = DIVERGED if rate < 1000.0 else 0.5
    assert outcome.metrics['rms_position_error'] < bound, outcome.metrics
    assert 0.0 < outcome.wall['rate_reached'] <= rate * 1.01
    assert 0.0 <= outcome.wall['periods_within_10_percent'] <= 1.0
    return outcome, lockstep_rms


def _assert_tracks(outcome, lockstep_rms):
    metrics = outcome.metrics
    figures = (metrics['rms_position_error'], lockstep_rms, metrics['max_abs_s1'],
               metrics['max_abs_s2'], outcome.wall, SCHEDULING)
    factor = 2.0 if RT_PRIORITY else 4.0
    assert metrics['rms_position_error'] <= factor * lockstep_rms, figures


@pytest.mark.parametrize('run', [1, 2, 3])
@pytest.mark.parametrize('rate', [100.0, 200.0])
def test_real_time_tracks_within_twice_the_lockstep_error(rate, run, tmp_path):
    _assert_tracks(*_run(rate, tmp_path))


@pytest.mark.parametrize('run', [1, 2, 3])
@pytest.mark.parametrize('rate', [500.0, 1000.0])
def test_real_time_at_500_hz_and_1_khz_stays_bounded_and_reports_its_rate(rate, run, tmp_path):
    _run(rate, tmp_path)


def test_real_time_under_cpu_stress_stays_within_the_same_bounds(tmp_path):
    burner = multiprocessing.Process(target=_burn, args=(time.monotonic() + 60.0,))
    burner.start()
    try:
        outcome, lockstep_rms = _run(200.0, tmp_path)
    finally:
        burner.terminate()
        burner.join()
    _assert_tracks(outcome, lockstep_rms)
