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
Closed-loop tier: the paper's promises, checked on the ROS-free simulation.

At 200 Hz control, τ = 0.02 s, RMS position error over t ∈ [3, 10] s.
"""

import math

from ismc_controller.core.control_law import ControllerParams, ControlOutput, tracking_error
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import seconds, simulate
import numpy as np
import pytest


@pytest.fixture(scope='module')
def runs():
    """Run every preset once (they take ~0.1 s each)."""
    return {name: simulate(scenario) for name, scenario in presets().items()}


def rms(runs, name):
    return runs[name].metrics()['rms_position_error']


def test_matched_disturbance_is_rejected(runs):
    # (b) tracks as well as the undisturbed nominal loop (d), and within 5 mm.
    assert rms(runs, 'paper_b') <= 1.5 * rms(runs, 'paper_d')
    assert rms(runs, 'paper_b') <= 0.005
    # ... while the nominal law under the same disturbance (e) is ten times worse.
    assert rms(runs, 'paper_e') >= 10 * rms(runs, 'paper_b')


def test_unmatched_disturbance_is_neither_rejected_nor_amplified(runs):
    reference = rms(runs, 'nominal_unmatched')
    assert abs(rms(runs, 'paper_c') - reference) <= 0.10 * reference


def test_nominal_law_under_full_disturbance_does_not_settle(runs):
    assert rms(runs, 'paper_a') >= 1.5 * rms(runs, 'paper_c')
    metrics = runs['paper_a'].metrics()
    assert metrics['settling_time'] is None
    # It never stays under 5 cm for as long as one disturbance period (2π/20 s) after 3 s.
    late = runs['paper_a'].t >= 3.0
    below = runs['paper_a'].position_error[late] < 0.05
    longest = max((len(r) for r in ''.join('1' if b else '0' for b in below).split('0')),
                  default=0)
    assert longest * seconds(5_000_000) < 2 * math.pi / 20


@pytest.mark.parametrize('case', ['paper_b', 'paper_c'])
def test_sliding_variable_stays_near_zero_from_the_start(runs, case):
    run = runs[case]
    assert run.s[0, 0] == 0.0 and run.s[0, 1] == 0.0
    metrics = run.metrics()
    assert metrics['max_abs_s1'] <= 0.03
    assert metrics['max_abs_s2'] <= 0.03


def test_ismc_case_b_converges_within_two_seconds(runs):
    assert runs['paper_b'].metrics()['settling_time'] < 2.0


def test_inputs_within_the_papers_figure_7_after_start_up(runs):
    for case in ('paper_b', 'paper_c'):
        metrics = runs[case].metrics()
        assert metrics['max_abs_v_after_0_5s'] <= 10.0
        assert metrics['max_abs_w_after_0_5s'] <= 5.0
    # The start-up spike the paper's axes clip: vc = 2 − 10·2·2·... ≈ −38 m/s at t = 0.
    assert runs['paper_b'].u[0, 0] == pytest.approx(2.0 - 10.0 * 2.0 * runs['paper_b'].qe[0, 0])


class PrintedSignController:
    """Eq. (36) exactly as printed: wc = wr − ky·vr·ye + kθ|vr|·tan θe (no ISMC)."""

    def __init__(self):
        self.params = ControllerParams(mode='nominal')

    def step(self, pose, reference, dt):
        error = tracking_error(pose, reference)
        p = self.params
        vr, wr = reference.v, reference.w
        vc = vr - p.kx * abs(vr) * error.x
        wc = wr - p.ky * vr * error.y + p.k_theta * abs(vr) * math.tan(error.theta)
        return ControlOutput(vc, wc, (vc, wc), (0.0, 0.0), (0.0, 0.0), error, False)


def test_printed_sign_of_eq36_diverges():
    """Documents the typo: from 1 cm off the circle the printed law is > 1 m off within 2 s."""
    scenario = presets()['paper_d'].replace(
        plant={'initial_x': 0.0, 'initial_y': 0.01, 'initial_theta': 0.0, 'duration': 2.0})
    printed = simulate(scenario, controller=PrintedSignController(), stop_error=1.0)
    assert printed.position_error.max() > 1.0
    assert printed.t[-1] <= 2.0
    corrected = simulate(scenario)
    assert corrected.position_error.max() < 0.02


def test_simulation_is_deterministic():
    scenario = presets()['paper_c']
    first, second = simulate(scenario), simulate(scenario)
    np.testing.assert_array_equal(first.q, second.q)
    np.testing.assert_array_equal(first.u, second.u)


def test_series_are_sampled_at_every_control_instant(runs):
    run = runs['paper_b']
    assert run.t.size == 2001
    assert run.t[0] == 0.0 and run.t[-1] == 10.0
    np.testing.assert_allclose(np.diff(run.t), 0.005, atol=1e-12)


@pytest.mark.parametrize('rate', [50.0, 100.0, 1000.0])
def test_ismc_beats_the_nominal_law_at_other_rates(rate):
    scenarios = presets()
    ismc = simulate(scenarios['paper_b'].replace(plant={'odom_rate': rate})).metrics()
    nominal = simulate(scenarios['paper_e'].replace(plant={'odom_rate': rate})).metrics()
    assert ismc['rms_position_error'] < 0.5 * nominal['rms_position_error']


@pytest.mark.parametrize('kind,extra', [('figure_eight', {'amplitude': 2.0,
                                                          'angular_frequency': 0.5}),
                                        ('line', {'speed': 1.0, 'heading': 0.5})])
def test_ismc_tracks_other_trajectories_under_matched_disturbance(kind, extra):
    changes = {'trajectory': {'kind': kind, **extra},
               'plant': {'initial_x': 0.3, 'initial_y': -0.2, 'initial_theta': 0.2}}
    scenarios = presets()
    ismc = simulate(scenarios['paper_b'].replace(**changes)).metrics()
    undisturbed = simulate(scenarios['paper_d'].replace(**changes)).metrics()
    disturbed = simulate(scenarios['paper_e'].replace(**changes)).metrics()
    assert ismc['rms_position_error'] <= 1.2 * undisturbed['rms_position_error']
    assert ismc['rms_position_error'] <= 0.5 * disturbed['rms_position_error']
    assert ismc['max_abs_s1'] <= 0.03 and ismc['max_abs_s2'] <= 0.03
