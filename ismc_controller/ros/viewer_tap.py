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
Viewer taps: a decimated copy of a loop topic, decimated before the transport.

A viewer that subscribed the loop's topics themselves was one more reader of every writer of
the loop: measured with a client on every channel of ``ismc_foxglove``, a lock-step run went at
0.75–0.79× of its speed without a viewer, whatever the bridge's priority, because every sample
still reached the bridge, which then dropped all but 50 per second.  DDS would drop them at
the writer with a time-based filter, which Fast DDS does not implement.

So each node publishes, beside each loop topic ``T``, a tap ``viewer/T`` of the same type: the
same bytes, at most :data:`~ismc_controller.system.contract.VIEWER_RATE` per wall-clock second,
and only while the tap has a subscriber — checked at most at that rate, so a run without a
viewer pays one clock read and one comparison per message.  Best effort, depth 1, volatile: a
viewer never makes the node wait or repair.  The bridge reads the taps (and falls back to the
topic itself in a graph whose nodes have none).
"""

from __future__ import annotations

import time
from typing import Callable, Union

from ismc_controller.system import contract
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: The taps' QoS: a viewer wants the newest sample, never a backlog.
TAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.VOLATILE)


class ViewerTap:
    """The decimated copy ``viewer/<topic>`` of one loop topic (see the module docstring)."""

    def __init__(self, node: Node, msg_type, topic: str,
                 rate: float = contract.VIEWER_RATE, clock=time.monotonic) -> None:
        """
        Create the tap's publisher.

        :param node: the node that publishes ``topic``.
        :param msg_type: the topic's message type.
        :param topic: the loop topic (relative, as the node names it).
        :param rate: at most this many messages per second [Hz].
        :param clock: the wall clock [s] (a test's fake).
        """
        self._publisher = node.create_publisher(msg_type, contract.viewer_topic(topic),
                                                TAP_QOS)
        self._period = 1.0 / rate
        self._clock = clock
        self._next = 0.0
        self.published = 0

    def offer(self, data: Union[bytes, Callable[[], bytes]]) -> None:
        """
        Publish ``data`` (CDR bytes, or a function that makes them) if a copy is due.

        Due: at least ``1 / rate`` since the last look, and a subscriber on the tap.
        """
        now = self._clock()
        if now < self._next:
            return
        self._next = now + self._period
        if self._publisher.get_subscription_count() < 1:
            return
        self._publisher.publish(data() if callable(data) else data)
        self.published += 1
