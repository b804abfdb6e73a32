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
Column-wise reads of this package's fixed CDR layouts with numpy, without decoding messages.

The run's topics have fixed layouts: nav_msgs/Odometry, geometry_msgs/Vector3Stamped,
TwistStamped, Twist and rosgraph_msgs/Clock hold numbers at fixed places once their strings
(``header.frame_id``, ``child_frame_id``) are known.  A topic's messages are then one
``(n, size)`` block of bytes, and each field is one strided numpy column.

The CDR (XCDR1, as rmw_fastrtps writes it): a 4-byte encapsulation header (``00 01 00 00`` for
little endian, the only one read here), then the fields in order, each aligned to its size
relative to the end of that header; a string is a uint32 length (with the NUL), the bytes and
the NUL; fixed arrays (the covariances) have no length.  Padding bytes are not defined (they
are what the writer's buffer held), so two messages are taken to share a layout when they
have the same size and the same string lengths and bytes — never by comparing padding.

:func:`read_columns` returns None when a topic's messages do not share one layout (frames that
change, another encoding, a type not listed here); the caller then decodes them one by one
with mcap-ros2-support, the reference decoder (the tests compare both on the committed bags).

ROS-free: numpy and the standard library.
"""

from __future__ import annotations

import struct
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

_ENCAPSULATION_LE = b'\x00\x01'
_SIZES = {'i4': 4, 'u4': 4, 'f8': 8}

_TIME = (('sec', 'i4'), ('nanosec', 'u4'))
_HEADER = tuple((f'header.stamp.{n}', k) for n, k in _TIME) + (('header.frame_id', 'str'),)
_VECTOR = ('x', 'y', 'z')
_TWIST = tuple((f'linear.{a}', 'f8') for a in _VECTOR) + \
    tuple((f'angular.{a}', 'f8') for a in _VECTOR)

#: The fields of each type, in CDR order: (dotted name, kind); kinds i4, u4, f8, str and
#: ``f8[n]`` (a fixed array).
LAYOUTS: Dict[str, Tuple[Tuple[str, str], ...]] = {
    'nav_msgs/msg/Odometry': _HEADER + (('child_frame_id', 'str'),)
    + tuple((f'pose.pose.position.{a}', 'f8') for a in _VECTOR)
    + tuple((f'pose.pose.orientation.{a}', 'f8') for a in ('x', 'y', 'z', 'w'))
    + (('pose.covariance', 'f8[36]'),)
    + tuple((f'twist.twist.{n}', k) for n, k in _TWIST) + (('twist.covariance', 'f8[36]'),),
    'geometry_msgs/msg/Vector3Stamped': _HEADER + tuple((f'vector.{a}', 'f8') for a in _VECTOR),
    'geometry_msgs/msg/TwistStamped': _HEADER + tuple((f'twist.{n}', k) for n, k in _TWIST),
    'geometry_msgs/msg/Twist': _TWIST,
    'rosgraph_msgs/msg/Clock': tuple((f'clock.{n}', k) for n, k in _TIME),
}


def _kind(kind: str) -> Tuple[str, int]:
    if kind.endswith(']'):
        base, count = kind[:-1].split('[')
        return base, int(count)
    return kind, 1


Layout = Tuple[Dict[str, Tuple[int, str, int]], List[Tuple[int, int]], int]


def field_offsets(type_name: str, data: bytes) -> Optional[Layout]:
    """
    Lay out one message: where each field is, given its strings.

    :param type_name: ``pkg/msg/Type`` (one of :data:`LAYOUTS`).
    :param data: the serialized message (with the encapsulation header).
    :return: ({field: (offset, kind, count)}, [(start, end) of each string's length and
        bytes], size), or None when the type is not listed, the encoding is not little-endian
        CDR, or the bytes do not fit the layout.
    """
    layout = LAYOUTS.get(type_name)
    if layout is None or data[:2] != _ENCAPSULATION_LE:
        return None
    offsets: Dict[str, Tuple[int, str, int]] = {}
    strings: List[Tuple[int, int]] = []
    position = 0  # relative to the end of the encapsulation header
    body = len(data) - 4
    for name, kind in layout:
        if kind == 'str':
            position += -position % 4
            if position + 4 > body:
                return None
            (length,) = struct.unpack_from('<I', data, 4 + position)
            end = position + 4 + length
            if length < 1 or end > body or data[4 + end - 1] != 0:
                return None
            strings.append((4 + position, 4 + end))
            offsets[name] = (4 + position, 'str', length)
            position = end
            continue
        base, count = _kind(kind)
        size = _SIZES[base]
        position += -position % size
        offsets[name] = (4 + position, base, count)
        position += size * count
    # The serializer may pad the end to the next multiple of 4 (or 8).
    if position > body or body - position >= 8:
        return None
    return offsets, strings, len(data)


def read_columns(type_name: str, payloads: Sequence[bytes]) -> Optional[Dict[str, np.ndarray]]:
    """
    Read every numeric field of a topic's messages as columns.

    :param type_name: the messages' type.
    :param payloads: the serialized messages, in order.
    :return: {field: array}: ``(n,)`` for numbers (int64 for the integer fields, float64 for
        the others), ``(n, count)`` for fixed arrays, and ``stamp`` (int64 ns) when the type
        has a header stamp or a clock; None when the messages do not share one layout (see
        the module docstring).
    """
    if not payloads:
        return None
    first = payloads[0]
    laid_out = field_offsets(type_name, first)
    if laid_out is None:
        return None
    offsets, strings, size = laid_out
    count = len(payloads)
    block = b''.join(payloads)
    if len(block) != size * count:
        return None  # messages of different sizes: different strings
    rows = np.frombuffer(block, dtype=np.uint8).reshape(count, size)
    if not np.all(rows[:, :2] == rows[0, :2]):
        return None
    for start, end in strings:
        if not np.all(rows[:, start:end] == rows[0, start:end]):
            return None
    columns: Dict[str, np.ndarray] = {}
    for name, (offset, kind, length) in offsets.items():
        if kind == 'str':
            continue
        dtype = np.dtype('<' + kind)
        width = dtype.itemsize * length
        view = np.ascontiguousarray(rows[:, offset:offset + width]).view(dtype)
        column = view.reshape(count, length) if length > 1 else view.reshape(count)
        columns[name] = column.astype(np.int64) if kind in ('i4', 'u4') else column
    for prefix in ('header.stamp', 'clock'):
        if f'{prefix}.sec' in columns:
            columns['stamp'] = columns[f'{prefix}.sec'] * 1_000_000_000 \
                + columns[f'{prefix}.nanosec']
    return columns


def string_fields(type_name: str, data: bytes) -> Dict[str, str]:
    """Return the string fields of one message (e.g. its frames), or {} if not laid out."""
    laid_out = field_offsets(type_name, data)
    if laid_out is None:
        return {}
    offsets = laid_out[0]
    return {name: data[offset + 4:offset + 4 + length - 1].decode('utf-8', 'replace')
            for name, (offset, kind, length) in offsets.items() if kind == 'str'}


def float_columns(columns: Dict[str, np.ndarray]) -> List[np.ndarray]:
    """Return the floating-point columns (for NaN/Inf counts)."""
    return [c for c in columns.values() if c.dtype.kind == 'f']


def count_non_finite(columns: Dict[str, np.ndarray]) -> int:
    """Count NaN/Inf over every floating-point field of every message."""
    return int(sum(np.count_nonzero(~np.isfinite(c)) for c in float_columns(columns)))


def pack_columns(type_name: str, template: bytes, count: int,
                 values: Dict[str, np.ndarray]) -> List[bytes]:
    """
    Write ``count`` messages from a template and columns (the inverse of :func:`read_columns`).

    :param type_name: the type.
    :param template: one serialized message with the strings every message shall have.
    :param count: how many messages.
    :param values: {field: column} for the fields to set; the others keep the template's.
    :return: the serialized messages.
    :raises ValueError: when the template does not fit the type's layout.
    """
    laid_out = field_offsets(type_name, template)
    if laid_out is None:
        raise ValueError(f'the template does not fit the layout of {type_name}')
    offsets, _, size = laid_out
    rows = np.tile(np.frombuffer(template, dtype=np.uint8), (count, 1))
    for name, column in values.items():
        offset, kind, length = offsets[name]
        dtype = np.dtype('<' + kind)
        data = np.ascontiguousarray(np.asarray(column).astype(dtype).reshape(count, length))
        rows[:, offset:offset + dtype.itemsize * length] = data.view(np.uint8).reshape(
            count, dtype.itemsize * length)
    block = rows.tobytes()
    return [block[i * size:(i + 1) * size] for i in range(count)]
