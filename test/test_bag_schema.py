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
Tests of ismc_controller.bag.schema: rosbag2's ros2msg schema text and type hashes.

The expected dependency orders below were derived by hand from the ``.msg`` files (depth
first, siblings sorted, each type once at its first use), following rosbag2's
``LocalMessageDefinitionSource::get_full_text``.  The parsers of mcap_ros2 and rosbags check
that each schema is usable, and decode bytes produced by ``rclpy.serialization``.
"""

import importlib
import json
import math
import os
from pathlib import Path

from ismc_controller.bag.schema import (DEFINITION_SEPARATOR, find_interface_file,
                                        interface_search_path, InterfaceNotFoundError,
                                        message_definition, parse_dependencies, type_hash)
from message_helpers import assert_same_values
import pytest

EXPECTED_DEPENDENCIES = {
    'geometry_msgs/msg/Vector3Stamped': [
        'geometry_msgs/Vector3', 'std_msgs/Header', 'builtin_interfaces/Time'],
    'nav_msgs/msg/Odometry': [
        'geometry_msgs/PoseWithCovariance', 'geometry_msgs/Pose', 'geometry_msgs/Point',
        'geometry_msgs/Quaternion', 'geometry_msgs/TwistWithCovariance', 'geometry_msgs/Twist',
        'geometry_msgs/Vector3', 'std_msgs/Header', 'builtin_interfaces/Time'],
    'geometry_msgs/msg/TwistStamped': [
        'geometry_msgs/Twist', 'geometry_msgs/Vector3', 'std_msgs/Header',
        'builtin_interfaces/Time'],
    'rosgraph_msgs/msg/Clock': ['builtin_interfaces/Time'],
    'diagnostic_msgs/msg/DiagnosticArray': [
        'diagnostic_msgs/DiagnosticStatus', 'diagnostic_msgs/KeyValue', 'std_msgs/Header',
        'builtin_interfaces/Time'],
    # Header is first reached through PoseStamped, so it is written there, not after it.
    'nav_msgs/msg/Path': [
        'geometry_msgs/PoseStamped', 'geometry_msgs/Pose', 'geometry_msgs/Point',
        'geometry_msgs/Quaternion', 'std_msgs/Header', 'builtin_interfaces/Time'],
}


def msg_lines(definition: str) -> list[str]:
    """Return the dependency names of a schema text, in order."""
    return [line[len('MSG: '):] for line in definition.split('\n') if line.startswith('MSG: ')]


def raw_text(type_name: str) -> str:
    """Return a .msg file's text as it lies on disk."""
    return find_interface_file(type_name).read_bytes().decode('utf-8')


def test_vector3_stamped_schema_is_rosbag2_full_text() -> None:
    expected = raw_text('geometry_msgs/msg/Vector3Stamped')
    for dependency in ['geometry_msgs/Vector3', 'std_msgs/Header', 'builtin_interfaces/Time']:
        expected += f'\n{"=" * 80}\nMSG: {dependency}\n{raw_text(dependency)}'
    assert message_definition('geometry_msgs/msg/Vector3Stamped') == expected


def test_odometry_dependencies_are_depth_first_and_sorted() -> None:
    assert msg_lines(message_definition('nav_msgs/msg/Odometry')) == \
        EXPECTED_DEPENDENCIES['nav_msgs/msg/Odometry']


@pytest.mark.parametrize('type_name', sorted(EXPECTED_DEPENDENCIES))
def test_schema_lists_each_referenced_type_once_in_documented_order(type_name: str) -> None:
    definition = message_definition(type_name)
    assert msg_lines(definition) == EXPECTED_DEPENDENCIES[type_name]
    # Independent source for the set: the type description rosidl wrote into the .json.
    description = json.loads(find_interface_file(type_name, '.json').read_text())
    referenced = {
        t['type_name'].replace('/msg/', '/')
        for t in description['type_description_msg']['referenced_type_descriptions']}
    assert set(msg_lines(definition)) == referenced
    # Every section is the unchanged file text, separated exactly as rosbag2 does.
    sections = definition.split(f'\n{DEFINITION_SEPARATOR}\n')
    assert sections[0] == raw_text(type_name)
    for section, dependency in zip(sections[1:], EXPECTED_DEPENDENCIES[type_name]):
        assert section == f'MSG: {dependency}\n{raw_text(dependency)}'


def test_primitives_arrays_and_bounded_strings_are_not_dependencies(tmp_path: Path) -> None:
    msg_dir = tmp_path / 'my_pkg' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Outer.msg').write_text(
        '# Header header   <- a comment, not a field\n'
        'uint8 MODE_A=1\n'
        'string<=10 name\n'
        'float64[36] covariance\n'
        'int8[] data\n'
        'uint8[<=4] small\n'
        'wstring wide\n'
        'char c\n'
        '  bool indented_flag\n'
        'Inner[<=3] inners\n'
        'builtin_interfaces/Duration period\n')
    (msg_dir / 'Inner.msg').write_text('builtin_interfaces/Time stamp\nfloat32 value\n')
    search_path = [str(tmp_path)] + interface_search_path()
    definition = message_definition('my_pkg/msg/Outer', search_path)
    assert msg_lines(definition) == [
        'builtin_interfaces/Duration', 'my_pkg/Inner', 'builtin_interfaces/Time']
    assert parse_dependencies((msg_dir / 'Outer.msg').read_text(), 'my_pkg') == [
        'builtin_interfaces/Duration', 'my_pkg/Inner']


def test_first_prefix_on_ament_prefix_path_wins(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shadow = tmp_path / 'prefix_a' / 'share' / 'geometry_msgs' / 'msg'
    shadow.mkdir(parents=True)
    (shadow / 'Vector3.msg').write_text('float64 x\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(
        [str(tmp_path / 'prefix_a'), str(tmp_path / 'prefix_b')]))
    path = interface_search_path()
    assert path[:2] == [str(tmp_path / 'prefix_a' / 'share'), str(tmp_path / 'prefix_b' / 'share')]
    assert path[-1].endswith('share')
    definition = message_definition('geometry_msgs/msg/Vector3Stamped')
    assert 'MSG: geometry_msgs/Vector3\nfloat64 x\n' in definition


def test_missing_definition_error_names_the_type_and_the_directories(tmp_path: Path) -> None:
    with pytest.raises(InterfaceNotFoundError) as caught:
        message_definition('geometry_msgs/msg/NoSuchType', [str(tmp_path)])
    assert isinstance(caught.value, LookupError)
    assert 'geometry_msgs/msg/NoSuchType' in str(caught.value)
    assert str(tmp_path) in str(caught.value)
    # A missing dependency is reported by its own name.
    msg_dir = tmp_path / 'my_pkg' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Broken.msg').write_text('Missing thing\n')
    with pytest.raises(InterfaceNotFoundError, match='my_pkg/Missing'):
        message_definition('my_pkg/msg/Broken', [str(tmp_path)])


@pytest.mark.parametrize('bad_name', ['Odometry', 'nav_msgs/msg/', '1pkg/msg/Type', 'a/b/c/d'])
def test_malformed_type_name_is_a_value_error(bad_name: str) -> None:
    with pytest.raises(ValueError, match='invalid interface type name'):
        message_definition(bad_name)


def test_type_hash_without_json_entry_is_a_lookup_error(tmp_path: Path) -> None:
    msg_dir = tmp_path / 'my_pkg' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Thing.json').write_text(json.dumps({'type_hashes': []}))
    with pytest.raises(InterfaceNotFoundError, match='type_hashes entry'):
        type_hash('my_pkg/msg/Thing', [str(tmp_path)])


def test_type_hash_equals_the_topic_type_hash_rclpy_reports(
        monkeypatch: pytest.MonkeyPatch) -> None:
    rclpy = pytest.importorskip('rclpy')
    from rclpy.context import Context
    from geometry_msgs.msg import Vector3Stamped
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', os.environ.get('ROS_DOMAIN_ID', '77'))
    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('bag_schema_hash_probe', context=context)
        node.create_publisher(Vector3Stamped, '/bag_schema_hash_probe', 1)
        infos = node.get_publishers_info_by_topic('/bag_schema_hash_probe')
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert len(infos) == 1
    assert str(infos[0].topic_type_hash) == type_hash('geometry_msgs/msg/Vector3Stamped')
    assert type_hash('geometry_msgs/msg/Vector3Stamped').startswith('RIHS01_')


# ------------------------------------------------------------ decoding real rclpy bytes
def sample_message(type_name: str):
    """Build an rclpy message with non-default values in every kind of field."""
    package, _, name = type_name.split('/')
    message = getattr(importlib.import_module(f'{package}.msg'), name)()
    if hasattr(message, 'header'):
        message.header.stamp.sec = 1_700_000_123
        message.header.stamp.nanosec = 456_789
        message.header.frame_id = 'odom'
    if name == 'Vector3Stamped':
        message.vector.x, message.vector.y, message.vector.z = 1.5, -2.25, 1e-9
    elif name == 'Odometry':
        message.child_frame_id = 'base_link'
        message.pose.pose.position.x = 3.25
        message.pose.pose.orientation.z = math.sin(0.3)
        message.pose.pose.orientation.w = math.cos(0.3)
        message.pose.covariance = [0.01 * i for i in range(36)]
        message.twist.twist.linear.x = 0.8
        message.twist.twist.angular.z = -0.4
        message.twist.covariance = [-0.5 * i for i in range(36)]
    elif name == 'TwistStamped':
        message.twist.linear.x = 0.7
        message.twist.angular.z = -1.25
    elif name == 'Clock':
        message.clock.sec = 42
        message.clock.nanosec = 999_999_999
    elif name == 'DiagnosticArray':
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='ismc', message='slow',
                                  hardware_id='sim')
        status.values = [KeyValue(key='dt', value='0.01'), KeyValue(key='k', value='2.0')]
        message.status = [status, DiagnosticStatus(level=DiagnosticStatus.OK, name='b')]
    elif name == 'Path':
        from geometry_msgs.msg import PoseStamped
        for i in range(3):
            pose = PoseStamped()
            pose.header.frame_id = f'p{i}'
            pose.pose.position.x = 0.5 * i
            pose.pose.orientation.w = 1.0
            message.poses.append(pose)
    return message


@pytest.mark.parametrize('type_name', sorted(EXPECTED_DEPENDENCIES))
def test_schema_decodes_rclpy_bytes_with_mcap_ros2_and_rosbags(type_name: str) -> None:
    serialization = pytest.importorskip('rclpy.serialization')
    from mcap_ros2._dynamic import generate_dynamic
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores

    definition = message_definition(type_name)
    message = sample_message(type_name)
    cdr = serialization.serialize_message(message)

    decoded = generate_dynamic(type_name, definition)[type_name](cdr)
    assert_same_values(message, decoded)

    typestore = get_typestore(Stores.EMPTY)
    typestore.register(get_types_from_msg(definition, type_name))
    assert_same_values(message, typestore.deserialize_cdr(cdr, type_name))
    # rosbags computes the RIHS01 hash from the schema text alone: it must equal rosidl's.
    assert typestore.hash_rihs01(type_name) == type_hash(type_name)
