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
Arriving and making progress along a path: Nav2's goal and progress checkers, and feedback.

Goal checker (ported from Nav2 Jazzy, ``nav2_controller/plugins/simple_goal_checker.cpp`` and
``stopped_goal_checker.cpp``; parameter names and defaults as there):

* the goal is reached when (x − x_g)² + (y − y_g)² ≤ ``xy_goal_tolerance``² and
  |shortest_angular_distance(θ, θ_g)| ≤ ``yaw_goal_tolerance``;
* ``stateful``: once inside the xy tolerance, xy is no longer checked until :meth:`reset`
  (the robot may drift out while it turns on the spot to the goal yaw);
* "stopped" (``StoppedGoalChecker``): in addition |w| ≤ ``rot_stopped_velocity`` and
  √(vx² + vy²) ≤ ``trans_stopped_velocity``.

Defaults: 0.25 m, 0.25 rad, stateful, 0.25 m/s, 0.25 rad/s.  Left out: Jazzy-later
``path_length_tolerance`` and ``symmetric_yaw_tolerance``.

Progress checker (``simple_progress_checker.cpp``): a baseline pose and time are set on the
first check and whenever the robot is farther than ``required_movement_radius`` (0.5 m) from
the baseline; the check fails when ``movement_time_allowance`` (10 s) has passed since the
baseline was set.  Time is an explicit argument (the node's clock), not read here.

Feedback of (robot pose, trajectory, t) — :func:`tracking_feedback`: the robot is projected
onto the curve near the reference's arc length s_r(t) (window ± ``window`` [m], so that a
path crossing itself is matched on the right branch); with s_p the projection's arc length:

* cross-track error e_c: signed distance to the curve, + = robot left of the path (Nav2's
  tracking feedback convention) [m];
* heading error e_θ = wrap(θ − θ_path(s_p)) [rad];
* along-track (timing) error e_s = s_r(t) − s_p: + = the robot is behind the schedule [m];
* distance to goal: Euclidean, robot to the goal pose [m];
* progress = s_p / L ∈ [0, 1], and the remaining length L − s_p [m].

ROS-free core: standard library and numpy.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from ismc_controller.core.geometry import wrap_angle
from ismc_controller.core.path_timing import PathTrajectory


class GoalChecker:
    """Nav2's ``SimpleGoalChecker`` / ``StoppedGoalChecker`` (module docstring); stateful."""

    def __init__(self, xy_goal_tolerance: float = 0.25, yaw_goal_tolerance: float = 0.25,
                 stateful: bool = True, trans_stopped_velocity: Optional[float] = 0.25,
                 rot_stopped_velocity: Optional[float] = 0.25) -> None:
        """
        Set the tolerances.

        :param xy_goal_tolerance: [m], ≥ 0.
        :param yaw_goal_tolerance: [rad], ≥ 0.
        :param stateful: latch the xy check once it has passed.
        :param trans_stopped_velocity: [m/s]; None = do not require stopping (Simple).
        :param rot_stopped_velocity: [rad/s]; None = do not require stopping (Simple).
        :raises ValueError: on a negative or non-finite tolerance.
        """
        for name, value in (('xy_goal_tolerance', xy_goal_tolerance),
                            ('yaw_goal_tolerance', yaw_goal_tolerance),
                            ('trans_stopped_velocity', trans_stopped_velocity),
                            ('rot_stopped_velocity', rot_stopped_velocity)):
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        self.xy_goal_tolerance = xy_goal_tolerance
        self.yaw_goal_tolerance = yaw_goal_tolerance
        self.stateful = stateful
        self.trans_stopped_velocity = trans_stopped_velocity
        self.rot_stopped_velocity = rot_stopped_velocity
        self._check_xy = True

    def reset(self) -> None:
        """Check xy again (a new goal)."""
        self._check_xy = True

    def is_goal_reached(self, x: float, y: float, theta: float, goal_x: float, goal_y: float,
                        goal_theta: float, v: float = 0.0, w: float = 0.0) -> bool:
        """
        Tell whether the robot is at the goal (and stopped).

        :param x: robot x [m].
        :param y: robot y [m].
        :param theta: robot yaw [rad].
        :param goal_x: [m].
        :param goal_y: [m].
        :param goal_theta: [rad].
        :param v: robot forward speed [m/s] (a diff-drive base has no vy).
        :param w: robot turn rate [rad/s].
        :return: True when reached.
        """
        if self._check_xy:
            dx, dy = x - goal_x, y - goal_y
            if dx * dx + dy * dy > self.xy_goal_tolerance ** 2:
                return False
            if self.stateful:
                self._check_xy = False
        if abs(wrap_angle(goal_theta - theta)) > self.yaw_goal_tolerance:
            return False
        if self.rot_stopped_velocity is not None and abs(w) > self.rot_stopped_velocity:
            return False
        if self.trans_stopped_velocity is not None and abs(v) > self.trans_stopped_velocity:
            return False
        return True


class ProgressChecker:
    """Nav2's ``SimpleProgressChecker`` (module docstring), with time passed in."""

    def __init__(self, required_movement_radius: float = 0.5,
                 movement_time_allowance: float = 10.0) -> None:
        """
        Set the radius and the allowance.

        :param required_movement_radius: [m], ≥ 0.
        :param movement_time_allowance: [s], > 0.
        :raises ValueError: on a bad value.
        """
        if not (math.isfinite(required_movement_radius) and required_movement_radius >= 0.0):
            raise ValueError('required_movement_radius must be finite and >= 0')
        if not (math.isfinite(movement_time_allowance) and movement_time_allowance > 0.0):
            raise ValueError('movement_time_allowance must be finite and > 0')
        self.required_movement_radius = required_movement_radius
        self.movement_time_allowance = movement_time_allowance
        self._baseline: Optional[tuple] = None

    def reset(self) -> None:
        """Forget the baseline (a new goal)."""
        self._baseline = None

    def check(self, x: float, y: float, now: float) -> bool:
        """
        Tell whether the robot is making progress.

        :param x: robot x [m].
        :param y: robot y [m].
        :param now: the node's clock [s].
        :return: False when it has not left a circle of the required radius within the
            allowance.
        """
        if self._baseline is None or math.hypot(x - self._baseline[0],
                                                y - self._baseline[1]) \
                > self.required_movement_radius:
            self._baseline = (x, y, now)
            return True
        return not (now - self._baseline[2] > self.movement_time_allowance)


class TrackingFeedback(NamedTuple):
    """How the robot follows the path (module docstring)."""

    cross_track_error: float    # [m], + = left of the path
    heading_error: float        # [rad], wrapped
    along_track_error: float    # [m], + = behind the schedule
    distance_to_goal: float     # [m]
    progress: float             # [1], 0 at the start, 1 at the goal
    remaining_length: float     # [m]


def tracking_feedback(x: float, y: float, theta: float, trajectory: PathTrajectory, t: float,
                      window: Optional[float] = 2.0) -> TrackingFeedback:
    """
    Return the feedback quantities of a robot pose against a path at time t.

    :param x: robot x [m].
    :param y: robot y [m].
    :param theta: robot yaw [rad].
    :param trajectory: the path.
    :param t: time on the path's clock [s].
    :param window: search for the nearest point within ± this of the reference's arc length
        [m]; None = the whole path (O(n)).
    :return: the feedback.
    """
    s_reference = trajectory.arc_length_at(t)
    nearest = trajectory.project(x, y, s_reference, window)
    goal = trajectory.goal
    length = trajectory.length
    return TrackingFeedback(nearest.cross_track, wrap_angle(theta - nearest.theta),
                            s_reference - nearest.s, math.hypot(goal.x - x, goal.y - y),
                            min(1.0, max(0.0, nearest.s / length)),
                            max(0.0, length - nearest.s))
