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

"""The delay model of a tick-latching robot and the predictor (ROS-free)."""

import dataclasses
import math
import random

from ismc_controller.core.latency import (body_propagate, input_gain, integral_correction,
                                          latch_periods, predict_pose)
from ismc_controller.system.scenarios import load_scenario
from ismc_controller.system.simulation import simulate, simulate_latched
import pytest


def _euler(pose, twist, dt, n=20000):
    x, y, th = pose
    h = dt / n
    for _ in range(n):
        # midpoint rule on the heading: second order, plenty at n = 20000
        mid = th + 0.5 * twist[2] * h
        x += h * (twist[0] * math.cos(mid) - twist[1] * math.sin(mid))
        y += h * (twist[0] * math.sin(mid) + twist[1] * math.cos(mid))
        th += twist[2] * h
    return x, y, th


@pytest.mark.parametrize('seed', range(6))
def test_body_propagate_is_the_exact_motion_under_a_constant_twist(seed):
    rng = random.Random(seed)
    pose = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi))
    twist = (rng.uniform(-2, 2), rng.uniform(-0.5, 0.5), rng.choice([0.0, 1e-9, 3.0, -6.0]))
    dt = rng.choice([1e-3, 0.01, 0.2])
    exact = body_propagate(pose, twist, dt)
    numeric = _euler(pose, twist, dt)
    assert exact == pytest.approx(numeric, abs=1e-9)


def test_body_propagate_backwards_undoes_forwards():
    pose = (1.0, -2.0, 0.3)
    there = body_propagate(pose, (1.5, 0.2, 2.0), 0.05)
    assert body_propagate(there, (1.5, 0.2, 2.0), -0.05) == pytest.approx(pose, abs=1e-12)


@pytest.mark.parametrize('latency, period, expected', [
    (0.0, 0.005, 1), (0.0049, 0.005, 1), (0.005, 0.005, 2), (0.0121, 0.005, 3),
    (5.0, 0.005, 4), (-1.0, 0.005, 1), (float('nan'), 0.005, 1), (0.001, 0.0, 1)])
def test_latch_periods_counts_the_tick_a_command_takes_effect_at(latency, period, expected):
    assert latch_periods(latency, period, maximum=4) == expected


def test_predict_pose_with_nothing_pending_is_one_period_of_the_measured_twist():
    pose, twist = (0.0, 0.0, 0.0), (1.0, 0.1, 0.5)
    assert predict_pose(pose, twist, [], (0.9, 0.4), 0.01) == body_propagate(pose, twist, 0.01)


def test_predict_pose_adds_the_disturbance_estimate_to_the_pending_commands():
    pose, period = (0.0, 0.0, 0.0), 0.01
    twist, in_force = (1.2, 0.05, 0.7), (1.0, 0.5)   # p̂ = (0.2, 0.05, 0.2)
    first = body_propagate(pose, twist, period)
    expected = body_propagate(first, (2.0 + 0.2, 0.05, -1.0 + 0.2), period)
    assert predict_pose(pose, twist, [(2.0, -1.0)], in_force, period) == \
        pytest.approx(expected, abs=1e-15)


def _paper_b(rate):
    scenario = load_scenario('paper_b')
    return dataclasses.replace(scenario, plant=dataclasses.replace(scenario.plant,
                                                                   odom_rate=rate))


def test_latched_loop_without_delay_is_the_lockstep_simulation():
    scenario = _paper_b(200.0)
    latched = simulate_latched(scenario, 0)
    assert latched['rms_position_error'] == pytest.approx(
        simulate(scenario).metrics()['rms_position_error'], rel=1e-12)


@pytest.mark.parametrize('rate, delay', [(200.0, 1), (500.0, 2)])
def test_predictor_makes_a_delayed_loop_track_like_the_lockstep_one(rate, delay):
    """The docstring's table: with the predictor, n periods of delay cost ≤ 15 % RMS."""
    scenario = _paper_b(rate)
    lockstep = simulate(scenario).metrics()['rms_position_error']
    predicted = simulate_latched(scenario, delay, 'twist')
    blind = simulate_latched(scenario, delay, 'none')
    assert predicted['rms_position_error'] <= 1.15 * lockstep, (predicted, lockstep)
    assert predicted['max_surface'] <= 0.03
    # Without the predictor the same delay costs far more (the check above can fail).
    assert blind['rms_position_error'] >= 1.5 * lockstep, (blind, lockstep)


def test_predicting_with_commands_only_misses_the_disturbance_share():
    scenario = _paper_b(200.0)
    twist = simulate_latched(scenario, 1, 'twist')['rms_position_error']
    command = simulate_latched(scenario, 1, 'command')['rms_position_error']
    assert command > 1.5 * twist


def test_simulate_latched_refuses_bad_arguments():
    with pytest.raises(ValueError):
        simulate_latched(_paper_b(200.0), -1)
    with pytest.raises(ValueError):
        simulate_latched(_paper_b(200.0), 1, 'guess')


def test_input_gain_is_h_times_g():
    from ismc_controller.core.control_law import input_matrix, surface_jacobian, TrackingError
    error = TrackingError(0.3, -0.2, 0.4)
    rows, columns = surface_jacobian(error), input_matrix(error)
    expected = [sum(r[i] * c[i] for i in range(3)) for r in rows for c in columns]
    assert [value for row in input_gain(error) for value in row] == \
        pytest.approx(expected, abs=1e-15)


def test_integral_correction_is_zero_when_the_assumed_command_was_applied():
    gain = ((0.0, 1.0), (1.0, 0.3))
    applied = [(0, (1.0, 0.5)), (5_000_000, (1.0, 0.5)), (10_000_000, (2.0, 0.0))]
    assert integral_correction(5_000_000, 10_000_000, (1.0, 0.5), gain, applied) == (0.0, 0.0)


def test_integral_correction_counts_the_time_another_command_was_held():
    gain = ((0.0, 1.0), (1.0, 0.5))
    # Assumed (2, 1) over [10, 20) ms; the robot held (1, 0) until 14 ms, then (2, 1).
    applied = [(5_000_000, (1.0, 0.0)), (14_000_000, (2.0, 1.0)), (30_000_000, (0.0, 0.0))]
    delta = integral_correction(10_000_000, 20_000_000, (2.0, 1.0), gain, applied)
    dv, dw = -1.0 * 0.004, -1.0 * 0.004
    assert delta == pytest.approx((dw, dv + 0.5 * dw), abs=1e-15)


def test_integral_correction_of_an_empty_interval_is_zero():
    assert integral_correction(5, 5, (1.0, 1.0), ((0, 1), (1, 0)), [(0, (0.0, 0.0))]) == \
        (0.0, 0.0)


def test_adjust_integral_moves_s_by_minus_the_correction():
    from ismc_controller.core.control_law import IsmcController
    from ismc_controller.core.trajectories import ReferenceSample
    law, twin = IsmcController(), IsmcController()
    reference = ReferenceSample(0.0, 0.0, 0.0, 1.0, 0.0)
    for controller in (law, twin):
        controller.step((0.1, 0.05, 0.02), reference, 0.0)
    law.adjust_integral((0.01, -0.02))
    s_law = law.step((0.1, 0.05, 0.02), reference, 0.005).surface
    s_twin = twin.step((0.1, 0.05, 0.02), reference, 0.005).surface
    assert s_law == pytest.approx((s_twin[0] - 0.01, s_twin[1] + 0.02), abs=1e-12)
    with pytest.raises(ValueError):
        law.adjust_integral((float('nan'), 0.0))


@pytest.mark.parametrize('rate', [200.0, pytest.param(500.0, marks=pytest.mark.extended)])
def test_correcting_the_integral_keeps_sliding_through_late_commands(rate):
    """20 % of the commands miss their tick: uncorrected, s jumps; corrected, it stays."""
    scenario = _paper_b(rate)
    plain = simulate_latched(scenario, 1, late=0.2, seed=1)
    corrected = simulate_latched(scenario, 1, late=0.2, correct=True, seed=1)
    assert plain['late_commands'] == corrected['late_commands'] > 0
    assert corrected['max_surface'] <= 0.03, corrected
    assert plain['max_surface'] >= 2.0 * corrected['max_surface'], (plain, corrected)
    assert corrected['rms_position_error'] <= plain['rms_position_error']
