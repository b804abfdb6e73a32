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
Unit tier: the wheel layer (sim_plant.wheels).

Independent solutions: the unicycle of sim_plant.model (the exact special case), the exact arc
of a constant command, the closed-form ramp of an acceleration-limited wheel, and a fine-step
quadrature of the wheel angle.
"""

import math
import random

from ismc_controller.core.parameters import from_mapping, ParameterError, validate
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest
from sim_plant import wheels
from sim_plant.disturbances import DisturbanceModel, DisturbanceParams, paper_profile
from sim_plant.model import integrate
from sim_plant.wheels import WheelParams

NO_DISTURBANCE = DisturbanceModel(DisturbanceParams())
PERIOD = 0.005
START = (2.0, 0.5, math.radians(20.0))


def random_commands(count, seed=1):
    rng = random.Random(seed)
    return [(rng.uniform(-5.0, 40.0), rng.uniform(-20.0, 20.0)) for _ in range(count)]


def drive(params, commands, disturbance=NO_DISTURBANCE, start=START):
    state = wheels.initial_state(start)
    out = [state]
    for k, command in enumerate(commands):
        state = wheels.step(params, state, command, k * PERIOD, PERIOD, disturbance, 0.001)
        out.append(state)
    return out


def unicycle(commands, disturbance=NO_DISTURBANCE, start=START):
    q = start
    out = [q]
    for k, command in enumerate(commands):
        q = integrate(q, command, k * PERIOD, PERIOD, disturbance, 0.001)
        out.append(q)
    return out


def test_layer_off_is_the_unicycle_bit_for_bit():
    commands = random_commands(400)
    disturbance = DisturbanceModel(paper_profile('both'))
    states = drive(WheelParams(), commands, disturbance)
    expected = unicycle(commands, DisturbanceModel(paper_profile('both')))
    np.testing.assert_array_equal([s.pose for s in states], expected)
    np.testing.assert_array_equal([s.odometry for s in states], expected)


@pytest.mark.parametrize('mode', ['none', 'both'])
def test_ideal_wheels_equal_the_unicycle_to_1e_12(mode):
    """On, no limits, no slip ratio, exact calibration, infinite resolution: (33) itself."""
    commands = random_commands(2000)
    states = drive(WheelParams(enabled=True), commands, DisturbanceModel(paper_profile(mode)))
    expected = unicycle(commands, DisturbanceModel(paper_profile(mode)))
    difference = np.abs(np.array([s.pose for s in states]) - np.array(expected))
    assert difference.max() <= 1e-12
    np.testing.assert_array_equal([s.pose for s in states], expected)  # in fact, bit for bit


def test_ideal_closed_loop_on_wheels_equals_the_unicycle_loop():
    unicycle_run = simulate(presets()['paper_b'])
    wheel_run = simulate(presets()['paper_b'].replace(
        wheels={'enabled': True, 'odometry_source': 'ground_truth'}))
    # The sliding mode amplifies a last-bit difference to millimetres: only bit-equality makes
    # the special case exact in closed loop.
    np.testing.assert_array_equal(wheel_run.q, unicycle_run.q)
    np.testing.assert_array_equal(wheel_run.u, unicycle_run.u)
    # a speed limit that is never reached changes nothing either (an acceleration limit, however
    # high, does: the wheels then start each period from their last speed)
    loose = {'wheel_speed_max': 1e4}
    limited_run = simulate(presets()['paper_b'].replace(
        wheels=dict(loose, enabled=True, odometry_source='ground_truth'), controller=loose))
    np.testing.assert_array_equal(limited_run.q, unicycle_run.q)


def test_ideal_encoder_odometry_is_the_exact_arc_of_each_command():
    v, w = 1.5, 0.8
    states = drive(WheelParams(enabled=True), [(v, w)] * 200, start=(0.0, 0.0, 0.0))
    t = 200 * PERIOD
    exact = (v / w * math.sin(w * t), v / w * (1.0 - math.cos(w * t)), w * t)
    np.testing.assert_allclose(states[-1].odometry, exact, rtol=0, atol=1e-12)
    np.testing.assert_allclose(states[-1].odometry_twist, (v, w), rtol=0, atol=1e-12)


def test_kinematics_round_trip():
    for command in random_commands(50):
        speeds = wheels.wheel_speeds(command, 0.033, 0.16)
        np.testing.assert_allclose(wheels.body_velocity(speeds, 0.033, 0.16), command,
                                   rtol=1e-12, atol=1e-12)
    # the right wheel is the outer one of a left turn
    left, right = wheels.wheel_speeds((1.0, 1.0), 0.1, 0.5)
    assert right == pytest.approx(12.5) and left == pytest.approx(7.5)


def test_speed_limit_clips_each_wheel_and_bends_the_path():
    params = WheelParams(enabled=True, wheel_speed_max=10.0)
    state = drive(params, [(1.0, 1.0)])[-1]        # asks 7.5 and 12.5 rad/s
    assert state.wheel_speeds == (7.5, 10.0)
    v, w = wheels.body_velocity(state.wheel_speeds, 0.1, 0.5)
    assert w / v != pytest.approx(1.0)             # the motor's clip changed the curvature


def test_acceleration_limit_ramps_and_the_angle_is_its_exact_integral():
    params = WheelParams(enabled=True, wheel_acceleration_max=1000.0)
    states = drive(params, [(2.0, 0.0)] * 4)       # 20 rad/s wanted, 5 rad/s per period
    speeds = [s.wheel_speeds[0] for s in states]
    np.testing.assert_allclose(speeds, [0.0, 5.0, 10.0, 15.0, 20.0], rtol=0, atol=1e-12)
    # a ramp that ends inside the period: ∫ by a fine midpoint sum
    start, target, rate, dt = 3.0, 4.0, 1000.0, 0.005
    fine = 100_000
    h = dt / fine
    numeric = sum(min(start + rate * (i + 0.5) * h, target) for i in range(fine)) * h
    assert wheels.ramp_angle(start, target, rate, dt) == pytest.approx(numeric, abs=1e-12)
    assert wheels.ramp_angle(start, -target, rate, dt) == pytest.approx(
        sum(max(start - rate * (i + 0.5) * h, -target) for i in range(fine)) * h, abs=1e-12)


def test_slip_and_skid_move_the_base_but_not_the_encoder_estimate():
    params = WheelParams(enabled=True, encoder_resolution=4096)
    commands = [(1.0, 0.5)] * 400
    clean = drive(params, commands)
    slipping = drive(params, commands, DisturbanceModel(paper_profile('both')))
    np.testing.assert_array_equal([s.odometry for s in clean], [s.odometry for s in slipping])
    assert np.abs(np.array(slipping[-1].pose) - np.array(clean[-1].pose)).max() > 0.01


def test_slip_map_onto_p():
    """p1, p3 from the per-wheel slip (matched), p2 the skid (unmatched), as documented."""
    params = WheelParams(enabled=True, slip_left=0.1, slip_right=0.2)
    speeds = (10.0, 20.0)
    p = wheels.slip_disturbance(params, speeds, (0.3, 0.4, 0.5))
    r, b = params.wheel_radius, params.wheel_separation
    # ground speeds of the contact points: (1 − σ) r ω + δ with δR,L = p1 ± (b/2) p3
    ground_left = (1 - 0.1) * r * 10.0 + (0.3 - 0.5 * b * 0.5)
    ground_right = (1 - 0.2) * r * 20.0 + (0.3 + 0.5 * b * 0.5)
    v, w = wheels.body_velocity(speeds, r, b)
    assert v + p[0] == pytest.approx(0.5 * (ground_left + ground_right), abs=1e-12)
    assert w + p[2] == pytest.approx((ground_right - ground_left) / b, abs=1e-12)
    assert p[1] == 0.4


def test_constant_slip_ratio_is_seen_by_ground_truth_only():
    params = WheelParams(enabled=True, slip_left=0.1, slip_right=0.1)
    state = drive(params, [(1.0, 0.0)] * 200, start=(0.0, 0.0, 0.0))[-1]
    assert state.pose[0] == pytest.approx(0.9, abs=1e-9)        # 10 % less way
    assert state.odometry[0] == pytest.approx(1.0, abs=1e-9)    # the encoders count it all


def test_encoder_quantization_and_calibration():
    ticks = 1024
    params = WheelParams(enabled=True, encoder_resolution=ticks)
    state = drive(params, [(0.5, 0.0)] * 100, start=(0.0, 0.0, 0.0))[-1]
    resolution = 2 * math.pi / ticks * params.wheel_radius
    assert abs(state.odometry[0] - state.pose[0]) <= resolution
    assert state.ticks[0] == math.floor(state.wheel_angles[0] / (2 * math.pi) * ticks)
    # pure rotation: the estimator with b̂ = 1.01 b sees 1/1.01 of the turn
    params = WheelParams(enabled=True, wheel_separation_multiplier=1.01)
    state = drive(params, [(0.0, 1.0)] * 200, start=(0.0, 0.0, 0.0))[-1]
    assert state.odometry[2] == pytest.approx(state.pose[2] / 1.01, rel=1e-9)
    params = WheelParams(enabled=True, left_wheel_radius_multiplier=1.01,
                         right_wheel_radius_multiplier=1.01)
    state = drive(params, [(1.0, 0.0)] * 200, start=(0.0, 0.0, 0.0))[-1]
    assert state.odometry[0] == pytest.approx(1.01 * state.pose[0], rel=1e-9)


def test_measured_pose_follows_the_odometry_source():
    state = drive(WheelParams(enabled=True, slip_left=0.2), [(1.0, 0.0)] * 10)[-1]
    assert wheels.measured_pose(WheelParams(enabled=True, slip_left=0.2), state) == \
        state.odometry
    assert wheels.measured_pose(WheelParams(enabled=True, odometry_source='ground_truth'),
                                state) == state.pose
    assert state.pose != state.odometry


def test_bad_wheel_parameters_are_refused_with_the_reason():
    with pytest.raises(ParameterError, match='wheel_radius'):
        from_mapping(WheelParams, {'wheel_radius': 0.0}, what='wheels')
    with pytest.raises(ParameterError, match='odometry_source'):
        from_mapping(WheelParams, {'odometry_source': 'gps'}, what='wheels')
    assert validate(WheelParams(left_joint_name='wheel', right_joint_name='wheel'))
    with pytest.raises(ValueError, match='dt'):
        wheels.step(WheelParams(enabled=True), wheels.initial_state(START), (1.0, 0.0), 0.0,
                    -0.1, NO_DISTURBANCE, 0.001)
    with pytest.raises(ValueError, match='finite'):
        wheels.step(WheelParams(enabled=True), wheels.initial_state(START), (math.nan, 0.0),
                    0.0, 0.1, NO_DISTURBANCE, 0.001)
