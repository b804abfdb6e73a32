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
Sliding health: the equivalent control as a disturbance estimate, and how thin the margin is.

ISMC's guarantee holds while the matched disturbance stays inside the switching term's
reach.  On the sliding surface the low-pass filtered switching term *is* the equivalent
control, which is minus the matched disturbance (Utkin, *Sliding Modes in Control and
Optimization*, 1992; Shtessel, Edwards, Fridman & Levant, *Sliding Mode Control and
Observation*, Birkhäuser 2014, §1.2 and ch. 2): the controller can estimate what it rejects,
and see the margin shrink before it leaves the surface.

The estimate, derived from this package's law (:mod:`ismc_controller.core.control_law`)
---------------------------------------------------------------------------------------
The plant (33) in the error coordinates is q̇e = f + g·(v + p1, w + p3) + g⊥·p2 (34), with
g⊥ = (−sin θe, cos θe, 0): p̄ = (p1, p3) enters through the input channels (matched), p2 does
not (unmatched).  The applied command is u = uc_eff + ud, where ud is the switching term as
applied (after the law's filter τ, ``ControlOutput.switching``) and uc_eff the nominal share
the integral of s is fed with (uc, or u_applied − ud under saturation).  Differentiating
s = s0(qe) − s0(qe(t0)) − ∫ H·(f + g·uc_eff) dτ (10):

    ṡ = H·q̇e − H·(f + g·uc_eff) = H·g·(ud + p̄) + H·g⊥·p2 = H·g·(ud + p̄),             (H1)

since H·g⊥ = 0 (18).  On the surface ṡ ≡ 0, and H·g = [[0, 1], [1, b]] has det −1, so

    ud,eq = −p̄:   p̂1 = −ud,v  (the v channel, M1),   p̂3 = −ud,w  (the w channel, M2).     (H2)

(H1) holds under saturation too (the integral is fed what was applied), so does (H2).  p2
leaves no trace in ṡ: it is not observable this way (its estimate is not given: 0).

The sampled switching term is the relay ±M·z/‖z‖ (14) through the law's filter: ud carries
the equivalent control plus a ripple at up to the Nyquist rate π/dt, and the sampled loop is
never exactly on the surface — s moves by what ud overshoots or misses.  (H1) says by how
much: off the surface p̄ = (Hg)⁻¹·ṡ − ud, with (Hg)⁻¹ = [[−b, 1], [1, 0]],
b = ye cos θe − xe sin θe.  Over one period, with ud_{k−1} held (it is part of the held
command) and Hg taken at its start,

    e_k = (Hg_{k−1})⁻¹·(s_k − s_{k−1})/dt − ud_{k−1}:
    ê1 = (s2,k − s2,k−1 − b_{k−1}·(s1,k − s1,k−1))/dt − ud_v,k−1,
    ê3 = (s1,k − s1,k−1)/dt − ud_w,k−1,                                                 (H3)

the mean of p̄ over [t_{k−1}, t_k] (up to the drift of Hg within the period).  On the surface
(Δs = 0) it is (H2); off it, it adds what the ripple put into s, so the ripple cancels instead
of being filtered out (at 100 Hz the plain −ud filtered with τh = 0.02 s is off by ±0.7 m/s
under a 2 rad/s sinusoid, (H3) by the lag alone), and it keeps estimating p̄ when p̄ has left
the reach and sliding is lost (−ud alone cannot exceed M: the ratio below would stop at 1).
A first-order filter with time constant τh takes out the measurement noise that Δs/dt
carries on a robot.  (A correction of the integral in real time,
:meth:`IsmcController.adjust_integral`, moves s without a disturbance: a caller that applies
one takes it out of Δs with :meth:`SlidingHealth.shift_surface`, as the controller node does;
the lock-step loop applies none.)

    d̂_k = d̂_{k−1} + (1 − e^{−dt/τh})·(e_k − d̂_{k−1}),   d̂_0 = −ud_0 (= 0 at t0).      (H4)

Choice of τh (``time_constant``, default 0.02 s), between the control period and the loop's
time scale:

* **τh ≥ the control period dt** (refused otherwise, :func:`time_constant_problems`):
  e_k is already the mean over one period, and Δs/dt carries the pose noise of one period
  amplified by 1/dt; a τh below dt gives each new sample a weight 1 − e^{−dt/τh} > 0.63, no
  filter at all.  The default 0.02 s equals the period of the slowest rate the package runs
  (50 Hz), so it is accepted at every rate.
* **τh ≪ the loop's time scale**: the nominal loop's poles are −1.1, −19, −20 s⁻¹ and the
  sliding reaches within the law's τ = 0.02 s; the estimate lags by τh + dt/2 (the period
  mean).  For a sinusoid of amplitude A at ω the error is at most A·ω·(τh + dt/2), and
  |d̂| = A/√(1 + ω²τh²): 0.05·A at 2 rad/s and 100 Hz, 0.4·A at the paper's 20 rad/s (mostly
  phase: the amplitude is still 93 %); a bias is exact after a few τh (e^{−5} at
  5τh = 0.1 s); a ramp of slope ρ lags by ρ·(τh + dt/2).  Under (46) at 100 Hz, 200 Hz and
  1 kHz the error of a 2 rad/s sinusoid was that lag bound, the same at every rate.

Health figures
--------------
* ratio per channel r1 = |p̂1|/M1, r3 = |p̂3|/M2, and the combined

      r = √(r1² + r3²)                                                                  (H5)

  — the relay's values −M·z/‖z‖ lie on the ellipse (u1/M1)² + (u2/M2)² = 1 and the filtered
  ud inside it, so the equivalent control −p̄ is attainable only while r < 1: r is the share
  of the reach in use (for M1 = M2 = M it is ‖p̄‖/M, the condition M > ‖(p1, p3)‖ of the
  paper's Lyapunov argument).  M = 0 with d̂ ≠ 0 gives r = ∞.
* on-surface share: an exponential average, time constant ``window``, of the indicator
  max(|s1|, |s2|) ≤ ``band`` (1 at t0): the share of recent steps on the surface.
* switching index: an exponential average (same window) of the indicator that an increment
  of ud reverses its sign in either channel, Δud_k·Δud_{k−1} < 0 — 0 for a smooth ud, 1 for
  a relay that flips every step (a period-2 limit cycle, the worst chattering a sampled law
  can do).  Times the control rate it is the reversal rate [Hz].
* level (the ``diagnostic_msgs`` levels OK = 0, WARN = 1, ERROR = 2):

      ERROR  if r ≥ ``error_ratio`` (0.95) or share < ``error_share`` (0.5)
      WARN   if r ≥ ``warn_ratio`` (0.8)   or share < ``warn_share`` (0.9)
      OK     otherwise                                                                 (H6)

  with r judged only once the estimate has settled, t − t0 ≥ 5·τh (:data:`SETTLE_TIME_CONSTANTS`;
  0.1 s at τh = 0.02 s, the e⁻⁵ < 1 % of a first-order filter; measured settling 0.08–0.10 s):
  before that r counts as 0 and only the share judges (H7).  In real time the first steps'
  command takes effect late and the integral assumed it applied, so s moves by the latency,
  not by a disturbance: d̂ read 1.3–1.6 m/s at the first step of an undisturbed 100-Hz run
  and raised ERROR at the start of a ramp run before (H7).

Why those thresholds: what the relay must reach is ‖p̄ + τ·ṗ̄‖ (the law's own filter lags,
paper README), while |d̂| ≈ |p̄|/√(1 + ω²τh²) — for a sinusoid the true use of the reach is
r·(1 + ω²τ²)^{½}(1 + ω²τh²)^{½}, 1.16·r at the paper's 20 rad/s with τ = τh = 0.02 s.  WARN at
r = 0.8 is then a true use of ≤ 0.93: it comes before sliding is lost even for the paper's
fastest disturbance, and for slow ones (a bias, a ramp) with a margin of 20 % of M.  ERROR at
0.95 is the edge with a margin for the estimate's lag under a slow drift (a ramp of
1 m/s² moves 0.025 m/s, 1 % of M = 3, during τh + dt/2); r ≥ 1 means the disturbance has
left the reach ((H3) keeps estimating it there).  The paper's cases use r ≤ 0.72
(‖(2, 0.8)‖/3; measured max r = 0.67 in cases (b), (c) at 100 Hz–1 kHz).
``band`` = 0.02 lies below the bag spec's surface bound 0.03 (``surface_bound``), so the
share drops before the bound is crossed, and above what
the law holds under the paper's (46) at ≥ 100 Hz (max |s| 0.026 at 100 Hz, median 0.005;
0.011 at 200 Hz), so sliding at 100 Hz keeps a share near 1; share 0.9 = more than one step
in ten off the surface over the last ``window`` (0.5 s, a few disturbance periods, short
against the slow pole 0.9 s); 0.5 = off the surface most of the time: sliding lost.

Under the nominal law (ud ≡ 0) (H3) still estimates p̄ from ṡ alone, and r compares it with
the M that ISMC would apply; the surface is then no invariant, and leaving it says the
disturbance is not rejected.

Symbols: τh ↔ ``time_constant`` [s]; band ↔ ``band`` [rad for s1, m for s2]; window ↔
``window`` [s].

ROS-free core: standard library only.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import NamedTuple, Optional, Tuple

from ismc_controller.core.control_law import ControlOutput
from ismc_controller.core.parameters import ParameterError, spec, validate

Vector2 = Tuple[float, float]


#: (H7): the ratio is judged from this many time constants τh after t0.
SETTLE_TIME_CONSTANTS = 5.0


@dataclasses.dataclass(frozen=True)
class SlidingHealthParams:
    """Parameter table of the sliding health (module docstring, eqs. (H3)–(H6))."""

    time_constant: float = spec(0.02, 'Time constant τh of the filter that makes the '
                                'disturbance estimate from the switching term (H3); not '
                                'below the control period.', 's', minimum=1e-4,
                                maximum=10.0)
    band: float = spec(0.02, 'Band around the surface: a step is on it while max(|s1|, '
                       '|s2|) is within this.', 'rad, m', minimum=1e-6, maximum=1.0)
    window: float = spec(0.5, 'Time constant of the recent-step averages (on-surface share, '
                         'switching index).', 's', minimum=1e-3, maximum=3600.0)
    warn_ratio: float = spec(0.8, 'WARN when the combined ratio r = ‖(p̂1/M1, p̂3/M2)‖ '
                             'reaches this.', '', minimum=0.0, maximum=10.0)
    error_ratio: float = spec(0.95, 'ERROR when r reaches this.', '', minimum=0.0,
                              maximum=10.0)
    warn_share: float = spec(0.9, 'WARN when the on-surface share falls below this.', '',
                             minimum=0.0, maximum=1.0)
    error_share: float = spec(0.5, 'ERROR when the on-surface share falls below this.', '',
                              minimum=0.0, maximum=1.0)

    def extra_checks(self) -> list:
        """Return why the thresholds are out of order, if they are."""
        problems = []
        if self.warn_ratio > self.error_ratio:
            problems.append(f'warn_ratio {self.warn_ratio!r} is above error_ratio '
                            f'{self.error_ratio!r}: WARN must come before ERROR')
        if self.error_share > self.warn_share:
            problems.append(f'error_share {self.error_share!r} is above warn_share '
                            f'{self.warn_share!r}: WARN must come before ERROR')
        return problems


def time_constant_problems(params: SlidingHealthParams, period: float) -> list:
    """
    Return why τh does not suit a control period (empty when it does).

    :param params: the health parameters.
    :param period: the control period dt [s], > 0.
    :return: one message, or none.
    """
    if params.time_constant >= period:
        return []
    return [f'time_constant: {params.time_constant!r} s is below the control period '
            f'{period!r} s: each sample, a one-period mean with the pose noise over dt, would '
            f'weigh {-math.expm1(-period / params.time_constant):.2f} (> 0.63) in the '
            'estimate: no filtering at all']


class HealthLevel(enum.IntEnum):
    """The health levels, with the values of ``diagnostic_msgs/DiagnosticStatus``."""

    OK = 0
    WARN = 1
    ERROR = 2


class HealthStatus(NamedTuple):
    """What one health step gives."""

    estimate: Vector2       # d̂ = (p̂1 [m/s], p̂3 [rad/s]), eq. (H4)
    ratio: Vector2          # (r1, r3) = (|p̂1|/M1, |p̂3|/M2)
    combined_ratio: float   # r of eq. (H5)
    on_surface: float       # share of recent steps with max(|s1|, |s2|) ≤ band, [0, 1]
    switching_index: float  # share of recent steps whose Δud reversed, [0, 1]
    level: HealthLevel      # eq. (H5)
    reason: str             # what set the level, for people


def _ratio(estimate: float, gain: float) -> float:
    if gain > 0.0:
        return abs(estimate) / gain
    return 0.0 if estimate == 0.0 else math.inf


class SlidingHealth:
    """
    The equivalent-control estimate and the health of one ISMC law, stepped with explicit dt.

    Call :meth:`step` after each control step with its output and the gain in force
    (:attr:`IsmcController.gain`); :meth:`reset` with the law's reset.
    """

    def __init__(self, params: Optional[SlidingHealthParams] = None,
                 period: Optional[float] = None) -> None:
        """
        Create the health monitor.

        :param params: thresholds and filter; defaults: the module docstring's.
        :param period: the nominal control period [s]; τh below it is refused.
        :raises ismc_controller.core.parameters.ParameterError: on a bad table, or τh below
            ``period``.
        """
        params = params if params is not None else SlidingHealthParams()
        problems = validate(params)
        if not problems and period is not None:
            problems = time_constant_problems(params, period)
        if problems:
            raise ParameterError(problems, 'sliding health parameters')
        self._params = params
        self.reset()

    @property
    def params(self) -> SlidingHealthParams:
        """Return the parameters in force."""
        return self._params

    @property
    def last(self) -> Optional[HealthStatus]:
        """Return the status of the last step, or None after a reset."""
        return self._last

    def reset(self) -> None:
        """Forget the estimate and the averages; the next step starts them."""
        self._estimate = (0.0, 0.0)
        self._switching = (0.0, 0.0)
        self._surface = (0.0, 0.0)
        self._coupling = 0.0
        self._increment = (0.0, 0.0)
        self._on_surface = 1.0
        self._reversals = 0.0
        self._elapsed = 0.0                 # [s] since t0
        self._last: Optional[HealthStatus] = None

    def shift_surface(self, delta: Vector2) -> None:
        """
        Take a correction of the law's integral out of the next Δs (real time).

        ``IsmcController.adjust_integral(delta)`` moves s by −delta at once for intervals
        already past (a command applied late or not at all): that jump is no disturbance, so
        the surface (H3) differences against is moved by it too.

        :param delta: what was added to the integral (Δ for s1, Δ for s2).
        """
        if self._last is not None:
            self._surface = (self._surface[0] - delta[0], self._surface[1] - delta[1])

    def step(self, output: ControlOutput, gain: Vector2, dt: float) -> HealthStatus:
        """
        Update the estimate and the health with one control step.

        :param output: the law's output of this step (``switching`` as applied, ``surface``,
            ``error``).
        :param gain: (M1 [m/s], M2 [rad/s]) in force at this step.
        :param dt: time since the previous step [s]; ignored on the first; 0 repeats.
        :return: the status.
        :raises ValueError: if dt is negative or not finite, or an input is not finite; the
            state is then unchanged.
        """
        values = (*output.switching, *output.surface, *output.error, *gain, dt)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f'sliding health: inputs must be finite, got switching '
                             f'{output.switching!r}, surface {output.surface!r}, gain '
                             f'{gain!r}, dt {dt!r}')
        if dt < 0.0:
            raise ValueError(f'dt must not be negative, got {dt!r}')
        if self._last is not None and dt == 0.0:
            return self._last
        params = self._params
        ud = output.switching
        sigma = max(abs(output.surface[0]), abs(output.surface[1]))
        inside = 1.0 if sigma <= params.band else 0.0
        error = output.error
        b = error.y * math.cos(error.theta) - error.x * math.sin(error.theta)
        if self._last is None:
            estimate = (-ud[0], -ud[1])                                  # (H4), k = 0
            increment = (0.0, 0.0)
            on_surface, reversals = inside, 0.0
        else:
            ds1 = output.surface[0] - self._surface[0]
            ds2 = output.surface[1] - self._surface[1]
            sample = ((ds2 - self._coupling * ds1) / dt - self._switching[0],   # (H3)
                      ds1 / dt - self._switching[1])
            alpha = -math.expm1(-dt / params.time_constant)
            estimate = (self._estimate[0] + alpha * (sample[0] - self._estimate[0]),
                        self._estimate[1] + alpha * (sample[1] - self._estimate[1]))
            increment = (ud[0] - self._switching[0], ud[1] - self._switching[1])
            reversed_ = 1.0 if (increment[0] * self._increment[0] < 0.0
                                or increment[1] * self._increment[1] < 0.0) else 0.0
            beta = -math.expm1(-dt / params.window)
            on_surface = self._on_surface + beta * (inside - self._on_surface)
            reversals = self._reversals + beta * (reversed_ - self._reversals)
        elapsed = 0.0 if self._last is None else self._elapsed + dt
        ratio = (_ratio(estimate[0], gain[0]), _ratio(estimate[1], gain[1]))
        combined = math.hypot(*ratio)
        # (H7) the ratio is judged once the estimate has settled, SETTLE_TIME_CONSTANTS·τh
        # after t0; the share from the first step.
        settled = elapsed >= SETTLE_TIME_CONSTANTS * params.time_constant
        level, reason = classify(combined if settled else 0.0, on_surface, params)
        self._elapsed = elapsed
        self._estimate = estimate
        self._switching = ud
        self._surface = output.surface
        self._coupling = b
        # A zero increment (a held ud) keeps the last sign, so a pause is no reversal.
        self._increment = tuple(i if i != 0.0 else p
                                for i, p in zip(increment, self._increment))
        self._on_surface = on_surface
        self._reversals = reversals
        self._last = HealthStatus(estimate, ratio, combined, on_surface, reversals, level,
                                  reason)
        return self._last


def classify(ratio: float, on_surface: float,
             params: SlidingHealthParams) -> Tuple[HealthLevel, str]:
    """
    Eq. (H6): the level of a combined ratio and an on-surface share.

    :param ratio: r of (H5).
    :param on_surface: the on-surface share, [0, 1].
    :param params: the thresholds.
    :return: (level, the reason in words).
    """
    if ratio >= params.error_ratio:
        return HealthLevel.ERROR, (f'disturbance estimate at {ratio:.2f} of the switching '
                                   f'gain (>= {params.error_ratio:g}): sliding at its limit')
    if on_surface < params.error_share:
        return HealthLevel.ERROR, (f'on the surface {on_surface:.0%} of recent steps '
                                   f'(< {params.error_share:.0%}): sliding lost')
    if ratio >= params.warn_ratio:
        return HealthLevel.WARN, (f'disturbance estimate at {ratio:.2f} of the switching '
                                  f'gain (>= {params.warn_ratio:g}): thin margin')
    if on_surface < params.warn_share:
        return HealthLevel.WARN, (f'on the surface {on_surface:.0%} of recent steps '
                                  f'(< {params.warn_share:.0%})')
    return HealthLevel.OK, f'margin {1.0 - ratio:.2f} of the gain, on the surface'
