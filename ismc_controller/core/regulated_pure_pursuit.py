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

r"""
Regulated Pure Pursuit, ported from Nav2 Jazzy (nav2_regulated_pure_pursuit_controller).

Source (the ``jazzy`` branch of ros-navigation/navigation2), ported function by function:
``src/regulated_pure_pursuit_controller.cpp`` (``computeVelocityCommands``,
``getLookAheadDistance``, ``shouldRotateToPath``, ``shouldRotateToGoalHeading``,
``rotateToHeading``, ``applyConstraints``), ``include/.../regulation_functions.hpp``
(namespace ``heuristics``: ``curvatureConstraint``, ``approachVelocityScalingFactor``,
``approachVelocityConstraint``), ``src/parameter_handler.cpp`` (names and defaults).  The
look-ahead geometry (carrot, κ = 2·y_L/L², plan pruning) is :mod:`.pure_pursuit`'s.

One step (v_d = |vr(t)|, the reference's speed, in place of Nav2's ``desired_linear_vel``,
so that every law of the comparison drives at the same speed):

1. L = ``lookahead_dist``; with ``use_velocity_scaled_lookahead_dist``:
   L = clamp(|v_meas|·``lookahead_time``, ``min_lookahead_dist``, ``max_lookahead_dist``).
2. carrot at L, κ_L = 2·y_L/L²; κ_reg = κ_L, or with ``use_fixed_curvature_lookahead`` the
   curvature of a second carrot at ``curvature_lookahead_dist`` (that carrot also decides
   rotate-to-path).
3. Rotate to the goal heading when |carrot| < ``xy_goal_tolerance`` (latched with
   ``stateful`` until reset): v = 0, w toward the goal's yaw; else rotate to the path when
   |atan2(y_c, x_c)| > ``rotate_to_heading_min_angle``: v = 0, w toward the carrot.  Both
   (``rotateToHeading``): w = sign(α)·``rotate_to_heading_angular_vel``, clamped to
   w_meas ± ``max_angular_accel``·T, then |w| ≤ √(2·``max_angular_accel``·|α|).
4. Otherwise regulate (``applyConstraints``)::

       v1 = v_d·(1 − |r − r_min|/r_min)  if r = |1/κ_reg| < r_min,  else v_d     (curvature)
       v2 = max(v1, ``regulated_linear_scaling_min_speed``)
       v3 = min(v2, max(v2·f, ``min_approach_linear_velocity``))               (approach)
            f = ‖goal‖/d_a if the remaining path length < d_a, else 1
       v  = clamp(|v3|, 0, v_d),   w = v·κ_reg

   with r_min = ``regulated_linear_scaling_min_radius``, d_a = ``approach_velocity_scaling_dist``
   and ‖goal‖ the Euclidean distance robot → last point of the path.

Where this port differs from Nav2, and why:

* v_meas, w_meas (Nav2: the odometry twist) are the law's own last command (0 after a reset):
  the interface carries the pose only.  T = 1/``controller_frequency`` as in Nav2 (not dt).
* The remaining-length test of the approach scaling applies only when the sampled path
  reaches the reference's end (an endless trajectory never approaches a goal); Nav2's plan,
  cut at the costmap's edge, has the same effect away from the goal.
* Left out (no costmap and no obstacles here): cost-regulated scaling (free space: the
  factor is 1), collision detection, reversing, cancel deceleration, transform tolerance.

Units: distances [m], speeds [m/s], angles [rad], angular speeds [rad/s], angular
acceleration [rad/s²], time [s].  Defaults are Nav2 Jazzy's ``parameter_handler.cpp`` (and
the goal checker's 0.25 m for ``xy_goal_tolerance``).

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Tuple

from ismc_controller.core.law_interface import (LawOutput, ReferenceWindow, sample_path,
                                                SteppedLaw)
from ismc_controller.core.parameters import spec
from ismc_controller.core.pure_pursuit import (calculate_curvature, check_params,
                                               lookahead_point, path_in_robot_frame,
                                               PursuitDetail, RobotFramePath)
import numpy as np

Vector3 = Tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class RegulatedPurePursuitParams:
    """Parameter table of RPP: Nav2 Jazzy's names and defaults (module docstring)."""

    lookahead_dist: float = spec(0.6, 'Look-ahead distance when not velocity-scaled.', 'm',
                                 minimum=0.01, maximum=100.0)
    min_lookahead_dist: float = spec(0.3, 'Lower bound of the velocity-scaled look-ahead.',
                                     'm', minimum=0.01, maximum=100.0)
    max_lookahead_dist: float = spec(0.9, 'Upper bound of the velocity-scaled look-ahead.',
                                     'm', minimum=0.01, maximum=100.0)
    lookahead_time: float = spec(1.5, 'Velocity-scaled look-ahead: L = |v|·lookahead_time.',
                                 's', minimum=0.0, maximum=100.0)
    use_velocity_scaled_lookahead_dist: bool = spec(False, 'Scale the look-ahead with the '
                                                    'speed.')
    rotate_to_heading_angular_vel: float = spec(1.8, 'Angular speed of a rotation on the '
                                                'spot.', 'rad/s', minimum=0.0, maximum=100.0)
    use_rotate_to_heading: bool = spec(True, 'Rotate on the spot toward the path or the '
                                       'goal heading.')
    rotate_to_heading_min_angle: float = spec(0.785, 'Angle to the carrot above which the '
                                              'robot rotates on the spot.', 'rad',
                                              minimum=0.0, maximum=math.pi)
    max_angular_accel: float = spec(3.2, 'Angular acceleration limit of rotations on the '
                                    'spot.', 'rad/s^2', minimum=1e-6, maximum=1e4)
    min_approach_linear_velocity: float = spec(0.05, 'Lowest speed of the approach to the '
                                               'goal.', 'm/s', minimum=0.0, maximum=100.0)
    approach_velocity_scaling_dist: float = spec(0.6, 'Remaining path length below which '
                                                 'the approach scaling acts.', 'm',
                                                 minimum=1e-6, maximum=1e3)
    use_regulated_linear_velocity_scaling: bool = spec(True, 'Slow down in tight turns.')
    regulated_linear_scaling_min_radius: float = spec(0.90, 'Turning radius below which '
                                                      'the speed is scaled down.', 'm',
                                                      minimum=1e-6, maximum=1e3)
    regulated_linear_scaling_min_speed: float = spec(0.25, 'Lowest speed the regulation '
                                                     'leaves.', 'm/s', minimum=0.0,
                                                     maximum=100.0)
    use_fixed_curvature_lookahead: bool = spec(False, 'Regulate on the curvature of a '
                                               'carrot at curvature_lookahead_dist.')
    curvature_lookahead_dist: float = spec(0.6, 'Distance of the curvature carrot.', 'm',
                                           minimum=0.01, maximum=100.0)
    interpolate_curvature_after_goal: bool = spec(False, 'Extend the path past the goal '
                                                  'for the curvature carrot.')
    stateful: bool = spec(True, 'Once the goal is within tolerance, keep rotating to its '
                          'heading until reset.')
    xy_goal_tolerance: float = spec(0.25, "Goal distance of the rotation to the goal's "
                                    "heading (Nav2: the goal checker's).", 'm',
                                    minimum=0.0, maximum=100.0)
    controller_frequency: float = spec(20.0, 'Nav2 controller_server rate; 1/it is the '
                                       'period of the acceleration limit.', 'Hz',
                                       minimum=0.1, maximum=1e4)
    path_resolution: float = spec(0.05, 'Spacing of the reference samples the law reads as '
                                  'its path.', 'm', minimum=1e-3, maximum=1.0)
    max_robot_pose_search_dist: float = spec(1.5, 'How far behind and ahead of the '
                                             "reference's present point the closest point "
                                             'is searched.', 'm', minimum=0.0, maximum=1e3)

    def extra_checks(self) -> list:
        """Cross-field check: the look-ahead bounds must be ordered."""
        if self.min_lookahead_dist > self.max_lookahead_dist:
            return [f'min_lookahead_dist: {self.min_lookahead_dist} exceeds '
                    f'max_lookahead_dist {self.max_lookahead_dist}']
        return []


def curvature_constraint(raw_linear_vel: float, curvature: float, min_radius: float) -> float:
    """
    ``heuristics::curvatureConstraint``: v·(1 − |r − r_min|/r_min) when r = |1/κ| < r_min.

    :param raw_linear_vel: v [m/s].
    :param curvature: κ [1/m].
    :param min_radius: r_min [m].
    :return: the regulated speed [m/s].
    """
    radius = math.inf if curvature == 0.0 else abs(1.0 / curvature)
    if radius < min_radius:
        return raw_linear_vel * (1.0 - abs(radius - min_radius) / min_radius)
    return raw_linear_vel


def approach_velocity_scaling_factor(path: RobotFramePath, scaling_dist: float) -> float:
    """
    ``heuristics::approachVelocityScalingFactor``: ‖goal‖/d_a once the path left is < d_a.

    :param path: the path in the robot frame (its last point is the goal if it reaches it).
    :param scaling_dist: d_a [m].
    :return: the factor (1 away from the goal).
    """
    if not path.reaches_end:
        return 1.0
    remaining = float(np.sum(np.hypot(*np.diff(path.xy, axis=0).T))) if len(path.xy) > 1 \
        else 0.0
    if remaining < scaling_dist:
        return math.hypot(path.xy[-1, 0], path.xy[-1, 1]) / scaling_dist
    return 1.0


def approach_velocity_constraint(constrained_linear_vel: float, path: RobotFramePath,
                                 min_approach_velocity: float, scaling_dist: float) -> float:
    """
    ``heuristics::approachVelocityConstraint``: min(v, max(v·f, v_min_approach)).

    :param constrained_linear_vel: v [m/s].
    :param path: the path in the robot frame.
    :param min_approach_velocity: [m/s].
    :param scaling_dist: d_a [m].
    :return: the speed [m/s].
    """
    approach = constrained_linear_vel * approach_velocity_scaling_factor(path, scaling_dist)
    return min(constrained_linear_vel, max(approach, min_approach_velocity))


def rotate_to_heading(angle: float, current_w: float, params: RegulatedPurePursuitParams
                      ) -> float:
    """
    ``rotateToHeading``: the angular speed of a rotation on the spot by ``angle``.

    :param angle: α, the angle still to turn [rad].
    :param current_w: the present angular speed [rad/s].
    :param params: the table (angular speed, acceleration, controller period).
    :return: w [rad/s] (v is 0).
    """
    sign = 1.0 if angle > 0.0 else -1.0
    period = 1.0 / params.controller_frequency
    step = params.max_angular_accel * period
    w = min(max(sign * params.rotate_to_heading_angular_vel, current_w - step),
            current_w + step)
    to_stop = math.sqrt(2.0 * params.max_angular_accel * abs(angle))
    return sign * to_stop if abs(w) > to_stop else w


def apply_constraints(desired: float, curvature: float, path: RobotFramePath,
                      params: RegulatedPurePursuitParams) -> float:
    """
    ``applyConstraints`` without the cost term (free space): the regulated linear speed.

    :param desired: v_d [m/s], ≥ 0.
    :param curvature: κ_reg [1/m].
    :param path: the path in the robot frame.
    :param params: the table.
    :return: v [m/s] in [0, v_d].
    """
    v = desired
    if params.use_regulated_linear_velocity_scaling:
        v = curvature_constraint(desired, curvature, params.regulated_linear_scaling_min_radius)
    v = max(v, params.regulated_linear_scaling_min_speed)
    v = approach_velocity_constraint(v, path, params.min_approach_linear_velocity,
                                     params.approach_velocity_scaling_dist)
    return min(max(abs(v), 0.0), desired)


class RegulatedPurePursuit(SteppedLaw):
    """Nav2 Jazzy's RPP at the reference's speed (module docstring); ``step`` as every law."""

    def __init__(self, params: Optional[RegulatedPurePursuitParams] = None) -> None:
        """
        Create the law.

        :param params: the parameter table; defaults are Nav2 Jazzy's.
        :raises ParameterError: if the table is invalid.
        """
        params = params if params is not None else RegulatedPurePursuitParams()
        check_params(params, RegulatedPurePursuitParams, 'regulated_pure_pursuit parameters')
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Forget the last command and the goal latch; the next step ignores its dt."""
        super().reset()
        self._reached_xy_tolerance = False

    def lookahead_distance(self, speed: float) -> float:
        """
        ``getLookAheadDistance``: L, velocity-scaled or fixed.

        :param speed: |v| [m/s].
        :return: L [m].
        """
        params = self.params
        if not params.use_velocity_scaled_lookahead_dist:
            return params.lookahead_dist
        return min(max(abs(speed) * params.lookahead_time, params.min_lookahead_dist),
                   params.max_lookahead_dist)

    def command(self, pose: Vector3, window: ReferenceWindow, dt: float) -> LawOutput:
        """Return (v, w, PursuitDetail) for one checked sample (:meth:`SteppedLaw.step`)."""
        params = self.params
        measured = self._last if self._last is not None else LawOutput(0.0, 0.0, None)
        lookahead = self.lookahead_distance(measured.v)
        reach = params.max_robot_pose_search_dist
        ahead = reach + max(lookahead, params.curvature_lookahead_dist)
        path = path_in_robot_frame(pose, sample_path(window, reach, ahead,
                                                     params.path_resolution))
        carrot = lookahead_point(path.xy, lookahead)
        curvature = calculate_curvature(carrot)
        direction_carrot = carrot
        if params.use_fixed_curvature_lookahead:
            direction_carrot = lookahead_point(path.xy, params.curvature_lookahead_dist,
                                               params.interpolate_curvature_after_goal)
            curvature = calculate_curvature(direction_carrot)
        desired = abs(window.current.v)
        reached = self._reached_xy_tolerance
        if params.use_rotate_to_heading:
            near_goal = math.hypot(carrot[0], carrot[1]) < params.xy_goal_tolerance
            reached = (reached or near_goal) if params.stateful else near_goal
        angle_to_path = math.atan2(direction_carrot[1], direction_carrot[0])
        rotating = True
        if params.use_rotate_to_heading and reached:
            v, w = 0.0, rotate_to_heading(float(path.yaw[-1]), measured.w, params)
        elif params.use_rotate_to_heading and \
                abs(angle_to_path) > params.rotate_to_heading_min_angle:
            v, w = 0.0, rotate_to_heading(angle_to_path, measured.w, params)
        else:
            rotating = False
            v = apply_constraints(desired, curvature, path, params)
            w = v * curvature
        self._reached_xy_tolerance = reached
        return LawOutput(v, w, PursuitDetail(carrot, lookahead, curvature, rotating))
