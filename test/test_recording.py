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

"""Recorder and player tier: what a run records is complete, replayable and recoverable."""

import os
import pathlib
import signal
import subprocess
import sys
import time

from ismc_controller.bag.reader import open_bag
from ismc_controller.bag.recover import recover
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip('rclpy')

BAGS = pathlib.Path(__file__).resolve().parent.parent / 'bags'


def stamps(path, topic):
    bag = open_bag(path)
    try:
        return [m.message.header.stamp.sec * 10 ** 9 + m.message.header.stamp.nanosec
                for m in bag.messages([topic])]
    finally:
        bag.close()


@pytest.fixture(scope='module')
def recorded_run(recorded_lockstep_run):
    """
    Return a 2 s lock-step run of case (b), three processes plus a recorder (read only).

    The session's run (conftest.py, shared_runs.py), which test_own_bag.py reads too.
    """
    run = recorded_lockstep_run
    return run.scenario, run.bag, run.outcome


def test_recorded_run_starts_as_soon_as_its_nodes_are_up(recorded_run):
    # The plant used to wait its whole start_timeout (30 s) for an odom subscriber that did
    # not exist (the monitor reads no odom when a recorder runs), then start anyway.
    import re
    _, _, outcome = recorded_run
    logs = pathlib.Path(outcome.work_dir)
    plant_log = (logs / 'sim_plant.log').read_text()
    waited = re.search(r'lock-step run starts: its peers were there after ([0-9.]+) s',
                       plant_log)
    assert waited, plant_log
    assert float(waited.group(1)) < 10.0, 'the plant waited for a peer that was late or absent'
    for log in logs.glob('*.log'):
        text = log.read_text()
        for warning in ('still missing', 'starting anyway', 'no command for step 0'):
            assert warning not in text, f'{log.name}: {warning}'


def test_recorded_run_starts_once_its_recorder_is_ready_through_the_plants_gate(recorded_run):
    """The plant's process starts with its peers; its run only once the gate is open."""
    import re
    _, _, outcome = recorded_run
    logs = pathlib.Path(outcome.work_dir)

    def logged(name, text):
        found = re.search(r'\[(\d+\.\d+)\] \[[^]]+\]: ' + text, (logs / name).read_text())
        assert found, f'{name}: no {text!r}'
        return float(found.group(1))
    assert logged('extra_0.log', 'ready: ')
    ready = (logs / 'recorder_ready').stat().st_mtime
    created = logged('sim_plant.log', 'plant at ')
    started = logged('sim_plant.log', 'lock-step run starts')
    gate = (logs / 'start_gate').stat().st_mtime
    assert ready <= gate <= started, (ready, gate, started)
    assert 'start_gate' in (logs / 'parameters.yaml').read_text()
    # the phases in order, and the plant's process spawned before its run could start
    marks = outcome.timeline.marks()
    order = ['peers_started', 'matched', 'plant_started', 'first_sample', 'plant_finished',
             'settled', 'nodes_stopped', 'stopped', 'summarised']
    assert [m for m in marks if m in order] == order
    assert [marks[m] for m in order] == sorted(marks[m] for m in order)
    assert created < started


def test_recorder_loses_nothing_of_a_lockstep_run(recorded_run):
    scenario, bag, _ = recorded_run
    expected = simulate(scenario)
    contents = open_bag(bag)
    try:
        counts = {name: info.message_count for name, info in contents.topics().items()}
        odom = [m.message for m in contents.messages(['/odom'])]
        metadata = contents.metadata('ismc_run')
    finally:
        contents.close()
    n = expected.t.size
    for topic in ('/odom', '/reference', '/ismc/sliding_surface', '/ismc/tracking_error',
                  '/ismc/nominal_cmd', '/ismc/switching_cmd', '/sim_plant/disturbance',
                  '/clock'):
        assert counts[topic] == n, topic
    assert counts['/cmd_vel'] >= n  # plus the zero command at shutdown
    assert counts['/reference_path'] == 1
    positions = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom])
    np.testing.assert_allclose(positions, expected.q[:, :2], rtol=0, atol=1e-9)
    assert metadata['scenario'] == 'paper_b' and metadata['mode'] == 'lockstep'
    assert 'kx: 10.0' in metadata['parameters']


def test_record_play_record_reproduces_the_message_sequence(recorded_run, tmp_path):
    """Play the bag (with its /clock) into a second recorder: same topics, order, values."""
    from ismc_controller.ros.player import play
    _, bag, _ = recorded_run
    second = tmp_path / 'again.mcap'
    topics = ['/odom', '/reference', '/cmd_vel', '/ismc/sliding_surface', '/clock']
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'ismc_controller.ros.recorder_node', '--ros-args',
         '-p', f'output:={second}', '-p', 'use_sim_time:=true',
         '-p', 'topics:=[' + ','.join(topics) + ']'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        published = play(str(bag), rate=2.0, topics=topics, wait_for_subscribers=True,
                         log=lambda *_: None)
    finally:
        os.killpg(recorder.pid, signal.SIGINT)
        output = recorder.communicate(timeout=30)[0].decode()
    assert recorder.returncode == 0, output
    assert 'Traceback' not in output
    first, again = open_bag(bag), open_bag(second)
    try:
        original = [(m.topic, bytes(m.message)) for m in first.messages(topics, decode=False)]
        replayed = [(m.topic, bytes(m.message)) for m in again.messages(topics, decode=False)]
        original_log = np.array([m.log_time_ns for m in first.messages(['/odom'])])
        clocks = [(m.log_time_ns, m.message.clock.sec * 10 ** 9 + m.message.clock.nanosec)
                  for m in first.messages(['/clock'])]
        replayed_log = np.array([m.log_time_ns for m in again.messages(['/odom'])])
    finally:
        first.close()
        again.close()
    assert published == len(original)
    # Values: every message of every topic, in order (compared per topic; the interleaving
    # of topics with equal log times is not defined).
    for topic in topics:
        a = [data for t, data in original if t == topic]
        b = [data for t, data in replayed if t == topic]
        assert len(b) == len(a), topic
        if topic != '/clock':
            assert [stamp_of(x, topic) for x in a] == [stamp_of(x, topic) for x in b]
    # Timing: the second recorder logs on the played /clock, and takes its sim time from the
    # /clock it records itself, in order with everything else it takes; so each odometry's
    # log time is the value of the last /clock played before it (the player keeps the
    # original log times).  Not the original log times themselves: those are the first
    # recorder's receipt on its sim clock.  Before the recorder followed its own /clock,
    # rclpy's time source (depth 1: the newest clock only) ran ahead of what the recorder
    # still had queued: over 10 runs up to 20 of the 401 odometries more than 20 ms off, in
    # stretches of 235-395 ms and once 980 ms.  Since: 0 ns off, every odometry of 5 runs.
    # At most one tick is allowed: a clock and the odometry after it come from different
    # writers, whose order on arrival DDS does not promise.
    clock_log, clock_value = (np.array(column) for column in zip(*clocks))
    before = np.searchsorted(clock_log, original_log, side='right') - 1
    assert (before >= 0).all()
    difference = np.abs(replayed_log - clock_value[before])
    assert np.median(difference) == 0, np.sort(difference)[-20:]
    assert difference.max() <= 5_000_000, np.sort(difference)[-20:]   # one tick at 200 Hz


def stamp_of(cdr: bytes, topic: str):
    """Decode the header stamp or values of a message (independent of byte padding)."""
    from rclpy.serialization import deserialize_message

    from ismc_controller.ros.recorder_node import KNOWN_TOPICS, message_class
    msg = deserialize_message(cdr, message_class(KNOWN_TOPICS[topic.lstrip('/')
                                                              if topic != '/clock'
                                                              else topic][0]))
    if hasattr(msg, 'header'):
        return (msg.header.stamp.sec, msg.header.stamp.nanosec, str(msg)[:400])
    return str(msg)


def test_killed_recorder_file_is_recoverable(tmp_path):
    """SIGKILL mid-run: every chunk written before the kill comes back."""
    from ismc_controller.launch.runner import run_processes
    bag = tmp_path / 'killed.mcap'
    scenario = presets()['paper_b'].replace(plant={'duration': 600.0})
    # Started by run_processes as an extra process, so the plant waits for its subscription
    # before step 0 (started apart, it could join after the start and miss it).
    command = [sys.executable, '-m', 'ismc_controller.ros.recorder_node', '--ros-args',
               '-p', f'output:={bag}', '-p', 'use_sim_time:=true', '-p', 'flush_period:=0.2']
    import threading
    done = threading.Event()
    killed = []

    def kill_when_enough():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not done.is_set():
            if bag.exists() and bag.stat().st_size > 400_000:
                for pid in recorder_pids(str(bag)):
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                # The run has nothing more to show: end it (the plant's Ctrl-C) instead of
                # waiting for its timeout.
                plants = processes_with('plant_node', str(tmp_path / 'logs'))
                if killed and plants:
                    time.sleep(0.5)
                    for pid in plants:
                        os.kill(pid, signal.SIGINT)
                return
            time.sleep(0.05)
    killer = threading.Thread(target=kill_when_enough, daemon=True)
    killer.start()
    try:
        # The run goes on without its recorder; its timeout ends it.
        run_processes(scenario, work_dir=tmp_path / 'logs', timeout=20,
                      extra_processes=[command])
    finally:
        done.set()
        killer.join()
    assert killed, 'the recorder was never killed'
    size = bag.stat().st_size
    report = recover(bag, tmp_path / 'repaired.mcap')
    assert report.chunks_recovered >= 1
    assert report.messages_recovered > 1000
    # Everything up to the last complete chunk: at most the open chunk (≤ 0.2 s) is lost.
    assert report.bytes_read >= size - 768 * 1024
    odom = stamps(tmp_path / 'repaired.mcap', '/odom')
    assert odom == sorted(odom) and odom[0] == 0
    np.testing.assert_array_equal(np.diff(odom), 5_000_000)  # no gap inside what was kept
    with pytest.raises(Exception) as excinfo:
        open_bag(bag).topics()
    assert 'Traceback' not in str(excinfo.value)


def recorder_pids(output: str) -> list:
    """Return the PIDs of live recorder processes writing ``output``."""
    return processes_with('recorder_node', output)


def processes_with(*words: str) -> list:
    """Return the PIDs of live processes whose command line holds every one of ``words``."""
    pids = []
    for entry in pathlib.Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / 'cmdline').read_bytes().decode(errors='replace')
            except OSError:
                continue
            if all(word in cmdline for word in words):
                pids.append(int(entry.name))
    return pids


def test_ctrl_c_finishes_the_file(tmp_path):
    """SIGINT to the recorder mid-run: a complete, readable file with every message so far."""
    bag = tmp_path / 'interrupted.mcap'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'ismc_controller.ros.recorder_node', '--ros-args',
         '-p', f'output:={bag}', '-p', 'topics:=[chatter]'],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    from std_msgs.msg import String
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('talker', context=context)
    try:
        publisher = node.create_publisher(String, 'chatter', 1000)
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert publisher.get_subscription_count() >= 1
        for i in range(500):
            publisher.publish(String(data=f'message {i}'))
        assert publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
    finally:
        os.killpg(recorder.pid, signal.SIGINT)
        output = recorder.communicate(timeout=30)[0].decode()
        node.destroy_node()
        context.try_shutdown()
    assert recorder.returncode == 0, output
    assert 'Traceback' not in output
    # its last line is there: node_main.exit_process flushes before it skips the teardown
    assert f'wrote 500 messages to {bag}' in output, output
    contents = open_bag(bag)
    try:
        data = [m.message.data for m in contents.messages(['/chatter'])]
        assert contents.rosbag2_metadata()['message_count'] == 500
    finally:
        contents.close()
    assert data == [f'message {i}' for i in range(500)]


def test_recorder_creates_its_ready_file_only_once_every_ready_topic_has_a_writer(tmp_path):
    """``ready_file``: ismc_run starts the plant only then, so the bag has the run's step 0."""
    import ros_harness
    from geometry_msgs.msg import Twist
    from ismc_controller.ros.qos import COMMAND_QOS, STATE_QOS
    from ismc_controller.ros.recorder_node import Recorder
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    ready = tmp_path / 'ready'
    ready.write_text('from an earlier run')   # a stale one is removed at start
    with ros_harness.ros_session() as session:
        recorder = session.add(Recorder, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'ready.mcap')),
            Parameter('ready_file', value=str(ready)),
            Parameter('ready_topics', value='odom, cmd_vel')])
        try:
            assert not ready.exists()
            talker = session.add(Node, node_name='half_a_run')
            talker.create_publisher(Odometry, 'odom', STATE_QOS)
            session.spin_for(0.5)
            assert not ready.exists(), 'ready with a writer on odom only'
            talker.create_publisher(Twist, 'cmd_vel', COMMAND_QOS)
            assert session.spin_until(ready.exists, ros_harness.MATCH_TIMEOUT), \
                'never ready with writers on both'
        finally:
            recorder.on_shutdown()


def test_recorder_refuses_ready_topics_it_does_not_record(tmp_path):
    import ros_harness
    from ismc_controller.ros.recorder_node import Recorder
    from rclpy.parameter import Parameter
    with ros_harness.ros_session() as session:
        with pytest.raises(ValueError, match='ready_topics.*chatter'):
            session.add(Recorder, parameter_overrides=[
                Parameter('output', value=str(tmp_path / 'refused.mcap')),
                Parameter('topics', value=['odom']),
                Parameter('ready_file', value=str(tmp_path / 'ready')),
                Parameter('ready_topics', value='odom,chatter')])


def test_recorder_creates_its_readers_in_reverse_and_lists_its_channels_in_order(tmp_path):
    """
    The readers in reverse, so that a writer waiting for its readers has matched the others.

    The plant waits on odom, the controller on cmd_vel; a participant announces its readers
    in creation order, and odom and cmd_vel are listed before those nodes' other topics.
    """
    import ros_harness
    from ismc_controller.bag.reader import open_bag as open_recorded
    from ismc_controller.ros.recorder_node import DEFAULT_TOPICS, Recorder
    from rclpy.parameter import Parameter
    bag = tmp_path / 'order.mcap'
    with ros_harness.ros_session() as session:
        recorder = session.add(Recorder, parameter_overrides=[
            Parameter('output', value=str(bag))])
        readers = [s.topic_name for s in recorder.subscriptions]
        recorder.on_shutdown()
    resolved = [t if t.startswith('/') else f'/{t}' for t in DEFAULT_TOPICS]
    assert readers == resolved[::-1]
    for before, after in (('/odom', '/sim_plant/disturbance'), ('/odom', '/clock'),
                          ('/cmd_vel', '/ismc/tracking_error'),
                          ('/cmd_vel', '/ismc/switching_cmd')):
        assert readers.index(before) > readers.index(after), (before, after)
    contents = open_recorded(bag)
    try:
        assert list(contents.topics()) == resolved
    finally:
        contents.close()


class _Executor:
    """Spins nothing: each spin_once waits its timeout (``delivering``: one message each)."""

    def __init__(self, delivering=0):
        self.calls, self.delivering = 0, delivering

    def spin_once(self, timeout_sec):
        self.calls += 1
        if self.delivering:
            self.delivering -= 1
            return
        time.sleep(timeout_sec)


def test_drain_ends_once_no_writer_is_left_and_a_spin_brought_nothing():
    from ismc_controller.ros.node_main import drain_until_quiet
    idle = _Executor()
    drain_until_quiet(idle, lambda: 0, writers_left=lambda: 0, quiet=10.0, poll=0.01)
    assert idle.calls == 1
    # with writers left it waits for quiet, as before (a live robot's topics on Ctrl-C)
    waiting = _Executor()
    drain_until_quiet(waiting, lambda: 0, writers_left=lambda: 1, quiet=0.2, poll=0.01)
    assert waiting.calls >= 2
    # a spin that dispatched something (returned before its timeout) does not end it
    busy = _Executor(delivering=3)
    drain_until_quiet(busy, lambda: 0, writers_left=lambda: 0, quiet=10.0, poll=0.05)
    assert busy.calls == 4
