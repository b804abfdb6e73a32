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
Sliding health, the ramp disturbance and the adaptive gain (issue 28, the ROS-free core).

Every bound below is derived in the module docstrings (core/sliding_health.py,
core/gain_adaptation.py) or here, before the run that checks it; the simulations are short
(a few seconds of simulated time) so the file stays within its ~5 s share of the suite.
"""

import math

from ismc_controller.core.control_law import (ControllerParams, ControlOutput, IsmcController,
                                              TrackingError)
from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.sliding_health import (HealthLevel, SlidingHealth,
                                                 SlidingHealthParams, time_constant_problems)
from ismc_controller.system.batch import columns_from_scenarios, simulate_batch
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest
from sim_plant.batch import BatchDisturbance
from sim_plant.disturbances import CHANNELS, DisturbanceModel, DisturbanceParams

#: The bag spec's bound on |s1|, |s2| (bag/check/spec.py ``surface_bound``).
SURFACE_BOUND = 0.03


class RecordingLaw:
    """The scenario's law, recording the gain in force at every step (for the health)."""

    def __init__(self, params):
        self.law = IsmcController(params)
        self.gains = []

    def step(self, pose, reference, dt):
        out = self.law.step(pose, reference, dt)
        self.gains.append(self.law.gain)
        return out

    def reset(self):
        self.law.reset()


def run(scenario):
    """Simulate a scenario; return the result and the gains in force, (N+1, 2)."""
    law = RecordingLaw(scenario.controller)
    return simulate(scenario, controller=law), np.array(law.gains)


def health_series(result, gains, params=None):
    """Step a SlidingHealth over a run's recorded outputs; return the statuses."""
    health = SlidingHealth(params, period=float(result.t[1] - result.t[0]))
    statuses = []
    for k in range(result.t.size):
        out = ControlOutput(result.u[k, 0], result.u[k, 1], tuple(result.uc[k]),
                            tuple(result.udisc[k]), tuple(result.s[k]),
                            TrackingError(*result.qe[k]), bool(result.saturated[k]))
        dt = float(result.t[k] - result.t[k - 1]) if k else 0.0
        statuses.append(health.step(out, tuple(gains[k]), dt))
    return statuses


def _base(rate, duration, **tables):
    return presets()['paper_b'].replace(plant={'odom_rate': rate, 'duration': duration},
                                        **tables)


# A known matched disturbance: a slow sinusoid on a bias, per channel (amplitude A, ω, bias).
KNOWN = {'p1': (1.0, 2.0, 0.5), 'p3': (0.4, 3.0, -0.3)}


@pytest.mark.parametrize('rate, duration', [(100.0, 3.0), (1000.0, 2.0)])
def test_estimate_follows_a_known_sine_and_bias(rate, duration):
    disturbance = {'mode': 'matched'}
    for channel, (amplitude, omega, bias) in KNOWN.items():
        disturbance.update({f'{channel}_sine_amplitude': amplitude,
                            f'{channel}_sine_frequency': omega, f'{channel}_bias': bias})
    result, gains = run(_base(rate, duration, disturbance=disturbance))
    tau_h = SlidingHealthParams().time_constant
    dt = 1.0 / rate
    estimate = np.array([status.estimate for status in health_series(result, gains)])
    true = result.p[:, [0, 2]]
    # The bound of the docstring: the lag τh + dt/2 of a first-order filter on a one-period
    # mean, A·ω·(τh + dt/2) per sinusoid, the bias exact once settled; 0.01 for the drift of
    # Hg within a period and the plant's substeps.
    bound = np.array([a * w * (tau_h + 0.5 * dt) for a, w, _ in KNOWN.values()]) + 0.01
    error = np.abs(estimate - true)
    outside = np.nonzero((error > bound).any(axis=1))[0]
    settled = result.t[outside[-1] + 1] if outside.size else result.t[0]
    # Settling: the bias through the filter, 0.5·e^{−t/τh} < 0.01 from t = 4τh = 0.08 s,
    # plus the first periods (d̂_0 = 0 at t0): stated 0.2 s (measured 0.08–0.10 s).
    assert settled <= 0.2, (settled, error[result.t > 0.3].max(axis=0), bound)
    # The estimate is not the plain filtered switching term: that one is off by the ripple
    # (±0.7 m/s at 100 Hz), which (H3) cancels.
    assert error[result.t >= 0.3].max() < 0.1


def test_estimate_is_the_mean_of_the_disturbance_derived_from_the_surface():
    # (H3) against its derivation at chosen points: ud = (0.3, −0.2) held, s moving at
    # ṡ = Hg·(ud + p̄) for a chosen p̄ = (0.7, −0.4) and b = 0.25: the estimate is p̄.
    p_bar, ud, b = (0.7, -0.4), (0.3, -0.2), 0.25
    s_dot = (ud[1] + p_bar[1], (ud[0] + p_bar[0]) + b * (ud[1] + p_bar[1]))
    error = TrackingError(x=0.0, y=b, theta=0.0)      # b = ye cos θe − xe sin θe = ye
    health = SlidingHealth(SlidingHealthParams(time_constant=0.01), period=0.005)
    dt = 0.005
    for k in range(400):
        surface = (s_dot[0] * k * dt, s_dot[1] * k * dt)
        status = health.step(ControlOutput(0.0, 0.0, (0.0, 0.0), ud, surface, error, False),
                             (3.0, 3.0), dt if k else 0.0)
    np.testing.assert_allclose(status.estimate, p_bar, atol=1e-9)
    np.testing.assert_allclose(status.ratio, (0.7 / 3.0, 0.4 / 3.0), atol=1e-9)
    assert status.combined_ratio == pytest.approx(math.hypot(0.7, 0.4) / 3.0, abs=1e-9)
    # Off the surface every step (|s| grows past the band): the share decays to 0, ERROR.
    assert status.on_surface < 0.5 and status.level is HealthLevel.ERROR


def test_warn_comes_before_the_surface_bound_is_crossed_under_a_ramp():
    # p1 ramps at ρ = 1 m/s² from t = 1 s, p3 a small sinusoid; M = 3.  r reaches 0.8 near
    # p1 = 2.4 and the reach ends near p1 = 3: (1 − 0.8)·M/ρ = 0.6 s between them, less the
    # estimate's lag τh + dt/2 = 0.025 s; |s| crosses the bound only after the reach is left.
    ramp = {'mode': 'matched', 'p1_sine_amplitude': 0.0, 'p1_ramp_rate': 1.0,
            'p1_ramp_time': 1.0, 'p3_sine_amplitude': 0.3, 'p3_sine_frequency': 3.0}
    result, gains = run(_base(200.0, 5.0, disturbance=ramp))
    levels = np.array([int(status.level) for status in health_series(result, gains)])
    beyond = np.abs(result.s).max(axis=1) > SURFACE_BOUND
    assert beyond.any() and (levels >= HealthLevel.WARN).any()
    t_cross = result.t[np.argmax(beyond)]
    t_warn = result.t[np.argmax(levels >= HealthLevel.WARN)]
    t_error = result.t[np.argmax(levels >= HealthLevel.ERROR)]
    assert t_cross - t_warn >= 0.5, (t_warn, t_cross)      # measured: 0.78 s
    assert t_warn < t_error < t_cross
    # Not a false early alarm: at the WARN the true disturbance used ≥ 0.75 of the reach.
    k = np.argmax(levels >= HealthLevel.WARN)
    assert math.hypot(result.p[k, 0] / 3.0, result.p[k, 2] / 3.0) >= 0.75


@pytest.mark.parametrize('name, mode, rate, duration', [
    ('paper_b', 'none', 200.0, 5.0),         # the paper's cases undisturbed
    ('paper_b', 'none', 100.0, 3.0),
    ('paper_b', 'matched', 200.0, 3.0),      # case (b): r ≤ ‖(2, 0.8)‖/3 = 0.72 < 0.8
    ('paper_c', 'both', 200.0, 3.0),         # case (c): p2 leaves no trace in ṡ (H1)
])
def test_no_warn_over_the_paper_cases(name, mode, rate, duration):
    scenario = presets()[name].replace(plant={'odom_rate': rate, 'duration': duration},
                                       disturbance={'mode': mode})
    statuses = health_series(*run(scenario))
    assert all(status.level is HealthLevel.OK for status in statuses), \
        next(status.reason for status in statuses if status.level is not HealthLevel.OK)
    ratio = max(status.combined_ratio for status in statuses)
    assert ratio < (0.5 if mode == 'none' else 0.75), ratio


def _ramp_beyond_fixed_m(adaptive):
    # p1 ramps to 4 m/s by t = 5 s: above the fixed M = 3's reach from t ≈ 4 s.
    return _base(200.0, 5.0, controller={'gain_adaptation': adaptive},
                 disturbance={'mode': 'matched', 'p1_sine_amplitude': 0.0,
                              'p1_ramp_rate': 1.0, 'p1_ramp_time': 1.0,
                              'p3_sine_amplitude': 0.3, 'p3_sine_frequency': 3.0})


def test_adaptive_gain_keeps_sliding_where_the_fixed_gain_loses_it():
    fixed, _ = run(_ramp_beyond_fixed_m(False))
    adaptive, gains = run(_ramp_beyond_fixed_m(True))
    assert np.abs(fixed.s).max() > SURFACE_BOUND                 # the fixed M loses it
    assert np.abs(adaptive.s).max() <= SURFACE_BOUND, np.abs(adaptive.s).max()
    assert gains[-1, 0] > adaptive.p[-1, 0]                       # M followed p1 above 3


def test_adaptive_gain_varies_the_command_less_at_a_small_disturbance():
    small = {'mode': 'matched', 'p1_sine_amplitude': 0.3, 'p1_sine_frequency': 2.0,
             'p3_sine_amplitude': 0.2, 'p3_sine_frequency': 3.0}
    fixed = simulate(_base(200.0, 4.0, disturbance=small)).metrics()
    adaptive_run, gains = run(_base(200.0, 4.0, controller={'gain_adaptation': True},
                                    disturbance=small))
    adaptive = adaptive_run.metrics()
    # The relay's variation scales with M: M decays towards the disturbance (≤ 0.36) from 3.
    assert adaptive['control_total_variation'] < 0.5 * fixed['control_total_variation']
    assert np.abs(adaptive_run.s).max() <= SURFACE_BOUND
    assert gains[adaptive_run.t > 2.0].min() < 1.0


def test_adaptive_gain_does_not_wind_up_while_the_command_is_clipped():
    # The start (xe = 2 m asks v = −38 m/s) saturates v_max = 3, w_max = 2 for a while.
    limits = {'gain_adaptation': True, 'v_max': 3.0, 'w_max': 2.0}
    result, gains = run(_base(200.0, 2.0, controller=limits))
    band = ControllerParams().adaptation_band
    clipped_before = result.saturated[:-1]
    outside = np.abs(result.s[1:]).max(axis=1) > band
    assert (clipped_before & outside).any()          # the freeze was exercised
    grew = (np.diff(gains, axis=0) > 0.0).any(axis=1)
    assert not (grew & clipped_before).any()


def test_adaptation_with_zero_rates_is_the_fixed_law():
    base = _base(200.0, 1.0, controller={'phi': 0.02})
    still = base.replace(controller={'gain_adaptation': True, 'adaptation_growth': 0.0,
                                     'adaptation_decay': 0.0})
    np.testing.assert_array_equal(simulate(still).u, simulate(base).u)


def test_a_ramp_is_the_same_scalar_and_batched():
    values = {'mode': 'both', 'p1_ramp_rate': 0.7, 'p1_ramp_time': 0.3, 'p2_ramp_rate': -0.2,
              'p3_ramp_rate': 1.3, 'p3_ramp_time': 1.1, 'p3_bias': 0.1}
    profile = DisturbanceParams(**values)
    columns = {f'{channel}_{term}': np.array([getattr(profile, f'{channel}_{term}'), 0.0])
               for channel in CHANNELS for term in ('sine_amplitude', 'sine_frequency',
                                                    'sine_phase', 'bias', 'step_time',
                                                    'step_value', 'ramp_rate', 'ramp_time',
                                                    'noise_amplitude')}
    for channel in CHANNELS:
        columns[f'{channel}_noise_hold'] = np.array([0.01, 0.01])
    columns.update(mode=np.array([0, 0]), seed=np.array([0, 0]))
    batch, scalar = BatchDisturbance(columns), DisturbanceModel(profile)
    for t in np.linspace(0.0, 3.0, 301):
        assert tuple(float(p[0]) for p in batch(float(t))) == scalar(float(t))
        assert all(float(p[1]) == 0.0 for p in batch(float(t)))
    assert scalar(2.0) == (0.7 * (2.0 - 0.3), -0.2 * 2.0, 0.1 + 1.3 * (2.0 - 1.1))
    # And in the closed loop (smooth law, φ > 0: the batch equals the scalar to 1e-9).
    scenario = _base(200.0, 1.5, controller={'phi': 0.05},
                     disturbance={'p1_ramp_rate': 2.0, 'p1_ramp_time': 0.5})
    series = simulate_batch(columns_from_scenarios([scenario]), record=True).series[0]
    reference = simulate(scenario)
    for name in ('u', 's', 'p'):
        np.testing.assert_allclose(series[name][:, 0, :], getattr(reference, name), rtol=0,
                                   atol=1e-9, err_msg=name)


def test_bad_parameters_are_refused_with_the_reason():
    with pytest.raises(ParameterError, match='below the control period'):
        SlidingHealth(SlidingHealthParams(time_constant=0.005), period=0.01)
    assert time_constant_problems(SlidingHealthParams(time_constant=0.01), 0.01) == []
    with pytest.raises(ParameterError, match='WARN must come before ERROR'):
        SlidingHealth(SlidingHealthParams(warn_ratio=0.99, error_ratio=0.95))
    with pytest.raises(ParameterError, match='m1_min: 5.0 is above m1_max 4.0'):
        IsmcController(ControllerParams(m1_min=5.0, m1_max=4.0))
    with pytest.raises(ParameterError, match='m2_min'):
        presets()['paper_b'].replace(controller={'m2_min': 2.0, 'm2_max': 1.0})
    with pytest.raises(ParameterError, match='adaptive gain is not batched'):
        simulate_batch(columns_from_scenarios([_base(200.0, 0.1, controller={
            'gain_adaptation': True})]))
    health = SlidingHealth()
    out = ControlOutput(0.0, 0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0),
                        TrackingError(0.0, 0.0, 0.0), False)
    health.step(out, (3.0, 3.0), 0.0)
    with pytest.raises(ValueError, match='negative'):
        health.step(out, (3.0, 3.0), -0.01)
    with pytest.raises(ValueError, match='finite'):
        health.step(out._replace(surface=(math.nan, 0.0)), (3.0, 3.0), 0.01)


def test_the_ratio_is_judged_once_the_estimate_has_settled():
    # (H7): s drifting at 2 m/s-equivalent from t0 (what a real-time start's late first
    # command looks like) reads as a disturbance at r = 0.67 per channel; its level waits for
    # 5·τh = 0.1 s, then says ERROR; the share (|s| > band later) is judged throughout.
    from ismc_controller.core.sliding_health import SETTLE_TIME_CONSTANTS
    health = SlidingHealth()
    dt = 0.005
    levels = []
    for k in range(40):
        s = 2.0 * dt * k * 0.01          # 0.01 m/s of s per step: within the band for 0.2 s
        out = ControlOutput(0.0, 0.0, (0.0, 0.0), (0.0, 0.0), (s, s),
                            TrackingError(0.0, 0.0, 0.0), False)
        status = health.step(out, (0.01, 0.01), dt if k else 0.0)
        levels.append((k * dt, status.level, status.ratio))
    settle = SETTLE_TIME_CONSTANTS * health.params.time_constant
    assert settle == pytest.approx(0.1)
    early = [level for t, level, ratio in levels if t < settle - 1e-9]
    late = [level for t, level, ratio in levels if t >= settle + dt]
    assert max(max(r) for t, _, r in levels if t < settle) > 0.95     # it would alarm
    assert set(early) == {HealthLevel.OK}
    assert set(late) == {HealthLevel.ERROR}
