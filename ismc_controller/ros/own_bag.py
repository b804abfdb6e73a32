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
A node's own bag: every message it publishes on a topic of the run, written to an MCAP file.

Recording with a recorder process puts one more reliable reader on each of the loop's
topics: every writer of the loop sends each sample once more, keeps it until that reader
has acknowledged it, and repairs what the reader missed.  In a real-time fleet on two cores
that is what held the loop back (README, "Real-time fleets": the plants of a recorded
4-robot fleet ran 1587-1760 of 2000 steps; with the recorder's readers best effort, which
loses samples, 1985-1997).  A node's own bag costs the loop no DDS traffic at all: the
node writes the CDR bytes it publishes (they are bytes already, :mod:`.wire`) to its own
file, in its own process.  ``ismc_run --record-in-nodes`` gives each node an ``own_bag``
and merges the files into the run's bag after the run
(:func:`ismc_controller.bag.merge.merge_bags`).

* **What**: the publishers a node creates on the recorder's default topics
  (:data:`contract.TOPICS`: the loop, the internals, ``/clock``, ``/diagnostics``); not its
  viewer taps, parameter events or ``/rosout``.  Channel: the publisher's full topic name
  (namespace and remaps applied), its type and the QoS it offers.
* **When** (``log_time`` = ``publish_time``): off sim time, the time of publishing on the
  wall clock (``time.time_ns()``, CLOCK_REALTIME: the recorder's clock off sim time; a
  recorder logs receipt, later by the transport's latency).  With ``use_sim_time``, the sim
  time the message belongs to: a ``/clock`` its value, a message with a header its stamp,
  any other (``Twist``) the later of the node's clock and the last time this bag logged.
  In lock-step that is what a recorder following the recorded ``/clock`` logs (the time of
  the step), without the lag of this node's time source (depth 1, its own reader): the log
  times of a lock-step run's bag equal the recorder's (``test_own_bag``).
* **Loss**: the file is finished when the node is destroyed; every ``flush_period`` (0.5 s,
  wall) the open chunk is written, so a SIGKILL loses at most that much and the merge
  recovers the rest (:func:`ismc_controller.bag.recover.recover`).
"""

from __future__ import annotations

import pathlib
import struct
import time
from typing import Optional

from ismc_controller.bag.writer import BagWriter
from ismc_controller.ros import wire
from ismc_controller.ros.conversions import clock_reader
from ismc_controller.ros.qos import bag_qos
from ismc_controller.system import contract
from rclpy.clock import Clock, ClockType
from rclpy.serialization import serialize_message

#: [s] wall-clock period of writing the open chunk (a SIGKILL loses at most this much).
FLUSH_PERIOD = 0.5

#: The metadata record an own bag holds: which node wrote it.
OWN_BAG_RECORD = 'ismc_own_bag'


def type_name_of(msg_type) -> str:
    """Return ``pkg/msg/Type`` of a generated message class."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


class OwnBag:
    """One node's own bag: the file, its channels and the clock it logs on."""

    def __init__(self, node, path: str, flush_period: float = FLUSH_PERIOD) -> None:
        """Create the file (replacing an old one) and the node's flush timer."""
        pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.writer = BagWriter(path, overwrite=True)
        self.writer.add_metadata(OWN_BAG_RECORD, {
            'node': node.get_fully_qualified_name(), 'namespace': node.get_namespace()})
        self._node = node
        self._now_ns = clock_reader(node.get_clock())  # [ns] the node's clock now
        self._sim_time = bool(node.get_parameter('use_sim_time').value)
        self._clock_topic = node.resolve_topic_name(contract.CLOCK)
        self._last: int = 0   # the last log time [ns] (sim time)
        self._timer = node.create_timer(flush_period, self.flush,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def log_time(self, data: bytes, kind: str) -> int:
        """Return the log time of ``data`` published now [ns] (``kind``: see :meth:`tap`)."""
        if not self._sim_time:
            return time.time_ns()
        if kind == 'clock':
            value = wire.read_clock(data)
        elif kind == 'stamped':
            sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
            value = sec * 1_000_000_000 + nanosec
        else:
            value = max(self._now_ns(), self._last)
        self._last = max(self._last, value)
        return value

    def tap(self, publisher, msg_type) -> 'OwnBagPublisher':
        """Return ``publisher`` with every message it publishes written to this bag too."""
        topic = publisher.topic_name
        self.writer.add_topic(topic, type_name_of(msg_type), [bag_qos(publisher.qos_profile)])
        fields = list(msg_type.get_fields_and_field_types())
        kind = 'clock' if topic == self._clock_topic else \
            'stamped' if fields[:1] == ['header'] else 'other'
        return OwnBagPublisher(publisher, self, topic, kind)

    def write(self, topic: str, data: bytes, kind: str) -> None:
        """Write one message published on ``topic``."""
        now = self.log_time(data, kind)
        self.writer.write(topic, data, now, now)

    def flush(self) -> None:
        """Write the open chunk (the flush timer's callback)."""
        if not self.writer.closed:
            self.writer.flush()

    def close(self) -> None:
        """Finish the file (summary, statistics, rosbag2 metadata)."""
        self._timer.cancel()
        if not self.writer.closed:
            self.writer.close()
            total = sum(self.writer.message_counts().values())
            self._node.get_logger().info(f'wrote {total} published messages to {self.path}')


class OwnBagPublisher:
    """A publisher whose messages also go to its node's own bag; otherwise the publisher."""

    __slots__ = ('_publisher', '_bag', '_topic', '_kind')

    def __init__(self, publisher, bag: OwnBag, topic: str, kind: str) -> None:
        self._publisher, self._bag, self._topic, self._kind = publisher, bag, topic, kind

    def publish(self, msg) -> None:
        """Write the message's CDR bytes to the bag, then publish them."""
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        self._bag.write(self._topic, data, self._kind)
        self._publisher.publish(data)

    def __getattr__(self, name):
        return getattr(self._publisher, name)


class OwnBagNode:
    """
    Node mixin (before ``Node`` in the bases): the node's own bag of what it publishes.

    With :meth:`open_own_bag` called, the node's publishers on the run's topics write what
    they publish to its own bag.  Call :meth:`open_own_bag` after the parameters are read
    and before the publishers are created; :meth:`destroy_node` finishes the file (after
    ``on_shutdown``'s last command).
    """

    own_bag: Optional[OwnBag] = None

    def open_own_bag(self, path: str) -> None:
        """Start the node's own bag at ``path`` ('' : none)."""
        if path:
            self.own_bag = OwnBag(self, path)
            self.get_logger().info(f'writing what this node publishes to {path}')

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """Create the publisher; on a run topic with an own bag, the tapped one."""
        publisher = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        if self.own_bag is None or topic not in contract.TOPICS:
            return publisher
        return self.own_bag.tap(publisher, msg_type)

    def destroy_node(self):
        """Finish the own bag, then destroy the node."""
        if self.own_bag is not None:
            self.own_bag.close()
        return super().destroy_node()
