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
The checker's benchmark: a long bag, and three ways of reading it.

:func:`generate` writes what ``ismc_record`` writes for a lock-step run of case (b) at a given
rate and length (the ROS-free simulation's values: bit-identical to a lock-step run over DDS),
without running DDS for ten minutes: the run's topics in the recorder's order per step, log
time = sim time, the ``ismc_run`` record, ``/diagnostics`` once per simulated second, zstd
chunks.  The messages are serialized by rclpy once per topic (a template with the run's
frames) and their numbers written column-wise (:func:`ismc_controller.bag.columns.pack_columns`).

The rates (messages/s over the whole bag): :func:`raw_rate` — the ``mcap`` reader iterating
every message without decoding; :func:`decoder_rate` — the same and decoding each with
mcap-ros2-support; :func:`checker_rate` — the
whole of ``ismc_check`` without plots (:func:`~ismc_controller.bag.check.check_bag`: the one
pass over the bag, the metrics, the rules, the report).
"""

from __future__ import annotations

import pathlib
import time
from typing import Optional

import numpy as np

#: Messages per write batch (memory: one batch of every topic at a time).
_BATCH = 20_000


def generate(path: pathlib.Path, duration: float, rate: float) -> pathlib.Path:
    """
    Write a bag of a lock-step run of case (b) (see the module docstring).

    :param path: the ``.mcap`` to write (its directory is created).
    :param duration: simulated seconds.
    :param rate: the control rate [Hz].
    :return: the path.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
    from ismc_controller.bag.columns import pack_columns
    from ismc_controller.bag.writer import BagWriter
    from ismc_controller.launch.recording import run_context
    from ismc_controller.launch.runner import prepare
    from ismc_controller.ros.qos import bag_qos
    from ismc_controller.ros.recorder_node import KNOWN_TOPICS
    from ismc_controller.system import contract
    from ismc_controller.system.scenarios import presets
    from ismc_controller.system.simulation import simulate
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    scenario = prepare(presets()['paper_b'].replace(
        plant={'odom_rate': rate, 'duration': duration}), True, 2)
    result = simulate(scenario)
    count = len(result.t)
    stamps = np.arange(count, dtype=np.int64) * int(round(1e9 / rate))
    sec, nanosec = np.divmod(stamps, 1_000_000_000)

    def stamped(kind, frame):
        message = kind()
        message.header.frame_id = frame
        return serialize_message(message)
    odometry = Odometry()
    odometry.header.frame_id, odometry.child_frame_id = 'odom', 'base_link'
    reference = Odometry()
    reference.header.frame_id, reference.child_frame_id = 'odom', 'reference'
    templates = {
        contract.CLOCK: ('rosgraph_msgs/msg/Clock', serialize_message(Clock())),
        contract.ODOM: ('nav_msgs/msg/Odometry', serialize_message(odometry)),
        contract.DISTURBANCE: ('geometry_msgs/msg/Vector3Stamped',
                               stamped(Vector3Stamped, 'base_link')),
        contract.REFERENCE: ('nav_msgs/msg/Odometry', serialize_message(reference)),
        contract.SLIDING_SURFACE: ('geometry_msgs/msg/Vector3Stamped',
                                   stamped(Vector3Stamped, 'base_link')),
        contract.TRACKING_ERROR: ('geometry_msgs/msg/Vector3Stamped',
                                  stamped(Vector3Stamped, 'base_link')),
        contract.NOMINAL_CMD: ('geometry_msgs/msg/TwistStamped',
                               stamped(TwistStamped, 'base_link')),
        contract.SWITCHING_CMD: ('geometry_msgs/msg/TwistStamped',
                                 stamped(TwistStamped, 'base_link')),
        contract.CMD_VEL: ('geometry_msgs/msg/Twist', serialize_message(Twist())),
    }
    header = {'header.stamp.sec': sec, 'header.stamp.nanosec': nanosec}
    theta, theta_r = result.q[:, 2], result.qr[:, 2]
    zeros = np.zeros(count)
    values = {
        contract.CLOCK: {'clock.sec': sec, 'clock.nanosec': nanosec},
        contract.ODOM: dict(header, **{
            'pose.pose.position.x': result.q[:, 0], 'pose.pose.position.y': result.q[:, 1],
            'pose.pose.orientation.z': np.sin(theta / 2), 'pose.pose.orientation.w':
            np.cos(theta / 2), 'twist.twist.linear.x': result.u[:, 0] + result.p[:, 0],
            'twist.twist.linear.y': result.p[:, 1],
            'twist.twist.angular.z': result.u[:, 1] + result.p[:, 2]}),
        contract.DISTURBANCE: dict(header, **{'vector.x': result.p[:, 0],
                                              'vector.y': result.p[:, 1],
                                              'vector.z': result.p[:, 2]}),
        contract.REFERENCE: dict(header, **{
            'pose.pose.position.x': result.qr[:, 0], 'pose.pose.position.y': result.qr[:, 1],
            'pose.pose.orientation.z': np.sin(theta_r / 2),
            'pose.pose.orientation.w': np.cos(theta_r / 2),
            'twist.twist.linear.x': result.ur[:, 0], 'twist.twist.angular.z': result.ur[:, 1]}),
        contract.SLIDING_SURFACE: dict(header, **{'vector.x': result.s[:, 0],
                                                  'vector.y': result.s[:, 1], 'vector.z': zeros}),
        contract.TRACKING_ERROR: dict(header, **{'vector.x': result.qe[:, 0],
                                                 'vector.y': result.qe[:, 1],
                                                 'vector.z': result.qe[:, 2]}),
        contract.NOMINAL_CMD: dict(header, **{'twist.linear.x': result.uc[:, 0],
                                              'twist.angular.z': result.uc[:, 1]}),
        contract.SWITCHING_CMD: dict(header, **{'twist.linear.x': result.udisc[:, 0],
                                                'twist.angular.z': result.udisc[:, 1]}),
        contract.CMD_VEL: {'linear.x': result.u[:, 0], 'angular.z': result.u[:, 1]},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix('.partial')
    writer = BagWriter(partial, compression='zstd', overwrite=True)
    writer.add_metadata(contract.RUN_RECORD, run_context(scenario, True))
    for topic, (type_name, _) in templates.items():
        writer.add_topic('/' + topic.lstrip('/'), type_name, [bag_qos(KNOWN_TOPICS[topic][1])])
    writer.add_topic(contract.DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray',
                     [bag_qos(KNOWN_TOPICS[contract.DIAGNOSTICS][1])])
    names = {topic: '/' + topic.lstrip('/') for topic in templates}
    per_second = int(round(rate))
    for start in range(0, count, _BATCH):
        end = min(count, start + _BATCH)
        batch = {topic: pack_columns(type_name, template, end - start,
                                     {k: v[start:end] for k, v in values[topic].items()})
                 for topic, (type_name, template) in templates.items()}
        order = [(names[topic], batch[topic]) for topic in templates]
        write = writer.write
        for index in range(end - start):
            stamp = int(stamps[start + index])
            for name, messages in order:
                write(name, messages[index], stamp, stamp)
            if (start + index) % per_second == 0:
                status = DiagnosticStatus(name='sim_plant: plant', message='running', values=[
                    KeyValue(key='missed_steps', value='0'),
                    KeyValue(key='steps', value=str(start + index))])
                array = DiagnosticArray(status=[status])
                array.header.stamp.sec, array.header.stamp.nanosec = divmod(stamp, 10**9)
                write(contract.DIAGNOSTICS, serialize_message(array), stamp, stamp)
    writer.close()
    partial.replace(path)
    return path


def raw_rate(path: pathlib.Path) -> float:
    """Messages/s of the ``mcap`` reader iterating the bag without decoding."""
    from mcap.reader import make_reader
    start = time.perf_counter()
    with open(path, 'rb') as stream:
        count = sum(1 for _ in make_reader(stream).iter_messages())
    return count / (time.perf_counter() - start)


def decoder_rate(path: pathlib.Path, limit: Optional[int] = None) -> float:
    """
    Messages/s of iterating and decoding with mcap-ros2-support (the reference decoder).

    :param limit: stop after this many messages (the rate of a prefix; decoding all of a
        long bag takes minutes).
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    start = time.perf_counter()
    count = 0
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _ in reader.iter_decoded_messages():
            count += 1
            if limit is not None and count >= limit:
                break
    return count / (time.perf_counter() - start)


def checker_rate(path: pathlib.Path) -> float:
    """Messages/s of ``ismc_check`` on the whole bag (:func:`check_bag`: read, rules, report)."""
    from ismc_controller.bag.check import check_bag
    from ismc_controller.bag.reader import open_bag
    with open_bag(path) as bag:
        count = bag.message_count
    start = time.perf_counter()
    check_bag(path)
    return count / (time.perf_counter() - start)
