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
Message schemas as rosbag2 (Jazzy) writes them into MCAP files.

Every MCAP channel of a rosbag2 bag points at one Schema record per message type:

* name ``pkg/msg/Type``, encoding ``ros2msg``;
* data = the type's ``.msg`` file text, unchanged, followed by every dependency once.

The dependency walk is the one of rosbag2's
``rosbag2_cpp/src/rosbag2_cpp/message_definitions/local_message_definition_source.cpp``
(``LocalMessageDefinitionSource::get_full_text``), reproduced here step by step::

    full_text(T) = text(T) + sum over D in sorted(deps(T)), D not yet seen:
                       '\n' + '=' * 80 + '\n' + 'MSG: ' + D + '\n' + full_text(D)

* ``deps(T)`` is the *set* of field types found by the regular expression
  ``(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+`` over the raw text, minus the primitive
  types; a bare name (``Vector3``) gets the package of the file that names it
  (``geometry_msgs/Vector3``).  ``sorted`` is the byte order of ``std::set<std::string>``.
* "Seen" is one set shared by the whole walk, and a dependency is marked seen *before* its own
  dependencies are walked; so the walk is depth first, siblings in sorted order, each type
  written once, at its first (depth-first) use.
* The ``MSG:`` name is the dependency as it was resolved (``pkg/Type``, no ``/msg/``).
* Primitive types (also as arrays ``float64[36]``, ``int8[]``, ``uint8[<=4]`` and bounded
  strings ``string<=10``, which the expression never matches) are not dependencies;
  ``builtin_interfaces/Time`` and ``Duration`` are ordinary dependencies.
* The recursion stops with an error beyond 50 levels
  (``ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH``).

Example, ``geometry_msgs/msg/Vector3Stamped``: its text, then ``MSG: geometry_msgs/Vector3``,
``MSG: std_msgs/Header``, and (Header's dependency) ``MSG: builtin_interfaces/Time``.

Two deliberate differences from rosbag2:

* ``wstring`` is treated as a primitive.  rosbag2's primitive list lacks it, so rosbag2 looks
  for a ``pkg/wstring.msg``, fails and falls back to an ``ros2idl`` schema; an ``ros2msg``
  schema that treats ``wstring`` as the primitive it is, is what every reader expects.
* A type without a ``.msg`` file raises :class:`InterfaceNotFoundError`; rosbag2 would fall
  back to the ``.idl`` text (``ros2idl`` schema) that ``mcap_ros2`` cannot decode.

Where definitions are looked for: ``<prefix>/share/<pkg>/msg/<Type>.msg`` for each prefix of
``AMENT_PREFIX_PATH`` (``os.pathsep``-separated, in order), then ``sys.prefix`` (a venv with
the pip-installed interfaces).  rosbag2 asks the ament index for the package's share
directory, which is the same first-match-wins walk over ``AMENT_PREFIX_PATH``.

The type hash (``RIHS01_<64 hex>``) is the ``type_hashes`` entry for the type itself in the
``<Type>.json`` that rosidl installs beside the ``.msg``; rclpy reports the same string as a
topic's ``topic_type_hash``.
"""

import json
import os
from pathlib import Path
import re
import sys
from typing import Optional, Sequence

#: The line that precedes each dependency in a ``ros2msg`` schema.
DEFINITION_SEPARATOR = '=' * 80

#: rosbag2's ``PRIMITIVE_TYPES`` plus ``wstring`` (see the module docstring).
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})

#: ``MSG_FIELD_TYPE_REGEX`` of local_message_definition_source.cpp (ECMAScript, no multiline:
#: ``^`` is the start of the text only, as in Python without ``re.MULTILINE``).
FIELD_TYPE_PATTERN = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+', re.ASCII)

#: rosbag2's recursion limit for the dependency walk.
MAX_RECURSION_DEPTH = 50

_ROS_NAME = '[a-zA-Z][a-zA-Z0-9_]*'
_TWO_PART_NAME = re.compile(f'^({_ROS_NAME})/({_ROS_NAME})$')
_THREE_PART_NAME = re.compile(f'^({_ROS_NAME})/({_ROS_NAME})/({_ROS_NAME})$')


class InterfaceNotFoundError(LookupError):
    """An interface file (``.msg`` or ``.json``) or its type hash could not be found."""

    def __init__(self, type_name: str, what: str, searched: Sequence[str]) -> None:
        """
        Build the one-line message.

        :param type_name: the type that was looked up, as given.
        :param what: what was missing, e.g. ``'geometry_msgs/msg/Foo.msg'``.
        :param searched: the share directories that were searched, in order.
        """
        self.type_name = type_name
        self.searched = list(searched)
        where = ', '.join(self.searched) if self.searched else '(no share directories)'
        super().__init__(f'{what} for {type_name!r} not found; searched: {where}')


def interface_search_path() -> list[str]:
    """
    List the ``share`` directories searched for interface files, in search order.

    :return: ``<prefix>/share`` for each ``AMENT_PREFIX_PATH`` entry, then for ``sys.prefix``,
        without duplicates.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    shares: list[str] = []
    for prefix in prefixes:
        share = os.path.join(prefix, 'share')
        if share not in shares:
            shares.append(share)
    return shares


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` (or ``pkg/Type``, meaning ``pkg/msg/Type``) into its parts.

    :param type_name: the interface type name.
    :return: ``(package, namespace, type)``, e.g. ``('std_msgs', 'msg', 'Header')``.
    :raises ValueError: if the name has neither form.
    """
    match = _TWO_PART_NAME.match(type_name)
    if match:
        return match.group(1), 'msg', match.group(2)
    match = _THREE_PART_NAME.match(type_name)
    if match:
        return match.group(1), match.group(2), match.group(3)
    raise ValueError(f'invalid interface type name {type_name!r} (expected pkg/msg/Type)')


def find_interface_file(
        type_name: str, extension: str = '.msg',
        search_path: Optional[Sequence[str]] = None) -> Path:
    """
    Find ``<share>/<pkg>/<namespace>/<Type><extension>`` in the first share dir that has it.

    :param type_name: ``pkg/msg/Type`` or ``pkg/Type``.
    :param extension: the file extension, ``'.msg'`` or ``'.json'``.
    :param search_path: share directories to search; default :func:`interface_search_path`.
    :return: the path of the file.
    :raises ValueError: if ``type_name`` is malformed.
    :raises InterfaceNotFoundError: if no share directory has the file.
    """
    package, namespace, name = split_type_name(type_name)
    shares = list(search_path) if search_path is not None else interface_search_path()
    for share in shares:
        candidate = Path(share) / package / namespace / f'{name}{extension}'
        if candidate.is_file():
            return candidate
    raise InterfaceNotFoundError(
        type_name, f'{package}/{namespace}/{name}{extension}', shares)


def parse_dependencies(text: str, package: str) -> list[str]:
    """
    List the non-primitive field types of a ``.msg`` text as rosbag2 finds them.

    :param text: the raw ``.msg`` text.
    :param package: the package of the file, used for bare type names.
    :return: the dependencies, sorted and unique, e.g. ``['geometry_msgs/Vector3', ...]``.
    """
    dependencies = set()
    for match in FIELD_TYPE_PATTERN.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(dependencies)


def message_definition(type_name: str, search_path: Optional[Sequence[str]] = None) -> str:
    """
    Build the ``ros2msg`` schema text rosbag2 writes for a message type.

    :param type_name: ``pkg/msg/Type`` (or ``pkg/Type``).
    :param search_path: share directories to search; default :func:`interface_search_path`.
    :return: the schema text (the type's ``.msg`` text, then its dependencies).
    :raises ValueError: if a type name is malformed or the nesting exceeds 50 levels.
    :raises InterfaceNotFoundError: if the ``.msg`` of the type or of a dependency is missing.
    """
    shares = list(search_path) if search_path is not None else interface_search_path()
    texts: dict[str, tuple[str, list[str]]] = {}
    seen: set[str] = set()

    def load(name: str) -> tuple[str, list[str]]:
        if name not in texts:
            path = find_interface_file(name, '.msg', shares)
            text = path.read_bytes().decode('utf-8')
            texts[name] = (text, parse_dependencies(text, split_type_name(name)[0]))
        return texts[name]

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'reached max recursion depth resolving definition of {type_name}')
        text, dependencies = load(name)
        parts = [text]
        for dependency in dependencies:
            if dependency not in seen:
                seen.add(dependency)
                parts.append(f'\n{DEFINITION_SEPARATOR}\nMSG: {dependency}\n')
                parts.append(append_recursive(dependency, depth - 1))
        return ''.join(parts)

    return append_recursive(type_name, MAX_RECURSION_DEPTH)


def type_hash(type_name: str, search_path: Optional[Sequence[str]] = None) -> str:
    """
    Read the RIHS01 type hash of a message type from the ``.json`` beside its ``.msg``.

    :param type_name: ``pkg/msg/Type`` (or ``pkg/Type``).
    :param search_path: share directories to search; default :func:`interface_search_path`.
    :return: the hash string, ``RIHS01_`` followed by 64 hex digits.
    :raises ValueError: if ``type_name`` is malformed.
    :raises InterfaceNotFoundError: if the ``.json`` is missing, unreadable or has no entry
        for the type.
    """
    package, namespace, name = split_type_name(type_name)
    full_name = f'{package}/{namespace}/{name}'
    shares = list(search_path) if search_path is not None else interface_search_path()
    path = find_interface_file(full_name, '.json', shares)
    try:
        entries = json.loads(path.read_text(encoding='utf-8'))['type_hashes']
        for entry in entries:
            if entry['type_name'] == full_name:
                return str(entry['hash_string'])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise InterfaceNotFoundError(
            type_name, f'type hash in {path} ({error})', shares) from error
    raise InterfaceNotFoundError(type_name, f'type_hashes entry in {path}', shares)
