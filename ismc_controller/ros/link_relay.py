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
The link relay: a degraded network between the plant and the controller, in real time.

Thin adapter over :mod:`ismc_controller.core.link` (one :class:`DelayLine` per topic and
direction, a one-way delay in seconds and seeded loss).  Placed like the lock-step fault
relay (:mod:`ismc_controller.ros.fault_relay`): the controller is remapped
(``-r odom:=faults/odom -r cmd_vel:=faults/cmd_vel
-r sim_plant/applied_cmd:=faults/applied_cmd``, ``use_stamped_cmd_vel: true``); the relay
subscribes the plant's ``odom`` and ``sim_plant/applied_cmd`` and the controller's
``faults/cmd_vel``, and publishes each message it does not lose, unchanged (its stamp too),
``delay`` seconds later (steady clock) on the other side.

Deliveries: with ``delay`` 0 a message is published from its callback; otherwise a sender
thread sleeps until the next message is due (a condition variable, no polling), so a message
leaves within the wake-up latency of the thread (under ``SCHED_FIFO``, tens of µs) of its
due time.  The relay is part of the loop: it runs at the loop's priority
(:mod:`ismc_controller.launch.scheduling`).

It reads every line **best effort** (each source's depth), for the reason the controller reads
``odom`` best effort in real time (:data:`ismc_controller.system.contract.REAL_TIME_BEST_EFFORT`):
a reliable reader that misses one sample holds every later one until the writer's repair, and
on this machine that came as odometry 341 ms old on arrival, then the guard tripping (the
5-ms link test's first run failed so in 3 of 5 full-suite runs while its relay read reliably).  The
relay stands for a network: it loses what its seeded draw says, and must not add a stall of
its own on the local hop in front of it.  On shutdown the relay logs its counters (for
people) and writes them to ``report_file`` (JSON, for the link tool), if one is set.
"""

from __future__ import annotations

import json
import threading
import time
from typing import Dict, List, Tuple

from geometry_msgs.msg import TwistStamped
from ismc_controller.core.link import DelayLine, link_lines, LinkParams, LinkRelayNodeParams
from ismc_controller.ros.node_main import exit_process, node_help, run_node
from ismc_controller.ros.parameters import ParameterTables
from ismc_controller.ros.qos import to_rclpy, topic_qos
from ismc_controller.system import contract
from ismc_controller.system.registry import node_tables
from ismc_controller.system.tables import write_json_atomically
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

#: line → (message type, the topic it is read from, the topic it is delivered on).
ROUTES: Dict[str, Tuple[type, str, str]] = {
    'odom': (Odometry, contract.ODOM, contract.FAULTY_ODOM),
    'cmd_vel': (TwistStamped, contract.CONTROLLER_CMD_VEL, contract.CMD_VEL),
    'applied_cmd': (TwistStamped, contract.APPLIED_CMD, contract.FAULTY_APPLIED_CMD),
}
COUNTERS_LOG = 'link relay counters: '


def _qos(name: str):
    topic = contract.TOPICS.get(name) or contract.FAULT_TOPICS.get(name) \
        or contract.LINK_TOPICS[name]
    return to_rclpy(topic.qos)


def input_qos(name: str) -> QoSProfile:
    """Return the QoS the relay reads a line's source with: its own, but best effort."""
    qos = topic_qos(name) if name in contract.TOPICS else _qos(name)
    qos.reliability = ReliabilityPolicy.BEST_EFFORT
    return qos


class LinkRelay(Node):
    """Delays and drops the messages between plant and controller (one LinkParams table)."""

    def __init__(self, **kwargs) -> None:
        """Declare the link table, create the lines, the topics and the sender thread."""
        super().__init__('link_relay', **kwargs)
        tables = ParameterTables(self, node_tables('link_relay'))
        self.link: LinkParams = tables.get(LinkParams)
        self._options: LinkRelayNodeParams = tables.get(LinkRelayNodeParams)
        self.lines: Dict[str, DelayLine] = link_lines(self.link)
        self._outputs = {}
        for line, (message_type, source, target) in ROUTES.items():
            self._outputs[line] = self.create_publisher(message_type, target, _qos(target))
            self.create_subscription(message_type, source,
                                     lambda msg, line=line: self._on_message(line, msg),
                                     input_qos(source))
        self._condition = threading.Condition()
        self._running = True
        self._sender = None
        if self.link.delay > 0.0:
            self._sender = threading.Thread(target=self._send_loop, name='link-sender',
                                            daemon=True)
            self._sender.start()
        self.get_logger().info(f'link relay: one-way delay {self.link.delay * 1e3:g} ms, loss '
                               f'{100 * self.link.loss_probability:g} % (seed {self.link.seed})')

    def _on_message(self, line: str, msg) -> None:
        with self._condition:
            kept = self.lines[line].push(time.monotonic_ns(), msg)
            if kept and self._sender is not None:
                self._condition.notify()
        if kept and self._sender is None:  # no delay: on the wire at once
            self._outputs[line].publish(*self.lines[line].due(time.monotonic_ns()))

    def _send_loop(self) -> None:
        while True:
            with self._condition:
                if not self._running:
                    return
                now = time.monotonic_ns()
                due: List[Tuple[str, object]] = [(line, msg) for line, queue in self.lines.items()
                                                 for msg in queue.due(now)]
                if not due:
                    times = [t for t in (q.next_due() for q in self.lines.values())
                             if t is not None]
                    self._condition.wait(None if not times else max(0.0, (min(times) - now)
                                                                    * 1e-9))
                    continue
            for line, msg in due:
                self._outputs[line].publish(msg)

    def counters(self) -> dict:
        """Return, per line, how many messages were sent, lost, delivered and are in flight."""
        with self._condition:
            return {line: queue.counters() for line, queue in self.lines.items()}

    def on_shutdown(self) -> None:
        """Stop the sender; log the counters and write them to ``report_file``."""
        with self._condition:
            self._running = False
            self._condition.notify()
        if self._sender is not None:
            self._sender.join(timeout=1.0)
        counters = self.counters()
        self.get_logger().info(COUNTERS_LOG + json.dumps(counters, sort_keys=True))
        if self._options.report_file:
            write_json_atomically(self._options.report_file, counters)


def main(args=None) -> int:
    """Entry point of ``python -m ismc_controller.ros.link_relay``."""
    return run_node(LinkRelay, args, help_text=lambda: node_help(
        'link_relay', 'Relay odom, sim_plant/applied_cmd and cmd_vel between the plant and the '
        'controller (real time) over a degraded link: a one-way delay [s] and seeded loss.'))


if __name__ == '__main__':
    exit_process(main())
