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
The recorder's benchmark: the highest rate it records with zero loss from another process.

A sender process publishes nav_msgs/Odometry on ``bench/recorder`` (the QoS of ``odom``:
reliable, volatile, depth 1000) in stages of rising rate, each for a given time, with the
stage in ``header.stamp.sec`` and the message's number in ``nanosec``, and a pause after each
stage so that the receiver catches up.  The receiver is either the package's recorder (an
``ismc_record`` process recording that topic, zstd) or the baseline — a bare process with
one raw subscription (the recorder's QoS) writing every message with the ``mcap`` library's
own writer (zstd chunks).  Afterwards the bag is read and each stage counted; the figure is
the highest rate the sender reached in a stage such that it and every slower one arrived
complete.

``python -m ismc_controller.bench.recorder send TOPIC --rates R ... --seconds S`` and
``... bare OUTPUT TOPIC`` are the two processes; :func:`sustained` runs one measurement.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import signal
import subprocess
import sys
import time
from typing import List, Optional

TOPIC = 'bench/recorder'
PAUSE = 1.0     # [s] between stages: the receiver drains
MATCH_TIMEOUT = 30.0


def _send(topic: str, rates: List[int], seconds: float) -> int:
    import rclpy
    from ismc_controller.ros.qos import topic_qos
    from ismc_controller.system import contract
    from nav_msgs.msg import Odometry
    rclpy.init()
    node = rclpy.create_node('bench_sender')
    publisher = node.create_publisher(Odometry, topic, topic_qos(contract.ODOM))
    deadline = time.monotonic() + MATCH_TIMEOUT
    while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # matching is per side
    message = Odometry()
    message.header.frame_id, message.child_frame_id = 'odom', 'base_link'
    stages = []
    for stage, rate in enumerate(rates):
        count = int(rate * seconds)
        interval = 1.0 / rate
        start = time.perf_counter()
        for k in range(count):
            due = start + k * interval
            while time.perf_counter() < due:
                pass
            message.header.stamp.sec, message.header.stamp.nanosec = stage, k
            publisher.publish(message)
        elapsed = time.perf_counter() - start
        stages.append({'rate': rate, 'sent': count, 'achieved': count / elapsed})
        time.sleep(PAUSE)
    from ismc_controller.ros.node_main import wait_for_acknowledgements
    wait_for_acknowledgements(node, timeout=5.0)
    print(json.dumps(stages), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _bare(output: str, topic: str) -> int:
    """Run the baseline: a raw subscription writing with the mcap library's writer."""
    import rclpy
    from ismc_controller.bag.schema import message_definition
    from ismc_controller.ros.qos import recording_qos
    from mcap.writer import CompressionType, Writer
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import DurabilityPolicy
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bench_bare_recorder')
    stream = open(output, 'wb')
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile='ros2', library='bench')
    schema = writer.register_schema('nav_msgs/msg/Odometry', 'ros2msg',
                                    message_definition('nav_msgs/msg/Odometry').encode())
    channel = writer.register_channel('/' + topic, 'cdr', schema)
    clock = node.get_clock()
    received = [0]

    def callback(data: bytes) -> None:
        now = clock.now().nanoseconds
        writer.add_message(channel, now, data, now)
        received[0] += 1
    node.create_subscription(Odometry, topic, callback,
                             recording_qos(DurabilityPolicy.VOLATILE), raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    last, changed = received[0], time.monotonic()   # drain what is still queued
    while time.monotonic() - changed < 0.3:
        executor.spin_once(timeout_sec=0.05)
        if received[0] != last:
            last, changed = received[0], time.monotonic()
    writer.finish()
    stream.close()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _count_stages(path: pathlib.Path, topic: str) -> dict:
    from ismc_controller.bag.columns import read_columns
    from ismc_controller.bag.reader import open_bag
    with open_bag(path) as bag:
        raw = bag.raw_by_topic().get('/' + topic)
    if not raw:
        return {}
    columns = read_columns('nav_msgs/msg/Odometry', raw[0])
    counts: dict = {}
    for stage, number in zip(columns['header.stamp.sec'].tolist(),
                             columns['header.stamp.nanosec'].tolist()):
        counts.setdefault(stage, set()).add(number)
    return {stage: len(numbers) for stage, numbers in counts.items()}


def sustained(work: pathlib.Path, receiver: str, rates: List[int],
              seconds: float) -> Optional[float]:
    """
    Measure one receiver's zero-loss rate (see the module docstring).

    :param work: a directory for the bag and logs.
    :param receiver: ``package`` (``ismc_record``) or ``bare``.
    :param rates: the sender's stages [messages/s].
    :param seconds: the length of each stage.
    :return: the highest rate reached with nothing lost up to it, or None (nothing complete).
    """
    from ismc_controller.launch.environment import ros_environment
    from ismc_controller.launch.processes import stop_processes
    work.mkdir(parents=True, exist_ok=True)
    bag = work / 'recorded.mcap'
    if receiver == 'package':
        command = [sys.executable, '-m', 'ismc_controller.ros.recorder_node', '--ros-args',
                   '-p', f'output:={bag}', '-p', f'topics:=[{TOPIC}]', '-p',
                   'compression:=zstd']
    else:
        command = [sys.executable, '-m', 'ismc_controller.bench.recorder', 'bare',
                   str(bag), TOPIC]
    env = ros_environment()
    with open(work / 'receiver.log', 'w', encoding='utf-8') as log:
        process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                                   start_new_session=True)
        try:
            sender = subprocess.run(
                [sys.executable, '-m', 'ismc_controller.bench.recorder', 'send', TOPIC,
                 '--rates', *map(str, rates), '--seconds', str(seconds)],
                env=env, capture_output=True, text=True, timeout=600)
        finally:
            time.sleep(PAUSE)
            stop_processes({'receiver': process})
    lines = [line for line in sender.stdout.splitlines() if line.startswith('[')]
    if not lines:
        return None
    stages = json.loads(lines[-1])
    counts = _count_stages(bag, TOPIC)
    best = None
    for index, stage in enumerate(stages):
        if counts.get(index, 0) != stage['sent']:
            break
        best = stage['achieved']
    return best


def main(argv: Optional[List[str]] = None) -> int:
    """Run the sender or the bare receiver."""
    parser = argparse.ArgumentParser(prog='bench_recorder')
    commands = parser.add_subparsers(dest='role', required=True)
    send = commands.add_parser('send')
    send.add_argument('topic')
    send.add_argument('--rates', type=int, nargs='+', required=True)
    send.add_argument('--seconds', type=float, default=1.0)
    bare = commands.add_parser('bare')
    bare.add_argument('output')
    bare.add_argument('topic')
    args = parser.parse_args(argv)
    if args.role == 'send':
        return _send(args.topic, args.rates, args.seconds)
    return _bare(args.output, args.topic)


if __name__ == '__main__':
    sys.exit(main())
