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
Wheel-aware command shaping: fit a command into the wheels' limits, keeping its curvature.

A differential-drive base turns u = (v, w) into wheel speeds (r: wheel radius, b: separation)

    ωR = (v + w·b/2) / r,   ωL = (v − w·b/2) / r,

both linear in u.  A motor that clips its own wheel at ω_max changes the curvature κ = w/v of
the command, so the robot leaves the path it was asked to follow.  Shaping instead scales the
whole command, u' = λ·u with λ ∈ [0, 1]: the curvature (and the sign of v and w) is kept and
only the speed along the path is reduced.  The constraints on λ are linear:

    speed:         |λ·ωi(u)| ≤ ω_max
    acceleration:  |λ·ωi(u) − ωi(u_prev)| ≤ α_max·dt     (u_prev: the last applied command)

each an interval of λ; the largest λ in their intersection with [0, 1] is taken.  When the
intersection is empty (the last command is so far from any multiple of u that the wheels
cannot get there in one step, e.g. reversing the curvature at full speed), the wheel speeds
are moved towards those of u as far as the acceleration limit allows, each wheel on its own,
then clipped to ±ω_max: the closest feasible command, whose curvature is then in between.

Effect on the sliding variable (with :mod:`ismc_controller.core.control_law`): shaping is one
more saturation, so the integral is fed with the nominal share of what was applied,
u' − udisc, instead of uc (the integral-under-saturation rule).  Then s still measures only
the disturbance and the error it leaves; without the rule it would wind up by
∫Hg·(u' − uc) dτ while the reference is infeasible and a reaching phase would follow.  With
it s stays bounded while the command is scaled and the loop tracks again, without a
reaching phase, once the reference is feasible (tested on a line that is first too fast).

All limits 0 (the default) or r = 0: shaping is off and the law is the paper's.

ROS-free core: standard library only.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

Vector2 = Tuple[float, float]


def wheel_speeds(command: Vector2, radius: float, separation: float) -> Vector2:
    """
    Return (ωL, ωR) [rad/s] of a command (v [m/s], w [rad/s]).

    :param command: (v, w).
    :param radius: r [m], > 0.
    :param separation: b [m], > 0.
    """
    half = 0.5 * command[1] * separation
    return ((command[0] - half) / radius, (command[0] + half) / radius)


def _interval(a: float, centre: float, half_width: float) -> Optional[Vector2]:
    """Return the λ with |λ·a − centre| ≤ half_width as (lo, hi), or None if there are none."""
    if a == 0.0:
        return (-math.inf, math.inf) if abs(centre) <= half_width else None
    lo, hi = (centre - half_width) / a, (centre + half_width) / a
    return (lo, hi) if lo <= hi else (hi, lo)


def shape_command(command: Vector2, previous: Optional[Vector2], dt: float, radius: float,
                  separation: float, speed_max: float, acceleration_max: float
                  ) -> Tuple[Vector2, bool]:
    """
    Fit a command into the wheel limits (see the module docstring).

    :param command: the wanted (v, w).
    :param previous: the last applied (v, w), or None after a reset (the base at rest).
    :param dt: the period the command will be held for [s] (the acceleration limit allows
        α_max·dt of change; dt = 0 with an acceleration limit allows none).
    :param radius: r [m]; 0 switches shaping off.
    :param separation: b [m].
    :param speed_max: ω_max [rad/s]; 0 = no speed limit.
    :param acceleration_max: α_max [rad/s²]; 0 = no acceleration limit.
    :return: (the command to apply, True if it differs from the wanted one).
    """
    if radius <= 0.0 or (speed_max <= 0.0 and acceleration_max <= 0.0):
        return command, False
    wanted = wheel_speeds(command, radius, separation)
    before = wheel_speeds(previous, radius, separation) if previous is not None else (0.0, 0.0)
    lo, hi = 0.0, 1.0
    for index in (0, 1):
        constraints = []
        if speed_max > 0.0:
            constraints.append(_interval(wanted[index], 0.0, speed_max))
        if acceleration_max > 0.0:
            constraints.append(_interval(wanted[index], before[index], acceleration_max * dt))
        for found in constraints:
            if found is None:
                lo, hi = 1.0, 0.0
            else:
                lo, hi = max(lo, found[0]), min(hi, found[1])
    if lo <= hi:
        if hi >= 1.0:
            return command, False
        return (hi * command[0], hi * command[1]), True
    # No multiple of the command is reachable: the closest feasible wheel speeds.
    step = acceleration_max * dt if acceleration_max > 0.0 else math.inf
    speeds = []
    for index in (0, 1):
        value = min(max(wanted[index], before[index] - step), before[index] + step)
        if speed_max > 0.0:
            value = min(max(value, -speed_max), speed_max)
        speeds.append(value)
    left, right = speeds
    return (0.5 * radius * (right + left), radius * (right - left) / separation), True
