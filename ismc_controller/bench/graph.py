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
The benchmark's baselines over DDS: a bare ping-pong and a bare replica of the run's graph.

Both are what :mod:`ismc_controller.bench.suite` divides the package's figures by, measured in
the same run on the same machine.

* **Ping-pong** (the transport's floor): node ``ping`` publishes ``odom`` (nav_msgs/Odometry),
  node ``pong`` answers each with one ``cmd_vel`` (geometry_msgs/Twist); ``ping`` sends the next
  one on the answer.  Two messages and two callbacks per round trip.  One process (one
  executor) or two (``pong`` in its own process).
* **Replica** (the limit of the graph as designed): the run's nodes with the same names,
  process layout, topics, types, QoS (:mod:`ismc_controller.system.contract`),
  ``use_sim_time`` (so a time source subscribes ``/clock`` as in the run, read from its
  bytes as the nodes read it: :mod:`ismc_controller.ros.time_source`) and
  messages per step, with callbacks that only forward: the plant publishes ``/clock``,
  ``odom``, ``sim_plant/disturbance`` and waits for ``cmd_vel``; the reference publisher
  answers ``/clock`` with ``reference``; the controller answers the pair (``odom``,
  ``reference``) of a stamp with the four internals and ``cmd_vel``; a monitor or recorder
  replica subscribes what the run's monitor or recorder subscribes and keeps nothing.  No
  law, no plant model, no metrics.  Messages are serialized once and only re-stamped.

As the package's nodes do (:mod:`ismc_controller.ros.wire`), every node here publishes CDR bytes
and subscribes raw, and is spun in chunks (:func:`ismc_controller.ros.node_main.spin_for`), not
one ``spin_once`` per callback: a replica that paid rclpy's message conversions and the
per-callback spin would no longer be the limit of the graph as the package runs it.  Every node
here uses the EventsExecutor (the package's default), and a process of it runs the interpreter
as a node process does (start-up objects frozen, the collector's passes between spins:
:func:`ismc_controller.ros.node_main.collect_at_safe_points`).  A process of the replica
is ``python -m ismc_controller.bench.graph ROLE``; the driving side (``ping``, the
replica's plant) prints one JSON line ``{"steps": N, "seconds": S}`` when it is done.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from typing import Iterable, List, Optional, Sequence

from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from ismc_controller.ros.node_main import collect_at_safe_points, collect_due, spin_for
from ismc_controller.ros.qos import recording_qos, topic_qos
from ismc_controller.ros.time_source import read_clock_raw
from ismc_controller.system import contract
from nav_msgs.msg import Odometry
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

PING_TOPIC = 'bench/ping'
PONG_TOPIC = 'bench/pong'
#: How long a driver waits for its peers to match [s] (discovery takes seconds here).
MATCH_TIMEOUT = 30.0
#: A step not answered within this [s] ends the run as failed (a lost message).
STEP_TIMEOUT = 5.0

_INTERNALS = ((contract.SLIDING_SURFACE, Vector3Stamped),
              (contract.TRACKING_ERROR, Vector3Stamped),
              (contract.NOMINAL_CMD, TwistStamped),
              (contract.SWITCHING_CMD, TwistStamped))
_CLASSES = {'nav_msgs/msg/Odometry': Odometry, 'geometry_msgs/msg/Twist': Twist,
            'geometry_msgs/msg/TwistStamped': TwistStamped,
            'geometry_msgs/msg/Vector3Stamped': Vector3Stamped,
            'rosgraph_msgs/msg/Clock': Clock}
#: The run's topics of the types above, by name (from the contract).
_TYPES = {name: _CLASSES[topic.message_type] for name, topic in contract.TOPICS.items()
          if topic.message_type in _CLASSES}
#: What the run's monitor subscribes: everything (unrecorded) or the metrics' topics.
MONITOR_ALL = ('odom', 'reference', 'cmd_vel', 'ismc/sliding_surface', 'ismc/tracking_error',
               'ismc/nominal_cmd', 'ismc/switching_cmd', 'sim_plant/disturbance')
MONITOR_METRICS = tuple(contract.METRIC_TOPICS)
#: What the recorder subscribes (the run's topics but the path; /diagnostics is silent here).
RECORDER_TOPICS = tuple(t for t in contract.RUN_TOPICS if t in _TYPES)


def _sim_time(value: bool) -> list:
    return [Parameter('use_sim_time', value=value)]


def _set_stamp(stamp, nanoseconds: int) -> None:
    stamp.sec, stamp.nanosec = divmod(nanoseconds, 1_000_000_000)


_STAMP = struct.Struct('<iI')  # a header's (or a Clock's) stamp: the first field after the
#                                4-byte encapsulation header


class _Stamped:
    """A serialized message whose stamp is rewritten in place before each publish."""

    def __init__(self, message) -> None:
        self._buffer = bytearray(serialize_message(message))

    def at(self, nanoseconds: int) -> bytes:
        _STAMP.pack_into(self._buffer, 4, *divmod(nanoseconds, 1_000_000_000))
        return bytes(self._buffer)

    def like(self, data: bytes) -> bytes:
        """Return the message with the stamp of another stamped message's bytes."""
        self._buffer[4:12] = data[4:12]
        return bytes(self._buffer)


# ----------------------------------------------------------------------------- ping-pong
class Ping(Node):
    """Publishes Odometry, sends the next one when the Twist answer arrives."""

    def __init__(self, steps: int, **kwargs) -> None:
        """Create the two endpoints; :meth:`start` sends the first message."""
        super().__init__('bench_ping', **kwargs)
        qos = topic_qos(contract.ODOM)
        self._pub = self.create_publisher(Odometry, PING_TOPIC, qos)
        self._sub = self.create_subscription(Twist, PONG_TOPIC, self._on_pong, qos, raw=True)
        self._message = _Stamped(Odometry())
        self.steps, self.done, self.count = steps, False, 0
        self.started = self.finished = None

    def matched(self) -> bool:
        """Tell whether the pong side is matched both ways."""
        return self._pub.get_subscription_count() >= 1 and self._sub.get_publisher_count() >= 1

    def start(self) -> None:
        """Send the first message."""
        self.started = time.perf_counter()
        self._send()

    def _send(self) -> None:
        self._pub.publish(self._message.at(self.count))

    def _on_pong(self, _msg) -> None:
        self.count += 1
        if self.count >= self.steps:
            self.finished = time.perf_counter()
            self.done = True
            return
        self._send()


class Pong(Node):
    """Answers each Odometry with one Twist."""

    def __init__(self, **kwargs) -> None:
        """Create the two endpoints."""
        super().__init__('bench_pong', **kwargs)
        qos = topic_qos(contract.ODOM)
        self._pub = self.create_publisher(Twist, PONG_TOPIC, qos)
        self._message = serialize_message(Twist())
        self.create_subscription(Odometry, PING_TOPIC, lambda _m: self._pub.publish(
            self._message), qos, raw=True)


# ------------------------------------------------------------------------------- replica
class ReplicaPlant(Node):
    """The plant's traffic: /clock, odom, disturbance per step; the next step on cmd_vel."""

    def __init__(self, steps: int, odom_subscribers: int, period_ns: int = 1_000_000,
                 **kwargs) -> None:
        """Publish as the plant does; :meth:`ready` says when the run may start."""
        super().__init__('sim_plant', parameter_overrides=_sim_time(True), **kwargs)
        read_clock_raw(self)  # as the package's nodes read /clock
        self._clock_pub = self.create_publisher(Clock, contract.CLOCK, topic_qos(contract.CLOCK))
        self._odom_pub = self.create_publisher(Odometry, contract.ODOM, topic_qos(contract.ODOM))
        self._disturbance_pub = self.create_publisher(
            Vector3Stamped, contract.DISTURBANCE, topic_qos(contract.DISTURBANCE))
        self._cmd_sub = self.create_subscription(Twist, contract.CMD_VEL, self._on_cmd,
                                                 topic_qos(contract.CMD_VEL), raw=True)
        odom, disturbance = Odometry(), Vector3Stamped()
        odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
        disturbance.header.frame_id = 'base_link'
        odom.pose.pose.orientation.w = 1.0
        self._clock, self._odom = _Stamped(Clock()), _Stamped(odom)
        self._disturbance = _Stamped(disturbance)
        self.steps, self.odom_subscribers, self.period_ns = steps, odom_subscribers, period_ns
        self.step, self.done = 0, False
        self.started = self.finished = None
        self.last_progress = time.monotonic()

    def ready(self) -> bool:
        """Tell whether the run's peers are there (as the plant's start condition)."""
        return (self._odom_pub.get_subscription_count() >= self.odom_subscribers
                and self._cmd_sub.get_publisher_count() >= 1
                and self._clock_pub.get_subscription_count() >= 1)

    def start(self) -> None:
        """Publish step 0."""
        self.started = time.perf_counter()
        self._publish()

    def _publish(self) -> None:
        stamp = self.step * self.period_ns
        self._clock_pub.publish(self._clock.at(stamp))
        self._odom_pub.publish(self._odom.at(stamp))
        self._disturbance_pub.publish(self._disturbance.at(stamp))
        self.last_progress = time.monotonic()

    def _on_cmd(self, _msg) -> None:
        if self.started is None or self.done:
            return
        self.step += 1
        if self.step >= self.steps:
            self.finished = time.perf_counter()
            self.done = True
            return
        self._publish()


class ReplicaReference(Node):
    """The reference publisher's traffic: one reference per /clock tick."""

    def __init__(self, **kwargs) -> None:
        """Subscribe /clock as the reference publisher does (the plant offers it latched)."""
        super().__init__('reference_publisher', parameter_overrides=_sim_time(True), **kwargs)
        read_clock_raw(self)  # as the package's nodes read /clock
        self._pub = self.create_publisher(Odometry, contract.REFERENCE,
                                          topic_qos(contract.REFERENCE))
        message = Odometry()
        message.header.frame_id, message.child_frame_id = 'odom', 'reference'
        message.pose.pose.orientation.w = 1.0
        self._message = _Stamped(message)
        self.create_subscription(Clock, contract.CLOCK, self._on_clock,
                                 topic_qos(contract.CLOCK), raw=True)

    def _on_clock(self, data: bytes) -> None:
        self._pub.publish(self._message.like(data))


class ReplicaController(Node):
    """The controller's traffic: on odom and reference of one stamp, internals and cmd_vel."""

    def __init__(self, **kwargs) -> None:
        """Create the controller's endpoints with the contract's QoS."""
        super().__init__('ismc_controller', parameter_overrides=_sim_time(True), **kwargs)
        read_clock_raw(self)  # as the package's nodes read /clock
        self._cmd_pub = self.create_publisher(Twist, contract.CMD_VEL,
                                              topic_qos(contract.CMD_VEL))
        self._internals = [(self.create_publisher(kind, name, topic_qos(name)),
                            _Stamped(kind())) for name, kind in _INTERNALS]
        self._command = serialize_message(Twist())
        self._odom_stamps: set = set()
        self._reference_stamps: set = set()
        self.create_subscription(Odometry, contract.ODOM, self._on_odom,
                                 topic_qos(contract.ODOM), raw=True)
        self.create_subscription(Odometry, contract.REFERENCE, self._on_reference,
                                 topic_qos(contract.REFERENCE), raw=True)

    def _on_odom(self, data: bytes) -> None:
        self._pair(data, self._odom_stamps, self._reference_stamps)

    def _on_reference(self, data: bytes) -> None:
        self._pair(data, self._reference_stamps, self._odom_stamps)

    def _pair(self, data: bytes, mine: set, other: set) -> None:
        key = data[4:12]
        if key not in other:
            mine.add(key)
            return
        other.discard(key)
        for publisher, message in self._internals:
            publisher.publish(message.like(data))
        self._cmd_pub.publish(self._command)


class ReplicaListener(Node):
    """A monitor's or recorder's subscriptions; the callbacks keep nothing."""

    def __init__(self, name: str, topics: Sequence[str], raw: bool = True,
                 sim_time: bool = False, **kwargs) -> None:
        """
        Subscribe the topics with the recording QoS (transient-local where latched).

        :param name: the node name.
        :param topics: the run's topics to subscribe.
        :param raw: take the CDR bytes (as the recorder and the monitor do) instead of
            messages.
        :param sim_time: ``use_sim_time`` (the recorder of a lock-step run has it).
        """
        super().__init__(name, parameter_overrides=_sim_time(sim_time), **kwargs)
        read_clock_raw(self)  # as the package's nodes read /clock (on sim time)
        self.received = 0

        def callback(_msg) -> None:
            self.received += 1
        for topic in topics:
            latched = contract.TOPICS[topic].qos.durability == 'transient_local'
            qos = recording_qos(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                else DurabilityPolicy.VOLATILE)
            self.create_subscription(_TYPES[topic], topic, callback, qos, raw=raw)


# -------------------------------------------------------------------------------- running
def _context():
    from rclpy.signals import SignalHandlerOptions
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    return context


def make_executor(context, nodes: Iterable[Node]):
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def drive(executor, driver, ready, timeout: float = MATCH_TIMEOUT,
          should_stop=lambda: False) -> dict:
    """
    Wait (bounded) for the peers, start the driver, spin until it is done.

    :param executor: the executor holding the driver (and any in-process peers).
    :param driver: a :class:`Ping` or :class:`ReplicaPlant`.
    :param ready: a callable that tells whether the peers are matched.
    :param timeout: the matching limit [s].
    :param should_stop: a callable that ends the wait early (a peer process died).
    :return: ``{"steps", "seconds"}`` (``seconds`` None when the run did not finish) and
        ``error`` when it failed.
    """
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline or should_stop():
            return {'steps': 0, 'seconds': None, 'error': 'peers did not match'}
        spin_for(executor, 0.05)
    # Matching is per side: give the other side's discovery a moment to agree.
    settle = time.monotonic() + 0.5
    while time.monotonic() < settle:
        spin_for(executor, 0.05)
    driver.start()
    last, last_count = time.monotonic(), -1
    while not driver.done:
        spin_for(executor, 0.02)
        collect_due()
        count = getattr(driver, 'step', getattr(driver, 'count', 0))
        if count != last_count:
            last, last_count = time.monotonic(), count
        elif time.monotonic() - last > STEP_TIMEOUT:
            return {'steps': count, 'seconds': None, 'error': f'stalled at step {count}'}
    return {'steps': driver.steps, 'seconds': driver.finished - driver.started}


def _close(executor, nodes, context) -> None:
    """
    Destroy the nodes, the executor and the context.

    A node left alive keeps its DDS endpoints: a replica controller would answer the next
    run's odometry with zeros (seen: a package run losing sliding after a replica run).
    """
    for node in nodes:
        node.destroy_node()
    if executor is not None:
        executor.shutdown()
    context.try_shutdown()


def pingpong_in_process(steps: int) -> dict:
    """Run the ping-pong in one process, one executor; return its figures."""
    context = _context()
    nodes: List[Node] = []
    executor = None
    try:
        nodes = [Ping(steps, context=context), Pong(context=context)]
        executor = make_executor(context, nodes)
        return drive(executor, nodes[0], nodes[0].matched)
    finally:
        _close(executor, nodes, context)


def replica_in_process(steps: int, listener_topics: Sequence[str] = (),
                       raw_listener: bool = False) -> dict:
    """
    Run the replica in one process (plant, reference, controller and a listener).

    :param steps: steps to run.
    :param listener_topics: what the monitor (or recorder) replica subscribes; () for none.
    :param raw_listener: the listener has sim time (a recorder); every listener takes raw
        bytes, as the package's monitor and recorder do.
    """
    context = _context()
    nodes: List[Node] = []
    executor = None
    try:
        nodes = [ReplicaReference(context=context), ReplicaController(context=context)]
        if listener_topics:
            nodes.append(ReplicaListener('ismc_run_monitor', listener_topics,
                                         sim_time=raw_listener, context=context))
        subscribers = 1 + int(contract.ODOM in listener_topics)
        plant = ReplicaPlant(steps, subscribers, context=context)
        nodes.append(plant)
        executor = make_executor(context, nodes)
        return drive(executor, plant, plant.ready)
    finally:
        _close(executor, nodes, context)


def _role_command(role: str, *args: str) -> List[str]:
    return [sys.executable, '-m', 'ismc_controller.bench.graph', role, *args]


def _run_with_processes(driver_command: List[str], peer_commands: Sequence[List[str]],
                        listener: Optional[Node], context, timeout: float) -> dict:
    """Start the peers, then the driver; spin the in-process listener until the driver ends."""
    import subprocess
    from ismc_controller.launch.environment import ros_environment
    from ismc_controller.launch.processes import stop_processes
    env = ros_environment()
    peers = {f'peer_{i}': subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL, start_new_session=True)
             for i, command in enumerate(peer_commands)}
    driver = subprocess.Popen(driver_command, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, start_new_session=True, text=True)
    executor = None
    try:
        executor = make_executor(context, [listener] if listener is not None else [])
        deadline = time.monotonic() + timeout
        while driver.poll() is None and time.monotonic() < deadline:
            spin_for(executor, 0.05)
        if driver.poll() is None:
            stop_processes({'driver': driver})
            return {'steps': 0, 'seconds': None, 'error': f'no result within {timeout:g} s'}
        lines = [line for line in driver.stdout.read().splitlines() if line.startswith('{')]
        return json.loads(lines[-1]) if lines else {'steps': 0, 'seconds': None,
                                                    'error': 'the driver printed nothing'}
    finally:
        stop_processes(peers)
        if driver.poll() is None:
            stop_processes({'driver': driver})
        if executor is not None:
            executor.shutdown()


def pingpong_processes(steps: int, timeout: float = 300.0) -> dict:
    """Run the ping-pong in two processes (``ping`` drives, ``pong`` answers)."""
    context = _context()
    try:
        return _run_with_processes(_role_command('ping', '--steps', str(steps)),
                                   [_role_command('pong')], None, context, timeout)
    finally:
        context.try_shutdown()


def replica_processes(steps: int, monitor_topics: Sequence[str], recorder: bool = False,
                      timeout: float = 300.0) -> dict:
    """
    Run the replica with the run's process layout.

    Plant, reference, controller (and a recorder) as processes, the monitor's subscriptions
    in this process.

    :param steps: steps to run.
    :param monitor_topics: what the run's monitor subscribes here.
    :param recorder: add a recorder replica process (raw subscriptions to the run's topics).
    """
    subscribers = 1 + int(contract.ODOM in monitor_topics) + int(recorder)
    peers = [_role_command('reference'), _role_command('controller')]
    if recorder:
        peers.insert(0, _role_command('recorder'))
    context = _context()
    try:
        listener = ReplicaListener('ismc_run_monitor', monitor_topics, context=context) \
            if monitor_topics else None
        try:
            return _run_with_processes(
                _role_command('plant', '--steps', str(steps), '--odom-subscribers',
                              str(subscribers)), peers, listener, context, timeout)
        finally:
            if listener is not None:
                listener.destroy_node()
    finally:
        context.try_shutdown()


def timer_loop(rate: float, seconds: float, priority: int = 0) -> dict:
    """
    Measure the machine's floor for late periods: a bare loop that sleeps to each deadline.

    A process of its own (``bench_graph timer``), started at ``priority`` as the real-time
    plant is (``SCHED_FIFO`` where permitted), with no DDS and nothing to compute: it sleeps
    until each deadline of a ``rate`` Hz clock and counts the intervals between wake-ups off
    the period by more than 10 %, as the plant counts its odometry periods.  What it counts is
    the platform's: the kernel's and the hypervisor's wake-up latency.  (Measured on the
    2-core VM: 9.1 % of 10 000 intervals at 1 kHz on an idle machine, and 4.8 % with the loop
    never sleeping — the vCPU itself is taken away.)

    :return: ``{"periods", "late_percent", "worst_ms"}`` (``error`` when it failed).
    """
    import subprocess

    from ismc_controller.launch import scheduling
    command = _role_command('timer', '--rate', repr(rate), '--seconds', repr(seconds))
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=seconds + 60.0,
                              preexec_fn=scheduling.preexec(priority))
        return json.loads(done.stdout.strip().splitlines()[-1])
    except (subprocess.SubprocessError, ValueError, IndexError) as exc:
        return {'periods': 0, 'late_percent': None, 'error': str(exc)}


def timer_role(rate: float, seconds: float) -> dict:
    period = round(1e9 / rate)
    count = max(1, round(seconds * rate))
    start = previous = time.monotonic_ns()
    late = worst = 0
    for index in range(1, count + 1):
        deadline = start + index * period
        now = time.monotonic_ns()
        while now < deadline:
            time.sleep((deadline - now) * 1e-9)
            now = time.monotonic_ns()
        if abs(now - previous - period) > 0.1 * period:
            late += 1
        worst = max(worst, now - deadline)
        previous = now
    return {'periods': count, 'late_percent': 100.0 * late / count, 'worst_ms': worst * 1e-6}


def _spin_forever(nodes_factory) -> int:
    import signal
    context = _context()
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    try:
        executor = make_executor(context, nodes_factory(context))
        collect_at_safe_points()  # as a node process runs (node_main.run_node)
        while not stop:
            spin_for(executor, 0.1)
            collect_due()
    finally:
        context.try_shutdown()
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    """Run one process of a baseline (see the module docstring)."""
    parser = argparse.ArgumentParser(prog='bench_graph')
    parser.add_argument('role', choices=('ping', 'pong', 'plant', 'reference', 'controller',
                                         'recorder', 'monitor', 'timer'))
    parser.add_argument('--steps', type=int, default=5000)
    parser.add_argument('--odom-subscribers', type=int, default=1)
    parser.add_argument('--topics', nargs='*', default=list(RECORDER_TOPICS))
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--seconds', type=float, default=10.0)
    args = parser.parse_args(argv)
    if args.role == 'timer':
        print(json.dumps(timer_role(args.rate, args.seconds)), flush=True)
        return 0
    if args.role in ('ping', 'plant'):
        context = _context()
        try:
            driver = Ping(args.steps, context=context) if args.role == 'ping' else \
                ReplicaPlant(args.steps, args.odom_subscribers, context=context)
            ready = driver.matched if args.role == 'ping' else driver.ready
            collect_at_safe_points()  # as a node process runs (node_main.run_node)
            result = drive(make_executor(context, (driver,)), driver, ready)
        finally:
            context.try_shutdown()
        print(json.dumps(result), flush=True)
        return 0 if result.get('seconds') else 1
    factories = {
        'pong': lambda c: [Pong(context=c)],
        'reference': lambda c: [ReplicaReference(context=c)],
        'controller': lambda c: [ReplicaController(context=c)],
        'recorder': lambda c: [ReplicaListener('ismc_record', args.topics, raw=True,
                                               sim_time=True, context=c)],
        'monitor': lambda c: [ReplicaListener('ismc_run_monitor', args.topics, context=c)],
    }
    return _spin_forever(factories[args.role])


if __name__ == '__main__':
    sys.exit(main())
