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

"""Intruders on the domain: a stale simulator on ``odom``, a second ``cmd_vel`` publisher."""

import copy

from ismc_controller.system.scenarios import presets
import pytest

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import Twist  # noqa: E402,I100
from ismc_controller.launch.runner import run_in_process  # noqa: E402
from ismc_controller.ros.qos import COMMAND_QOS, STATE_QOS  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.node import Node  # noqa: E402


class StaleSimulator(Node):
    """Publishes odometry at the plant's stamps with its own pose, and owns a cmd_vel writer."""

    def __init__(self, **kwargs):
        """Echo every odometry stamp with a pose 1 km off (unmistakable if ever used)."""
        super().__init__('stale_simulator', **kwargs)
        self._odom_pub = self.create_publisher(Odometry, 'odom', STATE_QOS)
        self._cmd_pub = self.create_publisher(Twist, 'cmd_vel', COMMAND_QOS)
        self.create_subscription(Odometry, 'odom', self._on_odom, STATE_QOS)
        self.sent = 0

    def _on_odom(self, msg):
        if msg.pose.pose.position.z == 1.0:
            return  # its own
        out = copy.copy(msg)
        out.pose.pose.position.x += 1000.0
        out.pose.pose.position.z = 1.0
        self._odom_pub.publish(out)
        self.sent += 1


def test_a_second_odometry_source_is_detected_reported_and_never_mixed_in():
    # Lock-step: the stale simulator answers every plant odometry with its own at the same
    # stamp.  The controller sees both in the graph (two odom publishers, another cmd_vel
    # writer) and in the stamps (one stamp, two poses) and holds the robot from each conflict
    # for guard_clear_time.  Never mixed in: no step of the law ever used the intruder's pose
    # (1 km off: every tracking error the controller published is the plant's, below 10 m),
    # and the robot is held most of the run.
    scenario = presets()['paper_b'].replace(plant={'duration': 2.0})
    nodes = []

    def intruder(context, namespace):
        nodes.append(StaleSimulator(context=context, namespace=namespace))
        return nodes[-1]

    outcome = run_in_process(scenario, timeout=300.0, extra_nodes=[intruder])
    assert outcome.failures == []
    counters = outcome.controller_counters
    assert counters['conflicting_odom'] > 100 and nodes[0].sent > 100
    assert counters['graph_intruders'] >= 1
    errors = [vector for _, vector in outcome.monitor_data['ismc/tracking_error']]
    assert errors and max(max(abs(e[0]), abs(e[1])) for e in errors) < 10.0
    commands = outcome.monitor_data['cmd_vel']
    held = sum(1 for command in commands if command == (0.0, 0.0))
    assert held > 0.8 * len(commands)
