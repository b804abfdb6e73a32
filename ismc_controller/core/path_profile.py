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
The speed profile of a path under the base's limits: the limits table, v_lim(κ), the passes.

:class:`PathTimingParams` is the base's table (its defaults: a small indoor
differential-drive base); :mod:`ismc_controller.core.path_timing` times a curve of
:mod:`ismc_controller.core.path_curve` with :func:`speed_limit` and :func:`profile_speeds`.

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

Symbols: v_max ↔ ``v_max`` [m/s], a_max ↔ ``a_max`` [m/s²], a_lat,max ↔
``lateral_acceleration_max`` [m/s²], w_max ↔ ``w_max`` [rad/s], r ↔ ``wheel_radius`` [m],
b ↔ ``wheel_separation`` [m], ω_wheel,max ↔ ``wheel_speed_max`` [rad/s], ρ ↔
``corner_radius`` [m], Δ ↔ ``resample_step`` [m]; κ [1/m], s [m], u [m or s].  Names and
wheel defaults as in ``ControllerParams`` and ``sim_plant.wheels.WheelParams``.

ROS-free core: standard library and numpy.
"""

from __future__ import annotations

import dataclasses

from ismc_controller.core.parameters import from_mapping, spec
import numpy as np

CORNER_RADIUS_STEPS = 2.0        # a rounded corner's radius ≥ this many resample steps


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


def speed_limit(curvature: np.ndarray, params: PathTimingParams) -> np.ndarray:
    """
    Return v_lim(κ), the fastest speed the limits allow on a curvature (module docstring).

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
