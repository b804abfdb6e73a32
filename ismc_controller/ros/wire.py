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
The loop's messages as CDR bytes, without rclpy's message objects.

What the nodes publish and read every step goes out and comes in as serialized bytes.

Why.  Measured on the 2-core development machine (rclpy 7.1.6, Fast DDS over shared memory,
one subscriber in another process; ``make bench``'s ``wire`` rows repeat it), the CPU per
message of the loop:

==========================  =====================  =========================
message                      rclpy message object   these bytes
==========================  =====================  =========================
publish nav_msgs/Odometry    125 µs (build + send)  23 µs send + ~3 µs pack
receive nav_msgs/Odometry    ~180 µs more than raw  ~4 µs unpack
publish Vector3Stamped       54 µs                  26 µs + ~1 µs
publish Twist                44 µs                  18 µs + ~1 µs
==========================  =====================  =========================

Most of an rclpy message's cost is its conversion between Python and C (for Odometry, two
36-element covariance arrays as numpy arrays), not DDS.  At 500 Hz the controller spent half
its CPU there, and the real-time loop did not fit on two cores at 1 kHz (issue 8).  A node
publishes these bytes with ``Publisher.publish(bytes)`` and reads them from a subscription
made with ``raw=True``; on the wire nothing changes: every other node, the recorder, the
viewer and any ROS tool see the same types and the same CDR.

The encoding (XCDR1 as rmw_fastrtps writes it, and as ``rclpy.serialization`` does): a
4-byte encapsulation header (``00 01 00 00``: CDR, little endian), then the fields in order,
each aligned to its size relative to the end of that header; a string is a uint32 length
(with the NUL), its bytes and the NUL; a fixed array (a covariance) has no length.  Writers
fill padding with zeros.  Readers take little- and big-endian XCDR1 directly; any other
encapsulation (XCDR2 from another vendor, say) goes through ``rclpy.serialization`` — slower,
never wrong.  Bytes that do not fit the type raise :class:`ValueError`, which the nodes count
and log as a refused message, as they do a NaN.

The writers publish what the nodes published before, field for field: odometry with zero
covariances and z = 0, internals with the base frame.  ``test/test_wire.py`` checks every
writer against ``rclpy.serialization.deserialize_message`` and every reader against
``serialize_message`` over random values and frame names, and the lock-step runs stay
bit-identical to the ROS-free core.

ROS-free but for that fallback (imported only when used).
"""

from __future__ import annotations

import struct
from typing import Callable, Dict, NamedTuple, Tuple

from ismc_controller.core.geometry import yaw_to_quaternion

_NS = 1_000_000_000
_HEADER_LE = b'\x00\x01\x00\x00'
_COVARIANCE = 36 * 8


def _pad(position: int, size: int) -> int:
    return -position % size


def _string(text: str) -> bytes:
    data = text.encode('utf-8')
    if b'\x00' in data:
        raise ValueError(f'a frame id may not hold a NUL: {text!r}')
    return data + b'\x00'


def _stamp(stamp_ns: int) -> Tuple[int, int]:
    return divmod(int(stamp_ns), _NS)


# ------------------------------------------------------------------------------- writers
class OdometryWriter:
    """``nav_msgs/Odometry`` bytes for fixed frames: pose, twist, zero covariances."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        """
        Lay the message out once for its two frames.

        :param frame_id: ``header.frame_id`` (the pose's frame, ``odom``).
        :param child_frame_id: the twist's frame (``base_link``).
        """
        frame, child = _string(frame_id), _string(child_frame_id)
        position = 8 + 4 + len(frame)
        pad1 = _pad(position, 4)
        position += pad1 + 4 + len(child)
        pad2 = _pad(position, 8)
        self._struct = struct.Struct(
            f'<4siII{len(frame)}s{pad1}xI{len(child)}s{pad2}x7d{_COVARIANCE}x6d{_COVARIANCE}x')
        self._frames = (len(frame), frame, len(child), child)

    def pack(self, stamp_ns: int, x: float, y: float, theta: float, v: float, w: float,
             v_lateral: float = 0.0) -> bytes:
        """Return the message: pose (x, y, θ as a quaternion), twist (v, v_lateral; w)."""
        sec, nanosec = _stamp(stamp_ns)
        qx, qy, qz, qw = yaw_to_quaternion(theta)
        return self._struct.pack(_HEADER_LE, sec, nanosec, *self._frames,
                                 x, y, 0.0, qx, qy, qz, qw, v, v_lateral, 0.0, 0.0, 0.0, w)


class _StampedWriter:
    """A header (stamp, a fixed frame) followed by doubles."""

    def __init__(self, frame_id: str, doubles: int) -> None:
        frame = _string(frame_id)
        pad = _pad(8 + 4 + len(frame), 8)
        self._struct = struct.Struct(f'<4siII{len(frame)}s{pad}x{doubles}d')
        self._frame = (len(frame), frame)


class Vector3StampedWriter(_StampedWriter):
    """``geometry_msgs/Vector3Stamped`` bytes for a fixed frame."""

    def __init__(self, frame_id: str) -> None:
        """:param frame_id: ``header.frame_id``."""
        super().__init__(frame_id, 3)

    def pack(self, stamp_ns: int, x: float, y: float, z: float = 0.0) -> bytes:
        """Return the message."""
        sec, nanosec = _stamp(stamp_ns)
        return self._struct.pack(_HEADER_LE, sec, nanosec, *self._frame,
                                 float(x), float(y), float(z))


class TwistStampedWriter(_StampedWriter):
    """``geometry_msgs/TwistStamped`` bytes of a unicycle command (v, w) for a fixed frame."""

    def __init__(self, frame_id: str) -> None:
        """:param frame_id: ``header.frame_id``."""
        super().__init__(frame_id, 6)

    def pack(self, stamp_ns: int, v: float, w: float) -> bytes:
        """Return the message: linear.x = v, angular.z = w, the rest zero."""
        sec, nanosec = _stamp(stamp_ns)
        return self._struct.pack(_HEADER_LE, sec, nanosec, *self._frame,
                                 float(v), 0.0, 0.0, 0.0, 0.0, float(w))


_TWIST = struct.Struct('<4s6d')
_CLOCK = struct.Struct('<4siI')


def twist(v: float, w: float) -> bytes:
    """Return ``geometry_msgs/Twist`` bytes: linear.x = v, angular.z = w, the rest zero."""
    return _TWIST.pack(_HEADER_LE, float(v), 0.0, 0.0, 0.0, 0.0, float(w))


def clock(stamp_ns: int) -> bytes:
    """Return ``rosgraph_msgs/Clock`` bytes."""
    return _CLOCK.pack(_HEADER_LE, *_stamp(stamp_ns))


# ------------------------------------------------------------------------------- readers
class OdometryFields(NamedTuple):
    """The numbers (and frames) of a ``nav_msgs/Odometry``; covariances are not read."""

    stamp: int          # header.stamp [ns]
    frame_id: str
    child_frame_id: str
    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float
    vx: float           # twist.twist.linear
    vy: float
    vz: float
    wx: float           # twist.twist.angular
    wy: float
    wz: float


class TwistFields(NamedTuple):
    """A ``geometry_msgs/Twist`` or ``TwistStamped`` (stamp 0 and frame '' for a Twist)."""

    stamp: int
    frame_id: str
    vx: float
    vy: float
    vz: float
    wx: float
    wy: float
    wz: float


class Vector3Fields(NamedTuple):
    """A ``geometry_msgs/Vector3Stamped``."""

    stamp: int
    frame_id: str
    x: float
    y: float
    z: float


_ORDERS = {b'\x00\x01': '<', b'\x00\x00': '>'}  # XCDR1 little, big endian
_STRUCTS: Dict[str, struct.Struct] = {}


def _s(fmt: str) -> struct.Struct:
    compiled = _STRUCTS.get(fmt)
    if compiled is None:
        compiled = _STRUCTS[fmt] = struct.Struct(fmt)
    return compiled


class _Cursor:
    """Reads fields in CDR order from a message body."""

    __slots__ = ('data', 'order', 'position')

    def __init__(self, data: bytes, order: str) -> None:
        self.data, self.order, self.position = data, order, 0

    def take(self, fmt: str, size: int, align: int):
        self.position += -self.position % align
        start = 4 + self.position
        values = _s(self.order + fmt).unpack_from(self.data, start)
        self.position += size
        return values

    def string(self) -> str:
        (length,) = self.take('I', 4, 4)
        text, end = _text(self.data, 4 + self.position, length)
        self.position = end - 4
        return text

    def stamp(self) -> int:
        sec, nanosec = self.take('iI', 8, 4)
        return sec * _NS + nanosec


def _read(data, type_name: str, fast: Callable[[_Cursor], tuple], slow: Callable[[object],
          tuple]):
    """Run the fast reader on XCDR1, the rclpy fallback on anything else."""
    data = bytes(data)
    order = _ORDERS.get(data[:2])
    if order is None:
        return slow(_deserialize(data, type_name))
    try:
        return fast(_Cursor(data, order))
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'{len(data)} bytes are not a {type_name}: {exc}') from None


def _deserialize(data: bytes, type_name: str):
    import importlib

    from rclpy.serialization import deserialize_message
    package, _, name = type_name.split('/')
    try:
        return deserialize_message(data, getattr(importlib.import_module(f'{package}.msg'), name))
    except Exception as exc:  # rclpy raises its own exception types for bad bytes
        raise ValueError(f'{len(data)} bytes (encapsulation {data[:2].hex()}) are not a '
                         f'{type_name}: {exc}') from None


_ODOMETRY_TAIL = 56 + _COVARIANCE + 48 + _COVARIANCE  # pose, covariance, twist, covariance


# The hot paths: little-endian XCDR1 (what every ROS 2 writer on this machine sends) read with
# structs compiled once and no cursor.  In a lock-step step in one process the general reader
# was 11 % of the samples (py-spy): a bytes copy, a cursor, a lambda and a struct lookup per
# field group.  Anything else (big endian, another encapsulation, a short or broken message)
# goes to the general reader, which reads it or says what is wrong.
_LE = b'\x00\x01'
_CLOCK_BODY = struct.Struct('<iI')
_STAMP_AND_LENGTH = struct.Struct('<iII')
_TWIST_BODY = struct.Struct('<6d')
_VECTOR_BODY = struct.Struct('<3d')
_BROKEN = (struct.error, ValueError)


def _little_endian(data) -> bool:
    return type(data) is bytes and data[:2] == _LE


def _stamped_le(data: bytes, body: struct.Struct) -> tuple:
    """Read a header (stamp, frame) and the doubles after it: (stamp, frame, values)."""
    sec, nanosec, length = _STAMP_AND_LENGTH.unpack_from(data, 4)
    frame, position = _text(data, 16, length)
    position += _pad(position - 4, 8)
    return sec * _NS + nanosec, frame, body.unpack_from(data, position)


def _stamped_fields(data, body: struct.Struct, fields):
    """Return a stamped message's ``fields`` by the fast path, or None: the general reader's."""
    if not _little_endian(data):
        return None
    try:
        stamp, frame, values = _stamped_le(data, body)
    except _BROKEN:
        return None   # the general reader says what is wrong
    return fields(stamp, frame, *values)


def _odometry_fast(c: _Cursor) -> OdometryFields:
    return _odometry_bytes(c.data, c.order)


def _odometry_bytes(data: bytes, order: str) -> OdometryFields:
    # The hot path (every step of the controller, twice): one unpack for the numbers.
    sec, nanosec, length = _s(order + 'iII').unpack_from(data, 4)
    frame, position = _text(data, 16, length)
    position += _pad(position - 4, 4)
    (length,) = _s(order + 'I').unpack_from(data, position)
    child, position = _text(data, position + 4, length)
    position += _pad(position - 4, 8)
    if position + _ODOMETRY_TAIL > len(data):
        raise ValueError(f'{len(data)} bytes are shorter than a nav_msgs/msg/Odometry')
    values = _s(order + f'7d{_COVARIANCE}x6d').unpack_from(data, position)
    return OdometryFields(sec * _NS + nanosec, frame, child, *values)


def _text(data: bytes, start: int, length: int) -> Tuple[str, int]:
    """Return a CDR string's text whose bytes start at ``start``, and the offset after it."""
    end = start + length
    if length < 1 or end > len(data) or data[end - 1] != 0:
        raise ValueError(f'a string of length {length} does not fit the message')
    return data[start:end - 1].decode('utf-8', errors='replace'), end


def _header_stamp(m) -> int:
    return m.header.stamp.sec * _NS + m.header.stamp.nanosec


def _odometry_slow(m) -> OdometryFields:
    p, q, t = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return OdometryFields(_header_stamp(m), m.header.frame_id, m.child_frame_id, p.x, p.y,
                          p.z, q.x, q.y, q.z, q.w, t.linear.x, t.linear.y, t.linear.z,
                          t.angular.x, t.angular.y, t.angular.z)


def read_odometry(data: bytes) -> OdometryFields:
    """
    Read a ``nav_msgs/Odometry`` from its serialized bytes.

    :raises ValueError: when the bytes are not one.
    """
    if _little_endian(data):
        try:
            return _odometry_bytes(data, '<')
        except _BROKEN:
            pass  # the general reader says what is wrong
    return _read(data, 'nav_msgs/msg/Odometry', _odometry_fast, _odometry_slow)


def _twist_values(m) -> tuple:
    return (m.linear.x, m.linear.y, m.linear.z, m.angular.x, m.angular.y, m.angular.z)


def read_twist(data: bytes) -> TwistFields:
    """Read a ``geometry_msgs/Twist`` (stamp 0, frame '')."""
    if _little_endian(data) and len(data) >= 52:
        return TwistFields(0, '', *_TWIST_BODY.unpack_from(data, 4))
    return _read(data, 'geometry_msgs/msg/Twist',
                 lambda c: TwistFields(0, '', *c.take('6d', 48, 8)),
                 lambda m: TwistFields(0, '', *_twist_values(m)))


def read_twist_stamped(data: bytes) -> TwistFields:
    """Read a ``geometry_msgs/TwistStamped``."""
    fields = _stamped_fields(data, _TWIST_BODY, TwistFields)
    if fields is not None:
        return fields

    def fast(c: _Cursor) -> TwistFields:
        stamp = c.stamp()
        return TwistFields(stamp, c.string(), *c.take('6d', 48, 8))
    return _read(data, 'geometry_msgs/msg/TwistStamped', fast,
                 lambda m: TwistFields(_header_stamp(m), m.header.frame_id,
                                       *_twist_values(m.twist)))


def read_vector3_stamped(data: bytes) -> Vector3Fields:
    """Read a ``geometry_msgs/Vector3Stamped``."""
    fields = _stamped_fields(data, _VECTOR_BODY, Vector3Fields)
    if fields is not None:
        return fields

    def fast(c: _Cursor) -> Vector3Fields:
        stamp = c.stamp()
        return Vector3Fields(stamp, c.string(), *c.take('3d', 24, 8))
    return _read(data, 'geometry_msgs/msg/Vector3Stamped', fast,
                 lambda m: Vector3Fields(_header_stamp(m), m.header.frame_id, m.vector.x,
                                         m.vector.y, m.vector.z))


def read_clock(data: bytes) -> int:
    """Read a ``rosgraph_msgs/Clock``: its time [ns]."""
    if _little_endian(data) and len(data) >= 12:
        sec, nanosec = _CLOCK_BODY.unpack_from(data, 4)
        return sec * _NS + nanosec
    return _read(data, 'rosgraph_msgs/msg/Clock', lambda c: c.stamp(),
                 lambda m: m.clock.sec * _NS + m.clock.nanosec)
