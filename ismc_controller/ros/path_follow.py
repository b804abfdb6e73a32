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
The controller's path supervision on the ROS side: ``reference_path`` in, feedback out.

Thin adapter over :class:`ismc_controller.core.path_supervisor.PathSupervisor` for the
controller node (its ``path_following`` parameter):

Subscribes ``reference_path`` (nav_msgs/Path; reliable, transient-local, depth 1, as the
reference publisher offers it): each message is the path followed from then on (the goal is
its last pose); the checkers restart.  A path that cannot be used (fewer than two distinct
poses, NaN) is refused with a log and the current one kept.
Publishes per control step, stamped with the odometry it answers (Vector3Stamped, in the
path's frame; layouts in :mod:`ismc_controller.system.contract`): ``ismc/path_tracking``
(along-track, cross-track, heading error) and ``ismc/path_progress`` (distance to the goal,
progress, state).  The state and its reason go into the controller's ``/diagnostics`` status
(:meth:`PathFollow.diagnostic`): an abort is ERROR, the others OK.
"""

from __future__ import annotations

from typing import Dict, Optional, Tuple

from geometry_msgs.msg import Vector3Stamped
from ismc_controller.core.geometry import planar_yaw
from ismc_controller.core.path_supervisor import (PathFollowingParams, PathPolyline,
                                                  PathState, PathSupervisor)
from ismc_controller.core.timing import seconds
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.ros import wire
from ismc_controller.ros.conversions import ERROR, OK
from ismc_controller.ros.qos import to_rclpy, topic_qos
from ismc_controller.system import contract
from nav_msgs.msg import Path
from rclpy.node import Node


class PathFollow:
    """The supervision of one controller node (module docstring)."""

    def __init__(self, node: Node, params: PathFollowingParams) -> None:
        """
        Subscribe ``reference_path`` and create the feedback publishers.

        :param node: the controller node.
        :param params: its ``path_following`` table.
        """
        self._node = node
        self.supervisor = PathSupervisor(params)
        self.paths = 0
        self._frame = 'odom'
        self._writer = wire.Vector3StampedWriter(self._frame)
        node.create_subscription(Path, contract.REFERENCE_PATH, self._on_path,
                                 to_rclpy(contract.PATH_QOS))
        self._tracking_pub = node.create_publisher(Vector3Stamped, contract.PATH_TRACKING,
                                                   topic_qos(contract.PATH_TRACKING))
        self._progress_pub = node.create_publisher(Vector3Stamped, contract.PATH_PROGRESS,
                                                   topic_qos(contract.PATH_PROGRESS))

    @property
    def state(self) -> PathState:
        """Return the current state."""
        return self.supervisor.state

    def _on_path(self, message: Path) -> None:
        poses = message.poses
        try:
            path = PathPolyline(
                [p.pose.position.x for p in poses], [p.pose.position.y for p in poses],
                [planar_yaw(p.pose.orientation.x, p.pose.orientation.y,
                            p.pose.orientation.z, p.pose.orientation.w) for p in poses])
        except ValueError as exc:
            self._node.get_logger().error(f'reference_path refused, the current path kept: '
                                          f'{exc}')
            return
        if message.header.frame_id != self._frame:
            self._frame = message.header.frame_id
            self._writer = wire.Vector3StampedWriter(self._frame)
        before = self.supervisor.state
        self.supervisor.set_path(path)
        self.paths += 1
        self._node.get_logger().info(
            f'path {self.paths}: {path.length:.2f} m to the goal '
            f'({path.goal[0]:.3f}, {path.goal[1]:.3f}, {path.goal[2]:.3f} rad); following'
            + ('' if before is PathState.NO_PATH else f' (was {before.label})'))

    def holds(self, stamp: int, pose: Tuple[float, float, float],
              twist: Tuple[float, float], reference: ReferenceSample) -> bool:
        """
        Supervise one step, publish its feedback, and tell whether to hold a zero command.

        :param stamp: the odometry stamp [ns].
        :param pose: the robot's (x, y, θ).
        :param twist: its (v, w) from the odometry.
        :param reference: the reference of the step.
        :return: True: publish zero instead of the law's command.
        """
        decision = self.supervisor.step(seconds(stamp), pose, twist, reference)
        if decision.reason:
            logger = self._node.get_logger()
            (logger.error if decision.state is PathState.ABORTED else logger.info)(
                decision.reason + ': zero command held until a new path')
        feedback = decision.feedback
        if feedback is not None:
            pack = self._writer.pack
            self._tracking_pub.publish(pack(stamp, feedback.along_track_error,
                                            feedback.cross_track_error,
                                            feedback.heading_error))
            self._progress_pub.publish(pack(stamp, feedback.distance_to_goal,
                                            feedback.progress, float(decision.state)))
        return decision.hold

    def diagnostic(self) -> Tuple[Optional[int], Optional[str], Dict[str, str]]:
        """
        Return (level, message, values) for the controller's status.

        :return: level and message None when the path adds nothing to the status (following
            or no path: the controller's own level stands); the values always.
        """
        state, reason = self.supervisor.state, self.supervisor.reason
        values = {'path_state': state.label, 'paths': str(self.paths),
                  'path_reason': reason or 'none'}
        if state is PathState.ABORTED:
            return ERROR, 'path ' + reason, values
        if state is PathState.GOAL_REACHED:
            return OK, 'path ' + reason, values
        return None, None, values
