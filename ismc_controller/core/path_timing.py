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
in one of two ways.

1. The curve
------------
Both kinds are a planar cubic spline r(u) = (x(u), y(u)), C² in its parameter u, in Hermite
form on each piece [u_i, u_i+1] (h_i = u_i+1 − u_i, τ = u − u_i, δ_i = (r_i+1 − r_i)/h_i):

    r(τ) = r_i + m_i τ + c_i τ² + d_i τ³,
    c_i = (3δ_i − 2m_i − m_i+1)/h_i,   d_i = (m_i + m_i+1 − 2δ_i)/h_i²,             (S1)

with the slopes m_i solving the C² conditions (de Boor, *A Practical Guide to Splines*,
ch. IV), a diagonally dominant tridiagonal system solved by the Thomas algorithm:

    h_i m_i−1 + 2(h_i−1 + h_i) m_i + h_i−1 m_i+1 = 3(h_i δ_i−1 + h_i−1 δ_i),          (S2)

clamped: m_0 and m_n are given.  From r' and r'' the feed-forward is exact for the curve:

    θr = atan2(y', x'),   κ = (x'y'' − y'x'')/|r'|³,   vr = |r'|·u̇,   wr = κ·vr.      (S3)

θr is made continuous by anchoring each piece to its knot's unwrapped tangent angle (a
piece turns by far less than π).  Arc length s(u) = ∫|r'|du is integrated per piece by
5-point Gauss–Legendre, and u(s) is found by Newton's method on that integral
(ds/du = |r'| > 0, checked), so r(u(s)) is C² in s as well.

**Timed path** (stamps t_k strictly increasing): u = t, knots at the stamps, so the curve
passes each pose at its time; m_0, m_n are the derivatives of the cubic through the first
(last) four poses, which keeps the O(h⁴) accuracy of the clamped spline at the ends.  The
standard interpolation bounds for f ∈ C⁴ (Hall & Meyer, J. Approx. Theory 16, 1976) are

    |r − f| ≤ 5/384·h⁴·|f⁗|,   |r' − f'| ≤ 1/24·h³·|f⁗|,   |r'' − f''| ≤ 3/8·h²·|f⁗|,    (E)

so for a pose sampled from the paper's circle (45) (R = 2 m, ω = 1 rad/s, |f⁗| = Rω⁴) every
h = 50 ms the pose is within 1.6e-7 m, vr within 1.0e-5 m/s and wr, ≈ |δr''|/vr, within
1e-3 rad/s (test_path_timing checks these).  A timed path is followed as given; it must keep
moving (|r'| > 1e-6 m/s: a stop has no heading) and is not checked against the limits.

**Untimed path** (waypoints): the package times it.

* Corners are rounded first: at each waypoint the polyline turns by φ_i; it is replaced by a
  circular arc of radius ρ_i = min(ρ, ½·min(ℓ_in, ℓ_out)/tan(|φ_i|/2)) tangent to both
  segments (ρ = ``corner_radius``; the tangent length ρ_i·tan(|φ_i|/2) is clipped to half of
  each adjacent segment).  A corner whose ρ_i falls below 2·``resample_step`` is refused:
  the turn is too sharp for its segments (a U-turn on the spot cannot be driven forwards on
  a C² curve).  This lines-and-arcs curve is C¹ with piecewise-constant curvature.
* It is resampled every Δ = L/⌈L/δ⌉ of its arc length L, δ = ``resample_step`` (the waypoints'
  spacing no longer matters: a spline through irregular points overshoots), and (S1)-(S2)
  interpolate the samples with u = that arc length, clamped with the unit tangents of the
  end segments.  The spline makes the curvature continuous (C²): it spreads each jump of
  the arcs' curvature over about one Δ, and deviates from the arcs by O(Δ²/ρ).

2. The speed profile (untimed paths)
------------------------------------
Along the spline's arc length the speed must obey, at every point,

    v(s) ≤ v_lim(s) = min( v_max,  √(a_lat,max/|κ|),  w_max/|κ|,  r·ω_wheel,max/(1 + b|κ|/2) )

(the last: the outer wheel turns at (v + |w|·b/2)/r = v(1 + b|κ|/2)/r, (W1) of
:mod:`sim_plant.wheels`).  On each piece |κ| is bounded by its maximum over nine points plus
the largest change between neighbours (a guard for the maximum between them), and each knot
takes the smaller limit of its two pieces.  With v² linear in s on each piece (constant
tangential acceleration a_i = (v_i+1² − v_i²)/(2ΔS_i)), the forward/backward pass of
time-optimal parameterisation along a fixed path (Bobrow, Dubowsky & Gibson, IJRR 4(3),
1985; Shin & McKay, IEEE TAC 30(6), 1985; Pham, IEEE T-RO 30(6), 2014 — here with
acceleration bounds independent of v, so the passes are exact) gives the fastest profile:

    forward:   v_i+1² = min(v_lim,i+1², v_i² + 2a_max ΔS_i),   v_0 = v_start (0 = at rest)
    backward:  v_i²   = min(v_i²,       v_i+1² + 2a_max ΔS_i),  v_n = 0 (ends at rest)

Both passes are cumulative minima of v² ∓ 2a_max·s, so they run vectorised.  Between knots v
is monotone, hence below both knots' limits, hence below the piece's: every limit holds at
every instant, not only at the knots.  The time law is t_i+1 = t_i + 2ΔS_i/(v_i + v_i+1);
within a piece s(t) = S_i + v_i τ + ½a_i τ², v = v_i + a_i τ.  Not limited (left for
later): the angular acceleration ẇ = κ'v² + κa and the wheel acceleration.

Sampling at t finds its piece by bisection, so it costs O(log n) (a Newton solve of fixed
length inside the piece), never O(n).  Outside [start, end] the reference holds the first or
last pose with zero feed-forward.

3. Replacing a path mid-run (:func:`splice`)
--------------------------------------------
The new waypoints are prefixed by the current reference position p and a lead-in point
p + λ(cos θ, sin θ), λ = 2·max(ρ, v²/(2a_max)) + Δ, so the new curve starts at p heading θ
(θr continuous, with the same 2π turn count), straight for at least v²/(2a_max); leading new
waypoints closer than λ to p are dropped (the lead-in replaces them).  The profile starts at
the current speed v (the limits are raised, within the lead-in only, to the braking curve
√(v² − 2a_max s), so a reference that was faster than the new limits brakes at a_max
instead of jumping).  Position, heading and speed are continuous; wr restarts at 0 on the
straight lead-in.

Symbols: v_max ↔ ``v_max`` [m/s], a_max ↔ ``a_max`` [m/s²], a_lat,max ↔
``lateral_acceleration_max`` [m/s²], w_max ↔ ``w_max`` [rad/s], r ↔ ``wheel_radius`` [m],
b ↔ ``wheel_separation`` [m], ω_wheel,max ↔ ``wheel_speed_max`` [rad/s], ρ ↔
``corner_radius`` [m], Δ ↔ ``resample_step`` [m]; κ [1/m], s [m], u [m or s].  Names and
wheel defaults as in ``ControllerParams`` and ``sim_plant.wheels.WheelParams``.

ROS-free core: standard library and numpy.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, Optional, Sequence, Tuple

from ismc_controller.core.parameters import from_mapping, ParameterError, spec, validate
from ismc_controller.core.path_input import check_points, MAX_POSES, PathError, PathPoints
from ismc_controller.core.trajectories import ReferenceSample
import numpy as np

CORNER_RADIUS_STEPS = 2.0        # a rounded corner's radius ≥ this many resample steps
CURVATURE_SUBSAMPLES = 8         # |κ| is checked at this many intervals per piece
MIN_TIMED_SPEED = 1e-6           # a timed path slower than this has no heading [m/s]
NEWTON_ITERATIONS = 8            # at most, for u(s) and the projection
NEWTON_TOLERANCE = 1e-13         # relative to the piece: converged [1]
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(5)
GAUSS_NODES = 0.5 * (_NODES + 1.0)     # on [0, 1]
GAUSS_WEIGHTS = 0.5 * _WEIGHTS


@dataclasses.dataclass(frozen=True)
class PathTimingParams:
    """
    Parameter table of path timing: the base's limits and how a polyline is made smooth.

    The defaults are a small indoor differential-drive base (the wheel geometry of
    ``sim_plant.wheels.WheelParams``: r = 0.1 m, b = 0.5 m): 0.5 m/s, 0.5 m/s², 0.5 m/s²
    sideways, 1 rad/s, wheels at most 6 rad/s (0.6 m/s at the rim).
    """

    v_max: float = spec(0.5, 'Speed limit |vr|.', 'm/s', minimum=1e-3, maximum=20.0)
    a_max: float = spec(0.5, 'Tangential acceleration and deceleration limit |dvr/dt|.',
                        'm/s^2', minimum=1e-3, maximum=50.0)
    lateral_acceleration_max: float = spec(0.5, 'Lateral acceleration limit vr²·|κ|.',
                                           'm/s^2', minimum=1e-3, maximum=50.0)
    w_max: float = spec(1.0, 'Turn rate limit |wr| = |κ|·vr.', 'rad/s', minimum=1e-3,
                        maximum=50.0)
    wheel_radius: float = spec(0.1, 'Wheel radius r of the base.', 'm', minimum=1e-3,
                               maximum=10.0)
    wheel_separation: float = spec(0.5, 'Distance b between the wheels.', 'm', minimum=1e-3,
                                   maximum=100.0)
    wheel_speed_max: float = spec(6.0, 'Wheel speed limit: (|vr| + |wr|·b/2)/r ≤ this; '
                                  '0 = no limit.', 'rad/s', minimum=0.0, maximum=1e5)
    corner_radius: float = spec(0.5, 'Radius ρ of the arc that rounds each corner of a '
                                'waypoint polyline (smaller where the segments are short).',
                                'm', minimum=2e-3, maximum=1e3)
    resample_step: float = spec(0.05, 'Arc-length spacing Δ of the spline knots.', 'm',
                                minimum=1e-3, maximum=10.0)

    def extra_checks(self) -> list:
        """Cross-field check: the spline must resolve a rounded corner."""
        if self.corner_radius < CORNER_RADIUS_STEPS * self.resample_step:
            return [f'corner_radius: {self.corner_radius} m is below '
                    f'{CORNER_RADIUS_STEPS:g}·resample_step = '
                    f'{CORNER_RADIUS_STEPS * self.resample_step} m: the spline could not '
                    'resolve the corner']
        return []

    @classmethod
    def from_mapping(cls, mapping: dict) -> 'PathTimingParams':
        """
        Build from a plain mapping of fields.

        :param mapping: field name → value.
        :return: a validated table.
        :raises ParameterError: on a bad value.
        """
        return from_mapping(cls, mapping, what='path timing parameters')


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


def speed_limit(curvature: np.ndarray, params: PathTimingParams) -> np.ndarray:
    """
    Return v_lim(κ), the fastest speed the limits allow on a curvature (module docstring, 2).

    :param curvature: κ [1/m], any shape.
    :param params: the limits.
    :return: v_lim [m/s], same shape, finite and positive.
    """
    k = np.abs(np.asarray(curvature, dtype=np.float64))
    limit = np.full(k.shape, params.v_max)
    with np.errstate(divide='ignore'):
        limit = np.minimum(limit, np.sqrt(params.lateral_acceleration_max / k))
        limit = np.minimum(limit, params.w_max / k)
    if params.wheel_speed_max > 0.0:
        limit = np.minimum(limit, params.wheel_radius * params.wheel_speed_max
                           / (1.0 + 0.5 * params.wheel_separation * k))
    return limit


def profile_speeds(piece_lengths: np.ndarray, knot_limits: np.ndarray, a_max: float,
                   v_start: float = 0.0, v_end: float = 0.0) -> np.ndarray:
    """
    Return the fastest knot speeds under the limits and |dv/dt| ≤ a_max (forward/backward).

    :param piece_lengths: ΔS_i > 0 [m], n values.
    :param knot_limits: v_lim at the n + 1 knots [m/s].
    :param a_max: the acceleration limit [m/s²].
    :param v_start: the speed at the first knot [m/s] (it overrides the first limit).
    :param v_end: the speed at the last knot [m/s], ≤ its limit.
    :return: v_i [m/s], n + 1 values.
    """
    s = np.concatenate(([0.0], np.cumsum(piece_lengths)))
    limit_sq = np.square(np.asarray(knot_limits, dtype=np.float64))
    limit_sq[0] = v_start * v_start
    limit_sq[-1] = min(limit_sq[-1], v_end * v_end)
    # forward: v² − 2a s is non-increasing: a cumulative minimum
    forward = np.minimum.accumulate(limit_sq - 2.0 * a_max * s) + 2.0 * a_max * s
    forward = np.minimum(forward, limit_sq)
    # backward: v² + 2a s is non-decreasing: a cumulative minimum from the end
    backward = (np.minimum.accumulate((forward + 2.0 * a_max * s)[::-1])[::-1]
                - 2.0 * a_max * s)
    return np.sqrt(np.clip(np.minimum(forward, backward), 0.0, None))


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def _solve_tridiagonal(sub: Sequence[float], diag: Sequence[float], sup: Sequence[float],
                       rhs: np.ndarray) -> np.ndarray:
    """Thomas algorithm for a diagonally dominant system with two right-hand sides."""
    count = len(diag)
    a, b, c = list(sub), list(diag), list(sup)
    dx, dy = rhs[:, 0].tolist(), rhs[:, 1].tolist()
    cp = [0.0] * count
    for i in range(count):
        if i == 0:
            den = b[0]
        else:
            den = b[i] - a[i] * cp[i - 1]
            dx[i] -= a[i] * dx[i - 1]
            dy[i] -= a[i] * dy[i - 1]
        cp[i] = c[i] / den
        dx[i] /= den
        dy[i] /= den
    for i in range(count - 2, -1, -1):
        dx[i] -= cp[i] * dx[i + 1]
        dy[i] -= cp[i] * dy[i + 1]
    return np.column_stack((dx, dy))


def _clamped_slopes(knots: np.ndarray, points: np.ndarray, start: np.ndarray,
                    end: np.ndarray) -> np.ndarray:
    """Return the knot slopes m_i of the clamped C² cubic spline, (S2)."""
    h = np.diff(knots)
    delta = np.diff(points, axis=0) / h[:, None]
    slopes = np.empty_like(points)
    slopes[0], slopes[-1] = start, end
    if len(h) == 1:
        return slopes
    sub, sup = h[1:].copy(), h[:-1].copy()
    diag = 2.0 * (h[:-1] + h[1:])
    rhs = 3.0 * (h[1:, None] * delta[:-1] + h[:-1, None] * delta[1:])
    rhs[0] -= sub[0] * slopes[0]
    rhs[-1] -= sup[-1] * slopes[-1]
    slopes[1:-1] = _solve_tridiagonal(sub, diag, sup, rhs)
    return slopes


class _PlanarSpline:
    """The cubic r(u) of (S1) with its arc length and continuous heading."""

    def __init__(self, knots: np.ndarray, points: np.ndarray, slopes: np.ndarray,
                 heading_offset: float = 0.0) -> None:
        self.knots = knots
        self.steps = np.diff(knots)
        h = self.steps[:, None]
        delta = np.diff(points, axis=0) / h
        self.c0, self.c1 = points[:-1], slopes[:-1]
        self.c2 = (3.0 * delta - 2.0 * slopes[:-1] - slopes[1:]) / h
        self.c3 = (slopes[:-1] + slopes[1:] - 2.0 * delta) / (h * h)
        self.end_point = points[-1]
        # |r'(τ)|² as a quartic in τ, per piece (Horner order: τ⁴ … τ⁰)
        b0, b1, b2 = self.c1, 2.0 * self.c2, 3.0 * self.c3
        self.speed_sq = np.column_stack([
            np.sum(b2 * b2, axis=1), np.sum(2.0 * b1 * b2, axis=1),
            np.sum(b1 * b1 + 2.0 * b0 * b2, axis=1), np.sum(2.0 * b0 * b1, axis=1),
            np.sum(b0 * b0, axis=1)])
        pieces = np.arange(len(self.steps))
        self.piece_lengths = self.arc_length(pieces, self.steps)
        self.s_knots = np.concatenate(([0.0], np.cumsum(self.piece_lengths)))
        self.knot_headings = np.unwrap(np.arctan2(slopes[:, 1], slopes[:, 0])) + heading_offset

    def evaluate(self, piece: np.ndarray, tau: np.ndarray
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = tau[:, None]
        c0, c1, c2, c3 = self.c0[piece], self.c1[piece], self.c2[piece], self.c3[piece]
        position = c0 + t * (c1 + t * (c2 + t * c3))
        first = c1 + t * (2.0 * c2 + 3.0 * t * c3)
        second = 2.0 * c2 + 6.0 * t * c3
        return position, first, second

    def speed(self, piece: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """|r'| at τ; τ has the shape of ``piece`` or one more axis."""
        q = self.speed_sq[piece]
        if tau.ndim > piece.ndim:
            q = q[:, None, :]
        value = q[..., 0]
        for index in range(1, 5):
            value = value * tau + q[..., index]
        return np.sqrt(np.maximum(value, 0.0))

    def arc_length(self, piece: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """∫₀^τ |r'| on each piece, 5-point Gauss–Legendre."""
        return tau * (self.speed(piece, tau[:, None] * GAUSS_NODES) @ GAUSS_WEIGHTS)

    def parameter_at(self, piece: np.ndarray, s_local: np.ndarray) -> np.ndarray:
        """Invert the arc length on each piece by Newton's method: τ with ∫₀^τ |r'| = s."""
        length = self.piece_lengths[piece]
        step = self.steps[piece]
        tau = np.where(length > 0.0, s_local / np.where(length > 0.0, length, 1.0), 0.0) * step
        for _ in range(NEWTON_ITERATIONS):
            change = (self.arc_length(piece, tau) - s_local) / self.speed(piece, tau)
            tau = np.minimum(np.maximum(tau - change, 0.0), step)
            if np.all(np.abs(change) <= NEWTON_TOLERANCE * step):
                break
        return tau

    def heading(self, piece: np.ndarray, first: np.ndarray) -> np.ndarray:
        anchor = self.knot_headings[piece]
        return anchor + _wrap(np.arctan2(first[:, 1], first[:, 0]) - anchor)

    def subsamples(self, count: int) -> Tuple[np.ndarray, np.ndarray]:
        """Return (piece, τ) of count + 1 evenly spaced points on every piece."""
        fractions = np.linspace(0.0, 1.0, count + 1)
        piece = np.repeat(np.arange(len(self.steps)), count + 1)
        return piece, np.tile(fractions, len(self.steps)) * self.steps[piece]

    def curvature(self, piece: np.ndarray, tau: np.ndarray) -> np.ndarray:
        _, first, second = self.evaluate(piece, tau)
        cross = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
        return cross / np.hypot(first[:, 0], first[:, 1]) ** 3


class PathTrajectory:
    """
    A path as a reference trajectory: the interface of ``Trajectory``, plus the arrays.

    Build it with :func:`trajectory_from_points`, :func:`time_path`,
    :func:`follow_timed_path` or :func:`splice` (see the module docstring).
    """

    def __init__(self, spline: _PlanarSpline, knot_times: np.ndarray,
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
        Return qr(t) and ur(t), in O(log n).

        :param t: time on the path's clock [s].
        :return: the reference sample.
        :raises ValueError: if ``t`` is not finite.
        """
        if not math.isfinite(t):
            raise ValueError(f'reference time must be finite, got {t!r}')
        row = self.sample_many(np.array([t]))[0]
        return ReferenceSample(*(float(value) for value in row))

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


def _end_slope(knots: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Return the derivative at knots[0] of the polynomial (degree ≤ 3) through the points."""
    degree = len(knots) - 1
    offsets = knots - knots[0]
    scale = float(np.max(np.abs(offsets)))
    slope = np.empty(2)
    for axis in range(2):
        coefficients = np.polynomial.polynomial.polyfit(offsets / scale, points[:, axis],
                                                        degree)
        slope[axis] = coefficients[1] / scale
    return slope


def follow_timed_path(points: PathPoints) -> PathTrajectory:
    """
    Build the trajectory that passes each pose at its stamp (module docstring, 1).

    :param points: a checked, timed path.
    :return: the trajectory, on the stamps' clock.
    :raises PathError: if the curve (nearly) stops, where it has no heading.
    """
    if not points.timed:
        raise PathError('follow_timed_path needs stamps; use time_path for waypoints')
    times = points.t
    xy = np.column_stack((points.x, points.y))
    ends = min(4, len(times))
    start = _end_slope(times[:ends], xy[:ends])
    end = _end_slope(times[::-1][:ends], xy[::-1][:ends])
    spline = _PlanarSpline(times, xy, _clamped_slopes(times, xy, start, end))
    piece, tau = spline.subsamples(CURVATURE_SUBSAMPLES)
    speed = spline.speed(piece, tau)
    slow = np.flatnonzero(speed < MIN_TIMED_SPEED)
    if slow.size:
        when = float(times[piece[slow[0]]] + tau[slow[0]])
        raise PathError(f'the timed path stops near t = {when:.6g} s (speed below '
                        f'{MIN_TIMED_SPEED} m/s), where it has no heading; give it untimed '
                        'and the package times the stops')
    return PathTrajectory(spline, times.copy(), None)


class _Elements(NamedTuple):
    """Lines and arcs: start arc length, start point, start heading, curvature, length."""

    s0: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    heading0: np.ndarray
    curvature: np.ndarray
    length: np.ndarray


def _round_corners(x: np.ndarray, y: np.ndarray, radius: float, min_radius: float
                   ) -> _Elements:
    """Replace each corner of the polyline by a tangent arc (module docstring, 1)."""
    dx, dy = np.diff(x), np.diff(y)
    segment = np.hypot(dx, dy)
    heading = np.arctan2(dy, dx)
    turn = _wrap(heading[1:] - heading[:-1])                 # at waypoints 1 .. n-2
    half_tan = np.tan(0.5 * np.abs(turn))
    straight = half_tan < 1e-12
    tangent = np.minimum.reduce([radius * half_tan, 0.5 * segment[:-1], 0.5 * segment[1:]])
    tangent[straight] = 0.0
    corner_radius = np.where(straight, np.inf, tangent / np.where(straight, 1.0, half_tan))
    tight = np.flatnonzero(corner_radius < min_radius)
    if tight.size:
        i = int(tight[0])
        raise PathError(
            f'the path turns by {math.degrees(abs(turn[i])):.1f}° at waypoint {i + 1} '
            f'between segments of {segment[i]:.4g} m and {segment[i + 1]:.4g} m: the '
            f'rounded corner would have a radius of {corner_radius[i]:.4g} m, below '
            f'{min_radius:.4g} m (2·resample_step); a base driven forwards cannot turn on '
            'the spot on a C² curve - space the waypoints, or lower resample_step')
    trim = np.concatenate(([0.0], tangent, [0.0]))           # per waypoint
    line_length = segment - trim[:-1] - trim[1:]
    arc_length = np.abs(turn) * np.where(straight, 0.0, corner_radius)
    safe_radius = np.where(straight, 1.0, corner_radius)
    arc_curvature = np.where(straight, 0.0, np.sign(turn) / safe_radius)
    count = len(segment)
    lengths = np.empty(2 * count - 1)
    lengths[0::2], lengths[1::2] = line_length, arc_length
    headings = np.empty(2 * count - 1)
    headings[0::2], headings[1::2] = heading, heading[:-1]
    curvature = np.zeros(2 * count - 1)
    curvature[1::2] = arc_curvature
    start_x = np.empty(2 * count - 1)
    start_y = np.empty(2 * count - 1)
    start_x[0::2] = x[:-1] + trim[:-1] * np.cos(heading)
    start_y[0::2] = y[:-1] + trim[:-1] * np.sin(heading)
    start_x[1::2] = x[1:-1] - tangent * np.cos(heading[:-1])
    start_y[1::2] = y[1:-1] - tangent * np.sin(heading[:-1])
    s0 = np.concatenate(([0.0], np.cumsum(lengths)[:-1]))
    return _Elements(s0, start_x, start_y, headings, curvature, lengths)


def _evaluate_elements(elements: _Elements, s: np.ndarray) -> np.ndarray:
    """Points at arc lengths s on the lines and arcs (exact: the chord of each arc)."""
    index = np.clip(np.searchsorted(elements.s0, s, side='right') - 1, 0,
                    len(elements.s0) - 1)
    along = np.clip(s - elements.s0[index], 0.0, elements.length[index])
    k = elements.curvature[index]
    chord = along * np.sinc(k * along / (2.0 * math.pi))     # 2 sin(kσ/2)/k
    direction = elements.heading0[index] + 0.5 * k * along
    return np.column_stack((elements.x0[index] + chord * np.cos(direction),
                            elements.y0[index] + chord * np.sin(direction)))


def _check(params: PathTimingParams) -> None:
    problems = validate(params)
    if problems:
        raise ParameterError(problems, 'path timing parameters')


def time_path(points: PathPoints, params: PathTimingParams, *, initial_speed: float = 0.0,
              heading_offset: float = 0.0) -> PathTrajectory:
    """
    Build the fastest trajectory along a waypoint path under the limits (module docstring).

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
    elements = _round_corners(points.x, points.y, params.corner_radius,
                              CORNER_RADIUS_STEPS * step)
    total = float(elements.s0[-1] + elements.length[-1])
    intervals = max(2, math.ceil(total / step))
    if intervals + 1 > MAX_POSES:
        raise PathError(f'the path is {total:.6g} m long: {intervals + 1} knots at '
                        f'resample_step = {step} m is more than the cap of {MAX_POSES}; '
                        'raise resample_step or split the route')
    knots = np.linspace(0.0, total, intervals + 1)
    xy = _evaluate_elements(elements, knots)
    start = np.array([math.cos(elements.heading0[0]), math.sin(elements.heading0[0])])
    end = np.array([math.cos(elements.heading0[-1]), math.sin(elements.heading0[-1])])
    spline = _PlanarSpline(knots, xy, _clamped_slopes(knots, xy, start, end),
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


def splice(current: ReferenceSample, x: Sequence[float], y: Sequence[float],
           params: PathTimingParams) -> PathTrajectory:
    """
    Replace the path mid-run: a trajectory along new waypoints from the current reference.

    :param current: the reference state now (position, θ continuous, v ≥ 0).
    :param x: the new waypoints' x [m].
    :param y: the new waypoints' y [m].
    :param params: the limits.
    :return: a trajectory whose t = 0 is now: sample(0) has the current position, heading
        and speed (module docstring, 3).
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
    lead_x = current.x + lead * math.cos(current.theta)
    lead_y = current.y + lead * math.sin(current.theta)
    joined = check_points(np.concatenate(([current.x, lead_x], new.x[first:])),
                          np.concatenate(([current.y, lead_y], new.y[first:])),
                          source='spliced path')
    offset = current.theta - math.atan2(math.sin(current.theta), math.cos(current.theta))
    return time_path(joined, params, initial_speed=float(current.v), heading_offset=offset)
