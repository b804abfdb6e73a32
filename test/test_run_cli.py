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

"""Process tier: ``ismc_run`` and ``ismc_play`` as a user starts them."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip('rclpy')

BAGS = pathlib.Path(__file__).resolve().parent.parent / 'bags'


def processes_mentioning(text):
    """Return the PIDs of live processes whose command line contains ``text``."""
    found = []
    for entry in pathlib.Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
        except OSError:
            continue
        if text in cmdline and int(entry.name) != os.getpid():
            found.append(int(entry.name))
    return found


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM])
def test_ismc_run_stops_every_process_when_interrupted(tmp_path, stop):
    out = tmp_path / 'run'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    run = subprocess.Popen([sys.executable, '-m', 'ismc_controller.tools.run', 'paper_b',
                            '--duration', '600', '--out', str(out)],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        # Wait until the plant steps (its log exists and says so), then interrupt.
        deadline = time.monotonic() + 60
        plant_log = out / 'logs' / 'sim_plant.log'
        while time.monotonic() < deadline and not (
                plant_log.exists() and 'lock-step run starts' in plant_log.read_text()):
            time.sleep(0.1)
        assert plant_log.exists() and 'lock-step run starts' in plant_log.read_text(), \
            'the run never started'
        assert processes_mentioning(str(out)), 'the node processes should be running'
        run.send_signal(stop)
        output = run.communicate(timeout=60)[0].decode()
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode != 0
    assert 'Traceback' not in output
    deadline = time.monotonic() + 10
    while processes_mentioning(str(out)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert processes_mentioning(str(out)) == []
    for log in (out / 'logs').glob('*.log'):
        assert 'Traceback' not in log.read_text(), log.name
        assert 'Exception in' not in log.read_text(), log.name
    # Recorded in its nodes (the default): no recorder ran, and the interrupted run's bag is
    # the nodes' own bags merged, finished and readable, with the steps taken before the stop.
    from ismc_controller.bag.reader import open_bag
    assert not (out / 'logs' / 'extra_0.log').exists(), 'a recorder ran'
    assert sorted(p.name for p in (out / 'logs' / 'own_bags').glob('*.mcap')) == [
        'ismc_controller.mcap', 'reference_publisher.mcap', 'sim_plant.mcap']
    # The timeline says where the interrupt came: once the plant ran, before the nodes' stop
    # (the stepping is not counted as "node stop").
    marks = list(json.loads((out / 'metrics.json').read_text())['timeline'])
    assert marks.index('plant_started') < marks.index('interrupted') \
        < marks.index('nodes_stopped'), marks
    with open_bag(out / 'paper_b.mcap') as contents:
        counts = {name: info.message_count for name, info in contents.topics().items()}
    assert counts['/odom'] >= 1 and counts['/clock'] >= counts['/odom'], counts


def test_ismc_run_writes_metrics_and_exits_zero(tmp_path):
    out = tmp_path / 'short'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-m', 'ismc_controller.tools.run', 'paper_b',
                           '--duration', '1', '--in-process', '--out', str(out)],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads((out / 'metrics.json').read_text())
    assert report['scenario'] == 'paper_b' and report['failures'] == []
    assert report['metrics']['samples'] == 201 and report['metrics']['missed_steps'] == 0
    assert 'speed_vs_real_time' in report['wall']
    steal = report['wall']['steal_percent']   # over the stepping (None off Linux)
    assert steal is None or 0.0 <= steal <= 100.0, steal
    assert 'faster than real time' in done.stdout
    # where the wall time went, in the order a run passes its phases
    from ismc_controller.launch.outcome import Timeline
    marks = report['timeline']
    assert list(marks) == [m for m in Timeline.PHASES if m in marks]
    for name in ('peers_started', 'matched', 'plant_started', 'first_sample', 'plant_finished',
                 'stopped', 'summarised', 'checked'):
        assert name in marks, name
    assert list(marks.values()) == sorted(marks.values()) and marks['peers_started'] > 0
    assert f'wall time {marks["checked"]:.2f} s: start-up ' in done.stdout


def test_ismc_run_refuses_an_unknown_scenario(tmp_path):
    done = subprocess.run([sys.executable, '-m', 'ismc_controller.tools.run', 'paper_z',
                           '--out', str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2
    assert 'paper_z' in done.stderr and 'Traceback' not in done.stderr


def test_play_filters_remaps_and_offsets(tmp_path):
    """--topics, --remap and --start-offset: only /odom from 9 s on, on another topic."""
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    from ismc_controller.ros.player import play
    from ismc_controller.ros.qos import recording_qos
    from rclpy.qos import DurabilityPolicy

    context = rclpy.Context()
    rclpy.init(context=context)
    received = []
    node = rclpy.create_node('listener', context=context)
    try:
        node.create_subscription(Odometry, '/replayed_odom', received.append,
                                 recording_qos(DurabilityPolicy.VOLATILE))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        import threading
        spinning = threading.Event()
        spinning.set()

        def spin():
            while spinning.is_set():
                executor.spin_once(timeout_sec=0.05)
        thread = threading.Thread(target=spin, daemon=True)
        thread.start()
        published = play(str(BAGS / 'paper_b.mcap'), rate=5.0, topics=['/odom'],
                         remaps={'/odom': '/replayed_odom'}, start_offset=9.0,
                         wait_for_subscribers=True, log=lambda *_: None)
        deadline = time.monotonic() + 10
        while len(received) < published and time.monotonic() < deadline:
            time.sleep(0.05)
        spinning.clear()
        thread.join()
    finally:
        node.destroy_node()
        context.try_shutdown()
    assert published == 201  # log times 9.000 … 10.000 s
    stamps = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in received]
    assert stamps[0] == 9_000_000_000 and stamps[-1] == 10_000_000_000
    assert len(stamps) == 201


def test_play_loops_until_interrupted(tmp_path):
    """--loop starts again at the end of the bag; Ctrl-C ends it cleanly."""
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    from ismc_controller.ros.qos import recording_qos
    from rclpy.qos import DurabilityPolicy

    context = rclpy.Context()
    rclpy.init(context=context)
    received = []
    node = rclpy.create_node('loop_listener', context=context)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    player = None
    try:
        subscription = node.create_subscription(Odometry, '/odom', received.append,
                                                recording_qos(DurabilityPolicy.VOLATILE))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        player = subprocess.Popen(
            [sys.executable, '-m', 'ismc_controller.ros.player', str(BAGS / 'paper_b.mcap'),
             '--topics', '/odom', '--start-offset', '9.8', '--rate', '5', '--loop'],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while len(received) < 3 * 41 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert subscription.get_publisher_count() >= 1
        player.send_signal(signal.SIGINT)
        output = player.communicate(timeout=30)[0].decode()
    finally:
        if player is not None and player.poll() is None:
            player.kill()
        node.destroy_node()
        context.try_shutdown()
    assert len(received) >= 3 * 41  # 41 messages per pass (9.8 … 10.0 s), three passes
    stamps = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in received]
    assert stamps.count(9_800_000_000) >= 2  # the bag started again
    assert player.returncode == 0, output
    assert 'Traceback' not in output and 'looping' in output


def test_ismc_run_prints_the_verdict_and_exits_non_zero_when_the_run_fails_its_spec(tmp_path):
    # Case (b)'s scenario, but with M1 below a matched bias: the guard trips, the check fails.
    from ismc_controller.system.scenarios import dump_scenario, presets
    failing = presets()['paper_b'].replace(controller={'m1': 0.5},
                                           disturbance={'p1_bias': 1.0})
    dump_scenario(failing, tmp_path / 'paper_b.yaml')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-m', 'ismc_controller.tools.run',
                           str(tmp_path / 'paper_b.yaml'), '--in-process',
                           '--out', str(tmp_path / 'out')],
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stdout + done.stderr
    assert 'verdict: FAIL' in done.stdout
    assert 'guard tripped' in done.stdout, done.stdout


def test_a_real_time_summary_prints_the_plants_own_figures_beside_the_monitors(tmp_path):
    # The plant's figures (its process, its scheduling) come from its report file; the
    # monitor's are labelled as the monitor's.  No plant line in lock-step, nor without a file.
    from ismc_controller.launch.outcome import plant_report, RunOutcome
    from ismc_controller.system.scenarios import presets
    from ismc_controller.tools.run import format_metrics
    from sim_plant.report import REPORT_FILE, write_report
    figures = {'steps': 9990, 'wall_seconds': 10.0, 'periods_within_10_percent': 0.987,
               'latency_p50': 57e-5, 'latency_p99': 9e-4, 'latency_max': 1.29e-3,
               'latency_count': 9988}
    write_report(tmp_path / REPORT_FILE, figures)
    assert plant_report(tmp_path) == figures
    wall = {'rate_reached': 999.0, 'periods_within_10_percent': 0.95, 'latency_p50': 0.0011,
            'latency_p99': 0.004, 'latency_max': 0.02}
    outcome = RunOutcome(presets()['paper_b'], {}, wall, {}, [], work_dir=str(tmp_path))
    text = format_metrics(outcome)
    assert 'latency at the run monitor p50 1.10 ms, p99 4.00 ms' in text
    assert ('at the plant: 98.7 % of the odometry periods within 10 %; odometry → command '
            'p50 0.57 ms, p99 0.90 ms, max 1.29 ms') in text
    assert plant_report(tmp_path / 'nowhere') == {}
    # a lock-step report: steps and wall time only
    write_report(tmp_path / REPORT_FILE, {'steps': 2000, 'wall_seconds': 1.9})
    assert plant_report(tmp_path) == {'steps': 2000, 'wall_seconds': 1.9}
    lockstep = RunOutcome(presets()['paper_b'], {}, {'speed_vs_real_time': 5.0,
                                                     'steps_per_second': 1000.0}, {}, [])
    assert 'at the plant' not in format_metrics(lockstep)


def test_timeline_phases_add_up_to_its_marks():
    from ismc_controller.launch.outcome import Timeline
    timeline = Timeline(origin=100.0)
    timeline._marks.update({'peers_started': 100.5, 'matched': 101.75, 'plant_finished': 104.0})
    timeline.mark('matched')   # the first mark of a name holds
    assert timeline.marks() == {'peers_started': 0.5, 'matched': 1.75, 'plant_finished': 4.0}
    assert timeline.phases() == {'peers_started': 0.5, 'matched': 1.25,
                                 'plant_finished': 2.25}
    assert timeline.summary() == 'wall time 4.00 s: start-up 0.50, peers 1.25, stepping 2.25'
    since_start = Timeline.since_process_start()
    assert since_start.origin <= time.monotonic()
    assert time.monotonic() - since_start.origin < 3600.0   # this process, not the machine


def test_stop_grace_outlasts_a_nodes_bounded_shutdown_and_kills_what_outlives_it():
    from ismc_controller.launch.processes import STOP_GRACE, stop_processes
    from ismc_controller.system import contract
    # A recorder may drain, then wait for its acknowledgements, then write and tear down.
    assert STOP_GRACE > contract.SHUTDOWN_DRAIN_LIMIT + contract.SHUTDOWN_ACK_TIMEOUT
    # A process that takes 0.6 s to stop after SIGINT: kept within the grace, killed past it.
    slow = ('import signal, sys, time\n'
            'signal.signal(signal.SIGINT, lambda *a: (time.sleep(0.6), sys.exit(0)))\n'
            'print("up", flush=True)\n'
            'time.sleep(30)\n')
    codes = {}
    for grace in (3.0, 0.2):
        process = subprocess.Popen([sys.executable, '-c', slow], stdout=subprocess.PIPE,
                                   text=True, start_new_session=True)
        assert process.stdout.readline().strip() == 'up'
        codes[grace] = stop_processes({'slow': process}, grace=grace)['slow']
        process.stdout.close()
    assert codes == {3.0: 0, 0.2: -9}, codes


def test_timeline_gives_the_cpu_steal_between_two_marks(monkeypatch):
    from ismc_controller.launch import runner as launch
    from ismc_controller.launch.outcome import Timeline
    readings = iter([(10, 1000), (30, 1100), (90, 1300)])   # (steal, total) jiffies
    monkeypatch.setattr(launch.scheduling, 'cpu_counters', lambda: next(readings))
    timeline = Timeline()
    for name in ('plant_started', 'first_sample', 'plant_finished'):
        timeline.mark(name)
    timeline.mark('first_sample')   # the first mark holds, its counters too
    assert timeline.steal_percent('first_sample', 'plant_finished') == pytest.approx(30.0)
    assert timeline.steal_percent('plant_started', 'plant_finished') == pytest.approx(80 / 3)
    assert timeline.steal_percent('first_sample', 'settled') is None   # not marked


def test_a_run_whose_monitor_never_matched_says_so_and_starts_the_plant(monkeypatch, capsys):
    """After MATCH_TIMEOUT the plant starts (it waits for its peers itself), with a line."""
    from ismc_controller.launch import runner as launch
    from ismc_controller.system import contract
    from ismc_controller.system.scenarios import presets

    class Monitor:
        data = {topic: [] for topic in contract.METRIC_TOPICS}

        def matched(self):
            return False

    class Executor:
        def spin_once(self, timeout_sec):
            time.sleep(timeout_sec)

        def spin_until_future_complete(self, future, timeout_sec):
            time.sleep(timeout_sec)

        def get_nodes(self):  # the run loop's SpinBound puts its timer on one
            return [Node()]

    class Node:
        def create_timer(self, period, callback, clock=None):
            return None

        def destroy_timer(self, timer):
            pass

    class Launcher(launch.Launcher):
        started = stopped = False

        def start_peers(self):
            pass

        def peers_ready(self):
            return False

        def start_plant(self):
            self.started = True

        def plant_running(self):
            return False

        def stop(self, interrupted):
            self.stopped = True
            return []
    monkeypatch.setattr(launch, 'MATCH_TIMEOUT', 0.2)
    launcher = Launcher()
    _, failures = launch.run_sequence(presets()['paper_b'], Monitor(), Executor(), launcher,
                                      lockstep=False, timeout=5.0)
    assert launcher.started and launcher.stopped and failures == []
    said = capsys.readouterr().err
    assert "after 0.2 s the run's monitor had not matched its peers and a recorder was not " \
        'ready: starting the plant' in said, said
