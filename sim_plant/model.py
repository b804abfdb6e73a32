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
Kinematic unicycle with a body-frame velocity disturbance — paper eqs. (27) and (33).

Model
-----
States x = (x [m], y [m], θ [rad]); θ is kept continuous (never wrapped) inside the plant.
Inputs u = (v [m/s], w [rad/s]); disturbance p = (p1 [m/s], p2 [m/s], p3 [rad/s]) in the body
frame (p1 longitudinal and p3 yaw rate are *matched*, p2 lateral slip is *unmatched*):

    ẋ = (v + p1) cos θ − p2 sin θ
    ẏ = (v + p1) sin θ + p2 cos θ                                                       (33)
    θ̇ = w + p3

With p = 0 this is eq. (27).

Integration
-----------
:func:`integrate` advances the state over one control period with the command held (zero-order
hold) by classic 4th-order Runge–Kutta with n = ⌈dt / max_step⌉ equal substeps, evaluating the
disturbance at the substep times.  With the default max_step = 1 ms the paper's 20 rad/s
disturbance has 314 samples per period, and RK4's local error (∝ (ω·h)⁵) is below 1e-10 m.

ROS-free core: standard library only.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Tuple

from ismc_controller.core.parameters import spec

State = Tuple[float, float, float]
Disturbance = Callable[[float], Tuple[float, float, float]]


@dataclasses.dataclass(frozen=True)
class PlantParams:
    """Parameter table of the simulated plant (physics and timing)."""

    initial_x: float = spec(2.0, 'Initial x in the odom frame (paper: 2 m).', 'm',
                            minimum=-1e4, maximum=1e4)
    initial_y: float = spec(0.5, 'Initial y in the odom frame (paper: 0.5 m).', 'm',
                            minimum=-1e4, maximum=1e4)
    initial_theta: float = spec(math.radians(20.0), 'Initial heading (paper: 20°).', 'rad',
                                minimum=-1e3, maximum=1e3)
    integration_step: float = spec(0.001, 'Largest RK4 substep within one control period.',
                                   's', minimum=1e-6, maximum=0.1)
    odom_rate: float = spec(50.0, 'Odometry rate; in lock-step also the control rate (one '
                            'step per odometry message).', 'Hz', minimum=1.0, maximum=10000.0)
    duration: float = spec(10.0, 'Length of the run; 0 runs until shut down.', 's',
                           minimum=0.0, maximum=1e6)


def rhs(t: float, state: State, u: Tuple[float, float],
        p: Tuple[float, float, float]) -> State:
    """
    Right-hand side of eq. (33).

    :param t: time [s] (unused: the model is time-invariant; kept for the f(t, x, u, p) form).
    :param state: (x, y, θ).
    :param u: (v, w).
    :param p: (p1, p2, p3) at time t.
    :return: (ẋ, ẏ, θ̇).
    """
    c, s = math.cos(state[2]), math.sin(state[2])
    forward = u[0] + p[0]
    return (forward * c - p[1] * s, forward * s + p[1] * c, u[1] + p[2])


def substep_count(dt: float, max_step: float) -> int:
    """
    Return how many equal RK4 substeps cover ``dt`` with none longer than ``max_step``.

    :param dt: the period [s], > 0.
    :param max_step: the largest substep [s], > 0.
    :return: n ≥ 1.
    """
    return max(1, math.ceil(dt / max_step - 1e-9))


def integrate(state: State, u: Tuple[float, float], t0: float, dt: float,
              disturbance: Disturbance, max_step: float) -> State:
    """
    Advance the plant over [t0, t0 + dt] with the command held.

    :param state: (x, y, θ) at t0.
    :param u: the held command (v, w).
    :param t0: start time [s].
    :param dt: period [s]; 0 returns the state unchanged.
    :param disturbance: p(t) → (p1, p2, p3).
    :param max_step: largest substep [s].
    :return: the state at t0 + dt.
    :raises ValueError: if dt < 0 or an input is not finite.
    """
    if not (math.isfinite(dt) and dt >= 0.0):
        raise ValueError(f'dt must be finite and non-negative, got {dt!r}')
    if not all(math.isfinite(v) for v in (t0, *state, *u)):
        raise ValueError(f'time, state and command must be finite, got {t0!r}, {state!r}, '
                         f'{u!r}')
    if dt == 0.0:
        return state
    n = substep_count(dt, max_step)
    h = dt / n
    x, y, th = state
    for i in range(n):
        t = t0 + i * h
        # p(t + h) of one substep is not reused as p(t) of the next: t0 + (i+1)h and
        # (t0 + ih) + h differ in the last bit, and the sliding mode amplifies such bits.
        p0 = disturbance(t)
        pm = disturbance(t + 0.5 * h)
        p1 = disturbance(t + h)
        k1 = rhs(t, (x, y, th), u, p0)
        k2 = rhs(t, (x + 0.5 * h * k1[0], y + 0.5 * h * k1[1], th + 0.5 * h * k1[2]), u, pm)
        k3 = rhs(t, (x + 0.5 * h * k2[0], y + 0.5 * h * k2[1], th + 0.5 * h * k2[2]), u, pm)
        k4 = rhs(t, (x + h * k3[0], y + h * k3[1], th + h * k3[2]), u, p1)
        x += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        y += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        th += h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    return (x, y, th)
