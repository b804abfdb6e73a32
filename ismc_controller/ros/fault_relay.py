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
The fault relay: sits on ``odom`` and ``cmd_vel`` between the plant and the controller.

Thin adapter over :mod:`ismc_controller.core.faults` (the one fault table and its seeded
schedules).  The controller is remapped (``-r odom:=faults/odom -r cmd_vel:=faults/cmd_vel``,
``use_stamped_cmd_vel: true``, so each command names the odometry stamp it answers); the
relay subscribes the plant's ``odom`` and the controller's ``faults/cmd_vel``, publishes
``faults/odom`` to the controller, ``cmd_vel`` to the plant (TwistStamped stamped t_k when
``plant_stamped``) and what it injected on ``faults/injected`` (DiagnosticArray, stamped with
the step; one status per fault: name = the fault, message = the detail), so the bag holds
the faults beside their effects.

Lock-step only.  Step k: the plant's odometry q_k goes through
:class:`~ismc_controller.core.faults.OdometryPath`; the messages it delivers go to the
controller; each answer (matched by stamp) goes into
:class:`~ismc_controller.core.faults.CommandPath`; once every delivered message is answered,
the command the wheels hold over [t_k, t_k+1) goes to the plant.  A message stamped before one
already answered is not answered by a lock-step controller (its reference is gone): for those
the relay waits ``answer_timeout`` (wall) at most.  A step in which nothing reaches the
controller is answered at once with the held command (the robot's zero-order hold), so loss
never costs the plant's ``lockstep_timeout``.  Exactly the loop of
:func:`ismc_controller.system.fault_simulation.simulate_faults` (a test compares them).
A delayed message carries its own stamp and pose but the twist of the step it is delivered
in (the lock-step law does not read the twist).
"""

from __future__ import annotations

import copy
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from ismc_controller.core.faults import CommandPath, FaultParams, OdometryPath, RelayNodeParams
from ismc_controller.core.timing import period_nanoseconds
from ismc_controller.ros.conversions import ns_to_stamp, pose_from_odometry, stamp_to_ns
from ismc_controller.ros.node_main import exit_process, node_help, run_node
from ismc_controller.ros.parameters import ParameterTables
from ismc_controller.ros.qos import to_rclpy, topic_qos
from ismc_controller.system import contract
from ismc_controller.system.registry import node_tables
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node


def _fault_qos(name: str):
    return to_rclpy(contract.FAULT_TOPICS[name].qos)


class FaultRelay(Node):
    """Injects the faults of one :class:`FaultParams` table between plant and controller."""

    def __init__(self, **kwargs) -> None:
        """Declare the fault table, create the paths and the topics."""
        super().__init__('fault_relay', **kwargs)
        tables = ParameterTables(self, node_tables('fault_relay'))
        self.faults: FaultParams = tables.get(FaultParams)
        self._options: RelayNodeParams = tables.get(RelayNodeParams)
        self._period = period_nanoseconds(self._options.odom_rate)
        self._odometry = OdometryPath(self.faults, self._period)
        self._commands = CommandPath(self.faults, self._period)
        self._recorded = (0, 0)   # events of each path already published
        self._plant_type = TwistStamped if self._options.plant_stamped else Twist
        self._odom_pub = self.create_publisher(Odometry, contract.FAULTY_ODOM,
                                               _fault_qos(contract.FAULTY_ODOM))
        self._cmd_pub = self.create_publisher(self._plant_type, contract.CMD_VEL,
                                              topic_qos(contract.CMD_VEL))
        self._events_pub = self.create_publisher(DiagnosticArray, contract.INJECTED_FAULTS,
                                                 _fault_qos(contract.INJECTED_FAULTS))
        self.create_subscription(Odometry, contract.ODOM, self._on_odom,
                                 topic_qos(contract.ODOM))
        self.create_subscription(TwistStamped, contract.CONTROLLER_CMD_VEL, self._on_answer,
                                 _fault_qos(contract.CONTROLLER_CMD_VEL))
        self.create_timer(0.005, self._on_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._step: Optional[int] = None
        self._waiting: List[int] = []        # stamps delivered and not yet answered
        self._optional: List[int] = []       # of those, the ones that may stay unanswered
        self._answered_up_to: Optional[int] = None
        self._since = 0.0
        self.counters = {'steps': 0, 'delivered': 0, 'answers': 0, 'ignored_answers': 0,
                         'unanswered': 0, 'off_grid_odom': 0}
        self.get_logger().info(f'fault relay: {", ".join(self.faults.active) or "no faults"} '
                               f'(seed {self.faults.seed})')

    # --------------------------------------------------------------------------- callbacks
    def _on_odom(self, msg: Odometry) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        if stamp % self._period:
            self.counters['off_grid_odom'] += 1
            self.get_logger().warning(f'odometry stamp {stamp} ns is not a step of '
                                      f'odom_rate {self._options.odom_rate:g} Hz: ignored',
                                      throttle_duration_sec=1.0)
            return
        if self._step is not None:
            self._finish_step()  # the plant moved on (its own timeout): close the last step
        step = stamp // self._period
        o = msg.pose.pose.orientation
        deliveries = self._odometry.step(step, pose_from_odometry(msg), (o.x, o.y, o.z, o.w))
        self._step = step
        self._waiting, self._optional = [], []
        self._since = time.monotonic()
        for sample in deliveries:
            out = copy.copy(msg)
            out.header.stamp = ns_to_stamp(sample.stamp)
            out.pose.pose.position.x = float(sample.x)
            out.pose.pose.position.y = float(sample.y)
            q = out.pose.pose.orientation
            q.x, q.y, q.z, q.w = (float(c) for c in sample.quaternion)
            self._waiting.append(sample.stamp)
            if self._answered_up_to is not None and sample.stamp < self._answered_up_to:
                self._optional.append(sample.stamp)
            self.counters['delivered'] += 1
            self._odom_pub.publish(out)
        if not self._waiting:
            self._finish_step()

    def _on_answer(self, msg: TwistStamped) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        if self._step is None or stamp not in self._waiting:
            self.counters['ignored_answers'] += 1  # a watchdog zero, or a step already closed
            return
        # The controller answers in order: what was delivered before this one and is still
        # unanswered will not be answered.
        index = self._waiting.index(stamp)
        skipped = self._waiting[:index]
        self.counters['unanswered'] += len(skipped)
        self._waiting = self._waiting[index + 1:]
        self._optional = [s for s in self._optional if s in self._waiting]
        self._answered_up_to = stamp if self._answered_up_to is None \
            else max(self._answered_up_to, stamp)
        self.counters['answers'] += 1
        self._commands.send(self._step, (msg.twist.linear.x, msg.twist.angular.z))
        self._since = time.monotonic()
        if not self._waiting:
            self._finish_step()

    def _on_timer(self) -> None:
        if self._step is None or not self._waiting:
            return
        if len(self._optional) == len(self._waiting) and \
                time.monotonic() - self._since > self._options.answer_timeout:
            self.counters['unanswered'] += len(self._waiting)
            self._waiting, self._optional = [], []
            self._finish_step()

    # -------------------------------------------------------------------------- publishing
    def _finish_step(self) -> None:
        step, self._step = self._step, None
        self._waiting, self._optional = [], []
        v, w = self._commands.applied(step)
        stamp = step * self._period
        if self._plant_type is TwistStamped:
            msg = TwistStamped()
            msg.header.stamp = ns_to_stamp(stamp)
            msg.header.frame_id = 'base_link'
            twist = msg.twist
        else:
            msg = twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(w)
        self.counters['steps'] += 1
        self._publish_events(stamp)
        self._cmd_pub.publish(msg)

    def _publish_events(self, stamp: int) -> None:
        odom_seen, cmd_seen = self._recorded
        events = self._odometry.events[odom_seen:] + self._commands.events[cmd_seen:]
        self._recorded = (len(self._odometry.events), len(self._commands.events))
        if not events:
            return
        array = DiagnosticArray(status=[DiagnosticStatus(
            level=bytes([1]), name=event.fault, message=event.detail,
            hardware_id=f'step {event.step}') for event in events])
        array.header.stamp = ns_to_stamp(stamp)
        self._events_pub.publish(array)

    @property
    def injected(self) -> dict:
        """Return fault name → how many times it was injected so far."""
        counts: dict = {}
        for event in self._odometry.events + self._commands.events:
            counts[event.fault] = counts.get(event.fault, 0) + 1
        return counts


def main(args=None) -> int:
    """Entry point of ``ros2 run ismc_controller fault_relay``."""
    return run_node(FaultRelay, args, help_text=lambda: node_help(
        'fault_relay', 'Relay odom and cmd_vel between the plant and the controller (lock-step), '
        'injecting the faults of the fault table and publishing what it injected on '
        'faults/injected.'))


if __name__ == '__main__':
    exit_process(main())
