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
Intruders on the domain: a second publisher on ``odom`` or ``cmd_vel``, seen by the controller.

Another node driving the same robot, or a stale simulator still publishing odometry, would mix
its messages into the loop.  Two signs, both watched:

* **the graph**: more than one publisher of ``odom``, or a publisher of ``cmd_vel`` other than
  this controller (:meth:`IntruderWatch.graph_intruders`, checked once a second on the steady
  clock; reported in ``/diagnostics`` with the intruding nodes' names, logged, counted);
* **the stamps**: an odometry message with the stamp of one of the last
  :data:`~ismc_controller.core.faults.REMEMBERED_STAMPS` (1000) messages but another pose is a
  second source stepping on the same clock (:meth:`IntruderWatch.conflicts`; a frozen sensor
  repeats the pose too; the two sources' messages may interleave in any order, lagging by
  many steps).  Counted (``conflicting_odom``) and logged; in lock-step **refused**: since
  either message may be the intruder's, the controller holds the robot (zero command, law
  reset, diagnostics ERROR) until no conflict has been seen for ``guard_clear_time`` of
  stamps, then tracking restarts with s(t0) = 0 — nothing of the second source is mixed in
  (:meth:`IntruderWatch.refuses`).
  The ROS-free model of this is in :mod:`ismc_controller.system.fault_simulation`.

A killed process's publisher can stay in the graph until its DDS lease expires, so the graph
alone only reports; the refusal acts on the messages themselves.  A lock-step simulator
restarted within 5 s of its start repeats stamps with other poses and is held like an
intruder until its stamps are new again (safe; a longer run's restart is a time jump back).

The fault relay (``faults/odom``, ``faults/cmd_vel``) is the one sanctioned middleman: its
topics are what the remapped controller sees, so it is no intruder.
"""

from __future__ import annotations

from typing import Dict, List, Optional, Tuple

from ismc_controller.core.faults import stamp_conflict
from rclpy.node import Node


class IntruderWatch:
    """
    Watches one controller's ``odom`` and ``cmd_vel`` for a second source.

    :param node: the controller node.
    :param odom: the (unresolved) name it subscribes odometry on.
    :param cmd_vel: the (unresolved) name it publishes commands on.
    :param counters: the node's counters (its diagnostics): ``conflicting_odom`` and
        ``graph_intruders`` are added to them.
    """

    def __init__(self, node: Node, odom: str, cmd_vel: str, counters: Dict[str, int]) -> None:
        """Resolve the names; nothing is seen yet."""
        self._node = node
        self._odom = node.resolve_topic_name(odom)
        self._cmd_vel = node.resolve_topic_name(cmd_vel)
        self._recent: Dict[int, Tuple[float, float, float]] = {}
        self._since: Optional[int] = None   # stamp of the last conflict, while holding
        self.intruders: List[str] = []
        self.counters = counters
        counters.update(conflicting_odom=0, graph_intruders=0)

    @property
    def holding(self) -> bool:
        """Return True while the lock-step controller holds the robot for a conflict."""
        return self._since is not None

    def refuses(self, stamp: int, pose: Tuple[float, float, float], lockstep: bool,
                clear_time: float) -> bool:
        """
        Tell whether an odometry message must not be used (see the module docstring).

        :param stamp: its stamp [ns].
        :param pose: its pose.
        :param lockstep: whether the controller is in lock-step (real time only counts).
        :param clear_time: how long [s] of stamps without conflict ends the hold.
        """
        if self.conflicts(stamp, pose):
            self.counters['conflicting_odom'] += 1
            self._node.get_logger().error(
                f'odometry stamped {stamp * 1e-9:.3f} s twice with two poses: a second odom '
                'source' + (' — robot held' if lockstep else ''), throttle_duration_sec=1.0)
            if lockstep:
                self._since = stamp
            return lockstep
        if self._since is None:
            return False
        if (stamp - self._since) * 1e-9 < clear_time:
            return True
        self._since = None
        self._node.get_logger().info('no second odometry source any more: tracking restarts')
        return False

    def graph_intruders(self) -> List[str]:
        """Return the extra publishers in the graph, one line each (and keep them)."""
        me = (self._node.get_name(), self._node.get_namespace())
        found = []
        odom = self._node.get_publishers_info_by_topic(self._odom)
        if len(odom) > 1:
            names = ', '.join(sorted(_name(info) for info in odom))
            found.append(f'{len(odom)} publishers of {self._odom}: {names}')
        others = [info for info in self._node.get_publishers_info_by_topic(self._cmd_vel)
                  if (info.node_name, info.node_namespace) != me]
        if others:
            names = ', '.join(sorted(_name(info) for info in others))
            found.append(f'another publisher of {self._cmd_vel}: {names}')
        self.intruders = found
        return found

    def conflicts(self, stamp: int, pose: Tuple[float, float, float]) -> bool:
        """Return True when a recent message had this stamp and another pose."""
        return stamp_conflict(self._recent, stamp, pose)


def _name(info) -> str:
    namespace = info.node_namespace.rstrip('/')
    return f'{namespace}/{info.node_name}'
