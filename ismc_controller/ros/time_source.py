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
A node's sim time read from ``/clock``'s bytes: rclpy's time source without its decoding.

On ``use_sim_time`` rclpy's ``TimeSource`` subscribes ``/clock`` (best effort, depth 1) with
a message subscription: each tick builds a ``rosgraph_msgs/Clock`` and its stamp in Python,
then an ``rclpy.time.Time`` from it, then sets each of the node's ROS clocks through two
type checks.  A lock-step run ticks ``/clock`` every step and every node of the run is on sim
time, so that chain runs four or five times a step in one process (py-spy: the time
source's callback alone 5 % of a step, the message's construction more).

:func:`read_clock_raw` swaps that subscription for a raw one on the same topic with the same
QoS, whose callback reads the stamp from the CDR bytes (:func:`wire.read_clock`) and sets the
same clocks' handles.  What stays rclpy's: the ``use_sim_time`` parameter (turned off, the
time source destroys this subscription as its own; turned on again, it subscribes as it
always did) and the clocks it keeps.  What it relies on: the time source's ``_clock_sub``
and ``_associated_clocks`` (rclpy 7.1.6, Jazzy); where they are missing the node keeps
rclpy's subscription and the swap says so (returns False).  One difference: a ROS clock
attached to the time source later starts at the time of the last ``/clock`` rclpy decoded
(none after the swap: zero) until the next tick, where rclpy's would start at the latest.
"""

from __future__ import annotations

from ismc_controller.ros import wire
from rclpy.clock import ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock


def read_clock_raw(node: Node) -> bool:
    """
    Give ``node``'s time source a raw ``/clock`` subscription (see the module docstring).

    :return: True if swapped; False if the node is not on sim time or rclpy's time source
        does not look as expected (it is then left as it was).
    """
    source = getattr(node, '_time_source', None)
    old = getattr(source, '_clock_sub', None)
    clocks = getattr(source, '_associated_clocks', None)
    if old is None or clocks is None:
        return False
    point = _rclpy.rcl_time_point_t
    ros_time = ClockType.ROS_TIME
    logger = node.get_logger()

    def on_clock(data: bytes) -> None:
        try:
            stamp = wire.read_clock(data)
        except ValueError as exc:
            logger.warning(f'/clock refused: {exc}', throttle_duration_sec=1.0)
            return
        if stamp < 0:  # rclpy's Time refuses it too (a negative sec)
            logger.warning(f'/clock refused: negative time {stamp} ns',
                           throttle_duration_sec=1.0)
            return
        time_point = point(stamp, ros_time)
        for clock in clocks:
            clock.handle.set_ros_time_override(time_point)

    qos = old.qos_profile
    topic = old.topic_name
    node.destroy_subscription(old)
    source._clock_sub = node.create_subscription(Clock, topic, on_clock, qos, raw=True)
    return True
