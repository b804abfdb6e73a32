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
The run contract's QoS as ``rclpy.qos.QoSProfile``: one conversion, one profile per topic.

The choices and their reasons are in :mod:`ismc_controller.system.contract`; this module only
turns that plain data into rclpy's profiles.
"""

from __future__ import annotations

from ismc_controller.bag.qos import QosProfile
from ismc_controller.system import contract
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

HISTORY_DEPTH = contract.HISTORY_DEPTH
RECORDING_DEPTH = contract.RECORDING_DEPTH


def to_rclpy(qos: contract.Qos) -> QoSProfile:
    """Return the rclpy profile of a contract QoS (keep-last)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
                      reliability=ReliabilityPolicy[qos.reliability.upper()],
                      durability=DurabilityPolicy[qos.durability.upper()])


def topic_qos(name: str) -> QoSProfile:
    """Return the QoS a publisher of one of the run's topics offers."""
    return to_rclpy(contract.TOPICS[name].qos)


def reader_qos(name: str, lockstep: bool) -> QoSProfile:
    """Return the QoS a node of the loop subscribes a topic with (see the contract)."""
    return to_rclpy(contract.reader_qos(name, lockstep))


STATE_QOS = to_rclpy(contract.STATE_QOS)
REFERENCE_QOS = to_rclpy(contract.REFERENCE_QOS)
COMMAND_QOS = to_rclpy(contract.COMMAND_QOS)
MONITOR_QOS = to_rclpy(contract.MONITOR_QOS)
PATH_QOS = to_rclpy(contract.PATH_QOS)
CLOCK_QOS = to_rclpy(contract.CLOCK_QOS)
DIAGNOSTICS_QOS = to_rclpy(contract.DIAGNOSTICS_QOS)


def clock_subscription_qos(offered) -> QoSProfile:
    """
    Return a ``/clock`` subscription profile that matches every offered profile.

    Reliable only if every publisher is reliable; transient-local only if every publisher is
    (then a reader that matches late still gets the tick the plant waits on); depth 1 beyond
    that would only queue old time.

    :param offered: the publishers' ``rclpy.qos.QoSProfile`` (from the graph).
    """
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=HISTORY_DEPTH if reliable else 1,
                      reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def recording_qos(durability: DurabilityPolicy) -> QoSProfile:
    """Return a monitor's or recorder's subscription QoS: reliable, deep, given durability."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORDING_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def bag_qos(profile: QoSProfile) -> QosProfile:
    """Convert an rclpy QoS profile to the bag's offered-QoS record."""
    def duration(d):
        sec, nsec = divmod(d.nanoseconds, 1_000_000_000)
        return (sec, nsec) if d.nanoseconds > 0 else (9223372036, 854775807)
    return QosProfile(
        history=profile.history.name.lower(), depth=int(profile.depth),
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline=duration(profile.deadline), lifespan=duration(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))
