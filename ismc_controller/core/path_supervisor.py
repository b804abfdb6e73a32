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
Supervising a path run: the state (no path, following, goal reached, aborted) and the feedback.

The controller follows a *timed* reference; the path it comes from is what the reference
publisher publishes on ``reference_path`` (poses every ``path_resolution`` seconds, the last
one the goal).  Per control step, with the robot's pose (x, y, θ) and twist (v, w) and the
reference sample (qr, vr, wr) of the step, :meth:`PathSupervisor.step` returns the state, the
feedback of :mod:`ismc_controller.core.path_tracking` and whether the command is to be held at
zero.

The path as a polyline (:class:`PathPolyline`): the poses p_0 … p_n joined by segments, arc
length s_i = Σ‖p_j+1 − p_j‖; a point is projected onto the nearest segment within ±``window``
of an arc-length hint; the heading there is the poses' yaw interpolated along the segment
(wrapped), so it is continuous along the path.  Against the C² curve the poses sample, the
polyline is off by at most the chord error κ·h²/8 (h the spacing): at 0.5 m/s and 0.05 s
(h = 25 mm) on a corner of radius 0.5 m, 0.16 mm — ten times below the tracking errors it
measures.

Per step, with s_r the projection of the *reference* near the last s_r (it moves forward with
the schedule, so a path that crosses itself is matched on the right branch) and the robot's
projection near s_r:

* feedback (:class:`~ismc_controller.core.path_tracking.TrackingFeedback`): the signed
  cross-track error (+ = left), the heading error, the along-track error s_r − s_robot, the
  distance to the goal, the progress s_robot / L and the remaining length;
* **abort** (state ``aborted``, command held at zero until a new path): |e_cross| >
  ``max_cross_track_error`` (0 = never), or Nav2's progress checker
  (:class:`~ismc_controller.core.path_tracking.ProgressChecker`: the robot must leave a circle
  of ``required_movement_radius`` within ``movement_time_allowance``) fails.  The progress
  check is suspended while the reference itself rests *before* the goal (a timed path that
  waits: the robot is asked not to move) and runs again when it moves or rests at the goal;
* **arrival**: once the reference has reached the goal (at rest, |vr|, |wr| ≤
  :data:`REFERENCE_AT_REST`, its progress s_r within :data:`REFERENCE_AT_GOAL` of the length
  L — by arc length, so that a loop whose goal is its start is not "arrived" at the start)
  and the robot is within Nav2's xy and yaw tolerances
  (:class:`~ismc_controller.core.path_tracking.GoalChecker`, stateful), the command is held at
  zero — the robot is brought to rest where it is, which is within the tolerances of the goal
  and short of it by the tracking error (no overshoot: the reference never passes the goal and
  the robot stops on arrival); the state is ``goal_reached`` once the robot also reports
  itself stopped (|v| ≤ ``trans_stopped_velocity``, |w| ≤ ``rot_stopped_velocity``, Nav2's
  StoppedGoalChecker) — for a base that obeys a zero command, the step after.

Goal reached and aborted both hold the zero command until :meth:`PathSupervisor.set_path`
gives a new path (the reference publisher publishes ``reference_path`` again when a path
replaces the current one).  Why the controller holds the robot at the goal instead of
tracking the reference at rest: with vr = wr = 0 the tracking law has no authority over the
lateral error (w = wr + vr·(…)) and the switching term keeps answering the sliding variable,
so the robot would dither at the goal.

ROS-free core: standard library and numpy.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import NamedTuple, Optional, Sequence, Tuple

from ismc_controller.core.geometry import wrap_angle
from ismc_controller.core.parameters import spec
from ismc_controller.core.path_timing import Projection
from ismc_controller.core.path_tracking import (GoalChecker, ProgressChecker,
                                                TrackingFeedback)
from ismc_controller.core.trajectories import ReferenceSample
import numpy as np

#: The reference has reached the goal when it rests with its progress within this of the
#: path's length [m] (its last sample *is* the goal; this covers a message's rounding).
REFERENCE_AT_GOAL = 1e-3


#: The reference rests when |vr| and |wr| are below this [m/s, rad/s] (a profile's end is
#: zero up to rounding: 1e-16 at the last knot).
REFERENCE_AT_REST = 1e-9


class PathState(enum.IntEnum):
    """The states of a path run (neonavigation's trajectory_tracker has the same four)."""

    NO_PATH = 0
    FOLLOWING = 1
    GOAL_REACHED = 2
    ABORTED = 3

    @property
    def label(self) -> str:
        """Return the lower-case name (``goal_reached``), as logs and diagnostics write it."""
        return self.name.lower()


@dataclasses.dataclass(frozen=True)
class PathFollowingParams:
    """
    Parameter table of the controller's path supervision (module docstring).

    The checkers' parameters are Nav2's (``goal_checker.*``, ``progress_checker.*`` with its
    names and defaults, ``nav2_controller`` Jazzy).
    """

    enabled: bool = spec(False, 'Supervise a path run: read `reference_path`, publish the '
                         'path feedback, hold a zero command at the goal or on an abort. '
                         "Off: the reference is tracked as it comes (the paper's curves).",
                         ros_name='path_following')
    xy_goal_tolerance: float = spec(0.25, 'Goal reached within this distance of the goal.',
                                    'm', minimum=0.0, maximum=100.0,
                                    ros_name='goal_checker.xy_goal_tolerance')
    yaw_goal_tolerance: float = spec(0.25, 'Goal reached within this yaw of the goal.', 'rad',
                                     minimum=0.0, maximum=math.pi,
                                     ros_name='goal_checker.yaw_goal_tolerance')
    stateful: bool = spec(True, 'Once within xy_goal_tolerance, xy is not checked again.',
                          ros_name='goal_checker.stateful')
    trans_stopped_velocity: float = spec(0.25, 'Stopped below this forward speed.', 'm/s',
                                         minimum=0.0, maximum=100.0,
                                         ros_name='goal_checker.trans_stopped_velocity')
    rot_stopped_velocity: float = spec(0.25, 'Stopped below this turn rate.', 'rad/s',
                                       minimum=0.0, maximum=100.0,
                                       ros_name='goal_checker.rot_stopped_velocity')
    required_movement_radius: float = spec(
        0.5, 'Progress: the robot must leave a circle of this radius ...', 'm', minimum=0.0,
        maximum=100.0, ros_name='progress_checker.required_movement_radius')
    movement_time_allowance: float = spec(
        10.0, '... within this time, or the path is aborted.', 's', minimum=0.01,
        maximum=3600.0, ros_name='progress_checker.movement_time_allowance')
    max_cross_track_error: float = spec(1.0, 'Abort the path when the robot is farther than '
                                        'this from it; 0 = never.', 'm', minimum=0.0,
                                        maximum=1000.0)
    projection_window: float = spec(2.0, 'The robot is matched to the path within this arc '
                                    'length of the reference (a path that crosses itself).',
                                    'm', minimum=0.01, maximum=1e6)


class PathPolyline:
    """A path as poses joined by segments (module docstring), with projection."""

    def __init__(self, x: Sequence[float], y: Sequence[float],
                 yaw: Sequence[float]) -> None:
        """
        Build the polyline; poses repeated in place are merged.

        :param x: [m], at least two distinct points.
        :param y: [m].
        :param yaw: the poses' headings [rad].
        :raises ValueError: on fewer than two distinct points or non-finite values.
        """
        xy = np.column_stack((np.asarray(x, float), np.asarray(y, float)))
        yaw = np.asarray(yaw, float)
        if xy.shape[0] != yaw.shape[0] or not (np.isfinite(xy).all() and np.isfinite(yaw).all()):
            raise ValueError('a path needs finite x, y and yaw of equal lengths')
        keep = np.ones(xy.shape[0], bool)
        keep[1:] = np.hypot(*np.diff(xy, axis=0).T) > 0.0
        xy, yaw = xy[keep], yaw[keep]
        if xy.shape[0] < 2:
            raise ValueError('a path needs at least two distinct poses')
        self._xy = xy
        # Unwrapped, so that interpolating between neighbours takes the short way round.
        self._yaw = np.unwrap(yaw)
        self._chord = np.diff(xy, axis=0)
        self._length = np.hypot(*self._chord.T)
        self.s = np.concatenate(([0.0], np.cumsum(self._length)))   # [m] at each pose

    @property
    def length(self) -> float:
        """Return the arc length [m]."""
        return float(self.s[-1])

    @property
    def goal(self) -> Tuple[float, float, float]:
        """Return the last pose (x, y, yaw wrapped)."""
        return (float(self._xy[-1, 0]), float(self._xy[-1, 1]),
                float(wrap_angle(self._yaw[-1])))

    def project(self, x: float, y: float, s_hint: Optional[float] = None,
                window: Optional[float] = None) -> Projection:
        """
        Return the point of the polyline nearest to (x, y) (within a window of the hint).

        :param x: [m].
        :param y: [m].
        :param s_hint: search around this arc length [m], or None (the whole path).
        :param window: within ±window of the hint [m].
        :return: arc length, point, interpolated heading, signed cross-track (+ = left).
        """
        first, last = 0, len(self._length)
        if s_hint is not None and window is not None:
            first = max(0, int(np.searchsorted(self.s, s_hint - window)) - 1)
            last = min(last, int(np.searchsorted(self.s, s_hint + window)) + 1)
            if first >= last:   # beyond an end: the end segment
                first = min(first, len(self._length) - 1)
                last = first + 1
        start = self._xy[first:last]
        chord = self._chord[first:last]
        length_sq = np.maximum(self._length[first:last] ** 2, 1e-300)
        offset = np.array([x, y]) - start
        fraction = np.clip(np.einsum('ij,ij->i', offset, chord) / length_sq, 0.0, 1.0)
        nearest = start + fraction[:, None] * chord
        best = int(np.argmin(np.hypot(*(nearest - (x, y)).T)))
        segment = first + best
        along = float(fraction[best])
        cx, cy = float(chord[best, 0]), float(chord[best, 1])
        px, py = float(nearest[best, 0]), float(nearest[best, 1])
        cross = (cx * (y - py) - cy * (x - px)) / math.sqrt(length_sq[best])
        yaw = self._yaw[segment] + along * (self._yaw[segment + 1] - self._yaw[segment])
        return Projection(float(self.s[segment] + along * self._length[segment]), px, py,
                          float(wrap_angle(yaw)), float(cross))


class Supervision(NamedTuple):
    """What :meth:`PathSupervisor.step` decided for one step."""

    state: PathState
    feedback: Optional[TrackingFeedback]   # None without a path
    hold: bool                             # publish a zero command instead of the law's
    reason: str                            # why the state changed this step ('' if not)


class PathSupervisor:
    """The state machine of a path run (module docstring)."""

    def __init__(self, params: PathFollowingParams) -> None:
        """
        Start without a path.

        :param params: the table (``enabled`` is the caller's business).
        """
        self.params = params
        self._goal = GoalChecker(params.xy_goal_tolerance, params.yaw_goal_tolerance,
                                 params.stateful, params.trans_stopped_velocity,
                                 params.rot_stopped_velocity)
        self._arrival = GoalChecker(params.xy_goal_tolerance, params.yaw_goal_tolerance,
                                    params.stateful, None, None)
        self._progress = ProgressChecker(params.required_movement_radius,
                                         params.movement_time_allowance)
        self.path: Optional[PathPolyline] = None
        self.state = PathState.NO_PATH
        #: Why the state last changed to goal reached or aborted ('' while following).
        self.reason = ''
        self._s_reference = 0.0
        self._arrived = False

    def set_path(self, path: PathPolyline) -> None:
        """Follow a new path: checkers reset, state following."""
        self.path = path
        self.state = PathState.FOLLOWING
        self.reason = ''
        self._s_reference = 0.0
        self._arrived = False
        self._goal.reset()
        self._arrival.reset()
        self._progress.reset()

    def step(self, t: float, pose: Tuple[float, float, float], twist: Tuple[float, float],
             reference: ReferenceSample) -> Supervision:
        """
        Supervise one control step.

        :param t: the step's time [s] (the odometry stamp).
        :param pose: the robot's (x, y, θ).
        :param twist: the robot's (v, w) as its odometry reports it.
        :param reference: the reference of the step.
        :return: the decision.
        """
        path = self.path
        if path is None:
            return Supervision(PathState.NO_PATH, None, False, '')
        x, y, theta = pose
        window = self.params.projection_window
        at_reference = path.project(reference.x, reference.y, self._s_reference, window)
        self._s_reference = at_reference.s
        robot = path.project(x, y, self._s_reference, window)
        goal_x, goal_y, goal_theta = path.goal
        length = path.length
        feedback = TrackingFeedback(
            robot.cross_track, float(wrap_angle(theta - robot.theta)),
            self._s_reference - robot.s, math.hypot(goal_x - x, goal_y - y),
            min(1.0, max(0.0, robot.s / length)), max(0.0, length - robot.s))
        if self.state is not PathState.FOLLOWING:
            return Supervision(self.state, feedback, True, '')
        reason = self._abort_reason(t, x, y, feedback, reference)
        if reason:
            self.state, self.reason = PathState.ABORTED, reason
            return Supervision(self.state, feedback, True, reason)
        if not self._arrived:
            at_goal = self._reference_rests(reference) and self._s_reference >= length - \
                REFERENCE_AT_GOAL
            self._arrived = at_goal and self._arrival.is_goal_reached(
                x, y, theta, goal_x, goal_y, goal_theta)
        if self._arrived and self._goal.is_goal_reached(x, y, theta, goal_x, goal_y,
                                                        goal_theta, *twist):
            self.state = PathState.GOAL_REACHED
            self.reason = (f'goal reached at t = {t:.3f} s: {feedback.distance_to_goal:.4f} m '
                           f'and {abs(wrap_angle(goal_theta - theta)):.4f} rad from it')
            return Supervision(self.state, feedback, True, self.reason)
        return Supervision(self.state, feedback, self._arrived, '')

    @staticmethod
    def _reference_rests(reference: ReferenceSample) -> bool:
        return abs(reference.v) <= REFERENCE_AT_REST and abs(reference.w) <= REFERENCE_AT_REST

    def _abort_reason(self, t: float, x: float, y: float, feedback: TrackingFeedback,
                      reference: ReferenceSample) -> str:
        bound = self.params.max_cross_track_error
        if bound > 0.0 and abs(feedback.cross_track_error) > bound:
            return (f'aborted at t = {t:.3f} s: {abs(feedback.cross_track_error):.3f} m from '
                    f'the path > max_cross_track_error {bound:g} m')
        waiting = self._reference_rests(reference) and \
            self._s_reference < self.path.length - REFERENCE_AT_GOAL
        if waiting or self._arrived:
            self._progress.reset()   # asked not to move (a timed path that waits) or arrived
            return ''
        if not self._progress.check(x, y, t):
            params = self.params
            return (f'aborted at t = {t:.3f} s: no progress (the robot stayed within '
                    f'{params.required_movement_radius:g} m for more than '
                    f'{params.movement_time_allowance:g} s)')
        return ''


def reference_path_times(duration: float, step_ns: int) -> np.ndarray:
    """
    Return the times of the poses of ``reference_path`` over a path of ``duration`` [s].

    Every ``step_ns`` from 0 (integer nanoseconds, as the reference publisher stamps them),
    and the end itself when it does not fall on that grid, so that the last pose is the goal.

    :param duration: the path's duration [s], > 0.
    :param step_ns: the spacing [ns], > 0.
    :return: nanoseconds from the path's start, increasing.
    """
    end_ns = round(duration * 1e9)
    times_ns = list(range(0, end_ns + 1, step_ns))
    if times_ns[-1] != end_ns:
        times_ns.append(end_ns)
    return np.array(times_ns, dtype=np.int64)
