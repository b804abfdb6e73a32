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
A user's path as a reference trajectory: a C² curve, timed under the base's limits.

:class:`PathTrajectory` has the interface of :class:`~ismc_controller.core.trajectories.
Trajectory` (``sample(t) -> ReferenceSample``, θr continuous) plus ``duration``, ``goal``
and the arrays.  It is built from checked points (:mod:`ismc_controller.core.path_input`)
in one of two ways: a **timed path** (stamps strictly increasing) is followed at its stamps,
u = t on the spline of :mod:`ismc_controller.core.path_curve`; an **untimed path**
(waypoints) has its corners rounded, is resampled and splined by arc length (the same
module) and timed by the fastest speed profile under the base's limits
(:mod:`ismc_controller.core.path_profile`, which holds :class:`PathTimingParams`).

Sampling
--------
Sampling at t finds its piece by bisection, so it costs O(log n) (a Newton solve of fixed
length inside the piece), never O(n).  Outside [start, end] the reference holds the first or
last pose with zero feed-forward.

:meth:`PathTrajectory.sample` (one time) runs in plain float arithmetic: the piece by
``bisect`` on the knot times, then the same operations as :meth:`PathTrajectory.sample_many`
on that piece's row of the spline's table (Horner, 5-point Gauss–Legendre, Newton with the
same stopping rule), so both agree to rounding (≤ 1e-12; test_path_sample).  Measured on a
2-core machine: 6 µs of CPU per sample of a timed path, 13–17 µs of an untimed one (the
Newton solve), against 180–410 µs for ``sample_many`` on one time (numpy's per-call cost on
one-element arrays).  The knot times are also kept as a list for ``bisect`` (8 bytes per knot
and a float object: about 32 MB at :data:`~ismc_controller.core.path_input.MAX_POSES`).

Replacing a path mid-run (:func:`splice`)
------------------------------------------
The new waypoints are prefixed by the current reference position p and a lead-in point
p + λ(cos θ, sin θ), λ = 2·max(ρ, v²/(2a_max)) + Δ, so the new curve starts at p heading θ
(θr continuous, with the same 2π turn count), straight for at least v²/(2a_max); leading new
waypoints closer than λ to p are dropped (the lead-in replaces them).  When the first kept
waypoint lies straight ahead on the heading line (within :data:`SPLICE_COLLINEAR` of it) the
lead-in point is left out: the curve already starts along θ, and the lead-in point would cut
that straight into a short piece before the waypoint (a corner there would be refused as too
tight — the case of a reference that creeps along a line when a plan along it arrives).  The
profile starts at
the current speed v (the limits are raised, within the lead-in only, to the braking curve
√(v² − 2a_max s), so a reference that was faster than the new limits brakes at a_max
instead of jumping).  Position, heading and speed are continuous; wr restarts at 0 on the
straight lead-in.

Symbols and units as in :mod:`ismc_controller.core.path_profile` (the limits' table).

ROS-free core: standard library and numpy.
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple, Optional, Sequence, Tuple

from ismc_controller.core.parameters import ParameterError, validate
from ismc_controller.core.path_curve import (clamped_slopes, end_slope, evaluate_elements,
                                             GAUSS_NODES, GAUSS_WEIGHTS, NEWTON_ITERATIONS,
                                             NEWTON_TOLERANCE, PlanarSpline, round_corners)
from ismc_controller.core.path_input import check_points, MAX_POSES, PathError, PathPoints
from ismc_controller.core.path_profile import (CORNER_RADIUS_STEPS, PathTimingParams,
                                               profile_speeds, speed_limit)
from ismc_controller.core.trajectories import ReferenceSample
import numpy as np

__all__ = ['follow_timed_path', 'PathArrays', 'PathTimingParams', 'PathTrajectory', 'Pose2D',
           'profile_speeds', 'Projection', 'speed_limit', 'splice', 'time_path',
           'trajectory_from_points']

CURVATURE_SUBSAMPLES = 8         # |κ| is checked at this many intervals per piece
MIN_TIMED_SPEED = 1e-6           # a timed path slower than this has no heading [m/s]
GAUSS_RULE = tuple(zip(GAUSS_NODES.tolist(), GAUSS_WEIGHTS.tolist()))   # (node, weight)


class Pose2D(NamedTuple):
    """A planar pose."""

    x: float        # [m]
    y: float        # [m]
    theta: float    # [rad]


class PathArrays(NamedTuple):
    """The trajectory at its knots: time [s], arc length [m], pose, feed-forward."""

    t: np.ndarray
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    w: np.ndarray


class Projection(NamedTuple):
    """The point of the curve nearest to a query point."""

    s: float                # arc length of the nearest point [m]
    x: float                # [m]
    y: float                # [m]
    theta: float            # the curve's heading there [rad], continuous
    cross_track: float      # signed distance, + = query left of the curve [m]


class PathTrajectory:
    """
    A path as a reference trajectory: the interface of ``Trajectory``, plus the arrays.

    Build it with :func:`trajectory_from_points`, :func:`time_path`,
    :func:`follow_timed_path` or :func:`splice` (see the module docstring).
    """

    def __init__(self, spline: PlanarSpline, knot_times: np.ndarray,
                 knot_speeds: Optional[np.ndarray]) -> None:
        """
        Assemble a trajectory (the builders do this).

        :param spline: the curve.
        :param knot_times: the time of every knot [s], strictly increasing.
        :param knot_speeds: the profile's knot speeds [m/s], or None for a timed path
            (u = t).
        """
        self._spline = spline
        self._times = knot_times
        self._time_list = knot_times.tolist()        # for bisect: O(log n) per sample
        self.timed = knot_speeds is None
        if knot_speeds is None:
            self._accelerations = None
            self._speeds = None
        else:
            self._speeds = knot_speeds
            self._accelerations = ((knot_speeds[1:] ** 2 - knot_speeds[:-1] ** 2)
                                   / (2.0 * spline.piece_lengths))
        self.start_time = float(knot_times[0])       # [s]
        self.end_time = float(knot_times[-1])        # [s]
        self.duration = self.end_time - self.start_time
        self.length = float(spline.s_knots[-1])      # [m]
        knots = self.sample_many(knot_times)
        self.arrays = PathArrays(knot_times.copy(), spline.s_knots.copy(), knots[:, 0],
                                 knots[:, 1], knots[:, 2], knots[:, 3], knots[:, 4])
        self.goal = Pose2D(float(knots[-1, 0]), float(knots[-1, 1]), float(knots[-1, 2]))

    def _locate(self, times: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (piece, τ, u̇) at each time, clamped to the trajectory's span."""
        clamped = np.clip(times, self.start_time, self.end_time)
        last = len(self._times) - 2
        piece = np.clip(np.searchsorted(self._times, clamped, side='right') - 1, 0, last)
        elapsed = clamped - self._times[piece]
        if self.timed:
            return piece, elapsed, np.ones_like(elapsed)
        speed = self._speeds[piece] + self._accelerations[piece] * elapsed
        s_local = np.clip(self._speeds[piece] * elapsed
                          + 0.5 * self._accelerations[piece] * elapsed * elapsed,
                          0.0, self._spline.piece_lengths[piece])
        tau = self._spline.parameter_at(piece, s_local)
        return piece, tau, np.clip(speed, 0.0, None) / self._spline.speed(piece, tau)

    def sample_many(self, times: Sequence[float]) -> np.ndarray:
        """
        Return the reference at many times, one row (x, y, θ, v, w) per time.

        :param times: [s], finite, on the path's clock (a timed path's stamps, 0 at the
            start of an untimed one).
        :return: an array of shape (len(times), 5).
        :raises ValueError: if a time is not finite.
        """
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(times)):
            raise ValueError('reference times must be finite')
        piece, tau, rate = self._locate(times)
        position, first, second = self._spline.evaluate(piece, tau)
        speed = np.hypot(first[:, 0], first[:, 1])
        cross = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
        v = speed * rate
        w = cross / speed ** 3 * v
        outside = (times < self.start_time) | (times > self.end_time)
        v[outside] = 0.0
        w[outside] = 0.0
        heading = self._spline.heading(piece, first)
        return np.column_stack((position[:, 0], position[:, 1], heading, v, w))

    def sample(self, t: float) -> ReferenceSample:
        """
        Return qr(t) and ur(t), in O(log n): the row of :meth:`sample_many`, in floats.

        :param t: time on the path's clock [s].
        :return: the reference sample.
        :raises ValueError: if ``t`` is not finite.
        """
        if not math.isfinite(t):
            raise ValueError(f'reference time must be finite, got {t!r}')
        # sample_many's operations on one piece, in floats (module docstring, Sampling).
        t = float(t)
        spline = self._spline
        clamped = min(max(t, self.start_time), self.end_time)
        piece = min(max(bisect.bisect_right(self._time_list, clamped) - 1, 0),
                    len(self._time_list) - 2)
        elapsed = clamped - self._time_list[piece]
        row = spline.table[piece].tolist()             # TABLE_COLUMNS of core.path_curve
        c0x, c0y, c1x, c1y, c2x, c2y, c3x, c3y = row[:8]
        if self.timed:
            tau, rate = elapsed, 1.0
        else:
            tau, rate = self._scalar_parameter(piece, elapsed, row)
        first_x = c1x + tau * (2.0 * c2x + 3.0 * tau * c3x)
        first_y = c1y + tau * (2.0 * c2y + 3.0 * tau * c3y)
        second_x = 2.0 * c2x + 6.0 * tau * c3x
        second_y = 2.0 * c2y + 6.0 * tau * c3y
        speed = math.hypot(first_x, first_y)
        v = speed * rate
        w = (first_x * second_y - first_y * second_x) / speed ** 3 * v
        if t < self.start_time or t > self.end_time:
            v = w = 0.0
        anchor = spline.knot_headings.item(piece)
        turn = math.atan2(first_y, first_x) - anchor
        return ReferenceSample(c0x + tau * (c1x + tau * (c2x + tau * c3x)),
                               c0y + tau * (c1y + tau * (c2y + tau * c3y)),
                               anchor + ((turn + math.pi) % (2.0 * math.pi) - math.pi), v, w)

    def _scalar_parameter(self, piece: int, elapsed: float, row: list
                          ) -> Tuple[float, float]:
        """Return (τ, u̇) of an untimed path at ``elapsed`` into a piece: _locate for one."""
        q4, q3, q2, q1, q0, step, length = row[8:]
        sqrt = math.sqrt
        start_speed = self._speeds.item(piece)
        acceleration = self._accelerations.item(piece)
        s_local = min(max(start_speed * elapsed + 0.5 * acceleration * elapsed * elapsed, 0.0),
                      length)
        tau = (s_local / length if length > 0.0 else 0.0) * step
        for _ in range(NEWTON_ITERATIONS):
            # |r'| at the five Gauss nodes of [0, τ] and at τ (Horner, inlined: calls cost)
            arc = 0.0
            for node, weight in GAUSS_RULE:
                u = tau * node
                value = (((q4 * u + q3) * u + q2) * u + q1) * u + q0
                arc += (sqrt(value) if value > 0.0 else 0.0) * weight
            value = (((q4 * tau + q3) * tau + q2) * tau + q1) * tau + q0
            change = (tau * arc - s_local) / (sqrt(value) if value > 0.0 else 0.0)
            tau = min(max(tau - change, 0.0), step)
            if abs(change) <= NEWTON_TOLERANCE * step:
                break
        value = (((q4 * tau + q3) * tau + q2) * tau + q1) * tau + q0
        speed = start_speed + acceleration * elapsed
        return tau, max(speed, 0.0) / (sqrt(value) if value > 0.0 else 0.0)

    def arc_length_at(self, t: float) -> float:
        """
        Return the arc length the reference has covered at time t.

        :param t: [s], finite.
        :return: s ∈ [0, length] [m].
        """
        piece, tau, _ = self._locate(np.array([float(t)]))
        return float(self._spline.s_knots[piece[0]]
                     + self._spline.arc_length(piece, tau)[0])

    def project(self, x: float, y: float, s_hint: Optional[float] = None,
                window: Optional[float] = None) -> Projection:
        """
        Return the point of the curve nearest to (x, y).

        :param x: [m].
        :param y: [m].
        :param s_hint: search around this arc length [m] (where the reference is), or None.
        :param window: only within ±window of ``s_hint`` [m] (so that a path that crosses
            itself is not matched on its other branch); None searches the whole curve,
            O(n).
        :return: the nearest point, its heading and the signed cross-track distance.
        """
        spline = self._spline
        s_knots = spline.s_knots
        first_knot, last_knot = 0, len(s_knots) - 1
        if s_hint is not None and window is not None:
            first_knot = max(0, int(np.searchsorted(s_knots, s_hint - window)) - 1)
            last_knot = min(last_knot, int(np.searchsorted(s_knots, s_hint + window)) + 1)
        knots = np.column_stack((spline.c0[first_knot:last_knot, 0],
                                 spline.c0[first_knot:last_knot, 1]))
        ends = np.vstack((knots[1:], spline.end_point if last_knot == len(s_knots) - 1
                          else spline.c0[last_knot]))
        query = np.array([x, y])
        chord = ends - knots
        chord_sq = np.maximum(np.einsum('ij,ij->i', chord, chord), 1e-300)
        fraction = np.clip(np.einsum('ij,ij->i', query - knots, chord) / chord_sq, 0.0, 1.0)
        distance = np.hypot(*(knots + fraction[:, None] * chord - query).T)
        best = int(np.argmin(distance))
        piece = np.array([first_knot + best])
        step = spline.steps[piece[0]]
        tau = np.array([fraction[best] * step])
        for _ in range(NEWTON_ITERATIONS):
            position, first, second = spline.evaluate(piece, tau)
            offset = position[0] - query
            gradient = offset @ first[0]
            curvature_term = first[0] @ first[0] + offset @ second[0]
            if curvature_term <= 0.0:
                break
            tau = np.clip(tau - gradient / curvature_term, 0.0, step)
        position, first, _ = spline.evaluate(piece, tau)
        speed = math.hypot(first[0, 0], first[0, 1])
        offset = query - position[0]
        cross = (first[0, 0] * offset[1] - first[0, 1] * offset[0]) / speed
        s = float(s_knots[piece[0]] + spline.arc_length(piece, tau)[0])
        return Projection(s, float(position[0, 0]), float(position[0, 1]),
                          float(spline.heading(piece, first)[0]), float(cross))


def follow_timed_path(points: PathPoints) -> PathTrajectory:
    """
    Build the trajectory that passes each pose at its stamp (core.path_curve, timed path).

    :param points: a checked, timed path.
    :return: the trajectory, on the stamps' clock.
    :raises PathError: if the curve (nearly) stops, where it has no heading.
    """
    if not points.timed:
        raise PathError('follow_timed_path needs stamps; use time_path for waypoints')
    times = points.t
    xy = np.column_stack((points.x, points.y))
    ends = min(4, len(times))
    start = end_slope(times[:ends], xy[:ends])
    end = end_slope(times[::-1][:ends], xy[::-1][:ends])
    spline = PlanarSpline(times, xy, clamped_slopes(times, xy, start, end))
    piece, tau = spline.subsamples(CURVATURE_SUBSAMPLES)
    speed = spline.speed(piece, tau)
    slow = np.flatnonzero(speed < MIN_TIMED_SPEED)
    if slow.size:
        when = float(times[piece[slow[0]]] + tau[slow[0]])
        raise PathError(f'the timed path stops near t = {when:.6g} s (speed below '
                        f'{MIN_TIMED_SPEED} m/s), where it has no heading; give it untimed '
                        'and the package times the stops')
    return PathTrajectory(spline, times.copy(), None)


def _check(params: PathTimingParams) -> None:
    problems = validate(params)
    if problems:
        raise ParameterError(problems, 'path timing parameters')


def time_path(points: PathPoints, params: PathTimingParams, *, initial_speed: float = 0.0,
              heading_offset: float = 0.0) -> PathTrajectory:
    """
    Build the fastest trajectory along a waypoint path under the limits.

    The curve as :mod:`~ismc_controller.core.path_curve` says, the profile as
    :mod:`~ismc_controller.core.path_profile` says.

    :param points: a checked path; its stamps, if any, are ignored.
    :param params: the limits and the smoothing.
    :param initial_speed: the speed at the start [m/s], 0 = from rest (see :func:`splice`).
    :param heading_offset: a multiple of 2π added to θr (see :func:`splice`) [rad].
    :return: the trajectory, starting at t = 0 and ending at rest.
    :raises PathError: on a corner too sharp for its segments, or a path too long for
        :data:`~ismc_controller.core.path_input.MAX_POSES` knots.
    :raises ParameterError: on bad parameters.
    """
    _check(params)
    step = params.resample_step
    elements = round_corners(points.x, points.y, params.corner_radius,
                             CORNER_RADIUS_STEPS * step)
    total = float(elements.s0[-1] + elements.length[-1])
    intervals = max(2, math.ceil(total / step))
    if intervals + 1 > MAX_POSES:
        raise PathError(f'the path is {total:.6g} m long: {intervals + 1} knots at '
                        f'resample_step = {step} m is more than the cap of {MAX_POSES}; '
                        'raise resample_step or split the route')
    knots = np.linspace(0.0, total, intervals + 1)
    xy = evaluate_elements(elements, knots)
    start = np.array([math.cos(elements.heading0[0]), math.sin(elements.heading0[0])])
    end = np.array([math.cos(elements.heading0[-1]), math.sin(elements.heading0[-1])])
    spline = PlanarSpline(knots, xy, clamped_slopes(knots, xy, start, end),
                          heading_offset)
    piece, tau = spline.subsamples(CURVATURE_SUBSAMPLES)
    if np.min(spline.speed(piece, tau)) < 0.5:
        raise PathError('the smoothed path degenerates (|dr/ds| < 0.5); raise corner_radius '
                        'or lower resample_step')
    curvature = np.abs(spline.curvature(piece, tau)).reshape(-1, CURVATURE_SUBSAMPLES + 1)
    bound = curvature.max(axis=1) + np.abs(np.diff(curvature, axis=1)).max(axis=1)
    piece_limit = speed_limit(bound, params)
    knot_limit = np.minimum(np.concatenate(([np.inf], piece_limit)),
                            np.concatenate((piece_limit, [np.inf])))
    if initial_speed > 0.0:
        braking = np.sqrt(np.clip(initial_speed ** 2 - 2.0 * params.a_max * spline.s_knots,
                                  0.0, None))
        knot_limit = np.maximum(knot_limit, braking)
    speeds = profile_speeds(spline.piece_lengths, knot_limit, params.a_max, initial_speed)
    durations = 2.0 * spline.piece_lengths / (speeds[:-1] + speeds[1:])
    return PathTrajectory(spline, np.concatenate(([0.0], np.cumsum(durations))), speeds)


def trajectory_from_points(points: PathPoints, params: PathTimingParams) -> PathTrajectory:
    """
    Build the trajectory of a checked path: timed by its stamps, or by the limits.

    :param points: from :func:`~ismc_controller.core.path_input.check_points` or a parser.
    :param params: the limits (used for an untimed path).
    :return: the trajectory.
    :raises PathError: see :func:`follow_timed_path` and :func:`time_path`.
    """
    return follow_timed_path(points) if points.timed else time_path(points, params)


#: A splice's first kept waypoint counts as straight ahead within this of the heading line
#: [m] (module docstring, Replacing): far below any path's tolerance, above rounding.
SPLICE_COLLINEAR = 1e-6


def splice(current: ReferenceSample, x: Sequence[float], y: Sequence[float],
           params: PathTimingParams) -> PathTrajectory:
    """
    Replace the path mid-run: a trajectory along new waypoints from the current reference.

    :param current: the reference state now (position, θ continuous, v ≥ 0).
    :param x: the new waypoints' x [m].
    :param y: the new waypoints' y [m].
    :param params: the limits.
    :return: a trajectory whose t = 0 is now: sample(0) has the current position, heading
        and speed (module docstring, Replacing).
    :raises PathError: on a bad current state or new path.
    """
    _check(params)
    state = np.array(current[:4], dtype=np.float64)
    if not np.all(np.isfinite(state)):
        raise PathError(f'the current reference state is not finite: {tuple(current)!r}')
    if current.v < 0.0:
        raise PathError(f'the current reference drives backwards (v = {current.v} m/s); '
                        'a path is driven forwards')
    new = check_points(x, y, source='new path')
    lead = (2.0 * max(params.corner_radius, current.v ** 2 / (2.0 * params.a_max))
            + params.resample_step)
    distance = np.hypot(new.x - current.x, new.y - current.y)
    far = np.flatnonzero(distance > lead)
    if far.size == 0:
        raise PathError(f'every point of the new path is within the lead-in length '
                        f'{lead:.4g} m of the current position')
    first = int(far[0])
    cos_theta, sin_theta = math.cos(current.theta), math.sin(current.theta)
    ahead_x, ahead_y = new.x[first] - current.x, new.y[first] - current.y
    if abs(cos_theta * ahead_y - sin_theta * ahead_x) <= SPLICE_COLLINEAR \
            and cos_theta * ahead_x + sin_theta * ahead_y > 0.0:
        lead_in = ([current.x], [current.y])     # straight ahead already (module docstring)
    else:
        lead_in = ([current.x, current.x + lead * cos_theta],
                   [current.y, current.y + lead * sin_theta])
    joined = check_points(np.concatenate((lead_in[0], new.x[first:])),
                          np.concatenate((lead_in[1], new.y[first:])),
                          source='spliced path')
    offset = current.theta - math.atan2(math.sin(current.theta), math.cos(current.theta))
    return time_path(joined, params, initial_speed=float(current.v), heading_offset=offset)
