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
The loop's CDR bytes (ismc_controller.ros.wire) against rclpy's own serialization.

Every writer's bytes are decoded by ``rclpy.serialization.deserialize_message`` into the
message the node used to build field by field, and every reader decodes what
``serialize_message`` made, over random values and frame names (hypothesis) — and over
messages read from the committed bags, which other tools wrote.  Bytes that are not the type
raise ValueError; another encapsulation takes rclpy's path.
"""

import math
import pathlib

from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from hypothesis import given, settings, strategies as st
from ismc_controller.core.geometry import yaw_to_quaternion
from ismc_controller.ros import wire
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

BAGS = pathlib.Path(__file__).resolve().parent.parent / 'bags'

frames = st.text(st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',)),
                 max_size=24)
numbers = st.floats(allow_nan=False, width=64)
stamps = st.integers(-(2 ** 31) * 10 ** 9, (2 ** 31 - 1) * 10 ** 9 + 999_999_999)


def _stamp(msg_stamp, stamp_ns):
    msg_stamp.sec, msg_stamp.nanosec = divmod(stamp_ns, 1_000_000_000)


def _odometry(stamp, frame, child, x, y, theta, v, w, lateral):
    msg = Odometry()
    _stamp(msg.header.stamp, stamp)
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(theta)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = v, lateral
    msg.twist.twist.angular.z = w
    return msg


@settings(max_examples=150, deadline=None)
@given(stamps, frames, frames, numbers, numbers, st.floats(-10.0, 10.0), numbers, numbers,
       numbers)
def test_odometry_writer_is_what_rclpy_reads(stamp, frame, child, x, y, theta, v, w, lateral):
    data = wire.OdometryWriter(frame, child).pack(stamp, x, y, theta, v, w, lateral)
    expected = _odometry(stamp, frame, child, x, y, theta, v, w, lateral)
    assert deserialize_message(data, Odometry) == expected
    assert len(data) == len(serialize_message(expected))
    read = wire.read_odometry(serialize_message(expected))
    assert (read.stamp, read.frame_id, read.child_frame_id) == (stamp, frame, child)
    assert (read.x, read.y, read.vx, read.vy, read.wz) == (x, y, v, lateral, w)
    assert (read.qx, read.qy, read.qz, read.qw) == yaw_to_quaternion(theta)
    assert wire.read_odometry(data) == read


@settings(max_examples=150, deadline=None)
@given(stamps, frames, numbers, numbers, numbers)
def test_stamped_writers_are_what_rclpy_reads(stamp, frame, a, b, c):
    vector = Vector3Stamped()
    _stamp(vector.header.stamp, stamp)
    vector.header.frame_id = frame
    vector.vector.x, vector.vector.y, vector.vector.z = a, b, c
    data = wire.Vector3StampedWriter(frame).pack(stamp, a, b, c)
    assert deserialize_message(data, Vector3Stamped) == vector
    assert wire.read_vector3_stamped(serialize_message(vector)) == (stamp, frame, a, b, c)

    twist = TwistStamped()
    _stamp(twist.header.stamp, stamp)
    twist.header.frame_id = frame
    twist.twist.linear.x, twist.twist.angular.z = a, b
    data = wire.TwistStampedWriter(frame).pack(stamp, a, b)
    assert deserialize_message(data, TwistStamped) == twist
    twist.twist.linear.y, twist.twist.angular.x = c, -c
    assert wire.read_twist_stamped(serialize_message(twist)) == (stamp, frame, a, c, 0.0, -c,
                                                                 0.0, b)


@settings(max_examples=100, deadline=None)
@given(numbers, numbers, stamps)
def test_twist_and_clock_are_what_rclpy_reads(v, w, stamp):
    expected = Twist()
    expected.linear.x, expected.angular.z = v, w
    assert deserialize_message(wire.twist(v, w), Twist) == expected
    assert wire.read_twist(serialize_message(expected)) == (0, '', v, 0.0, 0.0, 0.0, 0.0, w)
    clock = Clock()
    _stamp(clock.clock, stamp)
    assert deserialize_message(wire.clock(stamp), Clock) == clock
    assert wire.read_clock(serialize_message(clock)) == stamp


def test_readers_take_what_the_committed_bags_hold():
    """Bytes another writer made (the bags' odometry, commands, surfaces) read the same."""
    types = {'nav_msgs/msg/Odometry': (Odometry, wire.read_odometry),
             'geometry_msgs/msg/Vector3Stamped': (Vector3Stamped, wire.read_vector3_stamped),
             'geometry_msgs/msg/TwistStamped': (TwistStamped, wire.read_twist_stamped),
             'geometry_msgs/msg/Twist': (Twist, wire.read_twist),
             'rosgraph_msgs/msg/Clock': (Clock, wire.read_clock)}
    seen = set()
    with open(BAGS / 'paper_b.mcap', 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if schema.name not in types or channel.topic in seen:
                continue
            seen.add(channel.topic)
            msg_type, read = types[schema.name]
            msg, fields = deserialize_message(message.data, msg_type), read(message.data)
            if msg_type is Clock:
                assert fields == msg.clock.sec * 10 ** 9 + msg.clock.nanosec
            elif msg_type is Odometry:
                assert (fields.x, fields.qz, fields.vx, fields.wz, fields.child_frame_id) == (
                    msg.pose.pose.position.x, msg.pose.pose.orientation.z,
                    msg.twist.twist.linear.x, msg.twist.twist.angular.z, msg.child_frame_id)
            elif msg_type is Vector3Stamped:
                assert fields[2:] == (msg.vector.x, msg.vector.y, msg.vector.z)
            else:
                twist = msg.twist if msg_type is TwistStamped else msg
                assert (fields.vx, fields.wz) == (twist.linear.x, twist.angular.z)
    assert {'/odom', '/reference', '/cmd_vel', '/clock', '/ismc/sliding_surface'} <= seen


def test_big_endian_and_other_encapsulations_are_read_too():
    msg = _odometry(7, 'odom', 'base_link', 1.0, 2.0, 0.5, 3.0, 4.0, 0.0)
    little = serialize_message(msg)
    assert wire.read_odometry(little).x == 1.0
    # The same message in big-endian XCDR1: every number byte-swapped, strings unchanged.
    import struct
    frame_end = 4 + 8 + 4 + len('odom') + 1
    head = struct.pack('>iII', 0, 7, 5) + b'odom\x00'
    child = struct.pack('>I', 10) + b'base_link\x00'
    position = len(head) + 3 + len(child)  # 3 bytes of padding after 'odom\0' (17 → 20)
    pad = -position % 8
    body = (head + b'\x00' * 3 + child + b'\x00' * pad
            + struct.pack('>7d', 1.0, 2.0, 0.0, *yaw_to_quaternion(0.5)) + bytes(288)
            + struct.pack('>6d', 3.0, 0.0, 0.0, 0.0, 0.0, 4.0) + bytes(288))
    assert frame_end == 4 + len(head)
    big = b'\x00\x00\x00\x00' + body
    assert wire.read_odometry(big) == wire.read_odometry(little)
    # An encapsulation this module does not read directly takes rclpy's path.
    xcdr2 = b'\x00\x07' + little[2:]
    assert isinstance(wire.read_odometry(xcdr2), wire.OdometryFields)


@pytest.mark.parametrize('cut', (0, 3, 4, 20, 60, 400, -1))
def test_truncated_or_garbage_bytes_raise_value_error(cut):
    data = serialize_message(_odometry(7, 'odom', 'base_link', 1.0, 2.0, 0.5, 3.0, 4.0, 0.0))
    with pytest.raises(ValueError):
        wire.read_odometry(data[:cut])
    with pytest.raises(ValueError):
        wire.read_vector3_stamped(data[:4] + b'\xff\xff\xff\x7f' * 4)
    with pytest.raises(ValueError):
        wire.OdometryWriter('a\x00b', 'base_link')


def test_nan_passes_through_for_the_nodes_to_refuse():
    """The reader does not judge values: the nodes refuse NaN as before, and count it."""
    data = wire.OdometryWriter('odom', 'base_link').pack(1, math.nan, 0.0, 0.0, 0.0, 0.0)
    assert math.isnan(wire.read_odometry(data).x)


def _outcome(read, data):
    try:
        return read(data)
    except ValueError:
        return ValueError


_MESSAGES = {
    'odometry': (wire.read_odometry, wire.OdometryWriter('odom', 'base_link').pack(
        5_000_000_007, 1.0, -2.0, 0.3, 0.5, -0.25, 0.125)),
    'vector3_stamped': (wire.read_vector3_stamped,
                        wire.Vector3StampedWriter('odom').pack(3, 1.5, -2.5, 0.75)),
    'twist_stamped': (wire.read_twist_stamped,
                      wire.TwistStampedWriter('base_link').pack(9, 0.5, -1.5)),
    'twist': (wire.read_twist, wire.twist(0.5, -1.5)),
    'clock': (wire.read_clock, wire.clock(12_000_000_034)),
}


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(_MESSAGES)), st.integers(0, 400),
       st.lists(st.tuples(st.integers(0, 399), st.integers(0, 255)), max_size=3))
def test_the_little_endian_fast_paths_read_what_the_general_reader_reads(kind, cut, flips):
    # bytes take the fast path; a bytearray of the same bytes the general reader (_read).
    # Cut short or with bytes flipped (a frame's length, its NUL, the encapsulation), both
    # must give the same fields or both refuse with ValueError.
    read, message = _MESSAGES[kind]
    data = bytearray(message[:cut])
    for position, value in flips:
        if position < len(data):
            data[position] = value
    fast, general = _outcome(read, bytes(data)), _outcome(read, data)
    assert repr(fast) == repr(general), (kind, bytes(data))  # repr: NaN equals NaN
