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

r"""
What the standard readers require of a bag, checked once per channel and in bulk per message.

The column-wise reader (:mod:`ismc_controller.bag.columns`) reads bytes at fixed places and
trusts the type *name*; rosbag2, Foxglove and mcap-ros2-support trust the channel's encodings
and the schema *text*.  So a bag that they refuse must be refused here before any byte is read
column-wise.  Per channel (once, at :func:`ismc_controller.bag.reader.open_bag`):

* the message encoding is ``cdr`` and the schema encoding ``ros2msg`` (rosbag2 records
  nothing else; the payloads are CDR, so a ``json`` channel is unreadable for everyone);
* the schema text is not empty, parses (:func:`parse_definitions`), and defines every type it
  uses, each dependency in its own ``MSG: pkg/Type`` section (Foxglove decodes from the text
  alone; only ``builtin_interfaces/Time`` and ``Duration`` are known without it);
* for a type the fast reader reads (:data:`ismc_controller.bag.columns.LAYOUTS`), the
  schema's fields flatten (:func:`flatten`) to exactly that layout;
* ``topic_type_hash``, where present, is ``RIHS01_`` and 64 hex digits and equals the hash in
  the installed interface's ``.json`` (:func:`ismc_controller.bag.schema.type_hash`); a
  different hash is a different type description than the one the fast reader assumes.

Per message (in bulk, :class:`MessageSizer`): the CDR payload is walked along its schema to
the end of its last field.  The payload may be longer by the padding that rounds its body up
to a multiple of 4 bytes (0–3 bytes): DDS hands rosbag2 serialized payloads padded to 4
bytes, and ``rosbags`` accepts exactly that much (``rosbags/typesys/store.py``:
``pos + 4 + 3 < len(rawdata)`` is an error).  More bytes, fewer bytes, a string without its
NUL, or a count that runs past the end are refused.  A message of a fixed layout has one
exact size (its strings given); the walk is done once per topic and for the messages whose
size or counts differ from the first's, found with numpy, so the speed of the column-wise
read stays.

The ``rosbag2`` metadata record (:func:`rosbag2_metadata_problems`) follows
``rosbag2_storage/include/rosbag2_storage/yaml.hpp`` (``convert<BagMetadata>::decode``): if
the record is there, each key its ``version`` requires must be there, and a string must not
be null (yaml-cpp's ``as<std::string>`` throws on both, and ``ros2 bag play`` with it).

ROS-free: numpy, the standard library and :mod:`ismc_controller.bag.schema`.
"""

from __future__ import annotations

import re
import struct
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .schema import DEFINITION_SEPARATOR, PRIMITIVE_TYPES, split_type_name

#: The message encoding of every rosbag2 channel.
MESSAGE_ENCODING = 'cdr'
#: The schema encoding this package reads (rosbag2 falls back to ``ros2idl``; see schema.py).
SCHEMA_ENCODING = 'ros2msg'
#: Trailing bytes allowed after a payload's last field: the padding to a 4-byte body.
PADDING_ALIGNMENT = 4
#: ``topic_type_hash`` as rosidl writes it.
TYPE_HASH_PATTERN = re.compile(r'^RIHS01_[0-9a-f]{64}$')

#: Size [bytes] of each fixed-size primitive in CDR (also its alignment).
PRIMITIVE_SIZES = {
    'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
    'int32': 4, 'uint32': 4, 'int64': 8, 'uint64': 8, 'float32': 4, 'float64': 8,
}
#: Types every reader knows without a definition in the schema (Foxglove's rule).
BUILTIN_TYPES = {
    'builtin_interfaces/Time': (('sec', 'int32', None, None), ('nanosec', 'uint32', None, None)),
    'builtin_interfaces/Duration': (('sec', 'int32', None, None),
                                    ('nanosec', 'uint32', None, None)),
}
#: The kinds of :data:`ismc_controller.bag.columns.LAYOUTS` for the primitives it reads.
LAYOUT_KINDS = {'int32': 'i4', 'uint32': 'u4', 'float64': 'f8', 'string': 'str'}

_FIELD_TYPE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_/]*)(?:<=(\d+))?(?:\[(<=)?(\d*)\])?$')
_FIELD_NAME = re.compile(r'^[a-zA-Z][a-zA-Z0-9_]*$')
_ENCAPSULATIONS = {b'\x00\x00': '>', b'\x00\x01': '<'}  # plain CDR big / little endian
UNBOUNDED = -1


class SchemaProblem(ValueError):
    """A schema that the standard readers cannot use; the message says what and where."""


class PayloadProblem(ValueError):
    """A CDR payload that does not fit its schema; the message says what and at which byte."""


class Field(NamedTuple):
    """
    One field of a message definition.

    :ivar name: the field name.
    :ivar type_name: a primitive (``float64``, ``string``) or a message ``pkg/Type``.
    :ivar array: None for one value, N for a fixed array, :data:`UNBOUNDED` for a sequence.
    :ivar bound: the upper bound of a bounded sequence (``[<=N]``), else None.
    """

    name: str
    type_name: str
    array: Optional[int]
    bound: Optional[int]


Definitions = Dict[str, Tuple[Field, ...]]


def short_name(type_name: str) -> str:
    """Return ``pkg/Type`` for ``pkg/msg/Type`` or ``pkg/Type`` (the ``MSG:`` spelling)."""
    package, _, name = split_type_name(type_name)
    return f'{package}/{name}'


def _resolve(field_type: str, package: str) -> str:
    if field_type in PRIMITIVE_TYPES:
        return field_type
    parts = field_type.split('/')
    if len(parts) == 1:
        return f'{package}/{field_type}'
    if len(parts) == 3 and parts[1] == 'msg':
        return f'{parts[0]}/{parts[2]}'
    if len(parts) == 2:
        return field_type
    raise SchemaProblem(f'field type {field_type!r} is not a valid type name')


def _parse_section(text: str, package: str, where: str) -> Tuple[Field, ...]:
    fields = []
    for number, raw_line in enumerate(text.split('\n'), 1):
        line = raw_line.split('#', 1)[0].strip()
        if not line:
            continue
        tokens = line.split()
        if len(tokens) < 2:
            raise SchemaProblem(f'{where}, line {number}: {raw_line.strip()!r} is not a field')
        type_token, name = tokens[0], tokens[1]
        if '=' in name or (len(tokens) > 2 and tokens[2].startswith('=')):
            continue  # a constant: no bytes on the wire
        match = _FIELD_TYPE.match(type_token)
        if match is None or not _FIELD_NAME.match(name):
            raise SchemaProblem(f'{where}, line {number}: {raw_line.strip()!r} is not a field')
        base, _, bounded, size = match.groups()
        if bounded:
            array, bound = UNBOUNDED, int(size) if size else None
            if bound is None:
                raise SchemaProblem(f'{where}, line {number}: {type_token!r} has no bound')
        elif match.group(4) is not None or type_token.endswith('[]'):
            array, bound = (int(size) if size else UNBOUNDED), None
        else:
            array, bound = None, None
        fields.append(Field(name, _resolve(base, package), array, bound))
    return tuple(fields)


def parse_definitions(schema_name: str, text: str) -> Definitions:
    """
    Parse a ``ros2msg`` schema: the type's text, then ``MSG: pkg/Type`` sections.

    :param schema_name: the schema's name, ``pkg/msg/Type``.
    :param text: the schema data, decoded.
    :return: ``{pkg/Type: fields}`` for the type itself and every section.
    :raises SchemaProblem: for an empty text, a bad name, a section without its ``MSG:``
        line, a line that is no field, a type defined twice.
    """
    try:
        root = short_name(schema_name)
    except ValueError as error:
        raise SchemaProblem(str(error)) from error
    if not text.strip():
        raise SchemaProblem(f'schema {schema_name!r} is empty (readers that decode from the '
                            'schema, Foxglove and mcap-ros2-support, have no fields to read)')
    sections = re.split(r'(?:^|\n)' + DEFINITION_SEPARATOR + r'\n', text)
    definitions: Definitions = {}
    for index, section in enumerate(sections):
        if index == 0:
            name, body = root, section
        else:
            head, _, body = section.partition('\n')
            if not head.startswith('MSG: '):
                raise SchemaProblem(f'schema {schema_name!r}: section {index} does not start '
                                    f'with "MSG: pkg/Type" ({head[:40]!r})')
            try:
                name = short_name(head[5:].strip())
            except ValueError as error:
                raise SchemaProblem(f'schema {schema_name!r}: section {index}: '
                                    f'{error}') from error
        if name in definitions:
            raise SchemaProblem(f'schema {schema_name!r} defines {name} twice')
        definitions[name] = _parse_section(body, name.split('/')[0],
                                           f'schema {schema_name!r}, {name}')
    return definitions


def missing_definition(definitions: Definitions, root: str) -> Optional[str]:
    """
    Find a type used by ``root`` (directly or through its fields) that is not defined.

    :param definitions: from :func:`parse_definitions`.
    :param root: ``pkg/Type``.
    :return: ``'pkg/Type (field a.b)'`` of the first missing type, or None.
    """
    stack = [(root, '')]
    seen = set()
    while stack:
        name, path = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        fields = definitions.get(name)
        if fields is None:
            if name in BUILTIN_TYPES:
                continue
            return f'{name} (field {path})'
        for field in fields:
            if field.type_name not in PRIMITIVE_TYPES:
                stack.append((field.type_name, f'{path}.{field.name}' if path else field.name))
    return None


def _fields(definitions: Definitions, name: str) -> Sequence:
    fields = definitions.get(name)
    return fields if fields is not None else [Field(*f) for f in BUILTIN_TYPES[name]]


def flatten(definitions: Definitions, root: str, prefix: str = '') -> Tuple[Tuple[str, str], ...]:
    """
    Flatten a type to ``(dotted name, kind)`` in CDR order, the form of ``columns.LAYOUTS``.

    Kinds: ``i4``, ``u4``, ``f8``, ``str`` and ``f8[36]`` for what the column reader reads;
    any other field is spelled as it is (``float32``, ``pkg/Type[]``), so it never matches.
    """
    out: List[Tuple[str, str]] = []
    for field in _fields(definitions, root):
        dotted = f'{prefix}{field.name}'
        kind = LAYOUT_KINDS.get(field.type_name, field.type_name)
        if field.array is None and field.type_name not in PRIMITIVE_TYPES:
            out.extend(flatten(definitions, field.type_name, dotted + '.'))
        elif field.array is None:
            out.append((dotted, kind))
        else:
            count = '' if field.array == UNBOUNDED else str(field.array)
            out.append((dotted, f'{kind}[{"<=" if field.bound else ""}'
                        f'{field.bound or count}]'))
    return tuple(out)


class MessageSizer:
    """
    Walk CDR payloads of one type to the end of their last field; check a topic in bulk.

    :param definitions: from :func:`parse_definitions` (every type defined).
    :param root: the type, ``pkg/Type``.
    """

    def __init__(self, definitions: Definitions, root: str) -> None:
        """Keep the definitions of the type; find its nested types of one fixed size."""
        self._definitions = definitions
        self._root = root
        # A type without strings or sequences has a size that depends only on where it
        # starts modulo 8 (the largest alignment): walked once per start, then added.
        self._fixed = {name for name in (*definitions, *BUILTIN_TYPES) if self._is_fixed(name)}
        self._deltas: Dict[Tuple[str, int, int], Tuple[int, int]] = {}

    def _is_fixed(self, name: str, depth: int = 0) -> bool:
        if depth > 50:
            return False
        for field in _fields(self._definitions, name):
            if field.array == UNBOUNDED or field.type_name in ('string', 'wstring'):
                return False
            if field.type_name not in PRIMITIVE_SIZES and (
                    field.type_name not in self._definitions
                    and field.type_name not in BUILTIN_TYPES
                    or not self._is_fixed(field.type_name, depth + 1)):
                return False
        return True

    def end(self, data: bytes) -> Tuple[int, int, List[int]]:
        """
        Walk one payload.

        :param data: the serialized message, with its 4-byte encapsulation header.
        :return: (the byte after its last field, the same as rmw_fastrtps's size estimate
            puts it (see :func:`size_problem`), the offsets of its string lengths and
            sequence counts).
        :raises PayloadProblem: for an encapsulation that is not plain CDR, or a payload
            that ends before its fields do.
        """
        order = _ENCAPSULATIONS.get(bytes(data[:2]))
        if order is None or len(data) < 4:
            raise PayloadProblem(f'encapsulation 0x{bytes(data[:2]).hex() or "(none)"} is not '
                                 'plain CDR (00 00 or 00 01)')
        counts: List[int] = []
        end, estimate = self._walk(self._root, data, (4, 4), counts, struct.Struct(order + 'I'))
        return end, estimate, counts

    def problem(self, data: bytes) -> Optional[str]:
        """Return what is wrong with one payload's size, or None."""
        try:
            end, estimate, _ = self.end(data)
        except PayloadProblem as error:
            return str(error)
        return size_problem(len(data), end, estimate)

    def _walk(self, name: str, data: bytes, at: Tuple[int, int], counts: List[int],
              count: struct.Struct) -> Tuple[int, int]:
        # ``at`` is (the position, the position in rmw_fastrtps's size estimate).
        size = len(data)
        for field in _fields(self._definitions, name):
            if field.array is None:
                at = self._value(field, data, at, counts, count)
                continue
            if field.array == UNBOUNDED:
                position, estimate = _aligned(at, 4)
                if position + 4 > size:
                    raise PayloadProblem(f'field {field.name}: sequence count at byte '
                                         f'{position} runs past the end ({size} bytes)')
                (items,) = count.unpack_from(data, position)
                counts.append(position)
                at = (position + 4, estimate + 4)
                if field.bound is not None and items > field.bound:
                    raise PayloadProblem(f'field {field.name}: {items} items, bound '
                                         f'{field.bound}')
                if items > size:
                    raise PayloadProblem(f'field {field.name}: {items} items declared at byte '
                                         f'{position}, more than the payload holds')
            else:
                items = field.array
            width = PRIMITIVE_SIZES.get(field.type_name)
            if width is not None:
                if items:
                    position, estimate = _aligned(at, width)
                    at = (position + width * items, estimate + width * items)
                elif width == 8:  # the estimate aligns an empty sequence of 8-byte numbers
                    at = (at[0], _aligned(at, 8)[1])
            else:
                for _ in range(items):
                    at = self._value(field, data, at, counts, count)
            if at[0] > size:
                raise PayloadProblem(f'field {field.name} ends at byte {at[0]}, past the '
                                     f'end ({size} bytes)')
        return at

    def _value(self, field: Field, data: bytes, at: Tuple[int, int], counts: List[int],
               count: struct.Struct) -> Tuple[int, int]:
        size = len(data)
        width = PRIMITIVE_SIZES.get(field.type_name)
        if width is not None:
            position, estimate = _aligned(at, width)
            at = (position + width, estimate + width)
        elif field.type_name in ('string', 'wstring'):
            position, estimate = _aligned(at, 4)
            if position + 4 > size:
                raise PayloadProblem(f'field {field.name}: string length at byte {position} '
                                     f'runs past the end ({size} bytes)')
            (length,) = count.unpack_from(data, position)
            counts.append(position)
            if field.type_name == 'wstring':
                length *= 4  # rmw_fastrtps writes a wchar as 4 bytes, no terminator
            elif length < 1 or position + 4 + length > size or data[position + 3 + length]:
                raise PayloadProblem(f'field {field.name}: string at byte {position} declares '
                                     f'{length} bytes (with its NUL), {size - position - 4} '
                                     'remain, or it lacks its NUL')
            at = (position + 4 + length, estimate + 4 + length)
        elif field.type_name in self._fixed:
            key = (field.type_name, (at[0] - 4) % 8, (at[1] - 4) % 8)
            delta = self._deltas.get(key)
            if delta is None:
                end = self._walk(field.type_name, data, at, [], count)
                delta = self._deltas[key] = (end[0] - at[0], end[1] - at[1])
            at = (at[0] + delta[0], at[1] + delta[1])
        else:
            at = self._walk(field.type_name, data, at, counts, count)
        if at[0] > size:
            raise PayloadProblem(f'field {field.name} ends at byte {at[0]}, past the end '
                                 f'({size} bytes)')
        return at

    def first_problem(self, payloads: Sequence[bytes]) -> Optional[Tuple[int, str]]:
        """
        Check every payload of a topic; walk only those whose layout differs from the first's.

        Two payloads of the same size whose string lengths and sequence counts (at the first
        payload's count offsets) are equal have the same layout, hence the same end: numpy
        compares those bytes (and the encapsulation) over all rows at once.

        :param payloads: the topic's payloads, in order.
        :return: (index, what) of the first bad payload, or None.
        """
        if not payloads:
            return None
        first = payloads[0]
        try:
            end, estimate, counts = self.end(first)
        except PayloadProblem as error:
            return 0, str(error)
        problem = size_problem(len(first), end, estimate)
        if problem is not None:
            return 0, problem
        sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))
        same = sizes == len(first)
        # Only the bytes up to the last count are compared: for long payloads join those
        # (a slice each), for short ones the whole payloads (one copy is cheaper).
        prefix = max(counts) + 4 if counts else 2
        kept = payloads if same.all() else [p for p, s in zip(payloads, same) if s]
        if 2 * prefix < len(first):
            kept = [p[:prefix] for p in kept]
        rows = np.frombuffer(b''.join(kept), dtype=np.uint8).reshape(len(kept), -1)
        agree = np.all(rows[:, :2] == rows[0, :2], axis=1)
        for offset in counts:
            agree &= np.all(rows[:, offset:offset + 4] == rows[0, offset:offset + 4], axis=1)
        laid_out = np.zeros(len(payloads), dtype=bool)
        laid_out[np.flatnonzero(same)] = agree
        for index in np.flatnonzero(~laid_out).tolist():
            problem = self.problem(payloads[index])
            if problem is not None:
                return index, problem
        return None


def _aligned(at: Tuple[int, int], width: int) -> Tuple[int, int]:
    """Align both positions to ``width`` relative to the end of the 4-byte header."""
    return at[0] + (-(at[0] - 4) % width), at[1] + (-(at[1] - 4) % width)


def size_problem(length: int, end: int, estimate: int) -> Optional[str]:
    """
    Judge a payload's length against the end of its last field.

    Allowed: from ``end`` up to the next 4-byte boundary of the body, or of ``estimate``,
    the end as rmw_fastrtps's serialized-size estimate puts it (it aligns each empty
    sequence of 8-byte numbers to 8, and ``rclpy.serialization.serialize_message`` gives
    the estimate as the length, so a ``JointState`` without efforts carries 4-8 bytes more).

    :param length: the payload's length [bytes], header included.
    :param end: the byte after the last field.
    :param estimate: the same in rmw_fastrtps's estimate (``>= end``).
    :return: what is wrong, or None.
    """
    limit = max(end, estimate)
    padded = limit + (-(limit - 4) % PADDING_ALIGNMENT)
    if end <= length <= padded:
        return None
    return (f'{length} bytes, its fields end at byte {end} (allowed: up to {padded}, the '
            f'padding to a {PADDING_ALIGNMENT}-byte boundary): {length - padded} bytes too '
            'many')


def type_hash_problem(found: str, installed: Optional[str]) -> Optional[str]:
    """
    Judge a channel's ``topic_type_hash`` against the installed interface's.

    :param found: the channel's hash (``''`` when absent: nothing to judge).
    :param installed: the installed type's hash, or None when not installed.
    :return: what is wrong, or None.
    """
    if not found:
        return None
    if not TYPE_HASH_PATTERN.match(found):
        return f'topic_type_hash {found!r} is not RIHS01_ and 64 hex digits'
    if installed is not None and found != installed:
        return (f'topic_type_hash {found} differs from the installed interface, {installed}: '
                'another definition of the type than the one the checker reads')
    return None


# ------------------------------------------------------------------- the rosbag2 record
_INTEGER, _STRING, _STRINGS, _MAP, _QOS = 'integer', 'string', 'list of strings', 'map', 'qos'
#: (key, kind, first version that requires it), from rosbag2_storage's yaml.hpp.
ROSBAG2_KEYS = (
    ('version', _INTEGER, 1), ('storage_identifier', _STRING, 1),
    ('duration', {'nanoseconds': _INTEGER}, 1),
    ('starting_time', {'nanoseconds_since_epoch': _INTEGER}, 1),
    ('message_count', _INTEGER, 1), ('topics_with_message_count', 'topics', 1),
    ('relative_file_paths', _STRINGS, 1), ('compression_format', _STRING, 3),
    ('compression_mode', _STRING, 3), ('files', 'files', 5), ('custom_data', _MAP, 6),
    ('ros_distro', _STRING, 8),
)
#: The keys of one ``topics_with_message_count[].topic_metadata``, with their first version.
TOPIC_KEYS = (('name', _STRING, 1), ('type', _STRING, 1), ('serialization_format', _STRING, 1),
              ('offered_qos_profiles', _QOS, 4), ('type_description_hash', _STRING, 7))
#: The keys of one ``files[]`` entry.
FILE_KEYS = (('path', _STRING), ('starting_time', {'nanoseconds_since_epoch': _INTEGER}),
             ('duration', {'nanoseconds': _INTEGER}), ('message_count', _INTEGER))


def _value_problem(value: Any, kind: Any, where: str, version: int) -> Optional[str]:
    if isinstance(kind, dict):
        if not isinstance(value, dict):
            return f'{where} is {_shown(value)}, not a mapping'
        for key, sub in kind.items():
            if key not in value:
                return f'{where}.{key} is missing'
            problem = _value_problem(value[key], sub, f'{where}.{key}', version)
            if problem:
                return problem
        return None
    if kind == _INTEGER:
        ok = isinstance(value, int) and not isinstance(value, bool)
        return None if ok else f'{where} is {_shown(value)}, not an integer'
    if kind == _STRING:
        return None if isinstance(value, (str, int, float)) \
            else f'{where} is {_shown(value)}, not a string'
    if kind == _STRINGS:
        if not isinstance(value, list):
            return f'{where} is {_shown(value)}, not a list'
        return next((p for i, v in enumerate(value)
                     if (p := _value_problem(v, _STRING, f'{where}[{i}]', version))), None)
    if kind == _MAP:
        if not isinstance(value, dict):
            return f'{where} is {_shown(value)}, not a mapping'
        return next((p for k, v in value.items()
                     if (p := _value_problem(v, _STRING, f'{where}.{k}', version))), None)
    if kind == _QOS:  # a YAML string before version 9, a list of profiles from 9 on
        wanted = list if version >= 9 else str
        return None if isinstance(value, wanted) else \
            f'{where} is {_shown(value)}, not a {"list" if version >= 9 else "string"}'
    if kind in ('topics', 'files'):
        if not isinstance(value, list):
            return f'{where} is {_shown(value)}, not a list'
        for index, entry in enumerate(value):
            problem = (_topic_problem if kind == 'topics' else _file_problem)(
                entry, f'{where}[{index}]', version)
            if problem:
                return problem
        return None
    raise ValueError(f'unknown kind {kind!r}')


def _topic_problem(entry: Any, where: str, version: int) -> Optional[str]:
    if not isinstance(entry, dict):
        return f'{where} is {_shown(entry)}, not a mapping'
    for key in ('topic_metadata', 'message_count'):
        if key not in entry:
            return f'{where}.{key} is missing'
    problem = _value_problem(entry['message_count'], _INTEGER, f'{where}.message_count',
                             version)
    if problem:
        return problem
    metadata = entry['topic_metadata']
    if not isinstance(metadata, dict):
        return f'{where}.topic_metadata is {_shown(metadata)}, not a mapping'
    return _keys_problem(metadata, TOPIC_KEYS, f'{where}.topic_metadata', version)


def _file_problem(entry: Any, where: str, version: int) -> Optional[str]:
    if not isinstance(entry, dict):
        return f'{where} is {_shown(entry)}, not a mapping'
    return _keys_problem(entry, tuple((k, kind, 1) for k, kind in FILE_KEYS), where, version)


def _keys_problem(mapping: Dict[str, Any], keys, where: str, version: int) -> Optional[str]:
    for key, kind, since in keys:
        if since > version:
            continue
        name = f'{where}.{key}' if where else key
        if key not in mapping:
            return f'{name} is missing (required from version {since})'
        problem = _value_problem(mapping[key], kind, name, version)
        if problem:
            return problem
    return None


def _shown(value: Any) -> str:
    return 'null' if value is None else f'a {type(value).__name__}'


def rosbag2_metadata_problems(metadata: Any) -> List[str]:
    """
    Check a parsed ``serialized_metadata`` the way rosbag2 decodes it (module docstring).

    :param metadata: the YAML mapping of the last ``rosbag2`` record.
    :return: what is wrong (empty when rosbag2 would read it).
    """
    if not isinstance(metadata, dict):
        return [f'serialized_metadata is {_shown(metadata)}, not a mapping']
    version = metadata.get('version')
    if not isinstance(version, int) or isinstance(version, bool):
        return [f'version is {"missing" if "version" not in metadata else _shown(version)}'
                ', not an integer']
    problem = _keys_problem(metadata, ROSBAG2_KEYS, '', version)
    return [problem] if problem else []
