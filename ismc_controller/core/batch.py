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
The control law, the reference trajectories and the run metrics, vectorized over N scenarios.

Every quantity of :mod:`ismc_controller.core.control_law` (eqs. (30), (32), (36), (43), (44),
(14), (11), the filter, the limits and the integral under saturation),
:mod:`~ismc_controller.core.trajectories` (the circle (45), figure-eight and line) and
:mod:`~ismc_controller.core.metrics` becomes a numpy array of shape (N,): one call computes the
step of N controllers with N parameter sets.  (A ``path`` reference is not a formula of its
parameters but a timed curve read from a file: the core leaves its rows to the caller,
:mod:`ismc_controller.system.batch`, which samples each distinct path once per step.)  The
arithmetic is the scalar code's, operation by operation and in the same order, so a batch of
one gives the scalar results up to the last-bit differences between numpy's and the C library's
sin/cos/atan2/hypot (a few ulp); the scalar path stays the reference and the tests hold the two
together:

* nominal law and ISMC with a boundary layer φ > 0: the loop is smooth, so those ulps stay
  ulps: series equal to 1e-9;
* pure relay φ = 0: udisc = −M·z/‖z‖ switches on the sign of z, so an ulp near z = 0 flips a
  ±M command and the path moves by ~1 cm (a 1e-12 change of the initial pose does the same to
  the scalar loop itself): only the metrics are comparable (RMS within 5 %).

What is not vectorized: the ``dt == 0`` repeat of :meth:`IsmcController.step` (a batch steps
at one period for all) and the exceptions: a scenario whose step would not be finite is
*flagged* (``failed``) and frozen instead of raising, so one diverging robot does not stop the
N − 1 others.

Metrics are accumulated while the loop runs (:class:`MetricsAccumulator`): memory is O(N),
not O(N × samples), whatever the duration.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import math
from typing import Dict, Mapping, Optional, Tuple

from ismc_controller.core.metrics import DEFAULT_THRESHOLD
import numpy as np

TWO_PI = 2.0 * math.pi
#: The trajectory kinds the core samples itself (:func:`sample_trajectories`).
ANALYTIC_KINDS = ('circle', 'figure_eight', 'line')
#: The trajectory kinds, by their code in a batch: the analytic ones, then ``path`` (a file's
#: trajectory, read and timed outside the core; its rows are the caller's to fill).
TRAJECTORY_KINDS = ANALYTIC_KINDS + ('path',)
#: The controller modes, by their code in a batch.
CONTROLLER_MODES = ('ismc', 'nominal')
#: The controller parameters a batch needs, as arrays (``mode`` as codes of CONTROLLER_MODES).
CONTROLLER_FIELDS = ('mode', 'kx', 'ky', 'k_theta', 'm1', 'm2', 'tau', 'phi', 'v_max',
                     'w_max', 'a_max', 'alpha_max', 'theta_e_tan_limit')
#: The trajectory parameters :func:`sample_trajectories` needs (``kind`` as codes of
#: TRAJECTORY_KINDS).
TRAJECTORY_FIELDS = ('kind', 'radius', 'angular_frequency', 'amplitude', 'speed', 'heading')


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """
    Wrap angles to (−π, π], as :func:`ismc_controller.core.geometry.wrap_angle` (exactly).

    ``math.remainder(a, 2π)`` is exact; so is ``fmod`` and, by Sterbenz's lemma, the one
    subtraction of 2π that brings fmod's result from (π, 2π) into (−π, 0): the same double.
    (The tie |fmod| = π, which remainder resolves to an even quotient, maps to π here; the
    scalar maps −π to π as well.)

    :param angle: any finite angles [rad].
    :return: the equivalent angles in (−π, π] [rad].
    """
    r = np.fmod(angle, TWO_PI)
    r = np.where(r > math.pi, r - TWO_PI, r)
    r = np.where(r < -math.pi, r + TWO_PI, r)
    return np.where(r == -math.pi, math.pi, r)


def yaw_round_trip(yaw: np.ndarray) -> np.ndarray:
    """
    Headings as a receiver of their quaternions sees them (yaw → quaternion → yaw, wrapped).

    :param yaw: headings [rad].
    :return: the headings after the round trip [rad], as
        :func:`ismc_controller.core.geometry.yaw_round_trip`.
    """
    half = 0.5 * yaw
    z, w = np.sin(half), np.cos(half)
    return wrap_angle(np.arctan2(2.0 * (w * z + 0.0), 1.0 - 2.0 * (0.0 + z * z)))


def sample_trajectories(t: float, params: Mapping[str, np.ndarray]
                        ) -> Tuple[np.ndarray, ...]:
    """
    Return qr(t), ur(t) of N trajectories at one time (the formulas of ``trajectories``).

    :param t: time since the start [s], the same for all.
    :param params: arrays of :data:`TRAJECTORY_FIELDS` (``kind`` as codes).
    :return: (xr, yr, θr, vr, wr), each (N,); θr continuous; 0 in the rows of kind ``path``
        (their trajectories are objects the caller samples: ``system.batch``).
    """
    kind = params['kind']
    n = kind.shape[0]
    out = [np.zeros(n) for _ in range(5)]
    for code, name in enumerate(ANALYTIC_KINDS):
        rows = kind == code
        if not rows.any():
            continue
        every = bool(rows.all())
        pick = (lambda key: params[key]) if every else (lambda key: params[key][rows])
        if name == 'circle':
            radius, omega = pick('radius'), pick('angular_frequency')
            phase = omega * t
            values = (radius * np.sin(np.abs(omega) * t),
                      np.copysign(radius, omega) * (1.0 - np.cos(phase)),
                      phase, radius * np.abs(omega), omega)
        elif name == 'figure_eight':
            a, omega = pick('amplitude'), pick('angular_frequency')
            s, c = np.sin(omega * t), np.cos(omega * t)
            s2, c2 = np.sin(2.0 * omega * t), np.cos(2.0 * omega * t)
            dx, dy = a * omega * c, a * omega * c2
            ddx, ddy = -a * omega * omega * s, -2.0 * a * omega * omega * s2
            speed_sq = dx * dx + dy * dy
            theta = np.arctan2(dy, dx)
            theta = np.where((omega > 0.0) & (theta > 0.5 * math.pi), theta - TWO_PI, theta)
            theta = np.where((omega < 0.0) & (theta < -0.5 * math.pi), theta + TWO_PI, theta)
            values = (a * s, 0.5 * a * s2, theta, np.sqrt(speed_sq),
                      (dx * ddy - dy * ddx) / speed_sq)
        else:
            speed, heading = pick('speed'), pick('heading')
            values = (speed * t * np.cos(heading), speed * t * np.sin(heading),
                      heading + 0.0 * speed, speed + 0.0, np.zeros_like(speed))
        for column, value in zip(out, values):
            if every:
                column[:] = value
            else:
                column[rows] = value
    return tuple(out)


class BatchController:
    """
    N sampled ISMC (or nominal) laws, stepped together (:class:`IsmcController`, vectorized).

    The state of each law (surface origin, integral, pending integrand, filter, last applied
    command) is a column of (N,) arrays.  All laws start at the first :meth:`step`
    (s(t0) = 0); a law whose step would not be finite is marked in :attr:`failed` and keeps
    its last state and command from then on.
    """

    def __init__(self, params: Mapping[str, np.ndarray]) -> None:
        """
        Prepare N laws.

        :param params: arrays of :data:`CONTROLLER_FIELDS`, each (N,) (``mode`` as codes of
            :data:`CONTROLLER_MODES`); validated by the caller.
        """
        self.p = {key: np.asarray(params[key]) for key in CONTROLLER_FIELDS}
        n = self.p['kx'].shape[0]
        self.n = n
        self.ismc = self.p['mode'] == CONTROLLER_MODES.index('ismc')
        self.filtered_mode = self.ismc & (self.p['tau'] > 0.0)
        self.rate_limited = bool(np.any(self.p['a_max'] > 0.0) or
                                 np.any(self.p['alpha_max'] > 0.0))
        self.speed_limited = bool(np.any(self.p['v_max'] > 0.0) or
                                  np.any(self.p['w_max'] > 0.0))
        self._alpha_dt = None
        self._alpha = None
        self.started = False
        zeros = np.zeros
        self.origin = (zeros(n), zeros(n))
        self.integral = (zeros(n), zeros(n))
        self.pending = (zeros(n), zeros(n))
        self.filtered = (zeros(n), zeros(n))
        self.applied = (zeros(n), zeros(n))
        self.failed = np.zeros(n, dtype=bool)

    def _filter_gain(self, dt: float) -> np.ndarray:
        if self._alpha_dt != dt:
            tau = self.p['tau']
            safe = np.where(tau > 0.0, tau, 1.0)
            self._alpha = np.where(tau > 0.0, -np.expm1(-dt / safe), 1.0)
            self._alpha_dt = dt
        return self._alpha

    def step(self, x: np.ndarray, y: np.ndarray, theta: np.ndarray,
             reference: Tuple[np.ndarray, ...], dt: float) -> Dict[str, np.ndarray]:
        """
        Compute the commands of one sample for all N laws.

        :param x: measured x [m], (N,).
        :param y: measured y [m], (N,).
        :param theta: measured heading [rad], (N,) (as received: wrapped).
        :param reference: (xr, yr, θr, vr, wr) as received (θr wrapped), each (N,).
        :param dt: time since the previous step [s], > 0 (ignored on the first step).
        :return: ``v``, ``w`` (applied), ``uc``, ``udisc``, ``s`` (pairs), ``qe`` (triple),
            ``saturated``.
        """
        p = self.p
        xr, yr, thr, vr, wr = reference
        started = self.started
        if started:
            integral = (self.integral[0] + self.pending[0] * dt,
                        self.integral[1] + self.pending[1] * dt)
        else:
            integral = (np.zeros(self.n), np.zeros(self.n))
        # (30)
        ex, ey = x - xr, y - yr
        cr, sr = np.cos(thr), np.sin(thr)
        xe = cr * ex + sr * ey
        ye = -sr * ex + cr * ey
        the = wrap_angle(theta - thr)
        # (36), corrected sign
        limit = p['theta_e_tan_limit']
        clipped = np.minimum(np.maximum(the, -limit), limit)
        abs_vr = np.abs(vr)
        vc = vr - p['kx'] * abs_vr * xe
        wc = wr - p['ky'] * vr * ye - p['k_theta'] * abs_vr * np.tan(clipped)
        # (43)
        cos_e, sin_e = np.cos(the), np.sin(the)
        s0 = (the, xe * cos_e + ye * sin_e)
        origin = self.origin if started else s0
        if started:
            surface = (s0[0] - origin[0] - integral[0], s0[1] - origin[1] - integral[1])
        else:
            surface = (np.zeros(self.n), np.zeros(self.n))
        b = ye * cos_e - xe * sin_e
        # (14), boundary layer, filter
        if self.ismc.any():
            z0, z1 = surface[1], surface[0] + b * surface[1]
            denominator = np.maximum(np.hypot(z0, z1), p['phi'])
            zero = denominator == 0.0
            safe = np.where(zero, 1.0, denominator)
            raw = (np.where(zero, 0.0, -p['m1'] * (z0 / safe)),
                   np.where(zero, 0.0, -p['m2'] * (z1 / safe)))
            if started:
                alpha = self._filter_gain(dt)
                f0, f1 = self.filtered
                smooth = (f0 + alpha * (raw[0] - f0), f1 + alpha * (raw[1] - f1))
                udisc = (np.where(self.filtered_mode, smooth[0], raw[0]),
                         np.where(self.filtered_mode, smooth[1], raw[1]))
            else:
                udisc = (np.where(self.filtered_mode, 0.0, raw[0]),
                         np.where(self.filtered_mode, 0.0, raw[1]))
            udisc = (np.where(self.ismc, udisc[0], 0.0), np.where(self.ismc, udisc[1], 0.0))
        else:
            udisc = (np.zeros(self.n), np.zeros(self.n))
        v, w = vc + udisc[0], wc + udisc[1]
        saturated = np.zeros(self.n, dtype=bool)
        if self.rate_limited:
            step_dt = dt if started else 0.0
            for index, limit_key in ((0, 'a_max'), (1, 'alpha_max')):
                lim = p[limit_key]
                wanted = (v, w)[index] - self.applied[index]
                bound = lim * step_dt
                # control_law._clip: a zero bound (the first step: step_dt = 0) clips nothing.
                allowed = np.where((lim > 0.0) & (bound != 0.0),
                                   np.minimum(np.maximum(wanted, -bound), bound), wanted)
                clipped_here = allowed != wanted
                saturated |= clipped_here
                if index == 0:
                    v = np.where(clipped_here, self.applied[0] + allowed, v)
                else:
                    w = np.where(clipped_here, self.applied[1] + allowed, w)
        if self.speed_limited:
            v_lim, w_lim = p['v_max'], p['w_max']
            lv = np.where(v_lim > 0.0, np.minimum(np.maximum(v, -v_lim), v_lim), v)
            lw = np.where(w_lim > 0.0, np.minimum(np.maximum(w, -w_lim), w_lim), w)
            saturated |= (lv != v) | (lw != w)
            v, w = lv, lw
        if saturated.any():
            uc_eff = (np.where(saturated, v - udisc[0], vc), np.where(saturated, w - udisc[1], wc))
        else:
            uc_eff = (vc, wc)
        # (32), (44): H (f + g uc_eff)
        drift0, drift1, drift2 = ye * wr - vr, -xe * wr, -wr
        row2 = -xe * sin_e + ye * cos_e
        pending = (drift2 + uc_eff[1],
                   cos_e * (drift0 + cos_e * uc_eff[0])
                   + sin_e * (drift1 + sin_e * uc_eff[0])
                   + row2 * (drift2 + uc_eff[1]))
        finite = (np.isfinite(v) & np.isfinite(w) & np.isfinite(surface[0])
                  & np.isfinite(surface[1]) & np.isfinite(pending[0])
                  & np.isfinite(pending[1]) & np.isfinite(integral[0])
                  & np.isfinite(integral[1]))
        bad = ~finite | self.failed
        if bad.any():
            # A law that would not be finite keeps its state and last command (frozen).
            keep = (lambda new, old: np.where(bad, old, new))
            integral = tuple(keep(a, b) for a, b in zip(integral, self.integral))
            origin = tuple(keep(a, b) for a, b in zip(origin, self.origin))
            pending = tuple(keep(a, b) for a, b in zip(pending, self.pending))
            udisc = tuple(keep(a, b) for a, b in zip(udisc, self.filtered))
            v, w = keep(v, self.applied[0]), keep(w, self.applied[1])
            surface = tuple(np.where(bad, 0.0, a) for a in surface)
            self.failed = bad
        self.integral = integral
        self.origin = origin
        self.pending = pending
        self.filtered = udisc
        self.applied = (v, w)
        self.started = True
        return {'v': v, 'w': w, 'uc': (vc, wc), 'udisc': udisc, 's': surface,
                'qe': (xe, ye, the), 'saturated': saturated}


class MetricsAccumulator:
    """
    The metrics of :func:`ismc_controller.core.metrics.compute_metrics`, accumulated per sample.

    Feed every sample in time order with :meth:`add`; :meth:`result` then gives each metric
    as an (N,) array (NaN where the scalar function returns None).  Same definitions: window
    [t_a − 1e-9, t_b + 1e-9], ``…_after_0_5s`` from t ≥ 0.5 − 1e-9, settling = the sample
    after the last one at or above the threshold.  The RMS is a running sum instead of
    numpy's pairwise mean: equal to ~1e-15 relative.
    """

    def __init__(self, n: int, window: Tuple[float, float],
                 threshold: float = DEFAULT_THRESHOLD) -> None:
        """
        Prepare the accumulators of N runs.

        :param n: the number of runs.
        :param window: (t_a, t_b) of the RMS and max error [s].
        :param threshold: the settling threshold [m].
        """
        self.window = window
        self.threshold = threshold
        self.count = 0
        self.in_window = 0
        self.sum_sq = np.zeros(n)
        self.max_error = np.full(n, -np.inf)
        self.final_error = np.full(n, np.nan)
        self.first_below = np.full(n, np.nan)
        self.last_above = np.full(n, -1, dtype=np.int64)
        self.times = []
        self.max_s = [np.zeros(n), np.zeros(n)]
        self.max_u = [np.zeros(n), np.zeros(n)]
        self.max_u_late = [np.full(n, -np.inf), np.full(n, -np.inf)]
        self.tv = [np.zeros(n), np.zeros(n)]
        self.last_u: Optional[Tuple[np.ndarray, np.ndarray]] = None

    def add(self, t: float, error: np.ndarray, v: np.ndarray, w: np.ndarray,
            s1: np.ndarray, s2: np.ndarray) -> None:
        """
        Add the sample at time t.

        :param t: the sample time [s].
        :param error: position error [m], (N,).
        :param v: applied v, (N,).
        :param w: applied w, (N,).
        :param s1: s1, (N,).
        :param s2: s2, (N,).
        """
        k = self.count
        self.times.append(t)
        if self.window[0] - 1e-9 <= t <= self.window[1] + 1e-9:
            self.in_window += 1
            self.sum_sq += error * error
            np.maximum(self.max_error, error, out=self.max_error)
        self.final_error = error
        below = error < self.threshold
        new = below & np.isnan(self.first_below)
        if new.any():
            self.first_below[new] = t
        self.last_above[error >= self.threshold] = k
        np.maximum(self.max_s[0], np.abs(s1), out=self.max_s[0])
        np.maximum(self.max_s[1], np.abs(s2), out=self.max_s[1])
        abs_v, abs_w = np.abs(v), np.abs(w)
        np.maximum(self.max_u[0], abs_v, out=self.max_u[0])
        np.maximum(self.max_u[1], abs_w, out=self.max_u[1])
        if t >= 0.5 - 1e-9:
            np.maximum(self.max_u_late[0], abs_v, out=self.max_u_late[0])
            np.maximum(self.max_u_late[1], abs_w, out=self.max_u_late[1])
        if self.last_u is not None:
            self.tv[0] += np.abs(v - self.last_u[0])
            self.tv[1] += np.abs(w - self.last_u[1])
        self.last_u = (v, w)
        self.count += 1

    def result(self) -> Dict[str, np.ndarray]:
        """
        Return the metrics of :data:`ismc_controller.core.metrics.METRIC_KEYS` as arrays.

        :return: metric name → (N,) float array (``samples``: int), NaN for None.
        :raises ValueError: if no sample fell in the window.
        """
        if self.in_window == 0:
            raise ValueError(f'no sample in the window {self.window}')
        times = np.array(self.times)
        n = self.sum_sq.shape[0]
        last = self.last_above
        settling = np.where(last < 0, times[0], np.nan)
        inside = (last >= 0) & (last + 1 < times.size)
        settling[inside] = times[last[inside] + 1]
        late = [np.where(np.isneginf(m), np.nan, m) for m in self.max_u_late]
        return {
            'rms_position_error': np.sqrt(self.sum_sq / self.in_window),
            'max_position_error': self.max_error.copy(),
            'final_position_error': np.array(self.final_error, dtype=float),
            'first_time_below_threshold': self.first_below.copy(),
            'settling_time': settling,
            'max_abs_s1': self.max_s[0].copy(),
            'max_abs_s2': self.max_s[1].copy(),
            'max_abs_v': self.max_u[0].copy(),
            'max_abs_w': self.max_u[1].copy(),
            'max_abs_v_after_0_5s': late[0],
            'max_abs_w_after_0_5s': late[1],
            'control_total_variation': self.tv[0] + self.tv[1],
            'control_total_variation_v': self.tv[0].copy(),
            'control_total_variation_w': self.tv[1].copy(),
            'samples': np.full(n, self.count, dtype=np.int64),
        }
