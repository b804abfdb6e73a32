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
A path run, judged from its bag: cross-track and heading error, the goal, the profile's limits.

Only for runs whose ``ismc_run`` record says the trajectory is a path (``trajectory.kind:
path``) or the reference publisher followed the ``path`` topic (``path_topic``); any other
run gets no path figure and no path check.  Everything is computed here from the bag —
``odom`` (poses), the **last** ``reference_path`` message (the path followed at the
end; a run on the ``path`` topic may hold several, ``paths_received`` counts them),
``reference`` (its twist), ``cmd_vel`` and the record's parameters — never from what the
controller reports about itself.

The path is the polyline P_0 … P_n of the poses of that message, each with its stamp t_j and
heading θ_j; S_j its arc length.  On the run's clock the path starts at t_0 (a file path's
poses are stamped from 0 = the run's start; in real time, where the run's stamps are wall
clock, they are shifted to the first odometry stamp, the reference's t = 0).

**Cross-track and heading error** (odometry samples with t_0 ≤ t ≤ t_n: while the reference
is on the path).  The reference's progress is s_r(t) = S interpolated at t on (t_j, S_j).
Each pose (x, y, θ) is projected onto the polyline's segments within s_r(t) ± ``WINDOW``
(2 m, as :func:`ismc_controller.core.path_tracking.tracking_feedback`), so that a path that
crosses itself is matched on the branch the reference is on; the nearest foot F on segment j
at fraction f ∈ [0, 1] (the first and last segments extend as rays, so a robot short of the
start or past the goal is measured from the tangent line there, not from the end point)
gives

    e_c = sign((P_j+1 − P_j) × (p − F)) · ‖p − F‖      + = robot left of the path (Nav2)
    e_θ = wrap(θ − (θ_j + f·wrap(θ_j+1 − θ_j)))          against the tangent there

and ``rms_cross_track_error`` = √mean e_c², ``max_cross_track_error`` = max |e_c| [m],
``rms_heading_error`` = √mean e_θ², ``max_heading_error`` [rad].  The polyline is a chord of
the reference's C² curve: between two poses h apart the curve leaves the chord by at most
κ·h²/8; ``path_chord_error_bound`` = max_j h_j·tan(|Δθ_j|/4)/2 (the sagitta of a circular
arc of chord h_j turning by Δθ_j; κ·h²/8 to leading order, κ ≈ |Δθ_j|/h_j) is the part of
e_c that may be the polyline's rather than the robot's (1.6e-4 m at a 0.5 m corner radius
passed at 0.5 m/s, poses every 50 ms: h = 25 mm).

**The goal** is the last pose (x_g, y_g, θ_g), which the reference reaches at t_n (the poses
are ``path_resolution`` = 50 ms apart: the last is within one of them of the timed path's
end, where the reference is at rest).  From t_n on, the odometry is passed in order to Nav2's
goal checker (:class:`~ismc_controller.core.path_tracking.GoalChecker`: SimpleGoalChecker
with StoppedGoalChecker's stop test; xy 0.25 m, yaw 0.25 rad, stateful, stopped below
0.25 m/s and 0.25 rad/s).  The speeds of the stop test are the mean over the last
``STOP_WINDOW`` (0.1 s) of odometry poses, ‖Δp‖/Δt and |Δθ|/Δt, not the ``odom`` twist: the
simulated base's twist is the applied command, and at the goal the ISMC's switching term
makes it chatter (measured: v alternating within ±0.75 m/s, period 4 steps at 200 Hz, while
the pose moves by under 4 mm a step), so the twist passes the stop test only on the odd
sample near a zero crossing (at 100 Hz on none); Nav2 would read a filtered estimate.
``goal_reached``: the checker holds at some sample; ``time_to_goal`` = the first such stamp −
t_0 [s]; ``planned_duration`` = t_n − t_0 [s]; ``time_to_goal_ratio`` = their ratio (≥ 1:
the checker starts at t_n; 1 = at the goal on time).  ``final_goal_position_error`` =
‖(x, y) − (x_g, y_g)‖ and ``final_yaw_error`` = |wrap(θ − θ_g)| of the last odometry [m],
[rad].

**The limits the profile promised** are the record's ``path.*`` table
(:class:`~ismc_controller.core.path_profile.PathTimingParams`): v_max, a_max, a_lat,max,
w_max, and the wheel limit (|v| + |w|·b/2)/r ≤ ω_wheel,max.  Measured on the reference
(``reference`` twists: max |vr|, |wr|, |Δvr|/Δt, |vr·wr|, wheel speed) and on the commands
(``cmd_vel`` answering each sample: max |v|, |w| — the figures ``max_abs_command_v`` /
``_w`` of the run —, |Δv|/Δt, wheel speed).  The profile guarantees its limits at every
instant of an *untimed* path, so the reference must hold them to rounding
(``reference_within_profile``; skipped for a timed file, followed at its own stamps, and for
paths from the topic, which their sender may have timed).  The commands add the feedback and,
with ISMC, the filtered switching term (gain M = 3): they are *not* bounded by the profile;
``commands_within_profile`` checks them and is off unless a spec switches it on.

ROS-free: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.bag.check.extract import WALL_CLOCK_STAMP
from ismc_controller.bag.check.rules import Check, format_value, unless_switched_off
from ismc_controller.bag.check.spec import PATH_FIGURES
from ismc_controller.core.geometry import planar_yaw, wrap_angle
from ismc_controller.core.path_profile import PathTimingParams
from ismc_controller.core.path_tracking import GoalChecker
from ismc_controller.system import contract
import numpy as np

#: The projection searches the polyline within ± this of the reference's arc length [m].
WINDOW = 2.0
#: Queries projected at once (bounds the memory of the vectorised projection).
CHUNK = 2048
#: Relative slack of the reference's limits: the profile holds them exactly, up to rounding.
PROFILE_TOLERANCE = 1e-6
#: The stop test's speeds are the odometry's mean over this window [s] (module docstring).
STOP_WINDOW = 0.1
#: Segments shorter than this are dropped from the polyline (repeated poses) [m].
MIN_SEGMENT = 1e-9
#: What the limit figures measure, by prefix: (v, w, dv/dt, lateral, wheel).
LIMIT_NAMES = ('v', 'w', 'acceleration', 'lateral_acceleration', 'wheel_speed')


# ----------------------------------------------------------------------- pure geometry
@dataclasses.dataclass(frozen=True)
class Projection:
    """
    Poses projected onto a polyline.

    :ivar cross_track: (N,) signed distance, + = left of the path [m].
    :ivar heading_error: (N,) wrap(θ − path tangent) [rad].
    :ivar s: (N,) arc length of the foot [m].
    """

    cross_track: np.ndarray
    heading_error: np.ndarray
    s: np.ndarray


def polyline(x: Sequence[float], y: Sequence[float],
             theta: Sequence[float]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Build the polyline of a path's poses: repeated points dropped, arc length.

    :param x: [m].
    :param y: [m].
    :param theta: the poses' headings [rad].
    :return: points (M, 2), headings (M,) [rad], arc length (M,) [m], S_0 = 0.
    """
    points = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    headings = np.asarray(theta, dtype=float)
    keep = np.ones(len(points), dtype=bool)
    if len(points) > 1:
        keep[1:] = np.hypot(*np.diff(points, axis=0).T) > MIN_SEGMENT
    points, headings = points[keep], headings[keep]
    lengths = np.hypot(*np.diff(points, axis=0).T) if len(points) > 1 else np.zeros(0)
    return points, headings, np.concatenate([[0.0], np.cumsum(lengths)])


def chord_error_bound(points: np.ndarray, headings: np.ndarray) -> float:
    """
    Bound the distance between the curve and its polyline: max_j h_j·tan(|Δθ_j|/4)/2 [m].

    :param points: (M, 2) the polyline.
    :param headings: (M,) the curve's heading at each point [rad].
    :return: per segment the sagitta of the circular arc through its ends with its turn
        Δθ (≈ κ·h²/8), the largest (0 for one point).
    """
    if len(points) < 2:
        return 0.0
    turns = np.abs(np.angle(np.exp(1j * np.diff(headings))))
    return float(np.max(np.hypot(*np.diff(points, axis=0).T) * np.tan(turns / 4.0) / 2.0))


def project(points: np.ndarray, headings: np.ndarray, arc: np.ndarray, x: np.ndarray,
            y: np.ndarray, theta: np.ndarray, hint: np.ndarray,
            window: Optional[float] = WINDOW) -> Projection:
    """
    Project poses onto a polyline, each near its arc-length hint (module docstring).

    :param points: (M, 2) the polyline, M ≥ 2, no zero-length segment (:func:`polyline`).
    :param headings: (M,) the path's heading at the points [rad].
    :param arc: (M,) arc length at the points [m].
    :param x: (N,) pose x [m].
    :param y: (N,) pose y [m].
    :param theta: (N,) pose heading [rad].
    :param hint: (N,) the reference's arc length at each pose's time [m].
    :param window: search within ± this of the hint [m]; None: the whole polyline.
    :return: the signed cross-track error, the heading error and the foot's arc length
        (< 0 before the start, > the length past the end).
    """
    queries = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    count, segments = len(queries), len(points) - 1
    start, chord = points[:-1], np.diff(points, axis=0)
    length = np.hypot(chord[:, 0], chord[:, 1])
    if window is None:
        first = np.zeros(count, dtype=int)
        last = np.full(count, segments, dtype=int)
    else:
        hint = np.asarray(hint, dtype=float)
        first = np.clip(np.searchsorted(arc, hint - window, side='left') - 1, 0, segments - 1)
        last = np.clip(np.searchsorted(arc, hint + window, side='right'), first + 1, segments)
    cross = np.empty(count)
    heading_error = np.empty(count)
    s = np.empty(count)
    width = int(np.max(last - first)) if count else 0
    offsets = np.arange(width)
    for begin in range(0, count, CHUNK):
        rows = slice(begin, min(begin + CHUNK, count))
        index = first[rows, None] + offsets[None, :]
        valid = index < last[rows, None]
        index = np.minimum(index, segments - 1)
        delta = queries[rows, None, :] - start[index]
        # The end segments extend as rays: beyond the ends the error is the distance to the
        # tangent line there, not the along-track distance to the end point.
        fraction = np.clip(np.einsum('ijk,ijk->ij', delta, chord[index]) / length[index] ** 2,
                           np.where(index == 0, -np.inf, 0.0),
                           np.where(index == segments - 1, np.inf, 1.0))
        away = delta - fraction[..., None] * chord[index]
        distance = np.hypot(away[..., 0], away[..., 1])
        distance[~valid] = np.inf
        best = np.argmin(distance, axis=1)
        pick = np.arange(len(best))
        j, f = index[pick, best], fraction[pick, best]
        side = chord[j, 0] * away[pick, best, 1] - chord[j, 1] * away[pick, best, 0]
        cross[rows] = np.sign(side) * distance[pick, best]
        tangent = headings[j] + np.clip(f, 0.0, 1.0) * np.angle(
            np.exp(1j * (headings[j + 1] - headings[j])))
        heading = np.asarray(theta, dtype=float)[rows]
        heading_error[rows] = np.angle(np.exp(1j * (heading - tangent)))
        s[rows] = arc[j] + f * length[j]
    return Projection(cross, heading_error, s)


def mean_velocity(t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray,
                  window: float = STOP_WINDOW) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the robot's speed and turn rate over the last ``window`` of odometry poses.

    :param t: (N,) times [s], increasing.
    :param x: (N,) [m].
    :param y: (N,) [m].
    :param theta: (N,) [rad].
    :param window: [s].
    :return: ‖p_k − p_j‖/(t_k − t_j) [m/s] and |wrap(θ_k − θ_j)|/(t_k − t_j) [rad/s], j the
        first sample at or after t_k − window (the earliest sample: inf, "not stopped").
    """
    t, x, y, theta = (np.asarray(a, dtype=float) for a in (t, x, y, theta))
    j = np.searchsorted(t, t - window - 1e-12, side='left')
    span = t - t[j]
    with np.errstate(divide='ignore', invalid='ignore'):
        speed = np.where(span > 0.0, np.hypot(x - x[j], y - y[j]) / span, np.inf)
        turn = np.where(span > 0.0, np.abs(np.angle(np.exp(1j * (theta - theta[j])))) / span,
                        np.inf)
    return speed, turn


def goal_figures(t: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray,
                 v: np.ndarray, w: np.ndarray, goal: Tuple[float, float, float],
                 arrival: float, start: float,
                 checker: Optional[GoalChecker] = None) -> Dict[str, Any]:
    """
    Run Nav2's goal checker on the odometry from the reference's arrival on (docstring).

    :param t: (N,) odometry times [s], increasing.
    :param x: (N,) [m].
    :param y: (N,) [m].
    :param theta: (N,) [rad].
    :param v: (N,) the robot's speed [m/s] (:func:`mean_velocity`).
    :param w: (N,) its turn rate [rad/s].
    :param goal: (x_g, y_g, θ_g) [m, m, rad].
    :param arrival: when the reference reaches the goal, t_n [s].
    :param start: when the path starts, t_0 [s].
    :param checker: the checker (default: Nav2's defaults, stopped).
    :return: ``goal_reached``, ``time_to_goal``, ``planned_duration``,
        ``time_to_goal_ratio``, ``final_goal_position_error``, ``final_yaw_error``.
    """
    checker = checker if checker is not None else GoalChecker()
    figures: Dict[str, Any] = {'goal_reached': False, 'time_to_goal': None,
                               'planned_duration': arrival - start,
                               'time_to_goal_ratio': None,
                               'final_goal_position_error': None, 'final_yaw_error': None}
    if not len(t):
        return figures
    for k in np.flatnonzero(np.asarray(t) >= arrival):
        if checker.is_goal_reached(float(x[k]), float(y[k]), float(theta[k]), *goal,
                                   v=float(v[k]), w=float(w[k])):
            figures['goal_reached'] = True
            figures['time_to_goal'] = float(t[k] - start)
            if arrival > start:
                figures['time_to_goal_ratio'] = figures['time_to_goal'] / (arrival - start)
            break
    figures['final_goal_position_error'] = math.hypot(x[-1] - goal[0], y[-1] - goal[1])
    figures['final_yaw_error'] = abs(wrap_angle(float(theta[-1]) - goal[2]))
    return figures


def limit_figures(t: np.ndarray, v: np.ndarray, w: np.ndarray,
                  limits: PathTimingParams) -> Dict[str, Optional[float]]:
    """
    Measure a velocity series against the profile's limits.

    :param t: (N,) times [s].
    :param v: (N,) forward speed [m/s].
    :param w: (N,) turn rate [rad/s].
    :param limits: the profile's table (its wheel geometry gives the wheel speed).
    :return: :data:`LIMIT_NAMES` → max |v|, |w|, |Δv|/Δt (over Δt > 0), |v·w|,
        (|v| + |w|·b/2)/r; None for an empty series.
    """
    v, w, t = (np.asarray(a, dtype=float) for a in (v, w, t))
    if not v.size:
        return {name: None for name in LIMIT_NAMES}
    dt, dv = np.diff(t), np.diff(v)
    moving = dt > 0.0
    wheel = (np.abs(v) + np.abs(w) * limits.wheel_separation / 2.0) / limits.wheel_radius
    return {'v': float(np.max(np.abs(v))), 'w': float(np.max(np.abs(w))),
            'acceleration': float(np.max(np.abs(dv[moving]) / dt[moving]))
            if np.any(moving) else None,
            'lateral_acceleration': float(np.max(np.abs(v * w))),
            'wheel_speed': float(np.max(wheel))}


def profile_bounds(limits: PathTimingParams) -> Dict[str, float]:
    """:return: :data:`LIMIT_NAMES` → the profile's limit (0 = none: the wheel speed)."""
    return {'v': limits.v_max, 'w': limits.w_max, 'acceleration': limits.a_max,
            'lateral_acceleration': limits.lateral_acceleration_max,
            'wheel_speed': limits.wheel_speed_max}


# ------------------------------------------------------------------------ from the bag
@dataclasses.dataclass(frozen=True)
class PathEvidence:
    """
    A path run as measured from its bag (what the path rules look at).

    :ivar figures: :data:`PATH_FIGURES` → value (None where not computable).
    :ivar missing: why the path figures could not be computed (no ``reference_path``), or
        None.
    :ivar limits: the profile's table from the record.
    :ivar profile_timed: why the reference is not held to the profile (a timed path, a path
        from the topic, a file not found), or None when it is.
    :ivar reference: :data:`LIMIT_NAMES` → the reference's figure.
    :ivar commands: :data:`LIMIT_NAMES` → the commands' figure.
    :ivar ended_at: the last odometry's time from the path's start [s], or None.
    """

    figures: Mapping[str, Any]
    missing: Optional[str]
    limits: PathTimingParams
    profile_timed: Optional[str]
    reference: Mapping[str, Optional[float]]
    commands: Mapping[str, Optional[float]]
    ended_at: Optional[float] = None


def is_path_run(parameters: Any) -> bool:
    """:return: True when the record's parameters make the run a path run (docstring)."""
    return parameters is not None and (parameters.trajectory.kind == 'path'
                                       or bool(parameters.reference_node.path_topic))


def _not_held_to_profile(parameters: Any) -> Optional[str]:
    """Say why the reference is not held to the profile's limits, or None if it is."""
    if parameters.trajectory.kind != 'path':
        return 'a path from the path topic: its sender may have timed it'
    from ismc_controller.core.path_input import PathError
    from ismc_controller.system.references import load_path_file, resolve_path_file
    try:
        timed = load_path_file(resolve_path_file(parameters.trajectory.path_file)).timed
    except (PathError, OSError) as error:
        return f'cannot tell whether the path was timed ({" ".join(str(error).split())})'
    return 'a timed path, followed at its own stamps' if timed else None


def measure_path(recording: Any, parameters: Any, sample_t: np.ndarray,
                 commands: np.ndarray) -> Optional[PathEvidence]:
    """
    Measure a path run (module docstring); None for a run that is not one.

    :param recording: what :func:`ismc_controller.bag.check.extract.read` collected.
    :param parameters: the scenario rebuilt from the record, or None.
    :param sample_t: (N,) the samples' times [s] (any origin: only differences are used).
    :param commands: (N, 2) the command (v, w) answering each sample.
    :return: the evidence, or None.
    """
    if not is_path_run(parameters):
        return None
    limits = parameters.trajectory.path_timing()
    figures: Dict[str, Any] = {name: None for name in PATH_FIGURES}
    figures['paths_received'] = len(recording.paths)
    commands = np.asarray(commands, dtype=float).reshape(-1, 2)
    command_figures = limit_figures(sample_t, commands[:, 0], commands[:, 1], limits)
    reference_t = np.array([s for s, _ in recording.reference], dtype=np.int64)
    reference_twist = np.array(recording.twists.get(contract.REFERENCE, []),
                               dtype=float).reshape(-1, 2)
    reference_figures = limit_figures((reference_t - (reference_t[0] if reference_t.size
                                                      else 0)) * 1e-9,
                                      reference_twist[:, 0], reference_twist[:, 1], limits)
    figures['max_abs_command_acceleration'] = command_figures['acceleration']
    figures['max_command_wheel_speed'] = command_figures['wheel_speed']
    figures['max_abs_reference_v'] = reference_figures['v']
    figures['max_abs_reference_w'] = reference_figures['w']
    figures['max_abs_reference_acceleration'] = reference_figures['acceleration']
    figures['max_reference_lateral_acceleration'] = reference_figures['lateral_acceleration']
    figures['max_reference_wheel_speed'] = reference_figures['wheel_speed']
    evidence = {'figures': figures, 'limits': limits,
                'profile_timed': _not_held_to_profile(parameters),
                'reference': reference_figures, 'commands': command_figures}
    poses = recording.paths[-1][1] if recording.paths else ()
    if len(poses) < 2 or not recording.odom:
        what = ('the bag has no reference_path message' if not recording.paths
                else f'its last reference_path holds {len(poses)} pose(s)' if len(poses) < 2
                else 'the bag has no odometry')
        return PathEvidence(missing=f"{what}: a path run's cross-track error, heading "
                            'error and goal need the path the reference publisher published',
                            **evidence)
    path = np.array(poses, dtype=float)
    path_t = np.array([row[0] for row in poses], dtype=np.int64)
    odom_t = np.array([s for s, _ in recording.odom], dtype=np.int64)
    if path_t[0] < WALL_CLOCK_STAMP <= odom_t[0]:
        path_t = path_t + odom_t[0]      # a file path's stamps from 0, on a wall-clock run
    origin = min(int(path_t[0]), int(odom_t[0]))
    t = (odom_t - origin) * 1e-9
    t_path = (path_t - origin) * 1e-9
    rows = np.array([pose for _, pose in recording.odom], dtype=float).reshape(-1, 6)
    theta = planar_yaw(rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5], atan2=np.arctan2)
    points, headings, arc = polyline(path[:, 1], path[:, 2], path[:, 3])
    figures.update({'path_poses': len(poses), 'path_length': float(arc[-1]),
                    'path_chord_error_bound': chord_error_bound(points, headings)})
    on_path = (t >= t_path[0]) & (t <= t_path[-1])
    if len(points) >= 2 and np.any(on_path):
        progress = np.interp(t[on_path], t_path, np.concatenate(   # s_r(t), repeats kept
            [[0.0], np.cumsum(np.hypot(*np.diff(path[:, 1:3], axis=0).T))]))
        found = project(points, headings, arc, rows[on_path, 0], rows[on_path, 1],
                        theta[on_path], progress)
        figures.update({
            'rms_cross_track_error': float(np.sqrt(np.mean(found.cross_track ** 2))),
            'max_cross_track_error': float(np.max(np.abs(found.cross_track))),
            'rms_heading_error': float(np.sqrt(np.mean(found.heading_error ** 2))),
            'max_heading_error': float(np.max(np.abs(found.heading_error)))})
    v, w = mean_velocity(t, rows[:, 0], rows[:, 1], theta)
    figures.update(goal_figures(t, rows[:, 0], rows[:, 1], theta, v, w,
                                tuple(path[-1, 1:4]), float(t_path[-1]), float(t_path[0])))
    return PathEvidence(missing=None, ended_at=float(t[-1] - t_path[0]), **evidence)


# ----------------------------------------------------------------------------- the rules
def _within(measured: Mapping[str, Optional[float]], bounds: Mapping[str, float],
            tolerance: float) -> Tuple[bool, List[str]]:
    """Compare figures with limits (0 = none); return (ok, the figures over their limit)."""
    over = [f'{name} {format_value(measured[name])} > {bounds[name]:g}'
            for name in LIMIT_NAMES if bounds[name] > 0.0 and measured.get(name) is not None
            and measured[name] > bounds[name] * (1 + tolerance)]
    return not over, over


def _limits_text(bounds: Mapping[str, float]) -> str:
    labels = {'v': '|v|', 'w': '|w|', 'acceleration': '|dv/dt|',
              'lateral_acceleration': '|v·w|', 'wheel_speed': 'wheel'}
    return ', '.join(f'{labels[name]} <= {bounds[name]:g}' for name in LIMIT_NAMES
                     if bounds[name] > 0.0)


def goal_reached(path: PathEvidence, settings: Mapping[str, Any]) -> Check:
    """Nav2's goal checker holds on the odometry from the reference's arrival on."""
    figures = path.figures
    bound = 'xy <= 0.25 m, yaw <= 0.25 rad, stopped (Nav2)'
    if figures['goal_reached']:
        why = (f'at t = {figures["time_to_goal"]:.3f} s, '
               f'{format_value(figures["time_to_goal_ratio"])} x the planned '
               f'{figures["planned_duration"]:.3f} s')
    else:
        planned, ended = figures['planned_duration'], path.ended_at
        when = (f'the bag ends at {ended:.3f} s, before the reference reaches the goal at '
                f'{planned:.3f} s' if ended is not None and planned is not None
                and ended < planned else 'not within the tolerances when the bag ends')
        why = (f'{when}: the robot {format_value(figures["final_goal_position_error"])} m '
               f'and {format_value(figures["final_yaw_error"])} rad from the goal')
    return unless_switched_off(Check('goal_reached', 'invariant', figures['goal_reached'],
                                     bound, bool(figures['goal_reached']), why), settings)


def reference_within_profile(path: PathEvidence, settings: Mapping[str, Any]) -> Check:
    """Check the reference against the profile's limits (an untimed path: exact, to rounding)."""
    bounds = profile_bounds(path.limits)
    measured = [path.reference[name] for name in LIMIT_NAMES]
    if path.profile_timed:
        return Check('reference_within_profile', 'invariant', measured,
                     _limits_text(bounds), None, path.profile_timed)
    ok, over = _within(path.reference, bounds, PROFILE_TOLERANCE)
    return unless_switched_off(Check(
        'reference_within_profile', 'invariant', measured, _limits_text(bounds), ok,
        'over: ' + '; '.join(over) if over else 'the path.* limits the profile promised'),
        settings)


def commands_within_profile(path: PathEvidence, settings: Mapping[str, Any]) -> Check:
    """Check the commands against the profile's limits (off unless the spec switches it on)."""
    bounds = profile_bounds(path.limits)
    measured = [path.commands[name] for name in LIMIT_NAMES]
    if not settings.get('commands_within_profile'):
        return Check('commands_within_profile', 'invariant', measured, _limits_text(bounds),
                     None, 'off unless the spec switches it on (the ISMC switching term is '
                     'not bounded by the path profile)')
    ok, over = _within(path.commands, bounds, PROFILE_TOLERANCE)
    return Check('commands_within_profile', 'invariant', measured, _limits_text(bounds), ok,
                 'over: ' + '; '.join(over) if over else 'cmd_vel within the path.* limits')


#: The rules of a path run, in the order of the verdict table.
PATH_RULES = (goal_reached, reference_within_profile, commands_within_profile)


def path_checks(path: Optional[PathEvidence], settings: Mapping[str, Any]) -> List[Check]:
    """
    Run the path rules.

    :param path: the path run's evidence, or None (not a path run: no check).
    :param settings: the spec's invariant settings.
    :return: the checks: a failed ``path`` check when the path is missing, else
        :data:`PATH_RULES`'.
    """
    if path is None:
        return []
    if path.missing:
        return [Check('path', 'invariant', None, 'reference_path recorded', False,
                      path.missing)]
    return [rule(path, settings) for rule in PATH_RULES]
