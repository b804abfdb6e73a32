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
Recording in the nodes: each node's own bag, merged after the run into the run's bag.

The merge (ROS-free) first; then runs: a lock-step run recorded in its nodes gives the bag
the recorder gives, byte for byte and log time for log time; a real-time one keeps every
message its nodes published; a node killed with SIGKILL loses at most its last chunk and
nothing else is lost.
"""

import os
import pathlib
import re
import signal
import threading
import time

from ismc_controller.bag.merge import finished, merge_bags
from ismc_controller.bag.qos import QosProfile
from ismc_controller.bag.reader import BagError, open_bag
from ismc_controller.bag.writer import BagWriter
from ismc_controller.system import contract
from ismc_controller.system.scenarios import presets
import pytest

VECTOR = 'geometry_msgs/msg/Vector3'


def _source(path, topics, times, payload=lambda t: t.to_bytes(4, 'little') * 7):
    """Write a bag with one message per (topic, time), in the order given."""
    with BagWriter(path, overwrite=True) as bag:
        for topic in dict.fromkeys(topics):
            bag.add_topic(topic, VECTOR, [QosProfile()])
        for topic, at in zip(topics, times):
            bag.write(topic, payload(at), at, at)
    return path


def _messages(path):
    """Return (topic, log time, bytes) of every message as stored."""
    from mcap.reader import NonSeekingReader
    with open(path, 'rb') as handle:
        return [(channel.topic, message.log_time, message.data) for _, channel, message
                in NonSeekingReader(handle, validate_crcs=True).iter_messages()]


def test_merge_interleaves_the_sources_by_log_time(tmp_path):
    a = _source(tmp_path / 'a.mcap', ['/x', '/a', '/x'], [1, 3, 5])
    b = _source(tmp_path / 'b.mcap', ['/x', '/b', '/b', '/x'], [2, 3, 6, 7])
    report = merge_bags([a, b], tmp_path / 'out.mcap',
                        metadata=[(contract.RUN_RECORD, {'scenario': 'paper_b'})],
                        topic_order=['/b', '/x'])
    merged = _messages(tmp_path / 'out.mcap')
    # A tie in log time: the earlier source first.
    assert [(t, at) for t, at, _ in merged] == [
        ('/x', 1), ('/x', 2), ('/a', 3), ('/b', 3), ('/x', 5), ('/b', 6), ('/x', 7)]
    assert all(data == at.to_bytes(4, 'little') * 7 for _, at, data in merged)
    assert report.counts == {'/b': 2, '/x': 4, '/a': 1}
    assert report.sources == {str(a): 3, str(b): 4}
    assert not report.notes()
    with open_bag(tmp_path / 'out.mcap') as bag:
        assert list(bag.topics()) == ['/b', '/x', '/a']   # topic_order first, then as found
        assert bag.metadata(contract.RUN_RECORD) == {'scenario': 'paper_b'}
        assert bag.rosbag2_metadata()['message_count'] == 7


def test_merge_recovers_an_unfinished_source_and_reports_a_missing_one(tmp_path):
    whole = _source(tmp_path / 'whole.mcap', ['/x'] * 3, [1, 2, 3])
    killed = tmp_path / 'killed.mcap'
    writer = BagWriter(killed, overwrite=True)
    writer.add_topic('/k', VECTOR, [QosProfile()])
    for at in (10, 11):
        writer.write('/k', bytes(28), at, at)
    writer.flush()                      # a chunk on disk, as a node's flush timer writes it
    writer.write('/k', bytes(28), 12, 12)   # in the open chunk: lost with the process
    assert not finished(killed) and finished(whole)
    report = merge_bags([whole, killed, tmp_path / 'never.mcap'], tmp_path / 'out.mcap')
    writer.close()
    assert report.counts == {'/x': 3, '/k': 2}
    assert report.missing == [str(tmp_path / 'never.mcap')]
    assert list(report.recovered) == [str(killed)]
    notes = report.notes()
    assert any('never.mcap: missing' in n for n in notes)
    assert any('killed.mcap: unfinished, recovered 2 messages' in n for n in notes)
    assert [at for _, at, _ in _messages(tmp_path / 'out.mcap')] == [1, 2, 3, 10, 11]


def test_merge_refuses_one_topic_with_two_types(tmp_path):
    a = _source(tmp_path / 'a.mcap', ['/x'], [1])
    with BagWriter(tmp_path / 'b.mcap') as bag:
        bag.add_topic('/x', 'geometry_msgs/msg/Point', [QosProfile()])
    with pytest.raises(BagError, match='/x'):
        merge_bags([a, tmp_path / 'b.mcap'], tmp_path / 'out.mcap')


# ------------------------------------------------------------------------------------ runs
ros = pytest.mark.ros


@pytest.fixture(scope='module')
def two_recordings(tmp_path_factory, recorded_lockstep_run):
    """
    Run the same 2-s lock-step run of case (b) recorded by a recorder and in its nodes.

    The recorder's is the session's run (conftest.py, shared_runs.py: test_recording.py
    reads it too); the one recorded in its nodes is this file's.
    """
    pytest.importorskip('rclpy')
    from ismc_controller.launch.runner import run_processes
    scenario = recorded_lockstep_run.scenario
    assert scenario == presets()['paper_b'].replace(plant={'duration': 2.0})
    directory = tmp_path_factory.mktemp('in_nodes')
    outcome = run_processes(scenario, work_dir=directory / 'logs', timeout=300,
                            record=directory / 'run.mcap', record_in_nodes=True)
    assert not outcome.failures, outcome.failures
    return {False: recorded_lockstep_run.outcome, True: outcome}


@ros
def test_a_lockstep_run_recorded_in_its_nodes_is_the_recorders_bag(two_recordings):
    recorder, in_nodes = (open_bag(two_recordings[k].bag) for k in (False, True))
    with recorder, in_nodes:
        ours, theirs = in_nodes.raw_by_topic(), recorder.raw_by_topic()
        # The same channels in the same order; the recorder's has also channels of topics
        # nobody published in this run (applied_cmd is real time's, the wheels' are off).
        published = [topic for topic in recorder.topics() if theirs.get(topic, ([],))[0]]
        assert list(in_nodes.topics()) == published
        for topic in published:
            assert in_nodes.topics()[topic].qos_profiles == \
                recorder.topics()[topic].qos_profiles, topic
        assert set(ours) == set(theirs)
        steps = ours[contract.CLOCK][1]
        assert len(steps) == 401 and steps == sorted(set(steps))
        period = 5_000_000
        for topic in theirs:
            if topic == contract.DIAGNOSTICS:   # what they say is timing: counts only
                assert len(ours[topic][0]) >= 1
                continue
            assert ours[topic][0] == theirs[topic][0], f'{topic}: other messages'
            if topic == '/reference_path':   # latched: the recorder logs when it matched
                continue
            # Each node logs a message at the step it belongs to, exactly; the recorder at
            # the last /clock it took, which can be the step before (a reference that came
            # before its /clock) or after (a command after the plant's next /clock), and
            # further under load (a CI run under 26-32 % CPU steal: a /reference more than
            # one period off).  So of the recorder's only: within the run, and mostly at the
            # step.
            own, recorded = ours[topic][1], theirs[topic][1]
            assert all(steps[0] <= t <= steps[-1] for t in recorded), topic
            offsets = sorted(abs(t - o) for o, t in zip(own, recorded))
            assert offsets[len(offsets) // 2] <= period, topic
            if topic != '/cmd_vel':
                assert own == steps, f'{topic}: not logged at its step'
        assert len(ours['/odom'][0]) == 401
        assert in_nodes.metadata(contract.RUN_RECORD) == recorder.metadata(contract.RUN_RECORD)
    logs = pathlib.Path(two_recordings[True].work_dir)
    assert not any(logs.glob('extra_*.log')), 'a recorder process ran'
    assert 'bag merge' in two_recordings[True].timeline.summary()


@ros
def test_a_bag_recorded_in_the_nodes_decodes_with_two_independent_readers(two_recordings):
    # ismc_run's default bag is now a merge of the nodes' own bags: what rosbag2's users
    # open it with must read every message of it, as of a recorder's bag (test_bags).
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    path = pathlib.Path(two_recordings[True].bag)
    with open_bag(path) as contents:
        counts = {name: info.message_count for name, info in contents.topics().items()}
    with open(path, 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        by_mcap = [(channel.topic, message.log_time, decoded) for _, channel, message, decoded
                   in reader.iter_decoded_messages()]
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        by_rosbags = [(connection.topic, timestamp,
                       reader.deserialize(raw, connection.msgtype))
                      for connection, timestamp, raw in reader.messages()]
    for messages in (by_mcap, by_rosbags):
        found = {}
        for topic, _, _ in messages:
            found[topic] = found.get(topic, 0) + 1
        assert found == counts
    assert sorted((t, n) for t, n, _ in by_mcap) == sorted((t, n) for t, n, _ in by_rosbags)
    odometry = [m for topic, _, m in by_rosbags if topic == '/odom']
    assert len(odometry) == 401 and odometry[0].header.frame_id == 'odom'


@ros
def test_a_run_recorded_in_its_nodes_passes_ismc_check(two_recordings):
    from ismc_controller.bag.check.report import check_bag
    from ismc_controller.bag.check.spec import Spec
    report = check_bag(two_recordings[True].bag, Spec(window=(0.0, 2.0)))  # 2 s: invariants
    assert report.passed, report.to_text()
    assert report.metrics['samples'] == 401


def _kill_when_writing(work_dir: pathlib.Path, module: str, size: int, done: dict):
    """SIGKILL the node process of ``module`` once its own bag holds ``size`` bytes."""
    own = work_dir / 'own_bags' / 'ismc_controller.mcap'
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        if own.exists() and own.stat().st_size > size:
            for entry in pathlib.Path('/proc').iterdir():
                try:
                    command = (entry / 'cmdline').read_bytes().split(b'\0')
                except OSError:
                    continue
                if module.encode() in command and any(str(work_dir).encode() in part
                                                      for part in command):
                    os.kill(int(entry.name), signal.SIGKILL)
                    done['killed'] = int(entry.name)
                    return
        time.sleep(0.05)


@ros
def test_a_killed_node_loses_at_most_its_last_chunk_and_nothing_else_is_lost(tmp_path):
    pytest.importorskip('rclpy')
    from ismc_controller.launch.runner import run_processes
    scenario = presets()['paper_b'].replace(plant={'duration': 4.0, 'odom_rate': 100.0})
    work_dir = tmp_path / 'logs'
    done: dict = {}
    killer = threading.Thread(target=_kill_when_writing, daemon=True, args=(
        work_dir, 'ismc_controller.ros.controller_node', 20_000, done))
    killer.start()
    outcome = run_processes(scenario, lockstep=False, work_dir=work_dir, timeout=120,
                            record=tmp_path / 'run.mcap', record_in_nodes=True)
    killer.join()
    assert done.get('killed'), 'the controller was not found to kill'
    assert any('ismc_controller.mcap: unfinished, recovered' in f for f in outcome.failures), \
        outcome.failures
    with open_bag(tmp_path / 'run.mcap') as bag:
        raw = bag.raw_by_topic()
    # The controller's flushed chunks are there: its commands up to the kill.
    assert len(raw['/cmd_vel'][0]) > 10
    assert len(raw['/ismc/sliding_surface'][0]) > 10
    # The plant was stopped with the run and finished its file: every message it says it
    # published is in the run's bag.
    plant_bag = work_dir / 'own_bags' / 'sim_plant.mcap'
    assert finished(plant_bag)
    wrote = re.search(r'wrote (\d+) published messages', (work_dir / 'sim_plant.log').read_text())
    with open_bag(plant_bag) as bag:
        plant = {topic: len(payloads) for topic, (payloads, _) in bag.raw_by_topic().items()}
    assert sum(plant.values()) == int(wrote.group(1))
    for topic in ('/odom', '/sim_plant/disturbance', '/sim_plant/applied_cmd'):
        assert len(raw[topic][0]) == plant[topic] > 0, topic


@ros
def test_a_real_time_run_recorded_in_its_nodes_keeps_every_message_published(tmp_path):
    pytest.importorskip('rclpy')
    from ismc_controller.launch.outcome import plant_report
    from ismc_controller.launch.runner import run_processes
    scenario = presets()['paper_b'].replace(plant={'duration': 2.0, 'odom_rate': 100.0})
    outcome = run_processes(scenario, lockstep=False, work_dir=tmp_path / 'logs',
                            timeout=120, record=tmp_path / 'run.mcap', record_in_nodes=True)
    assert not [f for f in outcome.failures if f.startswith('own bag')], outcome.failures
    with open_bag(tmp_path / 'run.mcap') as bag:
        raw = bag.raw_by_topic()
        assert bag.metadata(contract.RUN_RECORD)['mode'] == 'real_time'
    steps = plant_report(tmp_path / 'logs')['steps']
    assert len(raw['/odom'][0]) == steps + 1
    assert len(raw['/sim_plant/disturbance'][0]) == steps + 1
    assert len(raw['/sim_plant/applied_cmd'][0]) >= 1
    # Log times on the wall clock, each node's in the order it published.
    times = raw['/odom'][1]
    assert times == sorted(times) and abs(times[-1] / 1e9 - time.time()) < 120
    # The monitor counted every command the plant saw; the bag has the controller's.
    assert len(raw['/cmd_vel'][0]) >= len(outcome.monitor_data['cmd_vel'])


def test_record_in_nodes_is_refused_in_process_and_unrecorded(capsys):
    from ismc_controller.tools import run
    for flags in (['--in-process'], ['--no-record']):
        with pytest.raises(SystemExit) as exit_info:
            run.main(['paper_b', '--record-in-nodes', *flags])
        assert exit_info.value.code == 2
        assert '--record-in-nodes records node processes' in capsys.readouterr().err


@pytest.mark.parametrize('flags, in_nodes', [
    ([], True), (['--real-time'], True), (['--real-time', '--record-with-recorder'], False),
    (['--record-with-recorder'], False), (['--record-in-nodes'], True),
    (['--real-time', '--no-record'], False), (['--real-time', '--in-process'], False),
    (['--in-process'], False)])
def test_a_recorded_run_of_processes_records_in_its_nodes_unless_told(flags, in_nodes):
    import argparse
    from ismc_controller.tools.run import records_in_nodes
    options = {'no_record': False, 'in_process': False, 'record_in_nodes': False,
               'real_time': False, 'record_with_recorder': False}
    options.update({flag[2:].replace('-', '_'): True for flag in flags})
    assert records_in_nodes(argparse.Namespace(**options)) == in_nodes
