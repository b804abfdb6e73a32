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
Adaptive switching gain for the ISMC law — after Plestan, Shtessel, Brégeault & Poznyak (2010).

F. Plestan, Y. Shtessel, V. Brégeault, A. Poznyak, "New methodologies for adaptive sliding
mode control", International Journal of Control 83(9):1907–1919, 2010,
doi:10.1080/00207179.2010.501385.  Their first method raises the gain while the sliding
variable is outside a vicinity ε of the surface and lets it decrease inside, so the gain
follows the disturbance instead of its worst case: K̇ = K̄·|σ|·sign(|σ| − ε) (their eq. (8)),
with a floor μ > 0.

The law used here (applied to eq. (14), per channel, M = diag(M1, M2))
----------------------------------------------------------------------
With σ = max(|s1|, |s2|) (the measure of the bag spec's ``surface_bound``):

    Ṁ_i = +ρ↑·M_i,max    if σ > ε   and the last command was not clipped
    Ṁ_i = 0              if σ > ε   and the last command was clipped (saturation)          (A1)
    Ṁ_i = −ρ↓·M_i,max    if σ ≤ ε
    M_i ∈ [M_i,min, M_i,max]      (clipped after each step; M_i(t0) = M_i clipped into it)  (A2)

sampled with the law's dt (explicit Euler, exact for piecewise-constant rates):
M_i,k = clip(M_i,k−1 + dt·Ṁ_i(σ_k), M_i,min, M_i,max), and the step k's udisc uses M_k.

Why not Plestan's rate ∝ |σ| as printed: inside the band |σ| is a few mm, so K̄|σ| makes the
gain decay at almost nothing and it never comes down from a transient (the sampled surface
here sits at |s| ≲ 1e-3 at 1 kHz).  The sign form keeps their structure (up outside ε, down
inside, floor) with rates that do not depend on how small σ is; scaling by M_i,max makes ρ↑,
ρ↓ plain rates [1/s] for both channels, whose M carry different units (m/s, rad/s).
ρ↑ ≫ ρ↓: the gain catches a disturbance that outgrows it within 1/ρ↑ (0.05 s by default,
the nominal loop's fast time scale), and drops slowly enough (1/ρ↓ = 2 s) that a periodic
disturbance finds it still high at its next peak.  In discrete time the gain settles into a
cycle just above the disturbance's reach (the accuracy is ε, not the ideal sliding of a
fixed M above the bound): that is the trade — less chattering and control variation at
small disturbances, sliding kept at disturbances above a fixed M's reach (up to M_max).

The band must be wider than the chattering of the sampled law at the largest gain, or the
gain runs up to M_max by itself: the relay moves s by about M·dt per step (max |s| 0.007 at
200 Hz and 0.026 at 100 Hz with M = 3 under (46)), and a larger M chatters more, leaves the
band, and grows further.  Defaults: ε = 0.02 (below the bag spec's surface bound 0.03, so
the gain reacts before the bound is crossed), M ∈ [0.1, 10] (the floor keeps a relay acting;
the ceiling is 3.3× Table 1's M = 3).  **Measured against that default**: at 200 Hz a gain
near the ceiling chatters at max|s| ≈ 0.028 on case (b), beyond the band, and keeps itself
there — after a saturation pulse with v_max = 3.5 the gain stayed at 9.5–10
(system/adaptive_gain.py's saturation case); at 100 Hz more so.  So the gain returns from
M_max only where M_max·T stays well inside ε: widen the band or lower M_max for the rate
(≈ 6 at 200 Hz for ε = 0.02, from the 0.007 at M = 3 above, linear in M).

**No wind-up under saturation**: while the command is clipped (v_max, w_max, a_max,
α_max or the wheel limits) a larger M cannot change what the actuators do; growing it then
would only wind it up towards M_max, and after the saturation the law would chatter at the
wound-up gain.  So growth is frozen while the last command was clipped (conditional
integration, the anti-wind-up of PI loops); decay stays on.  The surface itself does not
wind up under saturation (the integral is fed the applied nominal share, see
:mod:`ismc_controller.core.control_law`).

Symbols: ε ↔ ``adaptation_band`` [rad for s1, m for s2], ρ↑ ↔ ``adaptation_growth`` [1/s],
ρ↓ ↔ ``adaptation_decay`` [1/s], M_i,min/max ↔ ``m1_min``, ``m1_max`` [m/s], ``m2_min``,
``m2_max`` [rad/s].

ROS-free core: standard library only.
"""

from __future__ import annotations

from typing import Tuple

Vector2 = Tuple[float, float]


def initial_gain(m: Vector2, low: Vector2, high: Vector2) -> Vector2:
    """
    Eq. (A2) at t0: the fixed gains clipped into the adaptive range.

    :param m: (M1, M2), the law's fixed gains.
    :param low: (M1,min, M2,min).
    :param high: (M1,max, M2,max).
    :return: the starting gain.
    """
    return (min(max(m[0], low[0]), high[0]), min(max(m[1], low[1]), high[1]))


def adapt_gain(gain: Vector2, surface: Vector2, clipped: bool, dt: float, band: float,
               growth: float, decay: float, low: Vector2, high: Vector2) -> Vector2:
    """
    One sampled step of eqs. (A1)–(A2).

    :param gain: (M1, M2) of the previous step.
    :param surface: s = (s1 [rad], s2 [m]) of this step.
    :param clipped: the previous command was saturated (growth frozen).
    :param dt: time since the previous step [s], ≥ 0.
    :param band: ε, the half-width of the band around the surface.
    :param growth: ρ↑ [1/s].
    :param decay: ρ↓ [1/s].
    :param low: (M1,min, M2,min).
    :param high: (M1,max, M2,max).
    :return: the new (M1, M2).
    """
    sigma = max(abs(surface[0]), abs(surface[1]))
    if sigma > band:
        rate = 0.0 if clipped else growth
    else:
        rate = -decay
    return (min(max(gain[0] + dt * rate * high[0], low[0]), high[0]),
            min(max(gain[1] + dt * rate * high[1], low[1]), high[1]))
