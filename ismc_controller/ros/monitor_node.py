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
A monitor node: collects what the three nodes publish, for the run's metrics.

Used by ``ismc_run`` and the tests; it only stores message values (no computation in the
callbacks) and hands them to :mod:`ismc_controller.core.run_series`.
"""

from __future__ import annotations

from typing import Dict, List

from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from ismc_controller.ros import wire
from ismc_controller.ros.conversions import clock_reader
from ismc_controller.ros.qos import recording_qos
from ismc_controller.ros.time_source import read_clock_raw
from ismc_controller.system import contract
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy


class RunMonitor(Node):
    """Subscribes every run topic and keeps the values."""

    TOPICS = (contract.ODOM, contract.REFERENCE, contract.CMD_VEL, contract.SLIDING_SURFACE,
              contract.TRACKING_ERROR, contract.NOMINAL_CMD, contract.SWITCHING_CMD,
              contract.DISTURBANCE, contract.GROUND_TRUTH, contract.PATH_PROGRESS,
              contract.DISTURBANCE_ESTIMATE)

    # What the metrics need (run_series): enough when a recorder keeps the rest.
    METRIC_TOPICS = contract.METRIC_TOPICS

    def __init__(self, stamped_cmd_vel: bool = False, name: str = 'ismc_run_monitor',
                 topics=TOPICS, best_effort: bool = False,
                 **kwargs) -> None:
        """
        Subscribe everything.

        :param stamped_cmd_vel: subscribe ``cmd_vel`` as TwistStamped.
        :param name: the node name.
        :param topics: the topics to keep (default all of :data:`TOPICS`).
        :param best_effort: subscribe best effort (real time): a monitor that falls behind
            then loses samples (counted by the run as "monitor kept") instead of making the
            loop's reliable writers hold and repair them — measured at 1 kHz on two cores, a
            lagging reliable monitor took the controller from 64 % to 100–130 % of a core and
            the loop from 1000 to ~500 steps/s.
        """
        super().__init__(name, **kwargs)
        read_clock_raw(self)  # /clock read from its bytes (ros/time_source.py)
        self.topics = tuple(t for t in self.TOPICS if t in topics)
        self.data: Dict[str, List] = {topic: [] for topic in self.TOPICS}
        # Arrival times (node clock, ns) of odom, tracking_error and cmd_vel, for latency
        # figures (tracking_error carries the odometry stamp it answers).
        self.arrivals: Dict[str, List[int]] = {contract.ODOM: [], contract.CMD_VEL: [],
                                               contract.TRACKING_ERROR: []}
        self._subscriptions_by_topic = {}
        cmd_type = TwistStamped if stamped_cmd_vel else Twist

        now_ns = clock_reader(self.get_clock())
        errors = self.data[contract.TRACKING_ERROR]
        # cmd_vel received before the first tracking-error sample (real time: the watchdog's
        # zeros while the controller waited for odometry; they answer no sample).
        self.early_commands = 0

        # Messages that could not be read, per topic (bytes that are not the type).
        self.refused: Dict[str, int] = {}

        def keep(topic, convert):
            store = self.data[topic]
            arrivals = self.arrivals.get(topic)

            def callback(data):
                try:
                    value = convert(data)
                except ValueError:
                    self.refused[topic] = self.refused.get(topic, 0) + 1
                    return
                if topic == contract.CMD_VEL and not errors:
                    self.early_commands += 1
                store.append(value)
                if arrivals is not None:
                    arrivals.append(now_ns())
            return callback

        # Read from the CDR bytes (ros/wire.py): the monitor sees every message of the loop,
        # and an rclpy message object costs it several times the CPU.
        def odometry(data):
            m = wire.read_odometry(data)
            return (m.stamp, m.x, m.y, m.qz, m.qw, m.vx, m.wz)

        def vector(data):
            m = wire.read_vector3_stamped(data)
            return (m.stamp, (m.x, m.y, m.z))

        def twist_stamped(data):
            m = wire.read_twist_stamped(data)
            return (m.stamp, (m.vx, m.wz))

        read_command = wire.read_twist_stamped if stamped_cmd_vel else wire.read_twist

        def command(data):
            m = read_command(data)
            return (m.vx, m.wz)

        latched = recording_qos(DurabilityPolicy.TRANSIENT_LOCAL)
        volatile = recording_qos(DurabilityPolicy.VOLATILE)
        if best_effort:
            latched.reliability = volatile.reliability = ReliabilityPolicy.BEST_EFFORT
        spec = {contract.ODOM: (Odometry, odometry, volatile),
                contract.REFERENCE: (Odometry, odometry, latched),
                contract.CMD_VEL: (cmd_type, command, volatile),
                contract.SLIDING_SURFACE: (Vector3Stamped, vector, volatile),
                contract.TRACKING_ERROR: (Vector3Stamped, vector, volatile),
                contract.NOMINAL_CMD: (TwistStamped, twist_stamped, volatile),
                contract.SWITCHING_CMD: (TwistStamped, twist_stamped, volatile),
                contract.DISTURBANCE: (Vector3Stamped, vector, volatile),
                contract.GROUND_TRUTH: (Odometry, odometry, volatile),
                contract.PATH_PROGRESS: (Vector3Stamped, vector, volatile),
                contract.DISTURBANCE_ESTIMATE: (Vector3Stamped, vector, volatile)}
        # Created in reverse: a writer that waits for its readers before it sends (the plant
        # on odom, the controller on cmd_vel) has then matched this node's other readers too,
        # since a participant announces its readers in creation order over one reliable,
        # ordered discovery stream (SEDP) and the writer's side matches them in that order.
        for topic, (msg_type, convert, qos) in reversed(list(spec.items())):
            if topic not in topics:
                continue
            self._subscriptions_by_topic[topic] = self.create_subscription(
                msg_type, topic, keep(topic, convert), qos, raw=True)

    def matched(self, topics=(contract.CMD_VEL, contract.REFERENCE, contract.SLIDING_SURFACE,
                              contract.TRACKING_ERROR)) -> bool:
        """Return True when every named subscription has at least one publisher."""
        return all(self._subscriptions_by_topic[t].get_publisher_count() >= 1
                   for t in topics if t in self._subscriptions_by_topic)
