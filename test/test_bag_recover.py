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
Tests of ismc_controller.bag.recover on truncated, killed and corrupted bags.

The expected counts come from the finished file's own chunk index: a truncation at byte T
keeps exactly the chunks that end at or before T.  Payloads are hand-made little-endian CDR
(``rosgraph_msgs/Clock``, ``geometry_msgs/Vector3``, ``std_msgs/String``), so these tests
need no rclpy; recovered payloads are copied verbatim, so comparing bytes is meaningful here.
"""

import json
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time

from ismc_controller.bag.qos import QosProfile
from ismc_controller.bag.reader import BagError, open_bag
from ismc_controller.bag.recover import recover
from ismc_controller.bag.writer import BagWriter
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import breakup_chunk, StreamReader
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
CDR_HEADER = b'\x00\x01\x00\x00'
TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/ismc/error': 'geometry_msgs/msg/Vector3',
    '/status': 'std_msgs/msg/String',
}


def payload(topic: str, index: int) -> bytes:
    """Serialize message ``index`` of a topic as CDR by hand."""
    if topic == '/clock':
        return CDR_HEADER + struct.pack('<iI', index, 1000 * index)
    if topic == '/ismc/error':
        return CDR_HEADER + struct.pack('<ddd', 0.5 * index, -0.25 * index, 1.0)
    text = f'step {index}'.encode() + b'\0'
    return CDR_HEADER + struct.pack('<I', len(text)) + text


@pytest.fixture(scope='module')
def source(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Write a finished bag of 3 x 150 messages in small chunks and index its layout."""
    path = tmp_path_factory.mktemp('recover') / 'source.mcap'
    writes = []  # (topic, log_time_ns, publish_time_ns, data) in file order
    with BagWriter(path, chunk_size=2048) as bag:
        for topic, type_name in TOPICS.items():
            bag.add_topic(topic, type_name, [QosProfile(depth=7)])
        for index in range(150):
            if index == 75:
                bag.add_metadata('ismc_run', {'seed': '42'})
            for slot, topic in enumerate(TOPICS):
                log_time = 5_000_000_000 + index * 1_000_000 + slot
                bag.write(topic, payload(topic, index), log_time, log_time - 10)
                writes.append((topic, log_time, log_time - 10, payload(topic, index)))
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
        chunks = []
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            stream.seek(index.chunk_start_offset)
            record = next(StreamReader(stream, skip_magic=True, emit_chunks=True).records)
            messages = sum(isinstance(r, Message) for r in breakup_chunk(record))
            chunks.append((index.chunk_start_offset,
                           index.chunk_start_offset + index.chunk_length,
                           index.chunk_start_offset + index.chunk_length
                           + index.message_index_length, messages))
        (run_index,) = [m for m in summary.metadata_indexes if m.name == 'ismc_run']
        channels = {c.topic: c for c in summary.channels.values()}
        schemas = {s.id: s for s in summary.schemas.values()}
    data = path.read_bytes()
    (header_length,) = struct.unpack_from('<Q', data, 9)
    (summary_start,) = struct.unpack_from('<Q', data, len(data) - 8 - 29 + 9)  # footer field
    return {
        'path': path, 'data': data, 'writes': writes, 'chunks': chunks,
        'header_end': 8 + 9 + header_length, 'summary_start': summary_start,
        'run_metadata_end': run_index.offset + run_index.length,
        'channels': channels, 'schemas': schemas,
    }


def expected_messages(source: dict, cut: int) -> int:
    """Count the messages of the chunks that end at or before ``cut``."""
    if cut >= source['summary_start']:
        return len(source['writes'])
    return sum(n for _, end, _, n in source['chunks'] if end <= cut)


def read_file_order(path: Path) -> list:
    """Read (topic, log, publish, data) in file order with the plain mcap reader."""
    with open(path, 'rb') as stream:
        return [(channel.topic, message.log_time, message.publish_time, message.data)
                for _, channel, message in make_reader(stream).iter_messages(
                    log_time_order=False)]


CUTS = {
    'just_after_header': lambda s: s['header_end'],
    'inside_first_chunk': lambda s: (s['chunks'][0][0] + s['chunks'][0][1]) // 2,
    'at_end_of_a_chunk_record': lambda s: s['chunks'][5][1],
    'one_byte_short_of_a_chunk_end': lambda s: s['chunks'][5][1] - 1,
    'inside_message_indexes': lambda s: s['chunks'][5][1] + 5,
    'inside_a_late_chunk': lambda s: s['chunks'][-2][0] + 100,
    'inside_summary': lambda s: s['summary_start'] + 50,
    'inside_footer': lambda s: len(s['data']) - 8 - 15,
}


@pytest.mark.parametrize('cut_name', sorted(CUTS))
def test_truncated_copy_is_refused_then_recovered_to_its_complete_chunks(
        source: dict, tmp_path: Path, cut_name: str) -> None:
    cut = CUTS[cut_name](source)
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(source['data'][:cut])
    with pytest.raises(BagError, match='truncated|unfinished') as caught:
        open_bag(damaged)
    assert '\n' not in str(caught.value)

    report = recover(damaged, tmp_path / 'repaired.mcap')
    count = expected_messages(source, cut)
    writes = source['writes'][:count]
    assert report.messages_recovered == count
    assert report.chunks_recovered == (
        len(source['chunks']) if cut >= source['summary_start']
        else sum(end <= cut for _, end, _, _ in source['chunks']))
    assert report.data_section_complete == (cut >= source['summary_start'])
    assert report.stop_offset <= cut and report.file_size == cut
    assert 'corrupt' not in report.stop_reason  # a cut record is incomplete, not corrupt
    # All channels sit in the first chunk, and every chunk holds messages of every topic.
    assert report.messages_per_topic == (
        {t: sum(w[0] == t for w in writes) for t in TOPICS} if count else {})
    assert str(report.stop_offset) in report.summary()

    assert read_file_order(tmp_path / 'repaired.mcap') == writes
    with open_bag(tmp_path / 'repaired.mcap') as bag:
        assert sum(t.message_count for t in bag.topics().values()) == count
        assert ('ismc_run' in bag.metadata_names()) == (cut >= source['run_metadata_end'])
        assert bag.rosbag2_metadata()['message_count'] == count
        for topic, info in bag.topics().items():
            assert info.type_name == TOPICS[topic]
            assert info.qos_profiles == (QosProfile(depth=7),)
        decoded = list(bag.messages(['/clock'])) if '/clock' in bag.topics() else []
    assert [m.message.clock.sec for m in decoded] == list(range(len(decoded)))
    with open(tmp_path / 'repaired.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    for channel in summary.channels.values():
        original = source['channels'][channel.topic]
        assert channel.metadata == original.metadata
        assert summary.schemas[channel.schema_id].data == \
            source['schemas'][original.schema_id].data

    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'repaired.mcap']) as reader:
        assert sum(c.msgcount for c in reader.connections) == count
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)


def test_recovery_without_out_path_only_reports(source: dict, tmp_path: Path) -> None:
    damaged = tmp_path / 'damaged.mcap'
    cut = source['chunks'][3][1] + 1
    damaged.write_bytes(source['data'][:cut])
    report = recover(damaged)
    assert report.out_path is None and 'no repaired copy' in report.summary()
    assert report.messages_recovered == expected_messages(source, cut)
    assert report.stop_offset == source['chunks'][3][1]  # its first message index is cut
    assert 'incomplete' in report.stop_reason and list(tmp_path.iterdir()) == [damaged]


def test_corrupted_chunk_byte_is_a_bag_error_and_stops_recovery(
        source: dict, tmp_path: Path) -> None:
    start, end, _, _ = source['chunks'][4]
    data = bytearray(source['data'])
    data[end - 20] ^= 0xFF  # inside the (uncompressed) chunk data, covered by its CRC
    damaged = tmp_path / 'flipped.mcap'
    damaged.write_bytes(bytes(data))
    with open_bag(damaged) as bag:  # the summary is intact
        with pytest.raises(BagError, match='crc') as caught:
            list(bag.messages())
    assert caught.value.offset == start
    report = recover(damaged, tmp_path / 'repaired.mcap')
    assert report.chunks_recovered == 4 and report.stop_offset == start
    assert 'corrupt CHUNK' in report.stop_reason
    assert report.messages_recovered == sum(n for *_, n in source['chunks'][:4])


def test_corrupted_summary_byte_is_a_bag_error(source: dict, tmp_path: Path) -> None:
    data = bytearray(source['data'])
    data[source['summary_start'] + 30] ^= 0x01
    damaged = tmp_path / 'summary.mcap'
    damaged.write_bytes(bytes(data))
    with pytest.raises(BagError, match='summary section CRC') as caught:
        open_bag(damaged)
    assert caught.value.offset == source['summary_start']
    assert recover(damaged).messages_recovered == len(source['writes'])


def test_recover_refuses_non_mcap_and_its_own_input(source: dict, tmp_path: Path) -> None:
    (tmp_path / 'junk.mcap').write_bytes(b'\x00' * 100)
    with pytest.raises(BagError, match='not an MCAP file'):
        recover(tmp_path / 'junk.mcap')
    with pytest.raises(ValueError, match='differ'):
        recover(source['path'], source['path'])


CHILD_WRITER = r"""
import json, struct, sys, time
from ismc_controller.bag.qos import QosProfile
from ismc_controller.bag.writer import BagWriter
bag = BagWriter(sys.argv[1], chunk_size=int(sys.argv[3]))
bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [QosProfile()])
bag.add_metadata('ismc_run', {'mode': sys.argv[2]})
def clock(i):
    return b'\x00\x01\x00\x00' + struct.pack('<iI', i, 0)
if sys.argv[2] == 'hold':
    for i in range(300):
        bag.write('/clock', clock(i), 1000 + i, 1000 + i)
    bag.flush()
    for i in range(300, 303):  # stay in the open chunk: a kill must lose exactly these
        bag.write('/clock', clock(i), 1000 + i, 1000 + i)
    print(json.dumps({'on_disk': bag.messages_on_disk()['/clock'],
                      'written': bag.message_counts()['/clock']}), flush=True)
    time.sleep(60)
else:
    print('{}', flush=True)
    for i in range(3_000_000):
        bag.write('/clock', clock(i), 1000 + i, 1000 + i)
        if i % 997 == 0:
            bag.flush()
"""


def run_and_kill(path: Path, mode: str, chunk_size: int, delay_s: float) -> dict:
    """Start a writing child process, wait for its report line, SIGKILL it."""
    child = subprocess.Popen(
        [sys.executable, '-c', CHILD_WRITER, str(path), mode, str(chunk_size)],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, text=True)
    try:
        line = child.stdout.readline()
        time.sleep(delay_s)
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    assert line, 'the writing child died before reporting'
    return json.loads(line)


def test_sigkill_loses_exactly_the_open_chunk(tmp_path: Path) -> None:
    path = tmp_path / 'killed.mcap'
    state = run_and_kill(path, 'hold', 2048, 0.0)
    assert state == {'on_disk': 300, 'written': 303}
    with pytest.raises(BagError, match='unfinished'):
        open_bag(path)
    report = recover(path, tmp_path / 'repaired.mcap')
    assert report.messages_per_topic == {'/clock': 300}
    assert 'did not finish' in report.stop_reason and report.stop_offset == path.stat().st_size
    with open_bag(tmp_path / 'repaired.mcap') as bag:
        assert [m.message.clock.sec for m in bag.messages()] == list(range(300))
        assert bag.metadata('ismc_run') == {'mode': 'hold'}


def test_sigkill_at_a_random_moment_keeps_a_clean_prefix(tmp_path: Path) -> None:
    path = tmp_path / 'killed.mcap'
    run_and_kill(path, 'stream', 1024, 0.2)
    report = recover(path, tmp_path / 'repaired.mcap')
    count = report.messages_recovered
    assert count > 0 and report.stop_offset <= path.stat().st_size
    with open_bag(tmp_path / 'repaired.mcap') as bag:
        assert [m.message.clock.sec for m in bag.messages()] == list(range(count))
