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
Tests of the bag writer, reader and QoS YAML against independent MCAP readers.

Real CDR comes from ``rclpy.serialization`` (skipped without rclpy); files written by
:class:`BagWriter` are read back by our reader, by ``rosbags.highlevel.AnyReader`` (which
also recomputes each type's RIHS01 hash from the schema text and checks it against the
channel's ``topic_type_hash``) and by ``mcap_ros2`` directly.  Values are compared after
decoding, never as serialized bytes.
"""

import math
from pathlib import Path
import struct

from ismc_controller.bag.qos import (from_offered_qos_yaml, INFINITE_DURATION, QosProfile,
                                     to_offered_qos_yaml)
from ismc_controller.bag.reader import BagError, open_bag, read_topics
from ismc_controller.bag.schema import message_definition, type_hash
from ismc_controller.bag.writer import BagWriter, NO_MESSAGE_START_TIME
from mcap.reader import make_reader
from mcap.writer import Writer
from message_helpers import assert_same_values
import pytest
import yaml

TOPICS = {
    '/ismc/error': ('geometry_msgs/msg/Vector3Stamped', QosProfile()),
    '/odom': ('nav_msgs/msg/Odometry', QosProfile(depth=5, reliability='best_effort')),
    '/cmd_vel': ('geometry_msgs/msg/TwistStamped', QosProfile(depth=1)),
    '/clock': ('rosgraph_msgs/msg/Clock', QosProfile(
        depth=1, reliability='best_effort', durability='transient_local')),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', QosProfile(
        history='keep_all', depth=0, deadline=(0, 250_000_000))),
}
ROSBAG2_KEYS = [
    'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
    'topics_with_message_count', 'compression_format', 'compression_mode',
    'relative_file_paths', 'files', 'custom_data', 'ros_distro']


def build_message(topic: str, index: int):
    """Build the rclpy message number ``index`` of a topic, with varied values."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    stamp_sec, stamp_nsec = 100 + index // 10, (index % 10) * 100_000_000
    if topic == '/clock':
        message = Clock()
        message.clock.sec, message.clock.nanosec = stamp_sec, stamp_nsec
        return message
    message = {'/ismc/error': Vector3Stamped, '/odom': Odometry, '/cmd_vel': TwistStamped,
               '/diagnostics': DiagnosticArray}[topic]()
    message.header.stamp.sec, message.header.stamp.nanosec = stamp_sec, stamp_nsec
    message.header.frame_id = 'odom'
    if topic == '/ismc/error':
        message.vector.x, message.vector.y, message.vector.z = 0.1 * index, -0.2 * index, 1e-3
    elif topic == '/odom':
        message.child_frame_id = 'base_link'
        message.pose.pose.position.x = math.cos(0.1 * index)
        message.pose.pose.position.y = math.sin(0.1 * index)
        message.pose.pose.orientation.w = 1.0
        message.pose.covariance = [index + 0.001 * i for i in range(36)]
        message.twist.twist.linear.x = 0.5 + 0.01 * index
    elif topic == '/cmd_vel':
        message.twist.linear.x = 0.3 * index
        message.twist.angular.z = -0.05 * index
    else:
        message.status = [DiagnosticStatus(
            level=bytes([index % 3]), name='ismc_controller', message=f'tick {index}',
            values=[KeyValue(key='sigma', value=f'{0.01 * index:.3f}')])]
    return message


@pytest.fixture
def written_bag(tmp_path: Path, request: pytest.FixtureRequest):
    """Write 5 topics x 40 real CDR messages; log times deliberately not in file order."""
    serialization = pytest.importorskip('rclpy.serialization')
    compression = getattr(request, 'param', 'none')
    path = tmp_path / f'run_{compression}.mcap'
    expected = []  # (topic, log_time_ns, publish_time_ns, rclpy message)
    with BagWriter(path, compression=compression, chunk_size=4096,
                   custom_data={'experiment': 'unit'}) as bag:
        for topic, (type_name, qos) in TOPICS.items():
            bag.add_topic(topic, type_name, [qos])
        bag.add_metadata('ismc_run', {'git_commit': 'abc123', 'k_theta': '2.0'})
        for index in range(40):
            for offset, topic in enumerate(TOPICS):
                # The clock message is received late: its log time runs 7 ms behind.
                log_time = 1_000_000_000 + index * 10_000_000 + offset * 1000 \
                    - (7_000_000 if topic == '/clock' else 0)
                message = build_message(topic, index)
                bag.write(topic, serialization.serialize_message(message), log_time,
                          log_time - 500)
                expected.append((topic, log_time, log_time - 500, message))
        assert bag.message_counts() == {topic: 40 for topic in TOPICS}
    return path, expected


@pytest.mark.parametrize('written_bag', ['none', 'zstd', 'lz4'], indirect=True)
def test_own_reader_returns_every_value_in_log_time_order(written_bag) -> None:
    path, expected = written_bag
    with open_bag(path) as bag:
        items = list(bag.messages())
        topics = bag.topics()
    log_times = [item.log_time_ns for item in items]
    assert log_times == sorted(log_times)
    by_key = {(topic, log): (publish, message) for topic, log, publish, message in expected}
    assert len(items) == len(expected) == len(by_key)
    for item in items:
        publish, message = by_key[(item.topic, item.log_time_ns)]
        assert item.publish_time_ns == publish
        assert item.type_name == TOPICS[item.topic][0]
        assert_same_values(message, item.message, item.topic)
    for topic, (type_name, qos) in TOPICS.items():
        info = topics[topic]
        assert (info.type_name, info.message_count, info.qos_profiles) == \
            (type_name, 40, (qos,))
        assert (info.message_encoding, info.schema_encoding) == ('cdr', 'ros2msg')
        assert info.type_hash == type_hash(type_name)


def test_rosbags_anyreader_reads_the_bare_mcap(written_bag) -> None:
    from rosbags.highlevel import AnyReader
    path, expected = written_bag
    by_key = {(topic, log): message for topic, log, _, message in expected}
    seen = 0
    with AnyReader([path]) as reader:  # also verifies topic_type_hash against the schema
        assert {c.topic: c.msgcount for c in reader.connections} == \
            {topic: 40 for topic in TOPICS}
        for connection in reader.connections:
            assert connection.msgtype == TOPICS[connection.topic][0]
            qos = connection.ext.offered_qos_profiles
            assert len(qos) == 1 and qos[0].depth == TOPICS[connection.topic][1].depth
        for connection, log_time, raw in reader.messages():
            decoded = reader.deserialize(raw, connection.msgtype)
            assert_same_values(by_key[(connection.topic, log_time)], decoded, connection.topic)
            seen += 1
    assert seen == len(expected)


def test_raw_mcap_ros2_reads_values_and_times(written_bag) -> None:
    from mcap_ros2.reader import read_ros2_messages
    path, expected = written_bag
    by_key = {(topic, log): (publish, message) for topic, log, publish, message in expected}
    count = 0
    for item in read_ros2_messages(str(path)):
        publish, message = by_key[(item.channel.topic, item.log_time_ns)]
        assert item.publish_time_ns == publish
        assert item.sequence_count == 0
        assert_same_values(message, item.ros_msg, item.channel.topic)
        count += 1
    assert count == len(expected)


def test_schemas_and_channels_are_what_rosbag2_writes(written_bag) -> None:
    path, _ = written_bag
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
    schemas = {s.id: s for s in summary.schemas.values()}
    assert len(schemas) == len(TOPICS)  # one per type
    for channel in summary.channels.values():
        type_name, qos = TOPICS[channel.topic]
        schema = schemas[channel.schema_id]
        assert (schema.name, schema.encoding) == (type_name, 'ros2msg')
        assert schema.data.decode() == message_definition(type_name)
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert channel.metadata['topic_type_hash'] == type_hash(type_name)
        assert from_offered_qos_yaml(channel.metadata['offered_qos_profiles']) == [qos]
    assert summary.statistics.chunk_count > 3  # the small chunk size made several chunks


def test_rosbag2_record_has_every_key_and_the_counts(written_bag) -> None:
    path, expected = written_bag
    with open_bag(path) as bag:
        assert bag.metadata_names() == ['rosbag2', 'ismc_run', 'rosbag2']
        assert bag.metadata('ismc_run') == {'git_commit': 'abc123', 'k_theta': '2.0'}
        final = bag.rosbag2_metadata()
    with open(path, 'rb') as stream:
        records = [m for m in make_reader(stream).iter_metadata() if m.name == 'rosbag2']
    opening = yaml.safe_load(records[0].metadata['serialized_metadata'])
    log_times = [log for _, log, _, _ in expected]
    for metadata in (opening, final):
        assert list(metadata) == ROSBAG2_KEYS
        assert metadata['version'] == 9
        assert metadata['storage_identifier'] == 'mcap'
        assert metadata['relative_file_paths'] == [path.name]
        assert (metadata['compression_format'], metadata['compression_mode']) == ('', '')
        assert metadata['ros_distro'] == 'jazzy'
        assert metadata['custom_data'] == {'experiment': 'unit'}
    # At open rosbag2 knows no topics yet and starts from int64 max.
    assert opening['message_count'] == 0 and opening['topics_with_message_count'] == []
    assert opening['starting_time'] == {'nanoseconds_since_epoch': NO_MESSAGE_START_TIME}
    assert final['message_count'] == len(expected)
    assert final['starting_time'] == {'nanoseconds_since_epoch': min(log_times)}
    assert final['duration'] == {'nanoseconds': max(log_times) - min(log_times)}
    assert final['files'] == [{
        'path': path.name, 'starting_time': {'nanoseconds_since_epoch': min(log_times)},
        'duration': {'nanoseconds': max(log_times) - min(log_times)},
        'message_count': len(expected)}]
    entries = {e['topic_metadata']['name']: e for e in final['topics_with_message_count']}
    assert set(entries) == set(TOPICS)
    for topic, (type_name, qos) in TOPICS.items():
        entry = entries[topic]
        assert entry['message_count'] == 40
        assert list(entry['topic_metadata']) == [
            'name', 'type', 'serialization_format', 'offered_qos_profiles',
            'type_description_hash']
        assert entry['topic_metadata']['type'] == type_name
        assert entry['topic_metadata']['serialization_format'] == 'cdr'
        assert entry['topic_metadata']['type_description_hash'] == type_hash(type_name)
        # Version 9: a YAML sequence here (rosbag2's decoder requires one), not a string.
        assert entry['topic_metadata']['offered_qos_profiles'] == [qos.to_dict()]


def test_read_topics_groups_decoded_messages_by_topic(written_bag) -> None:
    path, expected = written_bag
    result = read_topics(path, ['/odom', '/clock'])
    assert list(result) == ['/odom', '/clock']
    for topic in result:
        wanted = sorted((log, m) for t, log, _, m in expected if t == topic)
        assert [log for log, _ in result[topic]] == [log for log, _ in wanted]
        for (_, decoded), (_, message) in zip(result[topic], wanted):
            assert_same_values(message, decoded)
    with pytest.raises(BagError, match='no topic /nope'):
        read_topics(path, ['/nope'])


def test_raw_payloads_and_time_window(written_bag) -> None:
    path, expected = written_bag
    with open_bag(path) as bag:
        window = list(bag.messages(['/cmd_vel'], start_ns=1_100_000_000,
                                   end_ns=1_200_000_000, decode=False))
    assert [item.log_time_ns for item in window] == [
        log for topic, log, _, _ in expected
        if topic == '/cmd_vel' and 1_100_000_000 <= log < 1_200_000_000]
    assert all(isinstance(item.message, bytes) for item in window) and len(window) == 10


# -------------------------------------------------------------------- writer behaviour
def clock_cdr(sec: int, nanosec: int) -> bytes:
    """Serialize rosgraph_msgs/msg/Clock by hand (little-endian CDR)."""
    return b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nanosec)


def test_flush_puts_every_message_written_so_far_on_disk(tmp_path: Path) -> None:
    from ismc_controller.bag.recover import recover
    with BagWriter(tmp_path / 'f.mcap', chunk_size=1 << 20) as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [QosProfile()])
        for i in range(25):
            bag.write('/clock', clock_cdr(i, 0), 1000 + i, 1000 + i)
        assert bag.messages_on_disk() == {'/clock': 0}
        assert recover(tmp_path / 'f.mcap').messages_recovered == 0
        bag.flush(fsync=True)
        assert bag.messages_on_disk() == {'/clock': 25}
        assert recover(tmp_path / 'f.mcap').messages_recovered == 25
        bag.write('/clock', clock_cdr(99, 0), 2000, 2000)
        assert bag.messages_on_disk() == {'/clock': 25}
    assert read_topics(tmp_path / 'f.mcap', ['/clock'])['/clock'][-1][1].clock.sec == 99


def test_close_is_idempotent_and_use_after_close_raises(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / 'c.mcap')
    bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [QosProfile()])
    bag.write('/clock', clock_cdr(1, 2), 5, 5)
    bag.close()
    size = (tmp_path / 'c.mcap').stat().st_size
    bag.close()
    assert bag.closed and (tmp_path / 'c.mcap').stat().st_size == size
    with pytest.raises(ValueError, match='closed'):
        bag.write('/clock', clock_cdr(1, 2), 6, 6)
    with open_bag(tmp_path / 'c.mcap') as reread:
        assert reread.message_count == 1


def test_writer_refuses_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='compression'):
        BagWriter(tmp_path / 'x.mcap', compression='gzip')
    with BagWriter(tmp_path / 'y.mcap') as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [QosProfile()])
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [QosProfile()])  # no-op
        with pytest.raises(ValueError, match='already registered'):
            bag.add_topic('/clock', 'std_msgs/msg/String', [QosProfile()])
        with pytest.raises(KeyError, match='/unknown'):
            bag.write('/unknown', b'', 1, 1)
        with pytest.raises(ValueError, match='log_time_ns'):
            bag.write('/clock', clock_cdr(0, 0), -1, 0)
        with pytest.raises(ValueError, match='reserved|rosbag2'):
            bag.add_metadata('rosbag2', {'a': 'b'})
        with pytest.raises(LookupError, match='NoSuchType'):
            bag.add_topic('/x', 'std_msgs/msg/NoSuchType', [])
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'y.mcap')
    assert read_topics(tmp_path / 'y.mcap', ['/clock']) == {'/clock': []}


def test_empty_bag_is_valid_and_keeps_rosbag2_start_time(tmp_path: Path) -> None:
    with BagWriter(tmp_path / 'e.mcap'):
        pass
    with open_bag(tmp_path / 'e.mcap') as bag:
        assert bag.topics() == {} and list(bag.messages()) == []
        metadata = bag.rosbag2_metadata()
    assert metadata['message_count'] == 0
    assert metadata['starting_time']['nanoseconds_since_epoch'] == NO_MESSAGE_START_TIME


def test_finished_file_without_summary_is_read_by_scanning(tmp_path: Path) -> None:
    from mcap.writer import IndexType
    bag_dir = tmp_path / 'run'
    bag_dir.mkdir()
    path = bag_dir / 'run_0.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, index_types=IndexType.NONE, repeat_channels=False,
                        repeat_schemas=False, use_statistics=False, use_summary_offsets=False)
        writer.start(profile='ros2', library='test')
        schema_id = writer.register_schema(
            'rosgraph_msgs/msg/Clock', 'ros2msg',
            message_definition('rosgraph_msgs/msg/Clock').encode())
        channel_id = writer.register_channel('/clock', 'cdr', schema_id)
        writer.add_metadata('ismc_run', {'note': 'no summary'})
        for sec in (3, 1, 2):
            writer.add_message(channel_id, 100 + sec, clock_cdr(sec, 0), 100 + sec)
        writer.finish()
    with open_bag(bag_dir) as bag:  # a bag directory with one .mcap opens too
        assert bag.path == path
        assert bag.topics()['/clock'].message_count == 3
        assert [m.message.clock.sec for m in bag.messages()] == [1, 2, 3]
        assert bag.metadata('ismc_run') == {'note': 'no summary'}
    (bag_dir / 'run_1.mcap').write_bytes(path.read_bytes())
    with pytest.raises(BagError, match='2 .mcap files'):
        open_bag(bag_dir)


# ----------------------------------------------------------------------- reader errors
def test_reader_errors_are_one_line_bag_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='cannot open'):
        open_bag(tmp_path / 'missing.mcap')
    (tmp_path / 'text.mcap').write_text('not a bag at all, but long enough to have a footer')
    with pytest.raises(BagError, match='not an MCAP file') as caught:
        open_bag(tmp_path / 'text.mcap')
    assert '\n' not in str(caught.value) and 'text.mcap' in str(caught.value)

    with open(tmp_path / 'plain.mcap', 'wb') as stream:  # a valid MCAP, profile not ros2
        writer = Writer(stream)
        writer.start(profile='', library='test')
        writer.finish()
    with pytest.raises(BagError, match="profile is ''"):
        open_bag(tmp_path / 'plain.mcap')


def test_unsupported_schema_and_undecodable_message_are_bag_errors(tmp_path: Path) -> None:
    path = tmp_path / 'odd.mcap'
    with BagWriter(path) as bag:
        bag.add_channel('/idl', 'my_pkg/msg/Thing', schema_encoding='ros2idl',
                        schema_data=b'module my_pkg { };', metadata={})
        bag.write('/idl', b'\x00\x01\x00\x00', 1, 1)
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [QosProfile()])
        bag.write('/clock', b'\x00\x01\x00\x00\x01', 2, 2)  # 1 byte instead of 8
    with open_bag(path) as opened:
        with pytest.raises(BagError, match="topic /idl: .*schema encoding 'ros2idl'"):
            list(opened.messages())
        with pytest.raises(BagError, match='topic /clock: message logged at 2 ns') as caught:
            list(opened.messages(['/clock']))
        assert caught.value.topic == '/clock'
        assert [m.message for m in opened.messages(decode=False)] == \
            [b'\x00\x01\x00\x00', b'\x00\x01\x00\x00\x01']


# --------------------------------------------------------------------------- QoS YAML
def test_offered_qos_yaml_is_the_yaml_cpp_text() -> None:
    assert to_offered_qos_yaml([QosProfile()]) == '\n'.join([
        '- history: keep_last',
        '  depth: 10',
        '  reliability: reliable',
        '  durability: volatile',
        '  deadline:',
        '    sec: 9223372036',
        '    nsec: 854775807',
        '  lifespan:',
        '    sec: 9223372036',
        '    nsec: 854775807',
        '  liveliness: automatic',
        '  liveliness_lease_duration:',
        '    sec: 9223372036',
        '    nsec: 854775807',
        '  avoid_ros_namespace_conventions: false'])
    assert to_offered_qos_yaml([]) == '[]'
    assert from_offered_qos_yaml('[]') == [] and from_offered_qos_yaml('') == []


def test_offered_qos_round_trip_and_old_integer_enums() -> None:
    profiles = [QosProfile(), QosProfile(history='keep_all', depth=0,
                                         reliability='best_effort',
                                         durability='transient_local', deadline=(1, 5),
                                         lifespan=(0, 999_999_999),
                                         avoid_ros_namespace_conventions=True)]
    assert from_offered_qos_yaml(to_offered_qos_yaml(profiles)) == profiles
    assert yaml.safe_load(to_offered_qos_yaml(profiles))[1]['deadline'] == {'sec': 1, 'nsec': 5}
    # A Foxy/Humble-era string (integer enums, Fast DDS "infinite").
    old = ('- history: 3\n  depth: 0\n  reliability: 2\n  durability: 1\n  deadline:\n'
           '    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n'
           '    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n'
           '    sec: 2147483647\n    nsec: 4294967295\n'
           '  avoid_ros_namespace_conventions: false')
    (profile,) = from_offered_qos_yaml(old)
    assert (profile.history, profile.reliability, profile.durability, profile.liveliness) == \
        ('unknown', 'best_effort', 'transient_local', 'automatic')
    assert profile.deadline == profile.lifespan == INFINITE_DURATION
    with pytest.raises(ValueError, match='history'):
        QosProfile(history='keep_some')
    with pytest.raises(ValueError, match='not valid YAML'):
        from_offered_qos_yaml('- history: [unclosed')


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_fast_message_path_writes_the_bytes_of_the_mcap_library(tmp_path: Path,
                                                                compression: str) -> None:
    # BagWriter appends message records itself (one struct pack per message); the file must
    # be byte for byte what mcap's own Writer.add_message gives, chunks and indexes included.
    files = []
    for name in ('fast', 'library'):
        (tmp_path / name).mkdir()
        path = tmp_path / name / 'run.mcap'
        with BagWriter(path, compression=compression, chunk_size=4096) as writer:
            if name == 'library':
                library = writer._writer

                def append(channel_id, log_time, data, publish_time, sequence):
                    library.add_message(channel_id, log_time, data, publish_time, sequence)
                    return True
                writer._append = append
            writer.add_topic('/a', 'geometry_msgs/msg/Twist', [])
            writer.add_topic('/b', 'geometry_msgs/msg/Vector3Stamped', [])
            for k in range(3000):
                # times out of order now and then, payloads of several sizes
                log_time = 10 * k - (15 if k % 97 == 5 else 0) + 20
                writer.write('/a' if k % 3 else '/b', bytes([k % 251]) * (8 + k % 40),
                             log_time, log_time + 1, sequence=k % 7)
                if k == 1500:
                    writer.flush()
        files.append(path.read_bytes())
    assert files[0] == files[1]
    with open_bag(tmp_path / 'fast' / 'run.mcap') as bag:
        assert bag.message_count == 3000
        raw = bag.raw_by_topic()
        assert len(raw['/a'][0]) == 2000 and len(raw['/b'][0]) == 1000
        assert raw['/a'][1] == sorted(raw['/a'][1])
