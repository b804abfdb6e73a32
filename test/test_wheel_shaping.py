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
Unit and closed-loop tier: wheel-aware command shaping (ismc_controller.core.wheel_shaping).

The closed loop runs the law against the wheel layer of sim_plant on a circle whose speed is
first beyond the wheels and then within them.
"""

import math
import random

from ismc_controller.core.control_law import ControllerParams, IsmcController
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.core.wheel_shaping import shape_command, wheel_speeds
import numpy as np
import pytest
from sim_plant import wheels
from sim_plant.disturbances import DisturbanceModel, DisturbanceParams

R, B = 0.033, 0.16          # the small base [m]
SPEED_MAX = 6.67            # [rad/s]: 0.22 m/s
ACCELERATION_MAX = 60.0     # [rad/s²]


def test_feasible_command_is_unchanged_bit_for_bit():
    command = (0.1, 0.3)
    assert shape_command(command, (0.1, 0.3), 0.005, R, B, SPEED_MAX, ACCELERATION_MAX) == \
        (command, False)
    assert shape_command(command, None, 0.005, R, B, 0.0, 0.0) == (command, False)


@pytest.mark.parametrize('seed', range(5))
def test_scaled_command_keeps_its_curvature_and_puts_a_wheel_on_the_limit(seed):
    rng = random.Random(seed)
    for _ in range(200):
        command = (rng.uniform(-2.0, 2.0), rng.uniform(-20.0, 20.0))
        shaped, scaled = shape_command(command, None, 0.0, R, B, SPEED_MAX, 0.0)
        speeds = wheel_speeds(shaped, R, B)
        assert max(abs(s) for s in speeds) <= SPEED_MAX * (1 + 1e-12)
        if scaled:
            assert max(abs(s) for s in speeds) == pytest.approx(SPEED_MAX, rel=1e-12)
            assert shaped[1] * command[0] == pytest.approx(shaped[0] * command[1], abs=1e-12)
            assert np.sign(shaped[0]) == np.sign(command[0])


def test_acceleration_limit_bounds_the_change_of_each_wheel():
    rng = random.Random(3)
    previous = (0.0, 0.0)
    dt = 0.005
    for _ in range(500):
        command = (rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0))
        shaped, _ = shape_command(command, previous, dt, R, B, SPEED_MAX, ACCELERATION_MAX)
        change = np.subtract(wheel_speeds(shaped, R, B), wheel_speeds(previous, R, B))
        assert np.all(np.abs(change) <= ACCELERATION_MAX * dt * (1 + 1e-9))
        assert np.all(np.abs(wheel_speeds(shaped, R, B)) <= SPEED_MAX * (1 + 1e-12))
        previous = shaped


def test_reversing_the_curvature_takes_the_closest_feasible_command():
    previous = (0.15, 0.5)                # turning left
    wanted = (0.15, -0.5)                 # now right: no multiple of it is one step away
    shaped, scaled = shape_command(wanted, previous, 0.005, R, B, SPEED_MAX, ACCELERATION_MAX)
    assert scaled
    step = np.subtract(wheel_speeds(shaped, R, B), wheel_speeds(previous, R, B))
    assert np.all(np.abs(step) == pytest.approx(ACCELERATION_MAX * 0.005))
    assert shaped[1] < previous[1]        # on its way towards the new curvature


def fast_then_slow_circle(t, switch=5.0, fast=0.3, slow=0.1, radius=0.5):
    """Return a circle of radius 0.5 m at 0.3 m/s (beyond the wheels), 0.1 after ``switch``."""
    travelled = fast * min(t, switch) + slow * max(t - switch, 0.0)
    speed = fast if t < switch else slow
    phase = travelled / radius
    return ReferenceSample(radius * math.sin(phase), radius * (1.0 - math.cos(phase)), phase,
                           speed, speed / radius)


def closed_loop(controller_limits, duration=25.0, rate=200.0):
    plant = wheels.WheelParams(enabled=True, wheel_radius=R, wheel_separation=B,
                               wheel_speed_max=SPEED_MAX,
                               wheel_acceleration_max=ACCELERATION_MAX)
    law = IsmcController(ControllerParams(m1=0.02, m2=0.2, wheel_radius=R,
                                          wheel_separation=B, **controller_limits))
    disturbance = DisturbanceModel(DisturbanceParams())
    state = wheels.initial_state((0.0, 0.0, 0.0))
    dt = 1.0 / rate
    rows = []
    for k in range(int(duration * rate) + 1):
        t = k * dt
        reference = fast_then_slow_circle(t)
        out = law.step(state.pose, reference, dt if k else 0.0)
        rows.append((t, math.hypot(state.pose[0] - reference.x, state.pose[1] - reference.y),
                     max(abs(out.surface[0]), abs(out.surface[1])), out.saturated))
        state = wheels.step(plant, state, (out.v, out.w), t, dt, disturbance, 0.001)
    return np.array(rows)


def test_shaped_loop_keeps_the_surface_bounded_and_tracks_once_feasible():
    rows = closed_loop({'wheel_speed_max': SPEED_MAX, 'wheel_acceleration_max': ACCELERATION_MAX})
    t, error, surface, saturated = rows.T
    infeasible = (t > 1.0) & (t < 5.0)
    assert saturated[infeasible].mean() > 0.9            # the wheels cannot keep up ...
    assert error[(t > 4.0) & (t < 5.0)].min() > 0.3      # ... so the robot falls behind
    assert surface.max() < 0.03                          # but s does not wind up
    assert not saturated[t > 10.0].any()                 # the reference is feasible again
    late = error[t > 10.0]
    assert np.all(np.diff(late) < 0.0)                   # and the error only decreases,
    assert late[-1] < 0.1 * error.max()                  # at the nominal loop's slow rate


def test_without_shaping_the_surface_winds_up_while_the_motors_clip():
    """The same loop with the limits known only to the motors: s grows with the clipping."""
    rows = closed_loop({})
    t, error, surface, saturated = rows.T
    assert not saturated.any()                           # the law does not know
    assert surface.max() > 1.0
