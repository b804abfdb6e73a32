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
The path ahead for the laws that look ahead: ``reference_path`` in, a reference window out.

Thin adapter for the controller node when ``controller.law`` is ``pure_pursuit``,
``regulated_pure_pursuit`` or ``mppi`` (:mod:`ismc_controller.core.node_law`):

Subscribes ``reference_path`` (nav_msgs/Path; reliable, transient-local, depth 1, as the
reference publisher offers it).  Its poses are stamped on the run's clock at the times the
reference passes them (the reference publisher re-publishes the preview of an endless curve
every quarter ``path_duration``, so the path ahead is always there): each message becomes a
:class:`~ismc_controller.core.law_interface.SampledReference` of its poses
(:func:`~ismc_controller.core.law_interface.path_rows`: headings through the quaternion, v and
w from the poses' differences), replacing the one before.  Its last pose is a goal only with
``path_following`` on (the node then follows a path to its goal); otherwise the path is a
preview of an endless reference and has none.  A message that cannot be used (fewer than two
poses, stamps not increasing, NaN) is refused with a log, the current path kept.  In
lock-step the node's steps wait for the first path (as they wait for their reference); in real
time a step before it sees the present sample's own arc.
"""

from __future__ import annotations

from typing import Callable, Optional

from ismc_controller.core.geometry import planar_yaw
from ismc_controller.core.law_interface import path_rows, ReferenceWindow, SampledReference
from ismc_controller.core.timing import seconds
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.ros.qos import to_rclpy
from ismc_controller.system import contract
from nav_msgs.msg import Path
from rclpy.node import Node


class PathPreview:
    """The latest ``reference_path`` as a reference source (module docstring)."""

    def __init__(self, node: Node, goal: bool,
                 on_first_path: Optional[Callable[[], None]] = None) -> None:
        """
        Subscribe ``reference_path``.

        :param node: the controller node.
        :param goal: whether a path's last pose is its goal (``path_following`` on).
        :param on_first_path: called once the first usable path has come (in lock-step the
            node's steps wait for it: a step without the path ahead would not be the
            ROS-free loop's).
        """
        self._node = node
        self._goal = goal
        self._on_first_path = on_first_path
        self.source: Optional[SampledReference] = None
        self.paths = 0
        node.create_subscription(Path, contract.REFERENCE_PATH, self._on_path,
                                 to_rclpy(contract.PATH_QOS))

    def _on_path(self, message: Path) -> None:
        poses = message.poses
        try:
            rows = path_rows(
                [seconds(p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec)
                 for p in poses],
                [p.pose.position.x for p in poses], [p.pose.position.y for p in poses],
                [planar_yaw(p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                            p.pose.orientation.w) for p in poses])
            self.source = SampledReference(rows, goal=self._goal)
        except ValueError as exc:
            self._node.get_logger().error(f'reference_path refused for the look-ahead law, '
                                          f'the current path kept: {exc}')
            return
        self.paths += 1
        if self.paths == 1 and self._on_first_path is not None:
            self._on_first_path()

    def window(self, t: float, current: ReferenceSample) -> Optional[ReferenceWindow]:
        """
        Return the reference seen at t [s] on the run's clock, or None before any path.

        :param t: the law's time (the odometry stamp, or the predicted law time) [s].
        :param current: the reference the node has for t (its present sample: the path's
            poses give the path ahead).
        """
        return None if self.source is None else ReferenceWindow(self.source, t, current)
