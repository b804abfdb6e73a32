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
Message conversions shared by the nodes: stamps, odometry, vectors, diagnostics.

Each function refuses bad input with a ``ValueError`` that says what is wrong; the nodes count
and log what they refuse.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Tuple

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from ismc_controller.core.geometry import quaternion_to_yaw, yaw_to_quaternion
from ismc_controller.core.timing import stamp_nanoseconds
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.ros.wire import OdometryFields
from nav_msgs.msg import Odometry
from rclpy.node import Node


stamp_to_ns = stamp_nanoseconds  # the one conversion, shared with the ROS-free checker


def clock_reader(clock) -> Callable[[], int]:
    """
    Return a function that reads ``clock`` (an rclpy ``Clock``, sim time or not) in ns.

    ``clock.now().nanoseconds`` builds and validates a ``Time`` each call: 3.6 µs here against
    0.8 µs for the clock handle's own ``get_now()`` (rclpy 7.1.6, timeit), paid by every
    message the monitor, the recorder and the controller stamp with their arrival — about 6 %
    of a lock-step step in one process (py-spy).  The handle is the clock's for its life; a
    ``/clock`` that arrives later moves the same handle (the time source overrides it).
    """
    get_now = clock.handle.get_now
    return lambda: get_now().nanoseconds


def ns_to_stamp(nanoseconds: int) -> TimeMsg:
    """Return integer nanoseconds as a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


# --------------------------------------------------------------------------- message helpers
def pose_from_odometry(msg: Odometry) -> Tuple[float, float, float]:
    """
    Return (x, y, θ) of an odometry message, refusing bad input.

    :param msg: the odometry.
    :return: (x [m], y [m], θ [rad] in (−π, π]).
    :raises ValueError: on a non-finite position or a bad quaternion.
    """
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return _pose(p.x, p.y, q.x, q.y, q.z, q.w)


def reference_from_odometry(msg: Odometry) -> ReferenceSample:
    """
    Return the reference sample carried by a ``reference`` message.

    :param msg: pose = qr, twist = (vr, wr).
    :return: the sample (θr wrapped, as the quaternion carries it).
    :raises ValueError: on non-finite values or a bad quaternion.
    """
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return _reference(_pose(p.x, p.y, q.x, q.y, q.z, q.w), msg.twist.twist.linear.x,
                      msg.twist.twist.angular.z)


def pose_of(odom: OdometryFields) -> Tuple[float, float, float]:
    """:func:`pose_from_odometry` of odometry read from its bytes (:mod:`ros.wire`)."""
    return _pose(odom.x, odom.y, odom.qx, odom.qy, odom.qz, odom.qw)


def reference_of(odom: OdometryFields) -> ReferenceSample:
    """:func:`reference_from_odometry` of a reference read from its bytes."""
    return _reference(pose_of(odom), odom.vx, odom.wz)


def _pose(x: float, y: float, qx: float, qy: float, qz: float,
          qw: float) -> Tuple[float, float, float]:
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f'position is not finite: ({x!r}, {y!r})')
    return (x, y, quaternion_to_yaw(qx, qy, qz, qw))


def _reference(pose: Tuple[float, float, float], v: float, w: float) -> ReferenceSample:
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f'feed-forward is not finite: ({v!r}, {w!r})')
    return ReferenceSample(*pose, v, w)


def fill_odometry(msg: Odometry, stamp_ns: int, frame_id: str, child_frame_id: str,
                  x: float, y: float, theta: float, v: float, w: float,
                  v_lateral: float = 0.0) -> Odometry:
    """Fill an odometry message (pose in ``frame_id``, twist in ``child_frame_id``)."""
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.position.z = 0.0
    qx, qy, qz, qw = yaw_to_quaternion(theta)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = v
    msg.twist.twist.linear.y = v_lateral
    msg.twist.twist.angular.z = w
    return msg


def vector3_stamped(stamp_ns: int, frame_id: str, x: float, y: float,
                    z: float = 0.0) -> Vector3Stamped:
    """Build a ``geometry_msgs/Vector3Stamped``."""
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = float(x), float(y), float(z)
    return msg


def diagnostic_array(node: Node, name: str, level: int, message: str,
                     values: Dict[str, Any]) -> DiagnosticArray:
    """Build a one-status ``/diagnostics`` message stamped with the node's clock."""
    status = DiagnosticStatus(level=bytes([level]), name=f'{node.get_name()}: {name}',
                              message=message, hardware_id=node.get_fully_qualified_name(),
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = node.get_clock().now().to_msg()
    return array


OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
