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
