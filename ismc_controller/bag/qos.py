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
Offered QoS profiles in the YAML form rosbag2 (Jazzy, metadata version 9) stores.

rosbag2 keeps the QoS offered by a topic's publishers in two places of an MCAP file:

* the channel metadata ``offered_qos_profiles``: a YAML *string*, the ``YAML::Dump`` of a
  sequence of profiles (``rosbag2_storage::serialize_rclcpp_qos_vector`` in
  ``rosbag2_storage/src/rosbag2_storage/qos.cpp``);
* the ``topic_metadata`` of the ``rosbag2`` metadata record: from version 9 on, the same
  sequence as a YAML *node* (``rosbag2_storage/yaml.hpp``), not a string.

One profile, in the key order of ``convert<Rosbag2QoS>::encode``::

    - history: keep_last
      depth: 10
      reliability: reliable
      durability: volatile
      deadline:
        sec: 9223372036
        nsec: 854775807
      lifespan:
        sec: 9223372036
        nsec: 854775807
      liveliness: automatic
      liveliness_lease_duration:
        sec: 9223372036
        nsec: 854775807
      avoid_ros_namespace_conventions: false

Version 9 writes the policies as the rmw names (``rmw_qos_*_policy_to_str``); version 8 and
older bags hold the rmw enum integers, which :func:`from_offered_qos_yaml` accepts::

    history:     0 system_default, 1 keep_last, 2 keep_all, 3 unknown
    reliability: 0 system_default, 1 reliable, 2 best_effort, 3 unknown, 4 best_available
    durability:  0 system_default, 1 transient_local, 2 volatile, 3 unknown, 4 best_available
    liveliness:  0 system_default, 1 automatic, 3 manual_by_topic, 4 unknown, 5 best_available

Durations are ``(sec, nsec)``; "infinite" is ``RMW_DURATION_INFINITE`` =
``{sec: 9223372036, nsec: 854775807}``.  As rosbag2 does on reading, the Foxy-era "infinite"
values ``{2147483647, 4294967295}`` (Fast DDS) and ``{2147483647, 2147483647}`` (Connext) are
read as infinite.  An empty profile list dumps as ``[]`` (yaml-cpp), and an empty string
reads as no profiles.

No rclpy here: the ROS adapter converts a :class:`QosProfile` to ``rclpy.qos.QoSProfile``.
"""

from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Mapping

import yaml

#: ``RMW_DURATION_INFINITE`` as ``(sec, nsec)``.
INFINITE_DURATION = (9223372036, 854775807)

#: Foxy-era "infinite" durations that rosbag2 translates to :data:`INFINITE_DURATION`.
FOXY_INFINITE_DURATIONS = frozenset({(2147483647, 4294967295), (2147483647, 2147483647)})

HISTORY_POLICIES = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY_POLICIES = {
    0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown', 4: 'best_available'}
DURABILITY_POLICIES = {
    0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
    4: 'best_available'}
LIVELINESS_POLICIES = {
    0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
    5: 'best_available'}

_POLICY_TABLES = {
    'history': HISTORY_POLICIES,
    'reliability': RELIABILITY_POLICIES,
    'durability': DURABILITY_POLICIES,
    'liveliness': LIVELINESS_POLICIES,
}
_DURATION_FIELDS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_NANOSECONDS_PER_SECOND = 1_000_000_000


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile, as rosbag2 stores it (rmw policy names, ``(sec, nsec)``)."""

    history: str = field(
        default='keep_last', metadata={'description': 'keep_last | keep_all (history policy)'})
    depth: int = field(
        default=10, metadata={'description': 'queue depth for keep_last', 'unit': 'messages'})
    reliability: str = field(
        default='reliable', metadata={'description': 'reliable | best_effort'})
    durability: str = field(
        default='volatile', metadata={'description': 'volatile | transient_local'})
    deadline: tuple[int, int] = field(
        default=INFINITE_DURATION, metadata={'description': 'deadline', 'unit': '(s, ns)'})
    lifespan: tuple[int, int] = field(
        default=INFINITE_DURATION, metadata={'description': 'lifespan', 'unit': '(s, ns)'})
    liveliness: str = field(
        default='automatic', metadata={'description': 'automatic | manual_by_topic'})
    liveliness_lease_duration: tuple[int, int] = field(
        default=INFINITE_DURATION,
        metadata={'description': 'liveliness lease duration', 'unit': '(s, ns)'})
    avoid_ros_namespace_conventions: bool = field(
        default=False, metadata={'description': 'skip the rt/ topic name prefix'})

    def __post_init__(self) -> None:
        """
        Check every field.

        :raises ValueError: naming each bad field.
        """
        problems = self.validate()
        if problems:
            raise ValueError('invalid QosProfile: ' + '; '.join(problems))

    def validate(self) -> list[str]:
        """
        List what is wrong with this profile.

        :return: one message per bad field; empty when the profile is valid.
        """
        problems = []
        for name, table in _POLICY_TABLES.items():
            value = getattr(self, name)
            if value not in table.values():
                problems.append(f'{name}={value!r} not one of {sorted(table.values())}')
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            problems.append(f'depth={self.depth!r} must be an integer >= 0')
        for name in _DURATION_FIELDS:
            value = getattr(self, name)
            if not (isinstance(value, tuple) and len(value) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                    and value[0] >= 0 and 0 <= value[1] < _NANOSECONDS_PER_SECOND):
                problems.append(f'{name}={value!r} must be (sec >= 0, 0 <= nsec < 1e9)')
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            problems.append('avoid_ros_namespace_conventions must be a bool')
        return problems

    def to_dict(self) -> dict[str, Any]:
        """
        Convert to the YAML mapping rosbag2 writes (key order of ``Rosbag2QoS`` encode).

        :return: a plain dict, durations as ``{'sec': s, 'nsec': ns}``.
        """
        values = asdict(self)
        result: dict[str, Any] = {}
        for key in ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                    'liveliness', 'liveliness_lease_duration',
                    'avoid_ros_namespace_conventions'):
            value = values[key]
            if key in _DURATION_FIELDS:
                value = {'sec': int(value[0]), 'nsec': int(value[1])}
            result[key] = value
        return result

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'QosProfile':
        """
        Build a profile from one YAML mapping (v9 names or older integer enums).

        Missing keys take the dataclass defaults; unknown integer enums read as
        ``'unknown'``, as rosbags does.

        :param data: the mapping of one profile.
        :return: the profile.
        :raises ValueError: if a value has the wrong form.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f'a QoS profile must be a mapping, got {type(data).__name__}')
        kwargs: dict[str, Any] = {}
        for name, table in _POLICY_TABLES.items():
            if name in data:
                kwargs[name] = _policy_name(name, data[name], table)
        if 'depth' in data:
            kwargs['depth'] = _integer('depth', data['depth'])
        for name in _DURATION_FIELDS:
            if name in data:
                kwargs[name] = _duration(name, data[name])
        if 'avoid_ros_namespace_conventions' in data:
            value = data['avoid_ros_namespace_conventions']
            if not isinstance(value, bool):
                raise ValueError(f'avoid_ros_namespace_conventions={value!r} is not a bool')
            kwargs['avoid_ros_namespace_conventions'] = value
        return cls(**kwargs)


def _policy_name(name: str, value: Any, table: Mapping[int, str]) -> str:
    if isinstance(value, bool):
        raise ValueError(f'{name}={value!r} is not a policy')
    if isinstance(value, int):
        return table.get(value, 'unknown')
    if isinstance(value, str):
        return value.strip().lower()
    raise ValueError(f'{name}={value!r} is not a policy name or number')


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f'{name}={value!r} is not an integer')
    return value


def _duration(name: str, value: Any) -> tuple[int, int]:
    if not isinstance(value, Mapping) or 'sec' not in value or 'nsec' not in value:
        raise ValueError(f'{name}={value!r} is not a {{sec, nsec}} mapping')
    duration = (_integer(f'{name}.sec', value['sec']), _integer(f'{name}.nsec', value['nsec']))
    if duration in FOXY_INFINITE_DURATIONS:
        return INFINITE_DURATION
    return duration


def _yaml_scalar(value: Any) -> str:
    # yaml-cpp emits bools as true/false and plain strings/integers unquoted.
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return str(value)


def to_offered_qos_yaml(profiles: Iterable[QosProfile]) -> str:
    """
    Serialize profiles as the channel-metadata string rosbag2 writes.

    The text is what yaml-cpp's ``YAML::Dump`` emits for the sequence: block style, two-space
    indentation, no trailing newline; ``[]`` for no profiles.

    :param profiles: the offered profiles (usually one per publisher).
    :return: the YAML text.
    """
    lines: list[str] = []
    for profile in profiles:
        first = True
        for key, value in profile.to_dict().items():
            prefix = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{prefix}{key}:')
                lines.extend(f'    {k}: {_yaml_scalar(v)}' for k, v in value.items())
            else:
                lines.append(f'{prefix}{key}: {_yaml_scalar(value)}')
    if not lines:
        return '[]'
    return '\n'.join(lines)


def profiles_from_data(items: Any) -> list[QosProfile]:
    """
    Build profiles from an already-parsed YAML sequence (as in v9 bag metadata).

    :param items: a list of mappings, or ``None`` for none.
    :return: the profiles, in order.
    :raises ValueError: if ``items`` is not a sequence of profile mappings.
    """
    if items is None:
        return []
    if not isinstance(items, list):
        raise ValueError(f'offered QoS profiles must be a sequence, got {type(items).__name__}')
    return [QosProfile.from_dict(item) for item in items]


def from_offered_qos_yaml(text: str) -> list[QosProfile]:
    """
    Parse the ``offered_qos_profiles`` text of a channel (any metadata version).

    :param text: the YAML text; empty or blank means no profiles.
    :return: the profiles, in order.
    :raises ValueError: if the text is not YAML or not a sequence of profile mappings.
    """
    if not text.strip():
        return []
    try:
        items = yaml.safe_load(text)
    except yaml.YAMLError as error:
        problem = str(error).replace('\n', ' ')
        raise ValueError(f'offered_qos_profiles is not valid YAML: {problem}') from error
    return profiles_from_data(items)
