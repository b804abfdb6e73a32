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
A path's curve: the C² cubic spline through its poses, and a polyline's rounded corners.

The geometry of :mod:`ismc_controller.core.path_timing` (which times it): a timed path's
spline in its stamps, an untimed path's lines and arcs resampled by arc length and splined.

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

Symbols: ρ ↔ ``corner_radius`` [m], Δ ↔ ``resample_step`` [m] (of
:class:`~ismc_controller.core.path_profile.PathTimingParams`); h, τ, u [m or s], κ [1/m],
s [m].

ROS-free core: standard library and numpy.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence, Tuple

from ismc_controller.core.path_input import PathError
import numpy as np

NEWTON_ITERATIONS = 8            # at most, for u(s) and the projection
NEWTON_TOLERANCE = 1e-13         # relative to the piece: converged [1]
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(5)
GAUSS_NODES = 0.5 * (_NODES + 1.0)     # on [0, 1]
GAUSS_WEIGHTS = 0.5 * _WEIGHTS
#: The columns of :attr:`PlanarSpline.table`, one row per piece: the coefficients of (S1),
#: |r'(τ)|² as a quartic (Horner order), h_i and the piece's arc length.
TABLE_COLUMNS = ('c0x', 'c0y', 'c1x', 'c1y', 'c2x', 'c2y', 'c3x', 'c3y',
                 'q4', 'q3', 'q2', 'q1', 'q0', 'step', 'length')


def wrap_angles(angle: np.ndarray) -> np.ndarray:
    """
    Wrap angles to [−π, π), elementwise (numpy's remainder: the sign of the divisor).

    :param angle: [rad], any shape.
    :return: the wrapped angles [rad].
    """
    return np.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def solve_tridiagonal(sub: Sequence[float], diag: Sequence[float], sup: Sequence[float],
                      rhs: np.ndarray) -> np.ndarray:
    """
    Solve a diagonally dominant tridiagonal system with two right-hand sides (Thomas).

    :param sub: the sub-diagonal (its first entry unused).
    :param diag: the diagonal.
    :param sup: the super-diagonal (its last entry unused).
    :param rhs: the right-hand sides, shape (n, 2).
    :return: the solution, shape (n, 2).
    """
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


def clamped_slopes(knots: np.ndarray, points: np.ndarray, start: np.ndarray,
                   end: np.ndarray) -> np.ndarray:
    """
    Return the knot slopes m_i of the clamped C² cubic spline, (S2).

    :param knots: u_i, strictly increasing.
    :param points: r_i, shape (n + 1, 2).
    :param start: m_0.
    :param end: m_n.
    :return: the slopes, shape (n + 1, 2).
    """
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
    slopes[1:-1] = solve_tridiagonal(sub, diag, sup, rhs)
    return slopes


class PlanarSpline:
    """
    The cubic r(u) of (S1) with its arc length and continuous heading.

    Per piece i: the coefficients ``c0`` … ``c3`` (rows, (x, y)), ``steps`` h_i, the quartic
    |r'(τ)|² in Horner order (``speed_sq``), ``piece_lengths`` — all views into ``table``
    (:data:`TABLE_COLUMNS`) — and per knot the arc length ``s_knots`` and the unwrapped
    tangent angle ``knot_headings``.  The methods take arrays of
    pieces and τ (one query per element).
    """

    def __init__(self, knots: np.ndarray, points: np.ndarray, slopes: np.ndarray,
                 heading_offset: float = 0.0) -> None:
        """
        Build the spline from its knots, points and slopes.

        :param knots: u_i, strictly increasing.
        :param points: r_i, shape (n + 1, 2).
        :param slopes: m_i of :func:`clamped_slopes`.
        :param heading_offset: added to every heading (a multiple of 2π) [rad].
        """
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
        # One row per piece (TABLE_COLUMNS), so that one sample reads its piece in one call
        # (PathTrajectory.sample); the arrays above become views into it.
        self.table = np.column_stack((self.c0, self.c1, self.c2, self.c3, self.speed_sq,
                                      self.steps, self.piece_lengths))
        self.c0, self.c1, self.c2, self.c3 = (self.table[:, i:i + 2] for i in (0, 2, 4, 6))
        self.speed_sq = self.table[:, 8:13]
        self.steps, self.piece_lengths = self.table[:, 13], self.table[:, 14]

    def evaluate(self, piece: np.ndarray, tau: np.ndarray
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return r, r' and r'' at τ on each piece, each of shape (len(τ), 2)."""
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
        """Return θr, continuous: the tangent r' = ``first`` anchored to its knot's angle."""
        anchor = self.knot_headings[piece]
        return anchor + wrap_angles(np.arctan2(first[:, 1], first[:, 0]) - anchor)

    def subsamples(self, count: int) -> Tuple[np.ndarray, np.ndarray]:
        """Return (piece, τ) of count + 1 evenly spaced points on every piece."""
        fractions = np.linspace(0.0, 1.0, count + 1)
        piece = np.repeat(np.arange(len(self.steps)), count + 1)
        return piece, np.tile(fractions, len(self.steps)) * self.steps[piece]

    def curvature(self, piece: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Return κ = (x'y'' − y'x'')/|r'|³ at τ on each piece [1/m]."""
        _, first, second = self.evaluate(piece, tau)
        cross = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
        return cross / np.hypot(first[:, 0], first[:, 1]) ** 3


def end_slope(knots: np.ndarray, points: np.ndarray) -> np.ndarray:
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


class Elements(NamedTuple):
    """Lines and arcs: start arc length, start point, start heading, curvature, length."""

    s0: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    heading0: np.ndarray
    curvature: np.ndarray
    length: np.ndarray


def round_corners(x: np.ndarray, y: np.ndarray, radius: float, min_radius: float
                  ) -> Elements:
    """
    Replace each corner of the polyline by a tangent arc (module docstring).

    :param x: the waypoints' x [m].
    :param y: the waypoints' y [m].
    :param radius: ρ, the largest corner radius [m].
    :param min_radius: a corner whose radius must fall below this is refused [m].
    :return: the lines and arcs.
    :raises PathError: on a corner too sharp for its segments.
    """
    dx, dy = np.diff(x), np.diff(y)
    segment = np.hypot(dx, dy)
    heading = np.arctan2(dy, dx)
    turn = wrap_angles(heading[1:] - heading[:-1])         # at waypoints 1 .. n-2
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
    return Elements(s0, start_x, start_y, headings, curvature, lengths)


def evaluate_elements(elements: Elements, s: np.ndarray) -> np.ndarray:
    """Return the points at arc lengths s on the lines and arcs (exact: each arc's chord)."""
    index = np.clip(np.searchsorted(elements.s0, s, side='right') - 1, 0,
                    len(elements.s0) - 1)
    along = np.clip(s - elements.s0[index], 0.0, elements.length[index])
    k = elements.curvature[index]
    chord = along * np.sinc(k * along / (2.0 * math.pi))     # 2 sin(kσ/2)/k
    direction = elements.heading0[index] + 0.5 * k * along
    return np.column_stack((elements.x0[index] + chord * np.cos(direction),
                            elements.y0[index] + chord * np.sin(direction)))
