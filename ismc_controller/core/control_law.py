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
Integral sliding mode control of a unicycle — Bessas, Benalia & Boudjema (2016).

Model and error (paper eqs. (27)–(32))
--------------------------------------
Unicycle q = (x, y, θ), input u = (v, w): ẋ = v cos θ, ẏ = v sin θ, θ̇ = w.          (27)
Tracking error in the reference frame, with θe wrapped to (−π, π]:                      (30)

    xe =  cos θr·(x − xr) + sin θr·(y − yr)
    ye = −sin θr·(x − xr) + cos θr·(y − yr)
    θe = θ − θr

Error dynamics q̇e = f(qe, t) + g(qe)·u (31)–(32), with ur = (vr, wr):

    f = (ye·wr − vr, −xe·wr, −wr),   g = [[cos θe, 0], [sin θe, 0], [0, 1]].

Nominal controller (36) — with the sign of the kθ term corrected
----------------------------------------------------------------
    vc = vr − kx·|vr|·xe
    wc = wr − ky·vr·ye − kθ·|vr|·tan θe

**The paper prints + kθ|vr| tan θe.**  With θe = θ − θr that loop is unstable: linearised on
the circle (vr = 2 m/s, wr = 1 rad/s) the (ye, θe) block has the characteristic polynomial
s² − kθ|vr|·s + ky·vr², roots +18.9 and +1.06 with the gains of Table 1; from 1 cm off it
diverges within seconds (``test_printed_sign_of_eq36_diverges`` documents it).  The corrected
law has eigenvalues ≈ −20, −18.9, −1.11.

tan θe is singular at |θe| = π/2, outside the paper's assumption |θe| < π/2.  This
implementation evaluates tan at θe clipped to ±``theta_e_tan_limit`` (default 1.4 rad,
tan = 5.8), so the command stays finite and keeps its sign; the paper's scenario
(|θe| ≤ 0.35 rad) never reaches the clip.

Integral sliding surface (10), (43), (44) and switching term (14)
-----------------------------------------------------------------
    s0(qe) = (θe, xe cos θe + ye sin θe)
    H(qe)  = ∂s0/∂qe = [[0, 0, 1], [cos θe, sin θe, −xe sin θe + ye cos θe]]
    s(t)   = s0(qe(t)) − s0(qe(t0)) − ∫_{t0}^{t} H(qe)·(f(qe, τ) + g(qe)·uc) dτ,  s(t0) = 0
    H·g    = [[0, 1], [1, ye cos θe − xe sin θe]]   (det = −1: always invertible)
    udisc  = −M·(Hg)ᵀs / ‖(Hg)ᵀs‖,   M = diag(M1, M2)                                   (14)
    u      = uc + udisc                                                                  (11)

H·g⊥ = 0 for g⊥ = (−sin θe, cos θe, 0): the unmatched disturbance (lateral slip p2) passes
through s unchanged — it is neither rejected nor amplified (18).  V = ½sᵀs gives
V̇ ≤ −(M − ‖(p1, p3)‖)·‖(Hg)ᵀs‖, so M must exceed the bound of the matched part (2.154 for (46)).

Discrete time (what this module computes)
-----------------------------------------
The law is sampled: :meth:`IsmcController.step` is called at t0, t1, … with the measured pose,
the reference and dt = tk − tk−1, and its output is held until the next call (zero-order hold).
The integral is the left-rectangle sum Σ_{j<k} H(qe_j)·(f(qe_j, t_j) + g(qe_j)·uc_j)·dt_j — the
exact integral of the held nominal input over each period, up to the drift of qe within it.
That discretisation error during the initial transient leaves a small constant offset in s,
larger at lower rates; the switching term then holds s near that offset instead of zero.

* ``‖(Hg)ᵀs‖ = 0`` (at t0, and whenever s is exactly on the surface): udisc is defined as 0.
* s1 is built from the wrapped θe: if θe crossed ±π during a run (far outside the paper's
  |θe| < π/2, and not seen in any scenario here) s1 would jump by 2π.
* Boundary layer φ ≥ 0: udisc = −M·z / max(‖z‖, φ) with z = (Hg)ᵀs, continuous for φ > 0
  (linear inside the layer, unit vector outside, equal at ‖z‖ = φ); φ = 0 is the paper's law.
* Low-pass filter τ ≥ 0 on udisc (the paper's chattering remedy, Sec. 5, no τ given):
  y_k = y_{k−1} + (1 − e^{−dt/τ})·(udisc_k − y_{k−1}), y_0 = 0; τ = 0 disables it.  τ ≈ 0.02 s
  works from 50 Hz to 1 kHz; τ ≥ 0.05 s loses sliding at ≤ 100 Hz (the filter's lag must
  satisfy M > max‖d + τ·ḋ‖).
* Velocity limits |v| ≤ v_max, |w| ≤ w_max and rate limits |Δv| ≤ a_max·dt, |Δw| ≤ α_max·dt
  (0 = off, the default, as in the paper); with a rate limit on, the first step after a reset
  starts from rest (the command is clamped to 0 and flagged saturated).  **Under saturation**
  the integral is fed with the nominal share of what was really applied, u_applied − udisc,
  instead of uc.  Then s measures only the disturbance, not the limiter: without this, s would
  wind up while the command is clipped (it grows as Hg·(u_applied − uc)) and, once out of
  saturation, a reaching phase would follow.  When nothing is clipped this is exactly uc, so the
  unsaturated law is the paper's.
* Wheel limits (``wheel_speed_max``, ``wheel_acceleration_max`` with ``wheel_radius``,
  ``wheel_separation``; 0 = off): after the limits above the command is scaled to fit the
  wheels keeping its curvature w/v (:mod:`ismc_controller.core.wheel_shaping`); a scaled
  command counts as saturated, so the integral follows it too.

* Adaptive gain (``gain_adaptation``, off by default): M1, M2 follow eq. (A1) of
  :mod:`ismc_controller.core.gain_adaptation` within [M_min, M_max] — up while
  max(|s1|, |s2|) > ε, down inside, growth frozen while the last command was clipped (no
  wind-up).  :attr:`IsmcController.gain` is the M in force.  Off, M = (m1, m2) exactly.

Symbols and units: kx ↔ ``kx`` [1/m], ky ↔ ``ky`` [1/m²], kθ ↔ ``k_theta`` [1/m], M1 ↔ ``m1``
[m/s], M2 ↔ ``m2`` [rad/s], τ ↔ ``tau`` [s], φ ↔ ``phi`` [1] (the unit of ‖z‖ mixes rad and m;
s1 is θe [rad], s2 a distance [m]).

ROS-free core: standard library only.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, Optional, Tuple

from ismc_controller.core.gain_adaptation import adapt_gain, initial_gain
from ismc_controller.core.geometry import wrap_angle
from ismc_controller.core.parameters import from_mapping, ParameterError, spec, validate
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.core.wheel_shaping import shape_command

Vector2 = Tuple[float, float]
Vector3 = Tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class ControllerParams:
    """Parameter table of the ISMC controller (defaults: Table 1 of the paper)."""

    law: str = spec('ismc', 'Tracking law the controller runs (core/peer_laws.py): ismc (this '
                    'table, with its mode), kanayama (this table, mode nominal), pure_pursuit, '
                    'regulated_pure_pursuit, mppi (their own tables); fixed at start.',
                    choices=('ismc', 'kanayama', 'pure_pursuit', 'regulated_pure_pursuit',
                             'mppi'))
    mode: str = spec('ismc', 'Control law: ismc = uc + udisc (11); nominal = uc only (36).',
                     choices=('ismc', 'nominal'))
    kx: float = spec(10.0, 'Nominal gain kx on the longitudinal error, eq. (36).', '1/m',
                     minimum=0.0, maximum=1e3)
    ky: float = spec(5.0, 'Nominal gain ky on the lateral error, eq. (36).', '1/m^2',
                     minimum=0.0, maximum=1e3)
    k_theta: float = spec(10.0, 'Nominal gain kθ on the heading error, eq. (36), corrected '
                          'sign.', '1/m', minimum=0.0, maximum=1e3)
    m1: float = spec(3.0, 'Switching gain M1 (on v), eq. (14); must exceed the bound of the '
                     'matched disturbance.', 'm/s', minimum=0.0, maximum=1e3)
    m2: float = spec(3.0, 'Switching gain M2 (on w), eq. (14).', 'rad/s',
                     minimum=0.0, maximum=1e3)
    tau: float = spec(0.02, 'Time constant of the first-order low-pass filter on udisc; '
                      '0 disables it.', 's', minimum=0.0, maximum=10.0)
    phi: float = spec(0.0, 'Boundary-layer width φ of the switching term; 0 = pure unit '
                      'vector (the paper).', '', minimum=0.0, maximum=10.0)
    v_max: float = spec(0.0, 'Limit on |v|; 0 = no limit (the paper).', 'm/s',
                        minimum=0.0, maximum=1e3)
    w_max: float = spec(0.0, 'Limit on |w|; 0 = no limit (the paper).', 'rad/s',
                        minimum=0.0, maximum=1e3)
    a_max: float = spec(0.0, 'Limit on the linear acceleration |Δv|/dt; 0 = no limit.',
                        'm/s^2', minimum=0.0, maximum=1e4)
    alpha_max: float = spec(0.0, 'Limit on the angular acceleration |Δw|/dt; 0 = no limit.',
                            'rad/s^2', minimum=0.0, maximum=1e4)
    theta_e_tan_limit: float = spec(1.4, 'tan θe in (36) is evaluated at θe clipped to '
                                    '±this, avoiding the singularity at π/2.', 'rad',
                                    minimum=0.1, maximum=1.5)
    wheel_radius: float = spec(0.1, 'Wheel radius r the command shaping assumes.', 'm',
                               minimum=1e-3, maximum=10.0)
    wheel_separation: float = spec(0.5, 'Wheel separation b the command shaping assumes.',
                                   'm', minimum=1e-3, maximum=100.0)
    wheel_speed_max: float = spec(0.0, 'Wheel speed limit: a command whose wheel speeds '
                                  'exceed it is scaled down, curvature kept; 0 = off.',
                                  'rad/s', minimum=0.0, maximum=1e5)
    wheel_acceleration_max: float = spec(0.0, 'Wheel acceleration limit of the command '
                                         'shaping; 0 = off.', 'rad/s^2', minimum=0.0,
                                         maximum=1e7)
    gain_adaptation: bool = spec(False, 'Adapt M1, M2 (core/gain_adaptation.py, eq. (A1)): '
                                 'grow while max(|s1|, |s2|) > adaptation_band, decay '
                                 'inside; off = the fixed gains m1, m2 (the paper).')
    adaptation_band: float = spec(0.02, 'Band ε around the surface of the gain adaptation, '
                                  'on max(|s1|, |s2|); wider than the sampled chattering '
                                  'at m1_max, m2_max.', 'rad, m', minimum=1e-6,
                                  maximum=1.0)
    adaptation_growth: float = spec(20.0, 'Growth rate ρ↑ of the adaptive gain outside the '
                                    'band, as a share of M_max per second.', '1/s',
                                    minimum=0.0, maximum=1e4)
    adaptation_decay: float = spec(0.5, 'Decay rate ρ↓ of the adaptive gain inside the '
                                   'band, as a share of M_max per second.', '1/s',
                                   minimum=0.0, maximum=1e4)
    m1_min: float = spec(0.1, 'Floor of the adaptive M1.', 'm/s', minimum=0.0, maximum=1e3)
    m1_max: float = spec(10.0, 'Ceiling of the adaptive M1.', 'm/s', minimum=0.0,
                         maximum=1e3)
    m2_min: float = spec(0.1, 'Floor of the adaptive M2.', 'rad/s', minimum=0.0,
                         maximum=1e3)
    m2_max: float = spec(10.0, 'Ceiling of the adaptive M2.', 'rad/s', minimum=0.0,
                         maximum=1e3)

    def extra_checks(self) -> list:
        """Return why the adaptive gain's ranges are empty, if they are."""
        return [f'{low}: {getattr(self, low)!r} is above {high} {getattr(self, high)!r}: '
                'the adaptive gain would have no admissible value'
                for low, high in (('m1_min', 'm1_max'), ('m2_min', 'm2_max'))
                if getattr(self, low) > getattr(self, high)]


class TrackingError(NamedTuple):
    """Tracking error in the reference frame, eq. (30)."""

    x: float        # xe [m]
    y: float        # ye [m]
    theta: float    # θe [rad], wrapped to (−π, π]


class ControlOutput(NamedTuple):
    """Everything one control step produces (the controller node publishes all of it)."""

    v: float                    # applied linear velocity [m/s]
    w: float                    # applied angular velocity [rad/s]
    nominal: Vector2            # uc = (vc, wc), eq. (36)
    switching: Vector2          # udisc as applied (filtered), eq. (14)
    surface: Vector2            # s = (s1, s2), eq. (10)
    error: TrackingError        # qe, eq. (30)
    saturated: bool             # True if a velocity or rate limit clipped the command


def tracking_error(pose: Vector3, reference: ReferenceSample) -> TrackingError:
    """
    Eq. (30): the pose error rotated into the reference frame, θe wrapped.

    :param pose: measured (x [m], y [m], θ [rad]).
    :param reference: the reference sample (only its pose is used).
    :return: (xe, ye, θe).
    """
    ex, ey = pose[0] - reference.x, pose[1] - reference.y
    cr, sr = math.cos(reference.theta), math.sin(reference.theta)
    return TrackingError(cr * ex + sr * ey, -sr * ex + cr * ey,
                         wrap_angle(pose[2] - reference.theta))


def error_drift(error: TrackingError, reference: ReferenceSample) -> Vector3:
    """
    F of eq. (32): f(qe, t) = (ye·wr − vr, −xe·wr, −wr).

    :param error: qe.
    :param reference: the reference sample (vr, wr are used).
    :return: f [m/s, m/s, rad/s].
    """
    return (error.y * reference.w - reference.v, -error.x * reference.w, -reference.w)


def input_matrix(error: TrackingError) -> Tuple[Vector3, Vector3]:
    """
    G of eq. (32), as its two columns: g = [[cos θe, 0], [sin θe, 0], [0, 1]].

    :param error: qe.
    :return: (column for v, column for w).
    """
    return ((math.cos(error.theta), math.sin(error.theta), 0.0), (0.0, 0.0, 1.0))


def surface_function(error: TrackingError) -> Vector2:
    """
    s0(qe) of eq. (43): (θe, xe cos θe + ye sin θe).

    :param error: qe.
    :return: s0 [rad, m].
    """
    return (error.theta, error.x * math.cos(error.theta) + error.y * math.sin(error.theta))


def surface_jacobian(error: TrackingError) -> Tuple[Vector3, Vector3]:
    """
    H = ∂s0/∂qe of eq. (44), as its two rows.

    :param error: qe.
    :return: ((0, 0, 1), (cos θe, sin θe, −xe sin θe + ye cos θe)).
    """
    c, s = math.cos(error.theta), math.sin(error.theta)
    return ((0.0, 0.0, 1.0), (c, s, -error.x * s + error.y * c))


def nominal_control(error: TrackingError, reference: ReferenceSample,
                    params: ControllerParams) -> Vector2:
    """
    Eq. (36), corrected sign: vc = vr − kx|vr|xe, wc = wr − ky·vr·ye − kθ|vr| tan θe.

    :param error: qe.
    :param reference: the reference sample (vr, wr).
    :param params: the gains; tan θe is taken at θe clipped to ±theta_e_tan_limit.
    :return: uc = (vc [m/s], wc [rad/s]).
    """
    vr, wr = reference.v, reference.w
    limit = params.theta_e_tan_limit
    theta_e = min(max(error.theta, -limit), limit)
    return (vr - params.kx * abs(vr) * error.x,
            wr - params.ky * vr * error.y - params.k_theta * abs(vr) * math.tan(theta_e))


def switching_term(z: Vector2, m1: float, m2: float, phi: float) -> Vector2:
    """
    Eq. (14) with a boundary layer: −M·z / max(‖z‖, φ), and 0 at z = 0.

    :param z: (Hg)ᵀs.
    :param m1: M1 [m/s].
    :param m2: M2 [rad/s].
    :param phi: boundary-layer width φ ≥ 0; 0 gives the pure unit vector.
    :return: udisc before filtering (v [m/s], w [rad/s]).
    """
    norm = math.hypot(z[0], z[1])
    denominator = max(norm, phi)
    if denominator == 0.0:
        return (0.0, 0.0)
    return (-m1 * (z[0] / denominator), -m2 * (z[1] / denominator))


def _all_finite(values) -> bool:
    # A NaN or ±Inf makes the sum NaN or ±Inf, so a finite sum proves every value finite (the
    # cheap test of every step); only a sum that overflowed needs the value-by-value test.
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


def _check_finite(name: str, values) -> None:
    if not _all_finite(values):
        raise ValueError(f'{name} must be finite, got {tuple(values)!r}')


def _clip(value: float, limit: float) -> float:
    return value if limit == 0.0 else min(max(value, -limit), limit)


class IsmcController:
    """
    The sampled ISMC law (or the nominal law alone), with explicit dt.

    Call :meth:`step` once per control period; call :meth:`reset` when the loop is broken
    (stale odometry, time jumping back).  The first step after a reset starts the surface:
    s(t0) = 0 exactly.
    """

    def __init__(self, params: Optional[ControllerParams] = None) -> None:
        """
        Create the controller.

        :param params: gains and options; defaults are Table 1's.
        :raises ismc_controller.core.parameters.ParameterError: if ``params`` is invalid.
        """
        self._params = ControllerParams()
        self.set_params(params if params is not None else ControllerParams())
        self.reset()

    @property
    def params(self) -> ControllerParams:
        """Return the parameters in force."""
        return self._params

    def set_params(self, params: ControllerParams) -> None:
        """
        Replace the parameters; the integral and filter state are kept.

        :param params: the new parameter table.
        :raises ismc_controller.core.parameters.ParameterError: if invalid (the old ones stay).
        """
        problems = validate(params)
        if problems:
            raise ParameterError(problems, 'controller parameters')
        self._params = params
        # The adaptive gain is state, kept like the integral; a new range clips it into it.
        current = getattr(self, '_gain', (params.m1, params.m2))
        self._gain = self._start_gain(current if params.gain_adaptation else
                                      (params.m1, params.m2))

    def _start_gain(self, gain: Vector2) -> Vector2:
        params = self._params
        if not params.gain_adaptation:
            return (params.m1, params.m2)
        return initial_gain(gain, (params.m1_min, params.m2_min),
                            (params.m1_max, params.m2_max))

    @classmethod
    def from_mapping(cls, mapping: dict) -> 'IsmcController':
        """Build from a mapping of :class:`ControllerParams` fields."""
        return cls(from_mapping(ControllerParams, mapping, what='controller parameters'))

    def reset(self) -> None:
        """Forget the surface, integral, filter, adapted gain and last command; next is a t0."""
        self._started = False
        self._origin = (0.0, 0.0)           # s0(qe(t0))
        self._integral = (0.0, 0.0)         # Σ H (f + g uc) dt
        self._pending = (0.0, 0.0)          # H (f + g uc_eff) at the last step
        self._filtered = (0.0, 0.0)         # filter state y
        self._applied = (0.0, 0.0)          # last applied command
        self._gain = self._start_gain((self._params.m1, self._params.m2))  # M in force
        self._last: Optional[ControlOutput] = None

    @property
    def started(self) -> bool:
        """Return True once a step has set t0 (and until the next reset)."""
        return self._started

    @property
    def gain(self) -> Vector2:
        """Return the switching gain M = (M1 [m/s], M2 [rad/s]) in force at the last step."""
        return self._gain

    @property
    def last_output(self) -> Optional[ControlOutput]:
        """Return the output of the last step, or None after a reset."""
        return self._last

    def adjust_integral(self, delta: Vector2) -> None:
        """
        Add a correction to the integral Σ H (f + g uc) dt of (10) (real time).

        For a period in which the robot held another command than the one the law assumed
        (a command late or never applied): delta = Hg·∫(u_applied − u_assumed) dt, so that
        the integral counts what happened and s keeps measuring the disturbance alone
        (:func:`ismc_controller.core.latency.integral_correction`).

        :param delta: (Δ for s1, Δ for s2).
        :raises ValueError: if delta is not finite; nothing changes then.
        """
        _check_finite('delta', delta)
        if self._started:
            self._integral = (self._integral[0] + delta[0], self._integral[1] + delta[1])

    def step(self, pose: Vector3, reference: ReferenceSample, dt: float) -> ControlOutput:
        """
        Compute the command for one sample.

        :param pose: measured (x [m], y [m], θ [rad]).
        :param reference: qr and ur at the same instant.
        :param dt: time since the previous step [s]; ignored on the first step after a reset;
            0 repeats the last output.
        :return: the command and the law's internals.
        :raises ValueError: if dt < 0, any input is not finite, or the result would not be
            finite (an absurd but finite input, e.g. a pose 1e300 m away); the state is then
            unchanged.
        """
        xr, yr, thr, vr, wr = reference
        x, y, theta = pose
        # One test of all inputs (a finite sum proves each finite; see _all_finite); only a
        # sum that is not finite needs the value-by-value tests, which name the culprit.
        if not math.isfinite(x + y + theta + xr + yr + thr + vr + wr + dt):
            _check_finite('pose', pose)
            _check_finite('reference', reference)
            if not math.isfinite(dt):
                raise ValueError(f'dt must be finite, got {(dt,)!r}')
        if dt < 0.0:
            raise ValueError(f'dt must not be negative, got {dt!r}')
        if self._started and dt == 0.0 and self._last is not None:
            return self._last
        params = self._params
        # Everything is computed into locals and committed at the end, so that a step that
        # raises leaves the controller as it was.
        if self._started:
            integral = (self._integral[0] + self._pending[0] * dt,
                        self._integral[1] + self._pending[1] * dt)
        else:
            integral = (0.0, 0.0)
        # The documented functions' arithmetic, term for term and in their order (one call
        # each cost this step more than its arithmetic; test_control_law holds the two
        # bit-identical): tracking_error (30), nominal_control (36), surface_function (43),
        # surface_jacobian (44), error_drift (32), switching_term (14).
        ex, ey = x - xr, y - yr
        cr, sr = math.cos(thr), math.sin(thr)
        xe, ye = cr * ex + sr * ey, -sr * ex + cr * ey
        te = math.remainder(theta - thr, 2.0 * math.pi)     # wrap_angle
        if te == -math.pi:
            te = math.pi
        error = TrackingError(xe, ye, te)
        limit = params.theta_e_tan_limit
        clipped = te if -limit <= te <= limit else (limit if te > limit else -limit)
        avr = abs(vr)
        uc = (vr - params.kx * avr * xe,
              wr - params.ky * vr * ye - params.k_theta * avr * math.tan(clipped))
        cos_e, sin_e = math.cos(te), math.sin(te)
        s0 = (te, xe * cos_e + ye * sin_e)
        origin = self._origin if self._started else s0
        surface = (s0[0] - origin[0] - integral[0], s0[1] - origin[1] - integral[1])
        if not self._started:
            surface = (0.0, 0.0)  # s(t0) = 0 exactly, whatever rounding says

        # (Hg)ᵀ s with Hg = [[0, 1], [1, b]], b = ye cos θe − xe sin θe.
        b = ye * cos_e - xe * sin_e
        gain = self._gain
        if params.mode == 'ismc':
            if params.gain_adaptation and self._started:
                last = self._last
                gain = adapt_gain(gain, surface, last is not None and last.saturated, dt,
                                  params.adaptation_band, params.adaptation_growth,
                                  params.adaptation_decay, (params.m1_min, params.m2_min),
                                  (params.m1_max, params.m2_max))
            z0, z1 = surface[1], surface[0] + b * surface[1]
            norm = math.hypot(z0, z1)
            phi = params.phi
            denominator = phi if phi > norm else norm      # max(‖z‖, φ)
            raw = (0.0, 0.0) if denominator == 0.0 else \
                (-gain[0] * (z0 / denominator), -gain[1] * (z1 / denominator))
            if params.tau > 0.0 and self._started:
                alpha = -math.expm1(-dt / params.tau)
                udisc = (self._filtered[0] + alpha * (raw[0] - self._filtered[0]),
                         self._filtered[1] + alpha * (raw[1] - self._filtered[1]))
            elif params.tau > 0.0:
                udisc = (0.0, 0.0)
            else:
                udisc = raw
        else:
            udisc = (0.0, 0.0)

        v, w = uc[0] + udisc[0], uc[1] + udisc[1]
        saturated = False
        if params.a_max > 0.0 or params.alpha_max > 0.0:
            step_dt = dt if self._started else 0.0
            # Clip the increments; the command changes only where one was clipped (adding an
            # unclipped increment back could move it by an ulp and flag a false saturation).
            for index, limit in ((0, params.a_max), (1, params.alpha_max)):
                wanted = (v, w)[index] - self._applied[index]
                allowed = _clip(wanted, limit * step_dt) if limit > 0.0 else wanted
                if allowed != wanted:
                    saturated = True
                    if index == 0:
                        v = self._applied[0] + allowed
                    else:
                        w = self._applied[1] + allowed
        if params.v_max > 0.0 or params.w_max > 0.0:
            limited = (_clip(v, params.v_max), _clip(w, params.w_max))
            saturated = saturated or limited != (v, w)
            v, w = limited
        if params.wheel_speed_max > 0.0 or params.wheel_acceleration_max > 0.0:
            (v, w), scaled = shape_command(
                (v, w), self._applied if self._started else None,
                dt if self._started else 0.0, params.wheel_radius, params.wheel_separation,
                params.wheel_speed_max, params.wheel_acceleration_max)
            saturated = saturated or scaled
        # The integral's input: uc, or under saturation the nominal share of what was applied.
        uc_eff = (v - udisc[0], w - udisc[1]) if saturated else uc

        drift = (ye * wr - vr, -xe * wr, -wr)                 # error_drift, eq. (32)
        row1 = (cos_e, sin_e, -xe * sin_e + ye * cos_e)     # H's second row, eq. (44)
        # H (f + g uc): row 1 of H is (0, 0, 1); g uc = (cos θe·vc, sin θe·vc, wc).
        pending = (drift[2] + uc_eff[1],
                   row1[0] * (drift[0] + cos_e * uc_eff[0])
                   + row1[1] * (drift[1] + sin_e * uc_eff[0])
                   + row1[2] * (drift[2] + uc_eff[1]))
        if not _all_finite((v, w, *surface, *pending, *integral)):
            raise ValueError(f'the step would not be finite (command {(v, w)!r}, surface '
                             f'{surface!r}): input out of any physical range')
        self._integral = integral
        self._origin = origin
        self._pending = pending
        self._filtered = udisc
        self._applied = (v, w)
        self._gain = gain
        self._started = True
        self._last = ControlOutput(v, w, uc, udisc, surface, error, saturated)
        return self._last
