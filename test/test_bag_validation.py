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
The checker's boundary: a bag the standard readers refuse never passes (issue 25, part 2).

Fifteen damaged copies of ``bags/diff_drive_slip.mcap`` are made here, byte surgery or a
rewrite with the ``mcap`` writer: seven of the kinds the checker refused already (truncations,
a corrupt summary, a ``ros1`` profile, a ``ros1msg`` schema, a truncated payload; the
``ros1msg`` schema only on a decoded topic: on ``/odom``, read column-wise, it passed too)
and eight it passed before the per-channel and per-message checks of
:mod:`ismc_controller.bag.validation` (a ``json`` channel, an empty schema, a schema missing a
dependency, a wrong type hash, 16 garbage bytes after a payload, a log time that runs
backwards, a ``rosbag2`` record without ``files`` or with a null ``ros_distro``).  Each must
get exit 2 with a located reason — except the log time that runs backwards, which every
reader reads (players schedule by log time): that one passes with a warning.

Then the independent readers (mcap-ros2-support, rosbags, and rclpy for the type hash) must
refuse each copy the checker refuses where they can tell; what they cannot tell is listed.
"""

import io
import pathlib
import re
import struct
from typing import Callable, Dict, NamedTuple, Optional

from ismc_controller.bag import validation
from ismc_controller.bag.check.cli import main
from ismc_controller.bag.schema import message_definition, type_hash
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
import pytest
import yaml

BAG = pathlib.Path(__file__).resolve().parent.parent / 'bags' / 'diff_drive_slip.mcap'
ODOMETRY = 'nav_msgs/msg/Odometry'
#: The message of /odom that the payload variants damage (one in the middle of the run).
DAMAGED_INDEX = 1000


class Bag(NamedTuple):
    """The committed bag, parsed once."""

    data: bytes
    header: object
    schemas: dict
    channels: dict
    messages: list
    metadata: list


@pytest.fixture(scope='module')
def bag() -> Bag:
    data = BAG.read_bytes()
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    return Bag(data, reader.get_header(), dict(summary.schemas), dict(summary.channels),
               [(channel.topic, message) for _, channel, message in
                reader.iter_messages(log_time_order=False)],
               [(m.name, dict(m.metadata)) for m in reader.iter_metadata()])


def rewrite(bag: Bag, *, profile: Optional[str] = None,
            schema: Optional[Callable] = None, channel: Optional[Callable] = None,
            message: Optional[Callable] = None, metadata: Optional[Callable] = None) -> bytes:
    """
    Write the bag again with the mcap writer, each hook changing what it is given.

    :param profile: the header profile instead of ``ros2``.
    :param schema: (name, encoding, data) → the same, for each schema.
    :param channel: (topic, message_encoding, metadata) → (message_encoding, metadata).
    :param message: (topic, index in the topic, log_time, data) → (log_time, data).
    :param metadata: (name, {key: value}) → {key: value}, for each metadata record.
    """
    out = io.BytesIO()
    writer = Writer(out, compression=CompressionType.ZSTD)
    writer.start(profile=bag.header.profile if profile is None else profile,
                 library=bag.header.library)
    schema_ids = {}
    for record in bag.schemas.values():
        fields = (record.name, record.encoding, record.data)
        schema_ids[record.id] = writer.register_schema(*(schema(*fields) if schema else fields))
    channel_ids = {}
    for record in bag.channels.values():
        encoding, meta = record.message_encoding, dict(record.metadata)
        if channel:
            encoding, meta = channel(record.topic, encoding, meta)
        channel_ids[record.topic] = writer.register_channel(
            record.topic, encoding, schema_ids[record.schema_id], meta)
    counts: Dict[str, int] = {}
    for topic, record in bag.messages:
        index = counts[topic] = counts.get(topic, -1) + 1
        log_time, data = record.log_time, record.data
        if message:
            log_time, data = message(topic, index, log_time, data)
        writer.add_message(channel_ids[topic], log_time, data, record.publish_time,
                           record.sequence)
    for name, values in bag.metadata:
        writer.add_metadata(name, metadata(name, dict(values)) if metadata else values)
    writer.finish()
    return out.getvalue()


def on_odom(edit: Callable[[bytes], bytes]) -> Callable:
    """Return a message hook that changes the payload of /odom message :data:`DAMAGED_INDEX`."""
    def hook(topic, index, log_time, data):
        return log_time, edit(data) if (topic, index) == ('/odom', DAMAGED_INDEX) else data
    return hook


def odom_schema(edit: Callable[[str], str]) -> Callable:
    """Return a schema hook that changes the text of the Odometry schema."""
    def hook(name, encoding, data):
        return name, encoding, edit(data.decode()).encode() if name == ODOMETRY else data
    return hook


def without_section(text: str, dependency: str) -> str:
    """Drop one ``MSG:`` section (the dependency stays used by the type's fields)."""
    sections = text.split('\n' + '=' * 80 + '\n')
    return ('\n' + '=' * 80 + '\n').join(
        s for s in sections if not s.startswith(f'MSG: {dependency}\n'))


def rosbag2_record(edit: Callable[[dict], None]) -> Callable:
    """Return a metadata hook that edits the parsed ``serialized_metadata`` of rosbag2 records."""
    def hook(name, values):
        if name == 'rosbag2':
            parsed = yaml.safe_load(values['serialized_metadata'])
            edit(parsed)
            values['serialized_metadata'] = yaml.safe_dump(parsed, sort_keys=False)
        return values
    return hook


def backwards(topic, index, log_time, data):
    """Log /cmd_vel message 500 5 ms before the one ahead of it."""
    return (log_time - 10_000_000 if (topic, index) == ('/cmd_vel', 500) else log_time), data


def wrong_hash(topic, encoding, meta):
    if topic == '/odom':
        digest = meta['topic_type_hash']
        meta['topic_type_hash'] = digest[:-1] + ('0' if digest[-1] != '0' else '1')
    return encoding, meta


def flip_summary(data: bytes) -> bytes:
    """XOR a byte in the middle of the summary section (which the footer's CRC covers)."""
    start, = struct.unpack_from('<Q', data, len(data) - 8 - 29 + 9)
    damaged = bytearray(data)
    damaged[(start + len(data) - 8 - 29) // 2] ^= 0xFF
    return bytes(damaged)


class Variant(NamedTuple):
    """A damaged copy: how to make it, the exit code, what the reason must say."""

    make: Callable[[Bag], bytes]
    code: int
    reason: str  # a regular expression searched in stderr (exit 2) or stdout (exit 0)


VARIANTS = {
    # --- refused before this change
    'truncated_head': Variant(lambda b: b.data[:4096], 2, r'truncated or unfinished'),
    'truncated_half': Variant(lambda b: b.data[:len(b.data) // 2], 2,
                              r'truncated or unfinished'),
    'truncated_last_byte': Variant(lambda b: b.data[:-1], 2, r'truncated or unfinished'),
    'corrupt_summary': Variant(lambda b: flip_summary(b.data), 2,
                               r'summary section CRC mismatch \(corrupt summary\) \(at byte'),
    'ros1_profile': Variant(lambda b: rewrite(b, profile='ros1'), 2,
                            r"MCAP profile is 'ros1', not 'ros2' \(at byte 8\)"),
    'ros1msg_schema': Variant(
        lambda b: rewrite(b, schema=lambda n, e, d: (n, 'ros1msg' if n == ODOMETRY else e, d)),
        2, r"topic /odom: channel 1: schema 'nav_msgs/msg/Odometry' has encoding 'ros1msg'"),
    'truncated_payload': Variant(
        lambda b: rewrite(b, message=on_odom(lambda d: d[:-16])), 2,
        r'topic /odom: message 1000 logged at \d+ ns does not decode as '
        r'nav_msgs/msg/Odometry: field \S+ ends at byte \d+, past the end \(\d+ bytes\)$'),
    # --- passed before this change
    'json_encoding': Variant(
        lambda b: rewrite(b, channel=lambda t, e, m: ('json' if t == '/odom' else e, m)), 2,
        r"topic /odom: channel 1: message encoding 'json', not 'cdr'"),
    'empty_schema': Variant(lambda b: rewrite(b, schema=odom_schema(lambda t: '')), 2,
                            r"topic /odom: channel 1: schema 'nav_msgs/msg/Odometry' is empty"),
    'missing_dependency': Variant(
        lambda b: rewrite(b, schema=odom_schema(
            lambda t: without_section(t, 'geometry_msgs/PoseWithCovariance'))), 2,
        r"topic /odom: channel 1: schema 'nav_msgs/msg/Odometry' uses "
        r'geometry_msgs/PoseWithCovariance \(field pose\) but does not define it'),
    'wrong_type_hash': Variant(
        lambda b: rewrite(b, channel=wrong_hash), 2,
        r'topic /odom: channel 1: topic_type_hash RIHS01_\w+ differs from the installed'),
    'garbage_after_payload': Variant(
        lambda b: rewrite(b, message=on_odom(lambda d: d + bytes(range(16)))), 2,
        r'topic /odom: message 1000 logged at \d+ ns does not decode as '
        r'nav_msgs/msg/Odometry: \d+ bytes, its fields end at byte \d+ .*16 bytes too many'),
    'log_time_backwards': Variant(
        lambda b: rewrite(b, message=backwards), 0,
        r'note: warning: topic /cmd_vel: log times run backwards in the file \(message 500 '
        r'in file order'),
    'rosbag2_without_files': Variant(
        lambda b: rewrite(b, metadata=rosbag2_record(lambda m: m.pop('files'))), 2,
        r"metadata record 'rosbag2' \(the last of 2\): files is missing"),
    'rosbag2_null_ros_distro': Variant(
        lambda b: rewrite(b, metadata=rosbag2_record(lambda m: m.update(ros_distro=None))),
        2, r"metadata record 'rosbag2' \(the last of 2\): ros_distro is null, not a string"),
}

#: Damage the checker refuses that no independent reader installable here can tell, and why.
#: (What each reader does see: mcap-ros2-support refuses bad encodings, schemas and short
#: payloads but ignores bytes after the last field; rosbags decodes with its own Jazzy
#: typestore and refuses more than 3 bytes after the last field; rclpy gives the type hash.)
CANNOT_TELL = {
    'rosbag2_without_files': 'only rosbag2 reads the rosbag2 record (yaml-cpp throws), and it '
    'is not installable here; rosbags reads the same YAML (as metadata.yaml) without '
    'requiring files (version 5) or ros_distro (version 8)',
    'rosbag2_null_ros_distro': 'as rosbag2_without_files',
}


@pytest.fixture(scope='module')
def copies(bag, tmp_path_factory) -> Dict[str, pathlib.Path]:
    folder = tmp_path_factory.mktemp('variants')
    paths = {}
    for name, variant in VARIANTS.items():
        paths[name] = folder / f'{name}.mcap'
        paths[name].write_bytes(variant.make(bag))
    return paths


@pytest.mark.parametrize('name', sorted(VARIANTS))
def test_a_damaged_copy_gets_its_exit_code_and_a_located_reason(name, copies, capsys):
    variant = VARIANTS[name]
    code = main([str(copies[name])])
    out, err = capsys.readouterr()
    assert code == variant.code, (out, err)
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and 'Traceback' not in err, err
        assert str(copies[name]) in lines[0]
        assert re.search(variant.reason, lines[0]), lines[0]
    else:
        assert 'verdict: PASS' in out
        assert re.search(variant.reason, out), out


#: The topics the variants damage: the independent readers decode these (the container they
#: read whole either way), which keeps the test to seconds.
DAMAGED_TOPICS = ('/odom', '/cmd_vel')


def mcap_ros2_refusal(path: pathlib.Path) -> Optional[str]:
    """Decode the damaged topics with mcap-ros2-support; return why it fails, or None."""
    from mcap_ros2.decoder import DecoderFactory
    try:
        with open(path, 'rb') as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            for _ in reader.iter_decoded_messages(topics=list(DAMAGED_TOPICS)):
                pass
    except Exception as error:  # noqa: B902 - any failure is a refusal
        return f'{type(error).__name__}: {error}'
    return None


def rosbags_refusal(path: pathlib.Path) -> Optional[str]:
    """Deserialize the damaged topics with rosbags; return why it fails, or None."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            wanted = [c for c in reader.connections if c.topic in DAMAGED_TOPICS]
            for connection, _, raw in reader.messages(connections=wanted):
                reader.deserialize(raw, connection.msgtype)
    except Exception as error:  # noqa: B902 - any failure is a refusal
        return f'{type(error).__name__}: {error}'
    return None


def rclpy_type_hash(type_name: str) -> str:
    """Return the hash rclpy gives a topic of this type (on a private context)."""
    import importlib

    import rclpy
    from rclpy.context import Context
    package, _, name = type_name.split('/')
    message_type = getattr(importlib.import_module(f'{package}.msg'), name)
    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('type_hash_probe', context=context)
        try:
            node.create_publisher(message_type, 'type_hash_probe', 1)
            info = node.get_publishers_info_by_topic('/type_hash_probe')
            return str(info[0].topic_type_hash)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def independent_refusal(name: str, path: pathlib.Path) -> Optional[str]:
    """Why an independent reader refuses the copy, or None if none can tell."""
    refusal = mcap_ros2_refusal(path) or rosbags_refusal(path)
    if refusal is None and name == 'wrong_type_hash':
        with open(path, 'rb') as handle:
            channels = make_reader(handle).get_summary().channels.values()
            found = next(c for c in channels if c.topic == '/odom').metadata['topic_type_hash']
        expected = rclpy_type_hash(ODOMETRY)
        if found != expected:
            refusal = f'rclpy gives {expected} for {ODOMETRY}, the channel says {found}'
    return refusal


@pytest.mark.ros  # rclpy gives the type hash
def test_the_independent_readers_refuse_what_the_checker_refuses(copies):
    pytest.importorskip('rclpy')
    verdicts = {name: independent_refusal(name, path) for name, path in copies.items()}
    for name, variant in VARIANTS.items():
        if variant.code == 0:
            assert verdicts[name] is None, (name, verdicts[name])  # readable: only warned
        elif name in CANNOT_TELL:
            assert verdicts[name] is None, f'{name}: a reader now tells: {verdicts[name]}'
        else:
            assert verdicts[name] is not None, f'{name}: no independent reader refuses it'


def test_rosbags_refuses_a_rosbag2_metadata_without_a_key_the_checker_requires(bag, tmp_path):
    record = [values for name, values in bag.metadata if name == 'rosbag2'][-1]
    parsed = yaml.safe_load(record['serialized_metadata'])
    parsed['topics_with_message_count'][0]['topic_metadata'].pop('type')
    assert validation.rosbag2_metadata_problems(parsed) == [
        'topics_with_message_count[0].topic_metadata.type is missing (required from version 1)']
    from rosbags.rosbag2 import Reader, ReaderError
    (tmp_path / BAG.name).write_bytes(bag.data)
    (tmp_path / 'metadata.yaml').write_text(
        yaml.safe_dump({'rosbag2_bagfile_information': parsed}), encoding='utf-8')
    with pytest.raises(ReaderError, match='key is missing'):
        Reader(tmp_path).open()


@pytest.mark.ros
def test_the_installed_type_hash_the_checker_compares_with_is_rclpys():
    pytest.importorskip('rclpy')
    assert type_hash(ODOMETRY) == rclpy_type_hash(ODOMETRY)


# ------------------------------------------------------------------------ the pure rules
def sizer(type_name: str) -> validation.MessageSizer:
    return validation.MessageSizer(
        validation.parse_definitions(type_name, message_definition(type_name)),
        validation.short_name(type_name))


def test_a_fixed_layout_allows_only_the_padding_to_4_bytes():
    twist = sizer('geometry_msgs/msg/Twist')
    data = b'\x00\x01\x00\x00' + bytes(48)
    assert twist.problem(data) is None
    assert twist.problem(data + bytes(1)) is not None  # 48 is 4-aligned: no padding left
    assert 'past the end' in twist.problem(data[:-1])
    clock = sizer('rosgraph_msgs/msg/Clock')
    assert clock.problem(b'\x00\x01\x00\x00' + bytes(8)) is None
    assert 'not plain CDR' in clock.problem(b'\x00\x07\x00\x00' + bytes(8))


def test_the_empty_sequences_of_doubles_get_the_serializers_estimate():
    # rclpy's serialize_message sizes a JointState by rmw_fastrtps's estimate, which aligns
    # each empty float64[] to 8: 4-8 bytes more than the fields, allowed; 12 are not.
    joints = sizer('sensor_msgs/msg/JointState')
    header = b'\x00\x01\x00\x00' + bytes(8) + struct.pack('<I', 1) + b'\x00' + bytes(3)
    fields = header + struct.pack('<IIII', 0, 0, 0, 0)
    end, estimate, _ = joints.end(fields)
    assert (end, estimate) == (len(fields), len(fields) + 8)
    assert joints.problem(fields + bytes(8)) is None
    assert 'too many' in joints.problem(fields + bytes(12))


def test_a_schema_must_define_what_it_uses():
    text = message_definition(ODOMETRY)
    definitions = validation.parse_definitions(ODOMETRY, text)
    assert validation.missing_definition(definitions, 'nav_msgs/Odometry') is None
    broken = validation.parse_definitions(
        ODOMETRY, without_section(text, 'builtin_interfaces/Time'))
    assert validation.missing_definition(broken, 'nav_msgs/Odometry') is None  # known to all
    with pytest.raises(validation.SchemaProblem, match='is empty'):
        validation.parse_definitions(ODOMETRY, '\n')


@pytest.mark.parametrize('edit, problem', [
    (lambda m: m.pop('files'), 'files is missing (required from version 5)'),
    (lambda m: m.update(ros_distro=None), 'ros_distro is null, not a string'),
    # Before version 5 rosbag2 reads neither files nor ros_distro; QoS were a YAML string.
    (lambda m: m.update(version=4, files=None, ros_distro=None,
                        topics_with_message_count=[]), None),
    (lambda m: m['duration'].pop('nanoseconds'), 'duration.nanoseconds is missing'),
])
def test_the_rosbag2_record_holds_every_key_its_version_requires(bag, edit, problem):
    record = [values for name, values in bag.metadata if name == 'rosbag2'][-1]
    parsed = yaml.safe_load(record['serialized_metadata'])
    assert validation.rosbag2_metadata_problems(parsed) == []
    edit(parsed)
    assert validation.rosbag2_metadata_problems(parsed) == ([problem] if problem else [])
