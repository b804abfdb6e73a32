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
Column-wise CDR reads (ismc_controller.bag.columns) against mcap-ros2-support, the reference.

The checker reads the run's fixed layouts with numpy; these tests hold it to the decoder on
every run topic of the committed bags, to the old decoded path on the whole recording, and
check that anything not of one layout falls back to decoding.
"""

import dataclasses
import pathlib
import struct

from ismc_controller.bag.check import extract
from ismc_controller.bag.columns import (count_non_finite, field_offsets, pack_columns,
                                         read_columns, string_fields)
from ismc_controller.bag.reader import open_bag
from ismc_controller.bag.writer import BagWriter
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

BAGS = pathlib.Path(__file__).resolve().parent.parent / 'bags'
CASES = ('paper_a', 'paper_b', 'paper_c')


def _field(message, name):
    for part in name.split('.'):
        message = getattr(message, part)
    return message


@pytest.mark.parametrize('case', CASES)
def test_columns_equal_the_reference_decoder_on_every_run_topic(case):
    by_topic = {}
    with open(BAGS / f'{case}.mcap', 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            by_topic.setdefault(channel.topic, (schema, []))[1].append(message.data)
    factory = DecoderFactory()
    checked = 0
    for topic, (schema, payloads) in by_topic.items():
        columns = read_columns(schema.name, payloads)
        if topic in ('/reference_path', '/diagnostics'):
            assert columns is None   # not fixed layouts: decoded by the checker
            continue
        assert columns is not None, topic
        decode = factory.decoder_for('cdr', schema)
        messages = [decode(data) for data in payloads]
        for name, column in columns.items():
            if name == 'stamp':
                stamp = 'clock' if schema.name.endswith('Clock') else 'header.stamp'
                expected = [_field(m, f'{stamp}.sec') * 10**9 + _field(m, f'{stamp}.nanosec')
                            for m in messages]
                assert column.tolist() == expected
                continue
            expected = np.array([_field(m, name) for m in messages], dtype=float)
            np.testing.assert_array_equal(column.astype(float), expected.reshape(column.shape),
                                          err_msg=f'{topic} {name}')
            checked += 1
        for name, value in string_fields(schema.name, payloads[0]).items():
            assert value == _field(messages[0], name)
    assert checked > 60


@pytest.mark.parametrize('case', CASES)
def test_the_column_reading_gives_the_recording_of_the_decoded_reading(case, monkeypatch):
    fast = extract.read(BAGS / f'{case}.mcap')
    # The decoded path: no topic has a fixed layout.
    monkeypatch.setattr(extract, 'read_columns', lambda type_name, payloads: None)
    decoded = extract.read(BAGS / f'{case}.mcap')
    assert dataclasses.asdict(fast) == dataclasses.asdict(decoded)
    assert fast.odom and fast.commands and fast.error


def _vector3_stamped(frame: str, stamp: int, values) -> bytes:
    """Serialize a Vector3Stamped by hand (little-endian CDR)."""
    text = frame.encode() + b'\0'
    data = struct.pack('<4siII', b'\x00\x01\x00\x00', stamp // 10**9, stamp % 10**9,
                       len(text)) + text
    data += b'\0' * (-(len(data) - 4) % 8)
    return data + struct.pack('<3d', *values)


def test_messages_whose_strings_differ_are_not_read_as_columns():
    same_size = [_vector3_stamped('ab', 1, (1.0, 2.0, 3.0)),
                 _vector3_stamped('cd', 2, (4.0, 5.0, 6.0))]
    assert len(same_size[0]) == len(same_size[1])
    assert read_columns('geometry_msgs/msg/Vector3Stamped', same_size) is None
    sizes = [_vector3_stamped('a', 1, (1.0, 2.0, 3.0)),
             _vector3_stamped('abcdefghijk', 2, (4.0, 5.0, 6.0))]
    assert read_columns('geometry_msgs/msg/Vector3Stamped', sizes) is None
    big_endian = b'\x00\x00' + same_size[0][2:]
    assert read_columns('geometry_msgs/msg/Vector3Stamped', [big_endian]) is None
    assert read_columns('geometry_msgs/msg/Vector3Stamped', [same_size[0][:-4]]) is None
    assert read_columns('std_msgs/msg/String', same_size[:1]) is None
    uniform = [_vector3_stamped('ab', k, (k, -k, np.nan if k == 2 else 0.0)) for k in range(4)]
    columns = read_columns('geometry_msgs/msg/Vector3Stamped', uniform)
    assert columns['stamp'].tolist() == [0, 1, 2, 3]
    assert columns['vector.y'].tolist() == [0.0, -1.0, -2.0, -3.0]
    assert count_non_finite(columns) == 1


def test_a_topic_whose_frame_changes_is_decoded_and_checked_the_same(tmp_path):
    # A bag of the run's required topics where the tracking error changes its frame midway:
    # that topic falls back to the decoder, the others are read as columns.
    from ismc_controller.system import contract
    bag = tmp_path / 'mixed.mcap'
    rows = [_vector3_stamped('base_link' if k < 3 else 'other', k, (0.1 * k, 0.0, 0.0))
            for k in range(6)]
    twist = struct.pack('<4s6d', b'\x00\x01\x00\x00', 1.0, 0.0, 0.0, 0.0, 0.0, 0.5)
    odom_template = bytes(open_bag(BAGS / 'paper_b.mcap').raw_by_topic()['/odom'][0][0])
    odometry = pack_columns('nav_msgs/msg/Odometry', odom_template, 6,
                            {'header.stamp.sec': np.zeros(6), 'header.stamp.nanosec':
                             np.arange(6), 'pose.pose.orientation.w': np.ones(6)})
    with BagWriter(bag) as writer:
        types = {contract.ODOM: 'nav_msgs/msg/Odometry',
                 contract.REFERENCE: 'nav_msgs/msg/Odometry',
                 contract.CMD_VEL: 'geometry_msgs/msg/Twist',
                 contract.TRACKING_ERROR: 'geometry_msgs/msg/Vector3Stamped',
                 contract.SLIDING_SURFACE: 'geometry_msgs/msg/Vector3Stamped'}
        for topic, type_name in types.items():
            writer.add_topic('/' + topic, type_name, [])
        for k in range(6):
            writer.write('/odom', odometry[k], k, k)
            writer.write('/reference', odometry[k], k, k)
            writer.write('/ismc/tracking_error', rows[k], k, k)
            writer.write('/ismc/sliding_surface', rows[0], k, k)
            writer.write('/cmd_vel', twist, k, k)
    recording = extract.read(bag)
    assert [v[0] for _, v in recording.error] == pytest.approx([0.1 * k for k in range(6)])
    assert recording.stamps['/ismc/tracking_error'] == list(range(6))
    assert recording.commands == [(1.0, 0.5)] * 6
    assert [s for s, _ in recording.odom] == list(range(6))


def test_pack_columns_is_the_inverse_of_read_columns():
    template = _vector3_stamped('base_link', 0, (0.0, 0.0, 0.0))
    values = {'header.stamp.sec': np.array([1, 2]), 'header.stamp.nanosec': np.array([5, 6]),
              'vector.x': np.array([0.5, -0.5]), 'vector.z': np.array([np.inf, 1.0])}
    messages = pack_columns('geometry_msgs/msg/Vector3Stamped', template, 2, values)
    columns = read_columns('geometry_msgs/msg/Vector3Stamped', messages)
    assert columns['stamp'].tolist() == [1_000_000_005, 2_000_000_006]
    assert columns['vector.x'].tolist() == [0.5, -0.5]
    assert columns['vector.y'].tolist() == [0.0, 0.0]
    assert count_non_finite(columns) == 1
    assert field_offsets('geometry_msgs/msg/Vector3Stamped', template)[2] == len(template)
    with pytest.raises(ValueError, match='layout'):
        pack_columns('geometry_msgs/msg/Vector3Stamped', template[:10], 1, {})
