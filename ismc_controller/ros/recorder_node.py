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
``ismc_record``: record topics to one rosbag2-compatible MCAP file.

The ``ros2 bag record`` of this package (rosbag2 is not available here), built on
:class:`ismc_controller.bag.writer.BagWriter`.

* Topics: ``topics`` (default: every topic of this package, ``/clock`` and ``/diagnostics``);
  relative names resolve in the node's namespace.  The types of this package's topics are
  known; any other topic's type is taken from the graph once a publisher appears.
* Subscriptions are raw (the CDR bytes are written as received), reliable and deep
  (:func:`ismc_controller.ros.qos.recording_qos`), transient-local for the latched topics.
  Channel metadata ``offered_qos_profiles`` holds the QoS the publishers offer.
* ``log_time`` = receive time on the node clock (sim time when ``use_sim_time``).  With
  ``use_sim_time`` and ``/clock`` among the recorded topics, the sim time is the value of the
  last ``/clock`` message this recorder has taken, in order with everything else it takes:
  rclpy's time source keeps only the newest clock (depth 1), so a recorder behind a fast
  lock-step run would log what is still queued at a time up to its lag later.
  ``publish_time`` = the DDS source timestamp when ``source_timestamps`` is true; rclpy 7.1.6's
  EventsExecutor fails on callbacks that take the message info ("SystemError: null argument
  to internal routine"), so that mode runs the SingleThreadedExecutor, which here keeps up
  with a lock-step run only with a deep publisher history.  By default (false) the recorder
  runs the EventsExecutor and ``publish_time`` = ``log_time``, as rosbag2 did before Iron.
* The run's context (``metadata_json``: scenario, parameters, version, commit) goes into an
  MCAP metadata record ``ismc_run``.
* A fleet (``namespaces``: ``/robot_0,/robot_1,…``): every relative topic and ``/clock`` is
  recorded under each namespace (``/robot_0/odom``, ``/robot_0/clock``, …), ``/diagnostics``
  once; ``metadata_json`` is then a JSON object namespace → run context, written as one
  record ``ismc_run<namespace>`` per robot and an ``ismc_fleet`` record listing them.  The
  robots' clocks advance independently, so a fleet recorder logs on its own (wall) clock:
  give it ``use_sim_time: false``.
* Nothing is lost: the file is finished on Ctrl-C/SIGTERM/shutdown; every
  ``flush_period`` seconds (wall) the open chunk is closed and written, so a SIGKILL loses at
  most that much, and ``ismc_check --recover`` gets back every chunk written before it.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pathlib
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence

from ismc_controller.bag.writer import bag_directory_paths, BagWriter, write_metadata_file
from ismc_controller.ros import wire
from ismc_controller.ros.conversions import clock_reader
from ismc_controller.ros.node_main import exit_process, run_node
from ismc_controller.ros.qos import bag_qos, recording_qos, to_rclpy
from ismc_controller.ros.time_source import read_clock_raw
from ismc_controller.system import contract
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile

# This package's topics: type and the QoS their publishers offer (the run contract); the
# fault relay's are known too (recorded when asked for: a run without the relay has none).
KNOWN_TOPICS = {name: (topic.message_type, to_rclpy(topic.qos))
                for name, topic in {**contract.TOPICS, **contract.FAULT_TOPICS}.items()}
DEFAULT_TOPICS = list(contract.TOPICS)

#: The recorder's options (ROS parameters of these names): default and meaning.
OPTIONS = {
    'output': ('', 'Where to record: a name ending in .mcap is one MCAP file; anything else '
               'is a bag directory as `ros2 bag record -s mcap -o DIR` makes it (DIR/DIR_0.mcap '
               'and metadata.yaml). Default: rosbag2_YYYY_MM_DD-HH_MM_SS (a directory), as '
               'ros2 bag record.'),
    'topics': (DEFAULT_TOPICS, 'Topics to record (relative names resolve in the namespace); '
               'default: every topic of this package, /clock and /diagnostics.'),
    'compression': ('none', 'Chunk compression: none (rosbag2 default), zstd or lz4.'),
    'flush_period': (0.5, 'Wall-clock period of closing the open chunk [s]; a SIGKILL loses at '
                     'most this much.'),
    'source_timestamps': (False, 'publish_time = DDS source timestamp (slower executor).'),
    'stamped_cmd_vel': (False, 'cmd_vel is TwistStamped.'),
    'namespaces': ('', 'A fleet: comma-separated robot namespaces whose topics are all '
                   'recorded (each relative topic and /clock under each).'),
    'metadata_json': ('{}', 'Run context (JSON object of strings) stored as the MCAP metadata '
                      f'record "{contract.RUN_RECORD}".'),
    'ready_file': ('', 'Create this file once every topic of ready_topics has a matched '
                   'publisher (ismc_run starts the run only then: nothing of its start is '
                   'lost); empty: none.'),
    'ready_topics': ('', 'Comma-separated recorded topics (as listed in topics) that must have '
                     'a matched publisher before ready_file is created; a fleet: under each '
                     'namespace.'),
}


def default_output() -> str:
    """Return ``ros2 bag record``'s default bag name for now: a directory."""
    return time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def message_class(type_name: str):
    """Import the Python class of ``pkg/msg/Type``."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class Recorder(Node):
    """Records topics to an MCAP file."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, open the file, subscribe."""
        super().__init__('ismc_record', **kwargs)
        read_clock_raw(self)  # /clock read from its bytes (ros/time_source.py)
        for name, (default, description) in OPTIONS.items():
            self.declare_parameter(name, default_output() if name == 'output' else default,
                                   ParameterDescriptor(description=description,
                                                       read_only=True))
        output = self.get_parameter('output').value
        compression = self.get_parameter('compression').value
        flush_period = self.get_parameter('flush_period').value
        if compression not in ('none', 'zstd', 'lz4'):
            raise ValueError(f'compression: {compression!r} is not one of none, zstd, lz4')
        if not flush_period > 0.0:
            raise ValueError(f'flush_period: must be > 0, got {flush_period!r}')
        try:
            context = json.loads(self.get_parameter('metadata_json').value)
        except json.JSONDecodeError as exc:
            raise ValueError(f'metadata_json: not JSON ({exc})') from None
        self.directory = None if str(output).endswith('.mcap') else pathlib.Path(output)
        if self.directory is not None:
            # A bag directory as `ros2 bag record -s mcap -o DIR` makes it: DIR/DIR_0.mcap and,
            # once finished, DIR/metadata.yaml.  Like ros2 bag, an existing one is not replaced.
            if self.directory.exists():
                raise ValueError(f'output: the bag directory {self.directory} exists already '
                                 '(ros2 bag record refuses it too); pick another -o')
            self.directory.mkdir(parents=True)
            output = str(bag_directory_paths(self.directory)[0])
        pathlib.Path(output).parent.mkdir(parents=True, exist_ok=True)
        namespaces = [contract.qualify_namespace(n) for n in
                      self.get_parameter('namespaces').value.split(',') if n.strip()]
        if namespaces and not all(isinstance(v, dict) for v in context.values()):
            raise ValueError('metadata_json: with namespaces, a JSON object namespace → '
                             'run context')
        self.writer = BagWriter(output, compression=compression, overwrite=True)
        if namespaces:
            self.writer.add_metadata(contract.FLEET_RECORD, {'namespaces': ','.join(namespaces)})
            for namespace in namespaces:
                self.writer.add_metadata(
                    contract.run_record_name(namespace),
                    {str(k): str(v) for k, v in context.get(namespace, {}).items()})
        else:
            self.writer.add_metadata(contract.RUN_RECORD,
                                     {str(k): str(v) for k, v in context.items()})
        self.path = output
        self._source_timestamps = self.get_parameter('source_timestamps').value
        self.executor_kind = 'single' if self._source_timestamps else 'events'
        targets = list(self._targets(self.get_parameter('topics').value, namespaces))
        # The sim time of log_time: the recorded /clock itself, when it is recorded.
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        clock_topic = self.resolve_topic_name(contract.CLOCK)
        self._clock_topic = clock_topic if self._sim_time and any(
            resolved == clock_topic for _, resolved in targets) else None
        self._sim_now: List[Optional[int]] = [None]   # the last /clock taken [ns]
        # On sim time without /clock recorded, one callback per spin (ros/node_main.py):
        # spun in chunks, the EventsExecutor let the node's sim-time clock run ahead of the
        # messages it was logging (measured, a bag played at 2x into it: log times off by a
        # median of 0-20 ms and up to 335 ms, against <= 5 ms and 45 ms spun one callback at
        # a time).  Following the recorded /clock, or on the wall clock (the receipt time,
        # chunks or not), chunks are safe, and a third of the recorder's CPU cheaper.
        self.spin_in_chunks = self._clock_topic is not None or not self._sim_time
        known = dict(KNOWN_TOPICS)
        if self.get_parameter('stamped_cmd_vel').value:
            known[contract.CMD_VEL] = (contract.cmd_vel_type(True), known[contract.CMD_VEL][1])
        self._known = known
        self._unresolved: Dict[str, str] = {}
        self.counts: Dict[str, int] = {}
        self._readers: Dict[str, object] = {}
        ready_topics = [t.strip() for t in self.get_parameter('ready_topics').value.split(',')
                        if t.strip()]
        self._ready_file = self.get_parameter('ready_file').value
        self._ready_wanted: List[str] = []
        try:
            # The channels in the order listed; the readers created in reverse: a writer
            # that waits for its readers before it sends (the plant on odom, the controller
            # on cmd_vel, each listed before the node's other topics) has then matched this
            # node's readers of that node's other topics too — a participant announces its
            # readers in creation order over one reliable, ordered discovery stream (SEDP),
            # and the writer's side matches them in that order.  Nothing of step 0 is lost.
            readers = []
            for topic, resolved in targets:
                if topic in known:
                    readers.append(self._add_channel(resolved, *known[topic]))
                else:
                    self._unresolved[resolved] = resolved
            for create in reversed(readers):
                create()
            unknown = sorted(set(ready_topics) - {topic for topic, _ in targets})
            if unknown:
                raise ValueError(f'ready_topics: {unknown} are not recorded (topics)')
            self._ready_wanted = [resolved for topic, resolved in targets
                                  if topic in ready_topics]
        except Exception:
            self.writer.close()  # a finished (empty) file rather than a truncated one
            raise
        if self._ready_file:
            pathlib.Path(self._ready_file).unlink(missing_ok=True)
            self._ready_since = time.monotonic()
            self._ready_timer = self.create_timer(
                0.01, self._check_ready, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self._unresolved:
            self.create_timer(0.5, self._resolve_types,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._flush_timer = self.create_timer(flush_period, self._flush,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        where = f'the bag directory {self.directory} ({pathlib.Path(output).name} and, when ' \
            'finished, metadata.yaml)' if self.directory is not None else output
        self.get_logger().info(f'recording {len(self.counts)} topics to {where}'
                               + (f' (waiting for {sorted(self._unresolved)})'
                                  if self._unresolved else '')
                               + '; press Ctrl-C (or send SIGTERM) to stop and finish the bag')

    def _targets(self, topics, namespaces):
        """Yield (topic as listed, its full name): once, or per robot for a fleet."""
        for topic in topics:
            if not namespaces or topic == contract.DIAGNOSTICS or \
                    (topic.startswith('/') and topic != contract.CLOCK):
                yield topic, self.resolve_topic_name(topic)
                continue
            for namespace in namespaces:
                yield topic, (contract.clock_topic(namespace) if topic == contract.CLOCK
                              else f'{namespace}/{topic}')

    def _subscribe(self, topic: str, type_name: str, offered: Optional[QoSProfile]) -> None:
        self._add_channel(topic, type_name, offered)()

    def _add_channel(self, topic: str, type_name: str,
                     offered: Optional[QoSProfile]) -> Callable[[], None]:
        """Add the topic's channel to the bag; return what creates its reader."""
        profiles = [bag_qos(offered)] if offered is not None else self._offered(topic)
        self.writer.add_topic(topic, type_name, profiles)
        latched = offered is not None and \
            offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
        qos = recording_qos(DurabilityPolicy.TRANSIENT_LOCAL if latched
                            else DurabilityPolicy.VOLATILE)
        self.counts[topic] = 0
        clock_now = clock_reader(self.get_clock())
        writer = self.writer
        counts = self.counts
        sim_now = self._sim_now
        if topic == self._clock_topic:
            def now_of(data: bytes) -> int:
                sim_now[0] = wire.read_clock(data)
                return sim_now[0]
        elif self._clock_topic is not None:
            def now_of(data: bytes) -> int:
                value = sim_now[0]
                return clock_now() if value is None else value
        elif self._sim_time:
            def now_of(data: bytes) -> int:
                return clock_now()
        else:
            # The node's clock off sim time is the system clock, CLOCK_REALTIME, as this
            # (without the Time object Clock.now() builds per message).
            def now_of(data: bytes) -> int:
                return time.time_ns()

        def callback(data: bytes) -> None:
            now = now_of(data)
            writer.write(topic, data, now, now)
            counts[topic] += 1

        def callback_with_info(data: bytes, info: dict) -> None:
            writer.write(topic, data, now_of(data),
                         int(info.get('source_timestamp', 0)))
            counts[topic] += 1

        def create() -> None:
            self._readers[topic] = self.create_subscription(
                message_class(type_name), topic,
                callback_with_info if self._source_timestamps else callback, qos, raw=True)
        return create

    def _check_ready(self) -> None:
        """Create ``ready_file`` once every ``ready_topics`` reader has matched a writer."""
        waiting = [topic for topic in self._ready_wanted
                   if topic not in self._readers
                   or self._readers[topic].get_publisher_count() < 1]
        if waiting:
            return
        self._ready_timer.cancel()
        pathlib.Path(self._ready_file).touch()
        self.get_logger().info(f'ready: {len(self._ready_wanted)} topics matched after '
                               f'{time.monotonic() - self._ready_since:.2f} s')

    def publishers_left(self) -> int:
        """Return how many writers are still matched with this recorder's readers."""
        return sum(s.get_publisher_count() for s in self._readers.values())

    def _offered(self, topic: str) -> list:
        return [bag_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]

    def _resolve_types(self) -> None:
        graph = dict(self.get_topic_names_and_types())
        for topic, resolved in list(self._unresolved.items()):
            types = graph.get(resolved)
            if types:
                self._subscribe(resolved, types[0], None)
                del self._unresolved[topic]
                self.get_logger().info(f'recording {resolved} ({types[0]})')

    def drain_on_shutdown(self) -> int:
        """
        Messages written so far (run_node drains the queue until this stops changing).

        The drain ends early once no writer is left (:meth:`publishers_left`): a writer that
        is gone had its samples acknowledged (``wait_for_acknowledgements``) before it left,
        so they are in this node's queue and one more spin takes them.
        """
        return sum(self.counts.values())

    def _flush(self) -> None:
        if not self.writer.closed:
            self.writer.flush()

    def on_shutdown(self) -> None:
        """Finish the file: summary, statistics, final rosbag2 metadata."""
        self._flush_timer.cancel()
        if not self.writer.closed:
            self.writer.close()
            total = sum(self.counts.values())
            if self.directory is not None:
                write_metadata_file(self.directory, self.writer.bag_metadata())
            self.get_logger().info(f'wrote {total} messages to '
                                   f'{self.directory or self.path}')


EXIT_CODES = ('exit status: 0 stopped by Ctrl-C/SIGTERM, bag finished; 1 could not start '
              '(bad option, the output exists or cannot be written); 2 bad command line')


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``ismc_record`` (one option per parameter)."""
    result = argparse.ArgumentParser(
        prog='ismc_record', description='Record topics to a rosbag2 MCAP bag (the ros2 bag '
        'record of this package) until Ctrl-C; the bag is finished on Ctrl-C or SIGTERM.',
        epilog=EXIT_CODES + '. ROS arguments follow --ros-args (e.g. -r __ns:=/robot1 -p '
        'use_sim_time:=true); every option is also the ROS parameter of its name.')
    result.add_argument('-o', '--output', help=OPTIONS['output'][1])
    result.add_argument('--topics', nargs='+', metavar='TOPIC', help=OPTIONS['topics'][1])
    result.add_argument('--compression', choices=('none', 'zstd', 'lz4'),
                        help=OPTIONS['compression'][1])
    result.add_argument('--flush-period', type=float, metavar='S',
                        help=OPTIONS['flush_period'][1])
    result.add_argument('--source-timestamps', action='store_true', default=None,
                        help=OPTIONS['source_timestamps'][1])
    result.add_argument('--stamped-cmd-vel', action='store_true', default=None,
                        help=OPTIONS['stamped_cmd_vel'][1])
    result.add_argument('--namespaces', metavar='NS,NS', help=OPTIONS['namespaces'][1])
    result.add_argument('--metadata-json', metavar='JSON', help=OPTIONS['metadata_json'][1])
    result.add_argument('--ready-file', metavar='PATH', help=OPTIONS['ready_file'][1])
    result.add_argument('--ready-topics', metavar='TOPIC,TOPIC', help=OPTIONS['ready_topics'][1])
    return result


def main(args: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``ros2 run ismc_controller ismc_record``."""
    argv = list(sys.argv[1:] if args is None else args)
    ros_args: List[str] = []
    if '--ros-args' in argv:
        index = argv.index('--ros-args')
        argv, ros_args = argv[:index], argv[index:]
    options = parser().parse_args(argv)
    from rclpy.parameter import Parameter
    overrides = [Parameter(name, value=getattr(options, name)) for name in OPTIONS
                 if getattr(options, name) is not None]

    def factory():
        return Recorder(parameter_overrides=overrides)
    return run_node(factory, ['ismc_record', *ros_args])


if __name__ == '__main__':
    exit_process(main())
