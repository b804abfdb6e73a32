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
Unicycles written from the public interface only: topics, types and QoS.

They import nothing of this package: they are what a user's simulator bridge or robot looks
like to the controller.

* :class:`MiniPlant`, lock-step: each step it publishes ``/clock`` (with the QoS it is given:
  a bridge's reliable + volatile, ``ros2 bag play --clock``'s best effort, ...) and then
  ``odom`` stamped with that time, waits for the ``cmd_vel`` answer, and moves the robot
  along the exact arc of the held (v, w) over one period.
* :class:`RealTimeMiniPlant`, real time: a timer on the node clock publishes ``odom``
  stamped now; a command acts from the moment it arrives (not at a tick, unlike the
  package's plant), and the odometry's twist is left empty unless asked for.  It publishes
  nothing else (no applied-command report).
"""

import math

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

RELIABLE_VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
RELIABLE_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)


class MiniPlant(Node):
    """A lock-step unicycle with its own /clock."""

    def __init__(self, clock_qos: QoSProfile, *, rate: float = 200.0, steps: int = 400,
                 pose=(2.0, 0.5, math.radians(20.0)), **kwargs) -> None:
        """Create the topics; the run starts with :meth:`start`."""
        super().__init__('mini_plant', **kwargs)
        self.period_ns = int(round(1e9 / rate))
        self.steps = steps
        self.pose = list(pose)
        self.step = 0
        self.poses = []
        self._clock_pub = self.create_publisher(Clock, '/clock', clock_qos)
        self._odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE_VOLATILE)
        self._cmd_sub = self.create_subscription(Twist, 'cmd_vel', self._on_cmd,
                                                 RELIABLE_VOLATILE)

    def peers_ready(self, clock_readers: int = 2) -> bool:
        """Tell whether the controller and the reference publisher are matched."""
        return (self._odom_pub.get_subscription_count() >= 1
                and self._cmd_sub.get_publisher_count() >= 1
                and self._clock_pub.get_subscription_count() >= clock_readers)

    def start(self) -> None:
        """Publish step 0."""
        self._tick()

    @property
    def finished(self) -> bool:
        """Tell whether every step has been answered."""
        return self.step >= self.steps

    def republish_clock(self) -> None:
        """Publish the current time again (a bridge's clock keeps ticking; odom is not resent)."""
        self._publish_clock(self.step * self.period_ns)

    def _publish_clock(self, stamp: int) -> None:
        sec, nanosec = divmod(stamp, 1_000_000_000)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = sec, nanosec
        self._clock_pub.publish(clock)

    def _tick(self) -> None:
        stamp = self.step * self.period_ns
        sec, nanosec = divmod(stamp, 1_000_000_000)
        self._publish_clock(stamp)
        odom = Odometry()
        odom.header.stamp.sec, odom.header.stamp.nanosec = sec, nanosec
        odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
        x, y, theta = self.pose
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        odom.pose.pose.orientation.z = math.sin(theta / 2.0)
        odom.pose.pose.orientation.w = math.cos(theta / 2.0)
        self.poses.append((stamp, x, y, theta))
        self._odom_pub.publish(odom)

    def _on_cmd(self, msg: Twist) -> None:
        if self.finished:
            return
        v, w, dt = msg.linear.x, msg.angular.z, self.period_ns * 1e-9
        x, y, theta = self.pose
        half = 0.5 * w * dt
        chord = v * dt * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        self.pose = [x + chord * math.cos(theta + half), y + chord * math.sin(theta + half),
                     theta + w * dt]
        self.step += 1
        if not self.finished:
            self._tick()


class RealTimeMiniPlant(Node):
    """A real-time unicycle that applies each command when it arrives."""

    def __init__(self, *, rate: float = 100.0, pose=(2.0, 0.5, math.radians(20.0)),
                 with_twist: bool = False, **kwargs) -> None:
        """Create the topics; ticking starts with :meth:`start`."""
        super().__init__('mini_rt_plant', **kwargs)
        self.rate, self.with_twist = rate, with_twist
        self.pose = list(pose)
        self.command = (0.0, 0.0)
        self.poses = []
        self._last = None
        self._odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE_VOLATILE)
        self._cmd_sub = self.create_subscription(Twist, 'cmd_vel', self._on_cmd,
                                                 RELIABLE_VOLATILE)
        self._timer = None

    def peers_ready(self) -> bool:
        """Tell whether a controller is matched both ways."""
        return (self._odom_pub.get_subscription_count() >= 1
                and self._cmd_sub.get_publisher_count() >= 1)

    def start(self) -> None:
        """Start ticking."""
        self._last = self.get_clock().now().nanoseconds
        self._timer = self.create_timer(1.0 / self.rate, self._tick)

    def _advance(self, now: int) -> None:
        dt = (now - self._last) * 1e-9
        v, w = self.command
        x, y, theta = self.pose
        half = 0.5 * w * dt
        chord = v * dt * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        self.pose = [x + chord * math.cos(theta + half), y + chord * math.sin(theta + half),
                     theta + w * dt]
        self._last = now

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        self._advance(now)
        odom = Odometry()
        odom.header.stamp.sec, odom.header.stamp.nanosec = divmod(now, 1_000_000_000)
        odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
        x, y, theta = self.pose
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        odom.pose.pose.orientation.z = math.sin(theta / 2.0)
        odom.pose.pose.orientation.w = math.cos(theta / 2.0)
        if self.with_twist:
            odom.twist.twist.linear.x, odom.twist.twist.angular.z = self.command
        self.poses.append((now, x, y, theta))
        self._odom_pub.publish(odom)

    def _on_cmd(self, msg: Twist) -> None:
        if self._last is not None:
            self._advance(self.get_clock().now().nanoseconds)
        self.command = (msg.linear.x, msg.angular.z)
