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
The committed bags: readable by independent decoders, reproducible, checked as the paper says.

Each bag in bags/ is a lock-step run of a paper case made with ``ismc_run`` (bags/README.md);
its scenario is in the bag's ``ismc_run`` metadata, so the ROS-free simulation of the same
scenario says what every recorded value must be.
"""

import pathlib

from ismc_controller.bag.check import check_bag, main as check_main
from ismc_controller.system.scenarios import Scenario
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest
import yaml

BAGS = pathlib.Path(__file__).resolve().parent.parent / 'bags'
CASES = ('paper_a', 'paper_b', 'paper_c', 'diff_drive_slip')
EXPECTED_VERDICT = {'paper_a': 'fail', 'paper_b': 'pass', 'paper_c': 'pass',
                    'diff_drive_slip': 'pass'}


def bag_path(case):
    return BAGS / f'{case}.mcap'


def recorded_scenario(case):
    from mcap.reader import make_reader
    with open(bag_path(case), 'rb') as handle:
        for record in make_reader(handle).iter_metadata():
            if record.name == 'ismc_run':
                return Scenario.from_ros_parameters(yaml.safe_load(record.metadata['parameters']),
                                                    name=case)
    raise AssertionError(f'{case}: no ismc_run metadata')


#: The cases whose every message is decoded by two readers and replayed through the
#: controller in ``make test``: paper_c (the paper's layout, Twist) and diff_drive_slip (the
#: wheel topics as well).  paper_a and paper_b have the same layout and the same law, so
#: they repeat what these prove; ``make test-extended`` decodes and replays them too (18 s).
DECODED = [pytest.param(case, marks=pytest.mark.extended)
           if case in ('paper_a', 'paper_b') else case for case in CASES]


@pytest.fixture(scope='module', params=CASES)
def case(request):
    return request.param


@pytest.fixture(scope='module', params=DECODED)
def decoded_case(request):
    return request.param


@pytest.fixture(scope='module')
def decoded(decoded_case):
    """Every message, decoded by mcap-ros2-support and by rosbags."""
    case = decoded_case
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    with open(bag_path(case), 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        by_mcap = [(channel.topic, message.log_time, ros_message)
                   for _, channel, message, ros_message in reader.iter_decoded_messages()]
    by_rosbags = []
    with AnyReader([bag_path(case)],
                   default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, timestamp, raw in reader.messages():
            by_rosbags.append((connection.topic, timestamp,
                               reader.deserialize(raw, connection.msgtype)))
    return by_mcap, by_rosbags


def fields(message, prefix=''):
    """Flatten a decoded message (either library's classes) to {path: number or str}."""
    out = {}
    names = getattr(message, '__slots__', None) or [
        k for k in vars(message) if not k.startswith('_')]
    for name in names:
        name = name.lstrip('_')
        value = getattr(message, name)
        path = f'{prefix}{name}'
        if isinstance(value, (int, float, str, bool)):
            out[path] = value
        elif isinstance(value, (list, tuple, np.ndarray)):
            for i, item in enumerate(value):
                if isinstance(item, (int, float, np.floating, np.integer)):
                    out[f'{path}[{i}]'] = float(item)
                elif isinstance(item, str):
                    out[f'{path}[{i}]'] = item
                else:
                    out.update(fields(item, f'{path}[{i}].'))
        elif value is not None and not isinstance(value, bytes):
            out.update(fields(value, f'{path}.'))
    return out


def test_every_message_decodes_with_two_independent_readers_that_agree(decoded):
    by_mcap, by_rosbags = decoded
    assert len(by_mcap) == len(by_rosbags) > 10_000
    for (topic_a, time_a, a), (topic_b, time_b, b) in zip(
            sorted(by_mcap, key=lambda m: (m[1], m[0])),
            sorted(by_rosbags, key=lambda m: (m[1], m[0]))):
        assert (topic_a, time_a) == (topic_b, time_b)
        if topic_a == '/diagnostics':
            continue  # byte fields decode to different types; covered by the counts
        fa, fb = fields(a), fields(b)
        assert fa and fa.keys() == fb.keys(), topic_a
        for key in fa:
            assert fa[key] == fb[key], (topic_a, key)


def test_recorded_values_are_what_the_nodes_computed(decoded_case, decoded):
    """Odometry = what the simulation's plant measured; commands and s = the law's, to 1e-9."""
    case = decoded_case
    by_mcap, _ = decoded
    expected = simulate(recorded_scenario(case))
    odom = [m for t, _, m in by_mcap if t == '/odom']
    commands = [m for t, _, m in by_mcap if t == '/cmd_vel'][:expected.t.size]
    surface = [m for t, _, m in by_mcap if t == '/ismc/sliding_surface']
    disturbance = [m for t, _, m in by_mcap if t == '/sim_plant/disturbance']
    np.testing.assert_allclose([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom],
                               expected.q_measured[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose([[m.linear.x, m.angular.z] for m in commands], expected.u,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose([[m.vector.x, m.vector.y] for m in surface], expected.s,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose([[m.vector.x, m.vector.y, m.vector.z] for m in disturbance],
                               expected.p, rtol=0, atol=1e-12)


def test_wheel_topics_are_the_simulated_base():
    """ground_truth = the true pose, joint_states = the wheels of the simulation, to 1e-9."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    expected = simulate(recorded_scenario('diff_drive_slip'))
    with open(bag_path('diff_drive_slip'), 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        messages = [(channel.topic, message)
                    for _, channel, _, message in reader.iter_decoded_messages(
                        topics=['/ground_truth', '/joint_states'])]
    truth = [m for t, m in messages if t == '/ground_truth']
    joints = [m for t, m in messages if t == '/joint_states']
    np.testing.assert_allclose([[m.pose.pose.position.x, m.pose.pose.position.y] for m in truth],
                               expected.q[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose([list(m.velocity) for m in joints], expected.wheel_speeds,
                               rtol=0, atol=1e-9)
    assert list(joints[0].name) == ['left_wheel_joint', 'right_wheel_joint']
    report = check_bag(bag_path('diff_drive_slip'))
    assert report.figures['odom_drift_end'] == pytest.approx(
        float(expected.odometry_drift[-1]), abs=1e-9)
    assert report.figures['odom_drift_max'] == pytest.approx(
        float(expected.odometry_drift.max()), abs=1e-9)
    window = (expected.t >= 3.0) & (expected.t <= 10.0)
    assert report.figures['rms_true_position_error'] == pytest.approx(
        float(np.sqrt(np.mean(expected.true_position_error[window] ** 2))), abs=1e-9)
    assert report.figures['max_wheel_speed'] <= 60.0 * (1 + 1e-12)
    assert 0.0 < report.figures['wheel_saturated_fraction'] < 0.1


def test_checker_verdict_and_metrics(case):
    report = check_bag(bag_path(case))
    assert report.verdict['result'] == EXPECTED_VERDICT[case], report.verdict
    if case == 'paper_a':
        assert any('settling_time' in reason for reason in report.verdict['reasons'])
    expected = simulate(recorded_scenario(case)).metrics()
    for key in ('rms_position_error', 'max_position_error', 'final_position_error',
                'max_abs_s1', 'max_abs_s2', 'max_abs_v', 'max_abs_w',
                'control_total_variation'):
        assert report.metrics[key] == pytest.approx(expected[key], abs=1e-9), key
    assert report.metrics['settling_time'] == expected['settling_time']


@pytest.mark.ros
def test_controller_replay_reproduces_the_recorded_commands(decoded_case):
    pytest.importorskip('rclpy')
    case = decoded_case
    from ismc_controller.ros.player import replay_through_controller
    report = replay_through_controller(str(bag_path(case)))
    assert report['answered'] == report['steps'] == 2001
    assert report['agree'], report
    assert report['fields']['linear.x']['max_abs_difference'] <= 1e-9


@pytest.mark.ros
def test_controller_replay_reports_where_a_changed_law_differs(tmp_path):
    pytest.importorskip('rclpy')
    from ismc_controller.ros.player import replay_through_controller
    from ismc_controller.system.scenarios import dump_scenario
    changed = recorded_scenario('paper_b').replace(controller={'m1': 2.5})
    params = dump_scenario(changed, tmp_path / 'changed.yaml') and tmp_path / 'changed.yaml'
    report = replay_through_controller(str(bag_path('paper_b')), params_file=str(params))
    assert not report['agree']
    assert report['fields']['linear.x']['first_step_over'] is not None
    assert report['fields']['linear.x']['first_step_over'] > 0  # s(t0) = 0: step 0 agrees


def _first_chunk_records(data: bytes) -> range:
    """Return the byte range of the first Chunk record's (compressed) records."""
    import struct
    position = 8  # after the magic
    while position < len(data):
        opcode = data[position]
        length = struct.unpack_from('<Q', data, position + 1)[0]
        if opcode == 0x06:  # Chunk: start, end, size, crc, compression, records
            body = position + 9
            compression_length = struct.unpack_from('<I', data, body + 28)[0]
            records_at = body + 32 + compression_length + 8
            return range(records_at, body + length)
        position += 9 + length
    raise AssertionError('no chunk in the bag')


def test_truncated_and_corrupted_copies_are_refused_in_one_line(tmp_path, capsys):
    data = bag_path('paper_b').read_bytes()
    truncated = tmp_path / 'truncated.mcap'
    truncated.write_bytes(data[:len(data) // 2])
    corrupted = tmp_path / 'corrupted.mcap'
    damaged = bytearray(data)
    # Damage the data itself: a byte in the middle of the first chunk's records. (A fixed
    # offset such as len/3 can land in a message index, which a reader need not use: the
    # data is then intact and reading it is right.)
    damaged[_first_chunk_records(data).start + 100] ^= 0xFF
    corrupted.write_bytes(bytes(damaged))
    for path in (truncated, corrupted):
        assert check_main([str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and 'Traceback' not in err[0] and path.name in err[0]
