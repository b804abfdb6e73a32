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
Helpers for the node tests: a private ROS session, bounded spinning, and driver nodes.

Nothing here is a test.  The test modules import it as ``import ros_harness``: pytest's
default ``prepend`` import mode puts the directory of the test file (``test/``) on
``sys.path``, so no ``sys.path`` manipulation and no ``__init__.py`` are needed.

* :func:`ros_session` — a context manager giving a private :class:`rclpy.Context` with a
  :class:`~rclpy.executors.SingleThreadedExecutor`; every node made through the session is
  destroyed, and the context shut down, on exit (also when the test fails).
* :func:`spin_until` / :func:`spin_for` — bounded ``spin_once(timeout_sec=0.05)`` loops.
* :class:`ControllerDriver` — stands in for the plant and the reference publisher of a
  controller under test: publishes ``odom`` and ``reference`` (nav_msgs/Odometry) with the
  stamps it is given and collects ``cmd_vel``, ``ismc/sliding_surface`` and ``/diagnostics``.
* :class:`PlantDriver` — stands in for the controller of a plant under test: publishes
  ``cmd_vel`` (Twist or TwistStamped), collects ``odom``, and can answer every odometry
  message by itself (a fake lock-step controller).

The topics use the package's own QoS profiles (:mod:`ismc_controller.ros.qos`), so a QoS
mismatch in a node shows up here as a matching timeout.
"""

import contextlib
import math
import time
from typing import Callable, Iterator, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from ismc_controller.core.geometry import yaw_to_quaternion
from ismc_controller.ros.conversions import ns_to_stamp, stamp_to_ns
from ismc_controller.ros.qos import (COMMAND_QOS, DIAGNOSTICS_QOS, MONITOR_QOS, REFERENCE_QOS,
                                     STATE_QOS)
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

# [s] wall: DDS matching of a late joiner takes 2–3 s on this machine; leave room for load.
MATCH_TIMEOUT = 15.0
SPIN_STEP = 0.05   # [s] wall: timeout of one spin_once
# A fake controller: odometry in, the (v [m/s], w [rad/s], stamp [ns]) commands to send out.
Answer = Callable[[Odometry], List[Tuple[float, float, int]]]


class RosSession:
    """A private context and executor; nodes added with :meth:`add` are cleaned up."""

    def __init__(self, context: rclpy.Context, executor: SingleThreadedExecutor) -> None:
        """Wrap an initialised context and its executor."""
        self.context = context
        self.executor = executor
        self.nodes: List[Node] = []

    def add(self, factory: Callable[..., Node], **kwargs) -> Node:
        """
        Build a node in this session's context and add it to the executor.

        :param factory: a node class (or any callable taking ``context=`` and ``**kwargs``).
        :param kwargs: passed on, e.g. ``parameter_overrides=[Parameter(...)]``.
        :return: the node.
        """
        node = factory(context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin this session's executor until ``predicate`` holds; see :func:`spin_until`."""
        return spin_until(self.executor, predicate, timeout)

    def spin_for(self, duration: float) -> None:
        """Spin this session's executor for ``duration`` seconds of wall time."""
        spin_for(self.executor, duration)


@contextlib.contextmanager
def ros_session() -> Iterator[RosSession]:
    """
    Yield a private ROS session; destroy its nodes and shut its context down afterwards.

    The domain id comes from ``ROS_DOMAIN_ID`` (test/conftest.py makes sure it is set and
    that discovery stays on loopback).

    :return: a context manager yielding a :class:`RosSession`.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    session = RosSession(context, executor)
    try:
        yield session
    finally:
        for node in reversed(session.nodes):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        context.try_shutdown()


def spin_until(executor, predicate: Callable[[], bool], timeout: float) -> bool:
    """
    Spin until ``predicate()`` is true or ``timeout`` seconds (wall) have passed.

    :param executor: the executor to spin.
    :param predicate: the condition, checked before every ``spin_once``.
    :param timeout: the wall-clock bound [s].
    :return: whether the condition became true.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() >= deadline:
            return bool(predicate())
        executor.spin_once(timeout_sec=SPIN_STEP)
    return True


def spin_for(executor, duration: float) -> None:
    """
    Spin for ``duration`` seconds of wall time (pacing, not waiting for a condition).

    :param executor: the executor to spin.
    :param duration: [s].
    """
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(SPIN_STEP, max(0.0, deadline - time.monotonic())))


def odometry(stamp_ns: int, x: float, y: float, theta: float, v: float = 0.0, w: float = 0.0,
             quaternion: Optional[Tuple[float, float, float, float]] = None) -> Odometry:
    """
    Build a nav_msgs/Odometry for ``odom`` or ``reference``; ``quaternion`` overrides θ.

    :param stamp_ns: header stamp [ns].
    :param x: position x [m].
    :param y: position y [m].
    :param theta: heading [rad] (ignored when ``quaternion`` is given).
    :param v: twist linear x [m/s].
    :param w: twist angular z [rad/s].
    :param quaternion: (x, y, z, w) to put in the message as is, e.g. a bad one.
    :return: the message (frames ``odom`` → ``base_link``).
    """
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x = float(x)
    msg.pose.pose.position.y = float(y)
    q = quaternion if quaternion is not None else yaw_to_quaternion(theta)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(c) for c in q)
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(w)
    return msg


def command_of(msg) -> Tuple[float, float]:
    """Return (v, w) of a Twist or TwistStamped."""
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return (twist.linear.x, twist.angular.z)


def is_zero_command(msg) -> bool:
    """Whether a Twist or TwistStamped commands (0, 0)."""
    return command_of(msg) == (0.0, 0.0)


class ControllerDriver(Node):
    """
    The world of a controller under test: publishes ``odom``/``reference``, records outputs.

    Recorded, in order of arrival: :attr:`commands` (Twist or TwistStamped),
    :attr:`surfaces` (Vector3Stamped) and :attr:`diagnostics` (DiagnosticStatus, every status
    of every array).

    :param stamped_cmd_vel: subscribe ``cmd_vel`` as TwistStamped instead of Twist.
    """

    def __init__(self, stamped_cmd_vel: bool = False, **kwargs) -> None:
        """Create the publishers and the recording subscriptions."""
        super().__init__('controller_driver', **kwargs)
        self.commands: list = []
        self.surfaces: List[Vector3Stamped] = []
        self.diagnostics: list = []
        self._odom_pub = self.create_publisher(Odometry, 'odom', STATE_QOS)
        self._reference_pub = self.create_publisher(Odometry, 'reference', REFERENCE_QOS)
        cmd_type = TwistStamped if stamped_cmd_vel else Twist
        self._cmd_sub = self.create_subscription(cmd_type, 'cmd_vel', self.commands.append,
                                                 COMMAND_QOS)
        self._surface_sub = self.create_subscription(
            Vector3Stamped, 'ismc/sliding_surface', self.surfaces.append, MONITOR_QOS)
        self._diagnostics_sub = self.create_subscription(
            DiagnosticArray, '/diagnostics', lambda m: self.diagnostics.extend(m.status),
            DIAGNOSTICS_QOS)

    def now_ns(self) -> int:
        """Return the driver's clock [ns] (system time: both sides run without sim time)."""
        return self.get_clock().now().nanoseconds

    def matched(self, with_outputs: bool = True) -> bool:
        """Whether the controller's subscriptions (and, optionally, outputs) are matched."""
        inputs = (self._odom_pub.get_subscription_count() >= 1
                  and self._reference_pub.get_subscription_count() >= 1)
        if not with_outputs:
            return inputs
        return inputs and self._cmd_sub.get_publisher_count() >= 1 \
            and self._surface_sub.get_publisher_count() >= 1

    def publish_odom(self, msg: Odometry) -> None:
        """Publish one ``odom`` message."""
        self._odom_pub.publish(msg)

    def publish_reference(self, msg: Odometry) -> None:
        """Publish one ``reference`` message."""
        self._reference_pub.publish(msg)

    def commands_stamped(self, stamp_ns: int) -> list:
        """Return the recorded TwistStamped commands whose stamp is ``stamp_ns``."""
        return [m for m in self.commands if stamp_to_ns(m.header.stamp) == stamp_ns]

    def surfaces_stamped(self, stamp_ns: int) -> List[Vector3Stamped]:
        """Return the recorded sliding-surface samples whose stamp is ``stamp_ns``."""
        return [m for m in self.surfaces if stamp_to_ns(m.header.stamp) == stamp_ns]

    def control_statuses(self) -> list:
        """Return the recorded diagnostic statuses of the controller ('control' in the name)."""
        return [s for s in self.diagnostics if 'control' in s.name]


class PlantDriver(Node):
    """
    The controller side of a plant under test: publishes ``cmd_vel``, records ``odom``.

    :param stamped_cmd_vel: publish TwistStamped instead of Twist.
    :param answer: if given, called with every received odometry message; it returns the
        commands to publish on ``cmd_vel`` in answer, as (v, w, stamp [ns]) tuples (the stamp
        is used only when stamped; an empty list: no answer).
    """

    def __init__(self, stamped_cmd_vel: bool = False, answer: Optional[Answer] = None,
                 **kwargs) -> None:
        """Create the command publisher and the odometry subscription."""
        super().__init__('plant_driver', **kwargs)
        self.odometry: List[Odometry] = []
        self.sent: list = []
        self._answer = answer
        self._cmd_type = TwistStamped if stamped_cmd_vel else Twist
        self._cmd_pub = self.create_publisher(self._cmd_type, 'cmd_vel', COMMAND_QOS)
        self._odom_sub = self.create_subscription(Odometry, 'odom', self._on_odom, STATE_QOS)

    def matched(self) -> bool:
        """Whether the plant's ``cmd_vel`` subscription and ``odom`` publisher are matched."""
        return self._cmd_pub.get_subscription_count() >= 1 \
            and self._odom_sub.get_publisher_count() >= 1

    def command(self, v: float, w: float, stamp_ns: int = 0):
        """Build a command message of the driver's type (the stamp is used if stamped)."""
        if self._cmd_type is TwistStamped:
            msg = TwistStamped()
            msg.header.stamp = ns_to_stamp(stamp_ns)
            msg.header.frame_id = 'base_link'
            twist = msg.twist
        else:
            msg = twist = Twist()
        twist.linear.x = float(v)
        twist.angular.z = float(w)
        return msg

    def send(self, v: float, w: float, stamp_ns: int = 0) -> None:
        """Publish one command."""
        msg = self.command(v, w, stamp_ns)
        self.sent.append(msg)
        self._cmd_pub.publish(msg)

    def _on_odom(self, msg: Odometry) -> None:
        self.odometry.append(msg)
        if self._answer is not None:
            for v, w, stamp_ns in self._answer(msg):
                self.send(v, w, stamp_ns)


def pose_of(msg: Odometry) -> Tuple[float, float, float]:
    """Return (x, y, yaw) of an odometry message (yaw of a planar unit quaternion)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return (p.x, p.y, 2.0 * math.atan2(q.z, q.w))
