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
``ismc_play``: republish a bag's messages, or replay its inputs through a fresh controller.

Playback (the ``ros2 bag play`` of this package)
-------------------------------------------------
``ismc_play BAG [--rate R] [--loop] [--clock [HZ]] [--topics T ...] [--remap OLD:=NEW ...]
[--start-offset S] [--wait-for-subscribers]``

Messages go out on their topics, as the recorded CDR bytes, at wall time
W0 + (log_time − L0 − offset)/rate, with the QoS the bag's ``offered_qos_profiles`` records.
``--clock HZ`` publishes ``/clock`` from the bag's time at HZ (default 1000 Hz — enough for a
1 kHz controller; rosbag2's 40 Hz default is too coarse for that) and then does not replay the
bag's own ``/clock``.  ``--loop`` starts again at the end (time jumps back; the controller
resets).  Ends at the end of the bag, or on Ctrl-C, cleanly.

Controller replay
-----------------
``ismc_play --through-controller BAG [--params-file FILE] [--tolerance TOL]`` starts a fresh
controller node in this process with the bag's parameters (the scenario in its ``ismc_run``
metadata; ``--params-file`` overrides, to check a changed law against recorded runs), feeds it
the recorded ``reference`` and ``odom`` of each step in order over DDS, and compares each
command it answers with the recorded ``cmd_vel``.  For a lock-step bag made with the same
parameters the commands are equal (≤ 1e-9, in practice bit-identical); a per-field report
says where they differ.  Exit 0 if they agree, 1 if not, 2 on a bad bag.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Dict, List, Optional, Sequence, Tuple

from ismc_controller.bag.reader import BagError, open_bag
from ismc_controller.core.progress import Progress
from ismc_controller.system import contract
from ismc_controller.system.contract import RUN_RECORD, RunRecord


def parse_remaps(items: Sequence[str]) -> Dict[str, str]:
    """
    Parse ``old:=new`` pairs.

    :raises ValueError: on an item without ``:=``.
    """
    remaps = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old or not new:
            raise ValueError(f'--remap {item!r}: expected OLD:=NEW')
        remaps[old] = new
    return remaps


def _rclpy_qos(profiles):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    if not profiles:
        return QoSProfile(depth=1000)
    first = profiles[0]
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if first.history == 'keep_all'
        else HistoryPolicy.KEEP_LAST,
        depth=max(1, int(first.depth)),
        reliability=ReliabilityPolicy.BEST_EFFORT if first.reliability == 'best_effort'
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if any(p.durability == 'transient_local' for p in profiles)
        else DurabilityPolicy.VOLATILE)


def load_messages(path: str, topics: Optional[Sequence[str]] = None,
                  start_offset: float = 0.0) -> Tuple[list, dict]:
    """
    Read a bag's raw messages (topic, type, log_time, bytes) and its topic infos.

    :raises BagError: on an unreadable bag or an unknown topic.
    """
    bag = open_bag(path)
    try:
        infos = bag.topics()
        if topics:
            missing = [t for t in topics if t not in infos]
            if missing:
                raise BagError(path, f'topics not in the bag: {", ".join(missing)}')
        start = bag.start_time_ns + int(round(start_offset * 1e9)) \
            if bag.start_time_ns is not None else None
        messages = [(m.topic, m.type_name, m.log_time_ns, m.message)
                    for m in bag.messages(topics or None, start_ns=start, decode=False)]
    finally:
        bag.close()
    return messages, infos


def play(path: str, *, rate: float = 1.0, loop: bool = False, clock_rate: float = 0.0,
         topics: Optional[Sequence[str]] = None, remaps: Optional[Dict[str, str]] = None,
         start_offset: float = 0.0, wait_for_subscribers: bool = False,
         context=None, log=print) -> int:
    """
    Republish a bag.

    :param path: the ``.mcap`` file.
    :param rate: playback speed factor (> 0).
    :param loop: repeat forever (until Ctrl-C).
    :param clock_rate: publish ``/clock`` at this rate [Hz]; 0 = no clock.
    :param topics: only these topics (bag names).
    :param remaps: bag topic → published topic.
    :param start_offset: skip this much of the bag's start [s].
    :param wait_for_subscribers: wait (≤ 10 s) until every topic has a subscriber.
    :param context: an rclpy context (a new one is made and shut down if None).
    :param log: progress output.
    :return: the number of messages published.
    :raises BagError: on a bad bag.
    :raises ValueError: on a bad option.
    """
    import rclpy
    from rosgraph_msgs.msg import Clock

    from ismc_controller.ros.conversions import ns_to_stamp
    from ismc_controller.ros.qos import CLOCK_QOS
    from ismc_controller.ros.recorder_node import message_class

    if not rate > 0.0:
        raise ValueError(f'--rate must be > 0, got {rate!r}')
    remaps = remaps or {}
    messages, infos = load_messages(path, topics, start_offset)
    if clock_rate > 0.0:
        messages = [m for m in messages if m[0] != '/clock']
    own_context = context is None
    if own_context:
        contract.localhost_discovery_by_default()
        context = rclpy.Context()
        rclpy.init(context=context)
    node = rclpy.create_node('ismc_play', context=context)
    published = 0
    try:
        publishers = {}
        for topic in {m[0] for m in messages}:
            info = infos[topic]
            publishers[topic] = node.create_publisher(
                message_class(info.type_name), remaps.get(topic, topic),
                _rclpy_qos(info.qos_profiles))
        clock_pub = node.create_publisher(Clock, remaps.get('/clock', '/clock'), CLOCK_QOS) \
            if clock_rate > 0.0 else None
        if wait_for_subscribers:
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and not all(
                    p.get_subscription_count() > 0 for p in publishers.values()):
                time.sleep(0.01)
        if not messages:
            log(f'{path}: nothing to play')
            return 0
        first = messages[0][2]
        log(f'playing {len(messages)} messages on {len(publishers)} topics from {path} '
            f'at {rate:g}× (log time {first * 1e-9:.3f} s …)')
        while True:
            wall0 = time.monotonic()
            next_clock = 0.0
            progress = Progress(len(messages), f'playing {path}', 'messages')  # terminal only
            for topic, _, log_time, data in messages:
                progress.update(published)
                due = (log_time - first) * 1e-9 / rate
                while True:
                    now = time.monotonic() - wall0
                    if clock_pub is not None and next_clock <= min(now, due):
                        bag_time = first + int(round(next_clock * rate * 1e9))
                        clock_pub.publish(Clock(clock=ns_to_stamp(bag_time)))
                        next_clock += 1.0 / clock_rate
                        continue
                    if now >= due:
                        break
                    wake = due if clock_pub is None else min(due, next_clock)
                    time.sleep(max(0.0, min(wake - now, 0.05)))
                publishers[topic].publish(bytes(data))
                published += 1
            progress.close()
            if not loop:
                break
            log('end of bag: looping')
        from ismc_controller.ros.node_main import wait_for_acknowledgements
        wait_for_acknowledgements(node)
    except KeyboardInterrupt:
        log('interrupted')
    finally:
        node.destroy_node()
        if own_context:
            context.try_shutdown()
    log(f'published {published} messages')
    return published


# ------------------------------------------------------------------------ controller replay
def _recorded_scenario(path: str, params_file: Optional[str]):
    from ismc_controller.system.scenarios import load_scenario
    if params_file:
        return load_scenario(params_file)
    bag = open_bag(path)
    try:
        try:
            record = RunRecord.decode(bag.metadata(RUN_RECORD))
        except KeyError:
            raise BagError(path, f'no {RUN_RECORD!r} metadata: pass --params-file') from None
    finally:
        bag.close()
    try:
        return record.rebuild_scenario(name=record.scenario or 'recorded')
    except ValueError as exc:
        raise BagError(path, f'{RUN_RECORD!r}: {exc}; pass --params-file') from None


def replay_through_controller(path: str, *, params_file: Optional[str] = None,
                              tolerance: float = 1e-9, timeout: float = 10.0,
                              context=None) -> dict:
    """
    Feed a bag's odometry and references to a fresh controller; compare the commands.

    :param path: a lock-step bag.
    :param params_file: controller parameters to use instead of the recorded ones.
    :param tolerance: largest accepted |Δv|, |Δw|.
    :param timeout: wall-clock wait for each answer [s].
    :param context: an rclpy context (a new one is made if None).
    :return: the report: steps, max differences per field, first differing step, agree.
    :raises BagError: on a bad bag or missing topics.
    """
    import rclpy
    from geometry_msgs.msg import Twist, TwistStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ismc_controller.ros.controller_node import IsmcControllerNode
    from ismc_controller.ros.qos import COMMAND_QOS, REFERENCE_QOS, STATE_QOS
    from ismc_controller.ros.recorder_node import message_class

    scenario = _recorded_scenario(path, params_file)
    bag = open_bag(path)
    try:
        infos = bag.topics()
        missing = [t for t in ('/odom', '/reference', '/cmd_vel') if t not in infos]
        if missing:
            raise BagError(path, f'controller replay needs {", ".join(missing)}')
        raw = {t: [m.message for m in bag.messages([t], decode=False)]
               for t in ('/odom', '/reference')}
        recorded = [m.message for m in bag.messages(['/cmd_vel'])]
        stamped = infos['/cmd_vel'].type_name.endswith('TwistStamped')
    finally:
        bag.close()
    commands = [((c.twist if stamped else c).linear.x, (c.twist if stamped else c).angular.z)
                for c in recorded]
    steps = min(len(raw['/odom']), len(raw['/reference']), len(commands))
    own_context = context is None
    if own_context:
        contract.localhost_discovery_by_default()
        context = rclpy.Context()
        rclpy.init(context=context)
    nodes = []
    answers: List[Tuple[float, float]] = []
    try:
        overrides = [Parameter(k, value=v) for k, v in
                     scenario.replace(controller_node={'lockstep': True})
                     .node_parameters('ismc_controller').items()]
        namespace = '/ismc_replay'
        controller = IsmcControllerNode(context=context, namespace=namespace,
                                        parameter_overrides=overrides)
        feeder = rclpy.create_node('ismc_replay_feeder', context=context, namespace=namespace)
        nodes += [controller, feeder]
        odom_pub = feeder.create_publisher(message_class('nav_msgs/msg/Odometry'), 'odom',
                                           STATE_QOS)
        reference_pub = feeder.create_publisher(message_class('nav_msgs/msg/Odometry'),
                                                'reference', REFERENCE_QOS)
        cmd_type = TwistStamped if scenario.controller_node.use_stamped_cmd_vel else Twist

        def on_cmd(msg):
            twist = msg.twist if cmd_type is TwistStamped else msg
            answers.append((twist.linear.x, twist.angular.z))
        feeder.create_subscription(cmd_type, 'cmd_vel', on_cmd, COMMAND_QOS)
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not (
                odom_pub.get_subscription_count() and reference_pub.get_subscription_count()
                and feeder.count_publishers(f'{namespace}/cmd_vel')):
            executor.spin_once(timeout_sec=0.05)
        for k in range(steps):
            reference_pub.publish(bytes(raw['/reference'][k]))
            odom_pub.publish(bytes(raw['/odom'][k]))
            deadline = time.monotonic() + timeout
            while len(answers) <= k and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            if len(answers) <= k:
                break
    finally:
        for node in nodes:
            node.destroy_node()
        if own_context:
            context.try_shutdown()
    return compare_commands(commands[:steps], answers, tolerance)


def compare_commands(recorded: Sequence[Tuple[float, float]],
                     replayed: Sequence[Tuple[float, float]], tolerance: float) -> dict:
    """
    Per-field comparison of two command sequences.

    :return: {steps, answered, fields: {linear.x: {max_abs_difference, first_step_over,
        steps_over}, angular.z: ...}, agree}.
    """
    fields = {}
    for index, name in enumerate(('linear.x', 'angular.z')):
        differences = [abs(a[index] - b[index]) if math.isfinite(a[index] - b[index])
                       else math.inf for a, b in zip(recorded, replayed)]
        over = [k for k, d in enumerate(differences) if d > tolerance]
        fields[name] = {'max_abs_difference': max(differences, default=0.0),
                        'first_step_over': over[0] if over else None,
                        'steps_over': len(over)}
    agree = len(replayed) >= len(recorded) and all(
        f['steps_over'] == 0 for f in fields.values())
    return {'steps': len(recorded), 'answered': len(replayed), 'tolerance': tolerance,
            'fields': fields, 'agree': agree}


def format_replay(report: dict) -> str:
    """Return a readable per-field report."""
    lines = [f'controller replay: {report["answered"]}/{report["steps"]} steps answered, '
             f'tolerance {report["tolerance"]:g}']
    for name, field in report['fields'].items():
        where = '' if field['first_step_over'] is None else \
            f', first at step {field["first_step_over"]} ({field["steps_over"]} steps over)'
        lines.append(f'  cmd_vel.{name:10s} max |Δ| = {field["max_abs_difference"]:.3g}{where}')
    lines.append('  AGREE' if report['agree'] else '  DIFFER')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of ``ismc_play``."""
    parser = argparse.ArgumentParser(
        prog='ismc_play', description='Republish a bag (the ros2 bag play of this package), '
        'or replay its inputs through a fresh controller and compare the commands. BAG is a '
        '.mcap file or a bag directory (metadata.yaml and its .mcap, as ros2 bag record and '
        'ismc_record make it).',
        epilog='exit status: 0 played to the end (or stopped by Ctrl-C), or with '
        '--through-controller the commands agree; 1 they differ; 2 the bag or an option '
        'cannot be used.')
    parser.add_argument('bag', help='the bag: a .mcap file or a bag directory')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor, > 0 (default 1: as recorded)')
    parser.add_argument('--loop', action='store_true',
                        help='start again at the end, until Ctrl-C')
    parser.add_argument('--clock', nargs='?', type=float, const=1000.0, default=0.0,
                        metavar='HZ', help="publish /clock from the bag's time at HZ "
                        "(default 1000 when given; the bag's own /clock is then not replayed)")
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (default: all)')
    parser.add_argument('--remap', nargs='+', default=[], metavar='OLD:=NEW',
                        help='publish topic OLD of the bag as NEW')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--wait-for-subscribers', action='store_true',
                        help='wait (at most 10 s) until every topic has a subscriber')
    parser.add_argument('--through-controller', action='store_true',
                        help="feed the bag's reference and odometry to a fresh controller "
                        'and compare its commands with the recorded cmd_vel')
    parser.add_argument('--params-file', metavar='FILE',
                        help='--through-controller: controller parameters instead of the '
                        "bag's own (to check a changed law against recorded runs)")
    parser.add_argument('--tolerance', type=float, default=1e-9,
                        help='--through-controller: largest accepted |Δv|, |Δw| (default 1e-9)')
    args = parser.parse_args(argv)
    try:
        if args.through_controller:
            report = replay_through_controller(args.bag, params_file=args.params_file,
                                               tolerance=args.tolerance)
            print(format_replay(report))
            return 0 if report['agree'] else 1
        play(args.bag, rate=args.rate, loop=args.loop, clock_rate=args.clock,
             topics=args.topics, remaps=parse_remaps(args.remap),
             start_offset=args.start_offset, wait_for_subscribers=args.wait_for_subscribers)
        return 0
    except (BagError, ValueError) as exc:
        print(f'ismc_play: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0


if __name__ == '__main__':
    raise SystemExit(main())
