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

"""
The plant (33) and its disturbances p(t), vectorized over N scenarios.

:class:`BatchDisturbance` is :class:`~sim_plant.disturbances.DisturbanceModel` for N profiles
at once: per channel, bias + a·sin(ωt + φ) + step + ramp + held noise, in the scalar code's order
of operations, the parts a profile's ``mode`` switches off exactly 0.  A channel whose ω and φ are
the same for every profile is evaluated once with :func:`math.sin` (the scalar code's own function,
so bit-identical) and scaled; otherwise with numpy per profile.  The noise is the scalar model's
(the value on hold interval k drawn from ``default_rng((seed, channel, k + 2**40))``), computed
once per distinct (seed, channel, k) in the batch: exact, but its cost grows with the number of
distinct seeds.

:class:`SampledDisturbance` is p(t) given as samples instead (a disturbance estimated from a
bag, replayed): linear between the samples, held beyond the first and the last, the same p(t)
for every scenario of the batch.

:func:`integrate_batch` is :func:`~sim_plant.model.integrate`: classic RK4 over one period
with the command held, n = ⌈dt / max_step⌉ equal substeps (one n for the batch: the caller
groups scenarios by their timing), the disturbance at t, t + h/2, t + h of each substep.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

from typing import Mapping, Tuple, Union

import numpy as np
from sim_plant.disturbances import CHANNELS, MATCHED

#: The disturbance modes, by their code in a batch.
DISTURBANCE_MODES = ('both', 'matched', 'unmatched', 'none')
_ACTIVE = {'both': CHANNELS, 'matched': MATCHED, 'unmatched': ('p2',), 'none': ()}
#: The per-channel terms of a profile (field ``<channel>_<term>``).
TERMS = ('sine_amplitude', 'sine_frequency', 'sine_phase', 'bias', 'step_time', 'step_value',
         'ramp_rate', 'ramp_time', 'noise_amplitude', 'noise_hold')


class BatchDisturbance:
    """p(t) of N profiles; call with one time, get (p1, p2, p3) as (N,) arrays."""

    def __init__(self, params: Mapping[str, np.ndarray]) -> None:
        """
        Prepare N validated profiles.

        :param params: ``mode`` (codes of :data:`DISTURBANCE_MODES`), ``seed`` and every
            ``<channel>_<term>`` of :class:`~sim_plant.disturbances.DisturbanceParams`, (N,).
        """
        mode = np.asarray(params['mode'])
        self.n = mode.shape[0]
        self.seed = np.asarray(params['seed'], dtype=np.int64)
        self._channels = []
        for index, channel in enumerate(CHANNELS):
            on = np.zeros(self.n, dtype=bool)
            for code, name in enumerate(DISTURBANCE_MODES):
                if channel in _ACTIVE[name]:
                    on |= mode == code
            terms = {term: np.where(on, np.asarray(params[f'{channel}_{term}'], dtype=float),
                                    0.0) for term in TERMS}
            terms['noise_hold'] = np.asarray(params[f'{channel}_noise_hold'], dtype=float)
            entry = {'index': index, 'any': bool(on.any()), **terms}
            amp = terms['sine_amplitude']
            entry['sine'] = bool(np.any(amp != 0.0))
            # sin(ωt + φ) = sin(ωt)·cos φ + cos(ωt)·sin φ: cos φ, sin φ once per profile, and
            # sin(ωt), cos(ωt) once per distinct ω at each t.  Every row's arithmetic depends
            # on that row only, so a scenario gives the same p(t) in any batch; with φ = 0 it
            # is exactly the scalar amp·sin(ωt) (the ulp of the identity otherwise).
            frequencies, inverse = np.unique(terms['sine_frequency'], return_inverse=True)
            entry['frequencies'] = frequencies
            entry['inverse'] = None if frequencies.size == 1 else inverse.reshape(-1)
            entry['cos_phase'] = np.cos(terms['sine_phase'])
            entry['sin_phase'] = np.sin(terms['sine_phase'])
            entry['phased'] = bool(np.any(terms['sine_phase'] != 0.0))
            entry['bias_any'] = bool(np.any(terms['bias'] != 0.0))
            entry['step'] = bool(np.any(terms['step_value'] != 0.0))
            entry['ramp'] = bool(np.any(terms['ramp_rate'] != 0.0))
            entry['noise'] = bool(np.any(terms['noise_amplitude'] != 0.0))
            self._channels.append(entry)
        self._noise_cache: dict = {}
        self._last: dict = {}  # t -> p(t): RK4 asks for the same t more than once

    def _noise(self, entry: dict, t: float) -> np.ndarray:
        amplitude, hold = entry['noise_amplitude'], entry['noise_hold']
        rows = np.nonzero(amplitude != 0.0)[0]
        out = np.zeros(self.n)
        k = np.floor(t / hold[rows]).astype(np.int64)
        for row, interval in zip(rows.tolist(), k.tolist()):
            key = (int(self.seed[row]), entry['index'], interval)
            value = self._noise_cache.get(key)
            if value is None:
                rng = np.random.default_rng((key[0], key[1], interval + 2 ** 40))
                value = float(rng.random())
                if len(self._noise_cache) > 100_000:
                    self._noise_cache.clear()
                self._noise_cache[key] = value
            out[row] = amplitude[row] * (2.0 * value - 1.0)
        return out

    def __call__(self, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (p1, p2, p3) at time t [s], each (N,) (the caller must not modify them)."""
        cached = self._last.get(t)
        if cached is not None:
            return cached
        out = []
        for entry in self._channels:
            if not entry['any']:
                out.append(np.zeros(self.n))
                continue
            value = entry['bias'].copy() if entry['bias_any'] else None
            if entry['sine']:
                argument = entry['frequencies'] * t
                sin_t = np.sin(argument)
                if entry['inverse'] is not None:
                    sin_t = sin_t[entry['inverse']]
                if entry['phased']:
                    cos_t = np.cos(argument)
                    if entry['inverse'] is not None:
                        cos_t = cos_t[entry['inverse']]
                    sine = entry['sine_amplitude'] * (sin_t * entry['cos_phase']
                                                      + cos_t * entry['sin_phase'])
                else:  # every φ = 0: the same doubles as the general formula, 4 products fewer
                    sine = entry['sine_amplitude'] * sin_t
                value = sine if value is None else value + sine
            if value is None:
                value = np.zeros(self.n)
            if entry['step']:
                value += np.where(t >= entry['step_time'], entry['step_value'], 0.0)
            if entry['ramp']:  # the scalar r·(t − t_ramp), the same doubles
                value += np.where((entry['ramp_rate'] != 0.0) & (t >= entry['ramp_time']),
                                  entry['ramp_rate'] * (t - entry['ramp_time']), 0.0)
            if entry['noise']:
                value += self._noise(entry, t)
            out.append(value)
        result = (out[0], out[1], out[2])
        if len(self._last) >= 4:
            self._last.clear()
        self._last[t] = result
        return result


class SampledDisturbance:
    """p(t) from samples (t_j, p_j), linear between them, held outside (module docstring)."""

    def __init__(self, times: np.ndarray, values: np.ndarray, n: int) -> None:
        """
        Prepare a sampled profile, the same for N scenarios.

        :param times: (K,) sample times [s], increasing, K ≥ 1.
        :param values: (K, 3) the samples of (p1 [m/s], p2 [m/s], p3 [rad/s]).
        :param n: the number of scenarios N (each gets the same p(t)).
        :raises ValueError: if the shapes do not fit, the times do not increase or a value is
            not finite.
        """
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float)
        if times.ndim != 1 or times.size < 1 or values.shape != (times.size, 3):
            raise ValueError(f'a sampled disturbance needs (K,) times and (K, 3) values, got '
                             f'{times.shape} and {values.shape}')
        if np.any(np.diff(times) <= 0.0):
            raise ValueError('the sample times of a sampled disturbance must increase')
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
            raise ValueError('a sampled disturbance must be finite')
        self.n = int(n)
        self._times = times
        self._values = values
        self._last: dict = {}

    def __call__(self, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (p1, p2, p3) at time t [s], each (N,) (the caller must not modify them)."""
        cached = self._last.get(t)
        if cached is not None:
            return cached
        times = self._times
        j = int(np.searchsorted(times, t, side='right'))
        if j == 0:
            row = self._values[0]
        elif j == times.size:
            row = self._values[-1]
        else:
            weight = (t - times[j - 1]) / (times[j] - times[j - 1])
            row = self._values[j - 1] + weight * (self._values[j] - self._values[j - 1])
        result = (np.full(self.n, row[0]), np.full(self.n, row[1]), np.full(self.n, row[2]))
        if len(self._last) >= 4:
            self._last.clear()
        self._last[t] = result
        return result


#: What :func:`integrate_batch` takes as p(t).
Disturbance = Union[BatchDisturbance, SampledDisturbance]


def integrate_batch(state: Tuple[np.ndarray, np.ndarray, np.ndarray],
                    u: Tuple[np.ndarray, np.ndarray], t0: float, dt: float, substeps: int,
                    disturbance: Disturbance) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Advance N plants over [t0, t0 + dt] with their commands held (RK4, eq. (33)).

    The right-hand side depends on θ only (through cos θ, sin θ), so the period takes cos and
    sin once, at its start, and those of each substep's three later stages, θ + δ with
    δ = (h/2)·k1θ, (h/2)·k2θ, h·k3θ, and of the next substep's θ, by the angle-addition
    formulas with δ's Taylor series (sin δ to δ³, cos δ to δ⁴: error below 3e-16 for
    |δ| ≤ :data:`SERIES_BOUND`, i.e. |w + p3| ≤ 8 rad/s at 1 ms substeps; a row with a larger
    δ gets numpy's cos and sin of θ + δ).  Against the scalar RK4, which takes cos and sin of
    the rounded θ + δ, that is an ulp of θ per substep, re-anchored at every period; it saves
    most of the cos/sin of each substep (numpy's float64 sin and cos are the C library's
    scalar ones here, ~30 ns each, the cost of the loop).

    :param state: (x, y, θ), each (N,).
    :param u: the held commands (v, w), each (N,).
    :param t0: start time [s].
    :param dt: period [s], > 0.
    :param substeps: n, from :func:`sim_plant.model.substep_count`.
    :param disturbance: p(t) (:class:`BatchDisturbance` or :class:`SampledDisturbance`).
    :return: the states at t0 + dt.
    """
    h = dt / substeps
    x, y, th = state
    v, w = u
    half = 0.5 * h
    sixth = h / 6.0
    c, s = np.cos(th), np.sin(th)
    for i in range(substeps):
        t = t0 + i * h
        p0 = disturbance(t)
        pm = disturbance(t + 0.5 * h)
        p1 = disturbance(t + h)
        k1 = _rhs(c, s, v + p0[0], p0[1], w + p0[2])
        forward_m, turn_m = v + pm[0], w + pm[2]      # k2 and k3 share p(t + h/2)
        k2 = _rhs(*_shifted(c, s, th, half * k1[2]), forward_m, pm[1], turn_m)
        k3 = _rhs(*_shifted(c, s, th, half * k2[2]), forward_m, pm[1], turn_m)
        k4 = _rhs(*_shifted(c, s, th, h * k3[2]), v + p1[0], p1[1], w + p1[2])
        x = x + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        y = y + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        new_th = th + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        if i + 1 < substeps:
            c, s = _shifted(c, s, th, new_th - th)
        th = new_th
    return (x, y, th)


#: Largest |δ| whose cos and sin :func:`integrate_batch` takes from the series [rad].
SERIES_BOUND = 0.002


def _shifted(c: np.ndarray, s: np.ndarray, theta: np.ndarray, delta: np.ndarray):
    """cos(θ + δ), sin(θ + δ) from cos θ, sin θ (see :func:`integrate_batch`)."""
    d2 = delta * delta
    sin_d = delta - delta * d2 * (1.0 / 6.0)          # error < δ⁵/120 ≈ 3e-16 at the bound
    cos_d = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0))       # error < δ⁶/720
    cos_out = c * cos_d
    cos_out -= s * sin_d
    sin_out = s * cos_d
    sin_out += c * sin_d
    if np.max(np.abs(delta)) > SERIES_BOUND:
        wide = np.nonzero(np.abs(delta) > SERIES_BOUND)[0]
        angle = theta[wide] + delta[wide]
        cos_out[wide] = np.cos(angle)
        sin_out[wide] = np.sin(angle)
    return cos_out, sin_out


def _rhs(c, s, forward, lateral, turn):
    """
    Eq. (33) for N plants from cos θ, sin θ (the scalar :func:`sim_plant.model.rhs`).

    ``forward`` = v + p1, ``lateral`` = p2, ``turn`` = w + p3.
    """
    return (forward * c - lateral * s, forward * s + lateral * c, turn)
