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
Node tier: the sliding-loss guard trips when it must, and never on the paper's presets.

Lock-step in one process (deterministic): when the matched disturbance exceeds M, s leaves
the surface, the guard declares a fault, the robot is commanded zero, /diagnostics says ERROR,
and the recorded run fails its check with the guard's reason.  On the paper's cases the
guard stays quiet (their max|s| is 0.011, the bound 0.25).
"""

import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip('rclpy')

from ismc_controller.bag.check import check_bag  # noqa: E402,I100
from ismc_controller.launch.recording import in_process_recorder  # noqa: E402
from ismc_controller.launch.runner import run_in_process  # noqa: E402
from ismc_controller.system.scenarios import presets  # noqa: E402


@pytest.mark.parametrize('case', ['paper_a', 'paper_b', 'paper_c'])
def test_the_guard_does_not_trip_on_the_paper_presets(case):
    outcome = run_in_process(presets()[case].replace(plant={'duration': 4.0}))
    assert not outcome.failures, outcome.failures
    assert outcome.controller_counters['guard_trips'] == 0
    assert outcome.controller_counters['health_alarms'] == 0     # no false alarm (health)
    assert outcome.metrics['missed_steps'] == 0


def test_a_matched_disturbance_beyond_m_trips_the_guard_stops_the_robot_and_fails_the_check(
        tmp_path):
    # A matched bias p1 = 1 m/s on top of (46) against M1 = 0.5: rejection needs M1 > |p1|,
    # so s2 drifts at about 0.5 m/s and leaves the guard's 0.25 within a second.
    scenario = presets()['paper_b'].replace(controller={'m1': 0.5}, plant={'duration': 3.0},
                                            disturbance={'p1_bias': 1.0})
    bag = tmp_path / 'guard.mcap'
    outcome = run_in_process(scenario, extra_nodes=[in_process_recorder(bag, scenario, True)])
    assert not outcome.failures, outcome.failures
    counters = outcome.controller_counters
    assert counters['guard_trips'] >= 1
    # After the trip the robot is stopped: some commands are exactly zero, and every answer
    # is finite and within what the law commands.
    commands = outcome.monitor_data['cmd_vel']
    assert any(v == 0.0 and w == 0.0 for v, w in commands[1:])
    report = check_bag(bag)
    assert report.verdict['result'] == 'fail'
    reasons = ' '.join(report.verdict['reasons'])
    assert 'guard tripped' in reasons, reasons


@pytest.mark.parametrize('rate, lockstep', [
    (200.0, True),
    pytest.param(100.0, True, marks=pytest.mark.extended),
    pytest.param(1000.0, True, marks=pytest.mark.extended),
    pytest.param(100.0, False, marks=pytest.mark.extended),
    pytest.param(200.0, False, marks=pytest.mark.extended)])
def test_the_sliding_health_warns_before_a_ramping_disturbance_leaves_the_surface(
        tmp_path, rate, lockstep):
    # p1 ramps at 1 m/s² from t = 0.5 s against M1 = 3 (core: test_sliding_health.py, WARN
    # 0.78 s before max|s| passes 0.03 in the ROS-free loop): over DDS the controller's
    # /diagnostics says WARN, then ERROR, before |s| leaves the spec's 0.03, and before the
    # guard (0.25) trips; at 100 Hz - 1 kHz, in lock-step and in real time (normal
    # scheduling: one real-time loop of the suite at a time, no SCHED_FIFO needed for 4 s).
    from ismc_controller.bag.reader import read_topics
    ramp = {'mode': 'matched', 'p1_sine_amplitude': 0.0, 'p1_ramp_rate': 1.0,
            'p1_ramp_time': 0.5, 'p3_sine_amplitude': 0.3, 'p3_sine_frequency': 3.0}
    scenario = presets()['paper_b'].replace(plant={'duration': 4.0, 'odom_rate': rate},
                                            disturbance=ramp)
    bag = tmp_path / 'ramp.mcap'
    outcome = run_in_process(scenario, lockstep=lockstep,
                             extra_nodes=[in_process_recorder(bag, scenario, lockstep)])
    assert not outcome.failures, outcome.failures
    assert outcome.controller_counters['health_alarms'] >= 1
    topics = read_topics(bag, ['/diagnostics', '/ismc/sliding_surface'])

    def stamp(message):
        return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
    surface = [(stamp(m), max(abs(m.vector.x), abs(m.vector.y)))
               for _, m in topics['/ismc/sliding_surface']]
    levels = [(stamp(m), status.level[0] if isinstance(status.level, bytes)
               else int(status.level), status.message)
              for _, m in topics['/diagnostics'] for status in m.status
              if status.name.startswith('ismc_controller')]
    # From the ramp's start (in real time the first steps' irregular periods may move s:
    # that is not the ramp's doing).
    start = surface[0][0] + 0.5
    t_cross = next(t for t, s in surface if s > 0.03 and t >= start)
    t_warn = next(t for t, level, _ in levels if level >= 1 and t >= start)
    t_error = next(t for t, level, _ in levels if level >= 2 and t >= start)
    print(f'{rate:g} Hz {"lock-step" if lockstep else "real time"}: WARN at {t_warn:.3f} s, '
          f'ERROR at {t_error:.3f} s, max|s| > 0.03 at {t_cross:.3f} s: lead '
          f'{t_cross - t_warn:.3f} s')
    # At 100 Hz the relay's ripple M·T = 0.03 is the spec's bound itself: |s| touches it as
    # soon as the disturbance takes most of M.  Measured leads: lock-step 0.19 s at 100 Hz,
    # 0.76 s at 200 Hz, 0.81 s at 1 kHz; real time 0.05-0.09 s at 100 Hz (WARN only just
    # first), 0.78-1.07 s at 200 Hz.
    lead = (0.1 if lockstep else 0.0) if rate <= 100.0 else (0.5 if lockstep else 0.3)
    assert t_cross - t_warn > lead, (t_warn, t_cross, levels[:5])
    assert t_warn < t_error
    assert rate <= 100.0 or t_error < t_cross     # at 100 Hz ERROR comes 0.26 s after
    first_alarm = next(m for _, level, m in levels if level >= 1)
    assert first_alarm.startswith('sliding health: disturbance estimate at'), first_alarm
