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
Pure pursuit (Coulter 1992), with the look-ahead geometry of Nav2 Jazzy's RPP.

Law (R. C. Coulter, *Implementation of the Pure Pursuit Path Tracking Algorithm*,
CMU-RI-TR-92-01, 1992): with the carrot (x_L, y_L) — the point of the path at distance L from
the robot, in the robot frame (x forward, y left) — the arc through the robot tangent to its
heading and through the carrot has the curvature

    κ = 2·y_L / L²,   L² = x_L² + y_L²          [1/m]
    v = |vr(t)|,  w = v·κ                         [m/s], [rad/s]

(a point on a circle of radius R reached by a chord of length L from a point of the same
circle, heading tangent, has y_L = L²/(2R): κ = 1/R exactly — the test's independent check).
v is the reference's speed (the job every law of the comparison does: the same speed, only the
steering differs); the path is driven forwards (Nav2's ``allow_reversing: false``), so a
reference driven backwards (vr < 0) is followed forwards at |vr|.

The geometry is Nav2 Jazzy's, nav2_regulated_pure_pursuit_controller
(``src/regulated_pure_pursuit_controller.cpp``: ``calculateCurvature``,
``getLookAheadPoint``, ``circleSegmentIntersection``; ``src/path_handler.cpp``:
``transformGlobalPlan``), ported from the jazzy branch:

* the path (the reference sampled around t, :func:`~ismc_controller.core.law_interface.
  sample_path`) is cut before its point closest to the robot (Nav2 prunes the plan there;
  at least two points are kept) and put into the robot frame;
* the carrot is the first path point at distance ≥ L, moved back along the segment from the
  previous point to the exact crossing of the circle of radius L (the closed-form
  circle–segment intersection); if no point is that far, the last point (the goal);
* κ = 2·y_L/L² if L² > 0.001 m², else 0 (``calculateCurvature``).

Symbols: L ↔ ``lookahead_dist`` [m] (Nav2's name and default 0.6 m); the sampled path's
spacing ``path_resolution`` [m] (0.05 m, the resolution of Nav2's default costmap, on which its
planners lay their poses); the search for the closest point covers
``max_robot_pose_search_dist`` [m] behind and ahead of the reference's present point (Nav2's
name; its default is half the local costmap's width, 1.5 m for the bringup's 3 m costmap).

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, Optional, Tuple

from ismc_controller.core.law_interface import (LawOutput, PathSamples, ReferenceWindow,
                                                sample_path, SteppedLaw)
from ismc_controller.core.parameters import ParameterError, spec, validate
import numpy as np

Vector2 = Tuple[float, float]
Vector3 = Tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class PurePursuitParams:
    """Parameter table of pure pursuit (names and defaults: Nav2 Jazzy RPP, see module)."""

    lookahead_dist: float = spec(0.6, 'Look-ahead distance L to the carrot (Nav2 '
                                 'lookahead_dist).', 'm', minimum=0.01, maximum=100.0)
    path_resolution: float = spec(0.05, 'Spacing of the reference samples the law reads as '
                                  'its path.', 'm', minimum=1e-3, maximum=1.0)
    max_robot_pose_search_dist: float = spec(1.5, 'How far behind and ahead of the '
                                             "reference's present point the closest point "
                                             'is searched (Nav2 max_robot_pose_search_dist).',
                                             'm', minimum=0.0, maximum=1e3)


class PursuitDetail(NamedTuple):
    """What one pure-pursuit or RPP step found."""

    carrot: Vector2                 # carrot (x_L, y_L) in the robot frame [m]
    lookahead_dist: float           # L used this step [m]
    curvature: float                # κ = 2 y_L / L² [1/m] (RPP: the regulation curvature)
    rotating_to_heading: bool       # RPP only: turning on the spot (v = 0)


def calculate_curvature(carrot: Vector2) -> float:
    """
    Nav2's ``calculateCurvature``: κ = 2·y/(x² + y²), 0 when x² + y² ≤ 0.001 m².

    :param carrot: (x, y) in the robot frame [m].
    :return: κ [1/m], + = to the left.
    """
    distance_sq = carrot[0] * carrot[0] + carrot[1] * carrot[1]
    return 2.0 * carrot[1] / distance_sq if distance_sq > 0.001 else 0.0


def circle_segment_intersection(p1: Vector2, p2: Vector2, radius: float) -> Vector2:
    """
    Nav2's ``circleSegmentIntersection``: where the segment p1→p2 crosses the circle |p| = r.

    p1 is inside the circle and p2 outside (or on it); the formula is the line–circle
    intersection (mathworld Circle-LineIntersection) with the root on the segment chosen by
    the sign of |p2|² − |p1|².

    :param p1: inner point [m].
    :param p2: outer point [m].
    :param radius: r [m].
    :return: the crossing point [m].
    """
    dx, dy = p2[0] - p1[0], p2[1] - p1[1]
    dr2 = dx * dx + dy * dy
    cross = p1[0] * p2[1] - p2[0] * p1[1]
    sign = math.copysign(1.0, (p2[0] ** 2 + p2[1] ** 2) - (p1[0] ** 2 + p1[1] ** 2))
    root = math.sqrt(max(radius * radius * dr2 - cross * cross, 0.0))
    return ((cross * dy + sign * dx * root) / dr2, (-cross * dx + sign * dy * root) / dr2)


def lookahead_point(path_xy: np.ndarray, lookahead: float,
                    interpolate_after_goal: bool = False) -> Vector2:
    """
    Nav2's ``getLookAheadPoint`` on a path in the robot frame.

    :param path_xy: shape (n, 2), n ≥ 1, from the point closest to the robot onwards [m].
    :param lookahead: L [m].
    :param interpolate_after_goal: if no point is L away, extend the last segment's direction
        to distance L (Nav2 ``interpolate_curvature_after_goal``); else take the last point.
    :return: the carrot (x, y) [m].
    """
    distances = np.hypot(path_xy[:, 0], path_xy[:, 1])
    beyond = np.flatnonzero(distances >= lookahead)
    if beyond.size == 0:
        last = (float(path_xy[-1, 0]), float(path_xy[-1, 1]))
        if interpolate_after_goal and len(path_xy) >= 2:
            heading = math.atan2(path_xy[-1, 1] - path_xy[-2, 1], path_xy[-1, 0] - path_xy[-2, 0])
            projected = (last[0] + math.cos(heading) * lookahead,
                         last[1] + math.sin(heading) * lookahead)
            return circle_segment_intersection(last, projected, lookahead)
        return last
    index = int(beyond[0])
    if index == 0:
        return (float(path_xy[0, 0]), float(path_xy[0, 1]))
    inner = (float(path_xy[index - 1, 0]), float(path_xy[index - 1, 1]))
    outer = (float(path_xy[index, 0]), float(path_xy[index, 1]))
    return circle_segment_intersection(inner, outer, lookahead)


class RobotFramePath(NamedTuple):
    """The path ahead in the robot frame, from the point closest to the robot onwards."""

    xy: np.ndarray          # (n, 2) [m], robot frame
    yaw: np.ndarray         # (n,) path heading relative to the robot, wrapped [rad]
    reaches_end: bool       # True if the last point is the reference's goal


def path_in_robot_frame(pose: Vector3, samples: PathSamples) -> RobotFramePath:
    """
    Cut the sampled path before its point closest to the robot, and express it in its frame.

    Nav2's ``transformGlobalPlan``: the closest point (first of equals) begins the plan; when
    it is the last one, the plan begins one point earlier so that two remain.

    :param pose: (x, y, θ) [m, m, rad].
    :param samples: the reference samples (:func:`sample_path`).
    :return: the path in the robot frame.
    """
    rows = samples.rows
    dx, dy = rows[:, 0] - pose[0], rows[:, 1] - pose[1]
    begin = int(np.argmin(dx * dx + dy * dy))
    if len(rows) > 1 and begin == len(rows) - 1:
        begin -= 1
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = dx[begin:], dy[begin:]
    xy = np.column_stack((c * dx + s * dy, -s * dx + c * dy))
    yaw = np.remainder(rows[begin:, 2] - pose[2] + math.pi, 2.0 * math.pi) - math.pi
    return RobotFramePath(xy, yaw, samples.reaches_end)


def check_params(params, table: type, what: str) -> None:
    """
    Refuse a parameter table of the wrong type or with a bad value.

    :param params: the candidate.
    :param table: the expected dataclass.
    :param what: a name for the message.
    :raises ParameterError: listing every problem.
    """
    if not isinstance(params, table):
        raise ParameterError([f'expected {table.__name__}, got {type(params).__name__}'], what)
    problems = validate(params)
    if problems:
        raise ParameterError(problems, what)


class PurePursuit(SteppedLaw):
    """Pure pursuit at the reference's speed (module docstring); ``step`` as every law."""

    def __init__(self, params: Optional[PurePursuitParams] = None) -> None:
        """
        Create the law.

        :param params: the parameter table; defaults as documented.
        :raises ParameterError: if the table is invalid.
        """
        params = params if params is not None else PurePursuitParams()
        check_params(params, PurePursuitParams, 'pure_pursuit parameters')
        self.params = params
        self.reset()

    def command(self, pose: Vector3, window: ReferenceWindow, dt: float) -> LawOutput:
        """Return (v, w, PursuitDetail) for one checked sample (:meth:`SteppedLaw.step`)."""
        params = self.params
        reach = params.max_robot_pose_search_dist
        path = path_in_robot_frame(pose, sample_path(
            window, reach, reach + params.lookahead_dist, params.path_resolution))
        carrot = lookahead_point(path.xy, params.lookahead_dist)
        curvature = calculate_curvature(carrot)
        v = abs(window.current.v)
        return LawOutput(v, v * curvature, PursuitDetail(
            carrot, params.lookahead_dist, curvature, False))
