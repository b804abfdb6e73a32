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
Unit tier: the simulated plant (sim_plant.model) and the loop's timing helpers.

Independent solutions: the exact arc of a unicycle with constant (v, w), and a fine-step RK4
written in this file, with its own right-hand side, for the disturbed plant.
"""

from fractions import Fraction
import math

from ismc_controller.core.timing import (NANOSECONDS_PER_SECOND, period_nanoseconds, seconds,
                                         step_count)
import numpy as np
import pytest
from sim_plant.disturbances import DisturbanceModel, paper_profile
from sim_plant.model import integrate, PlantParams, rhs, substep_count


def no_disturbance(t):
    return (0.0, 0.0, 0.0)


def paper_disturbance(t):
    """Eq. (46), written out here."""
    return (2.0 * math.sin(20.0 * t), math.sin(20.0 * t), 0.8 * math.sin(8.0 * t))


def exact_arc(state, u, dt):
    x, y, th = state
    v, w = u
    if w == 0.0:
        return (x + v * dt * math.cos(th), y + v * dt * math.sin(th), th)
    return (x + v / w * (math.sin(th + w * dt) - math.sin(th)),
            y - v / w * (math.cos(th + w * dt) - math.cos(th)), th + w * dt)


def fine_rk4(state, u, t0, dt, disturbance, h):
    """Classic RK4 on eq. (33) with its own rhs, as numpy vectors."""
    def f(t, q):
        v, w = u
        p1, p2, p3 = disturbance(t)
        c, s = math.cos(q[2]), math.sin(q[2])
        body = np.array([v + p1, p2])
        return np.array([c * body[0] - s * body[1], s * body[0] + c * body[1], w + p3])

    n = int(round(dt / h))
    h = dt / n
    q = np.array(state, dtype=float)
    for i in range(n):
        t = t0 + i * h
        k1 = f(t, q)
        k2 = f(t + h / 2, q + h / 2 * k1)
        k3 = f(t + h / 2, q + h / 2 * k2)
        k4 = f(t + h, q + h * k3)
        q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return q


@pytest.mark.parametrize('seed', range(5))
def test_rhs_is_equation_33(seed):
    rng = np.random.default_rng(seed)
    state = tuple(rng.uniform(-5, 5, 3))
    u, p = tuple(rng.uniform(-3, 3, 2)), tuple(rng.uniform(-2, 2, 3))
    # The body-frame velocity (v + p1, p2) rotated by θ into the world frame, and w + p3.
    world = complex(u[0] + p[0], p[1]) * np.exp(1j * state[2])
    np.testing.assert_allclose(rhs(0.0, state, u, p), (world.real, world.imag, u[1] + p[2]),
                               atol=1e-14)


def test_rhs_without_disturbance_is_the_unicycle_27():
    for th in np.linspace(-4.0, 4.0, 17):
        np.testing.assert_allclose(rhs(1.0, (3.0, -2.0, th), (1.5, -0.4), (0.0, 0.0, 0.0)),
                                   (1.5 * math.cos(th), 1.5 * math.sin(th), -0.4), rtol=1e-15)


@pytest.mark.parametrize('u', [(1.0, 0.5), (2.0, 1.0), (-1.5, 3.0), (0.8, -4.0), (2.0, 0.0),
                               (0.0, 2.0), (-38.0, 1.0)])
@pytest.mark.parametrize('dt', [0.001, 0.005, 0.02, 0.1])
def test_integrate_without_disturbance_follows_the_exact_arc(u, dt):
    state = (2.0, 0.5, math.radians(20.0))
    np.testing.assert_allclose(integrate(state, u, 0.3, dt, no_disturbance, 1e-3),
                               exact_arc(state, u, dt), atol=1e-9, rtol=0)


def test_integrate_keeps_the_heading_continuous():
    state = (0.0, 0.0, 3.0)
    for k in range(20):
        state = integrate(state, (1.0, 5.0), 0.01 * k, 0.01, no_disturbance, 1e-3)
    assert state[2] == pytest.approx(3.0 + 20 * 0.01 * 5.0, abs=1e-12)   # 4 rad, not wrapped


@pytest.mark.parametrize('t0', [0.0, 0.0789, 3.14, 9.995])
@pytest.mark.parametrize('u', [(2.0, 1.0), (-10.0, 4.0)])
def test_integrate_with_the_paper_disturbance_agrees_with_a_much_finer_step(t0, u):
    state = (1.0, -0.5, 0.3)
    coarse = integrate(state, u, t0, 0.005, DisturbanceModel(paper_profile('both')), 1e-3)
    fine = fine_rk4(state, u, t0, 0.005, paper_disturbance, 1e-5)
    np.testing.assert_allclose(coarse, fine, atol=1e-9, rtol=0)


def test_integrate_evaluates_the_disturbance_at_the_right_times():
    # A disturbance that is a pure yaw rate p3 = t: θ(t0 + dt) = θ0 + w·dt + ((t0+dt)² − t0²)/2,
    # which RK4 integrates exactly (the integrand is linear in t).
    t0, dt = 1.7, 0.01
    state = integrate((0.0, 0.0, 0.0), (0.0, 0.3), t0, dt, lambda t: (0.0, 0.0, t), 1e-3)
    assert state[2] == pytest.approx(0.3 * dt + ((t0 + dt) ** 2 - t0 ** 2) / 2, abs=1e-15)


@pytest.mark.parametrize('dt,max_step', [(0.005, 0.001), (0.02, 0.001), (0.0051, 0.001),
                                         (0.0049, 0.001), (0.001, 0.001), (1e-4, 1e-3),
                                         (1 / 3, 0.01), (0.1, 1e-6), (1.0, 0.3)])
def test_substep_count_is_the_fewest_substeps_no_longer_than_max_step(dt, max_step):
    n = substep_count(dt, max_step)
    exact = Fraction(dt) / Fraction(max_step)
    assert n >= 1
    # No substep is longer than max_step (to a relative 1e-9), and one fewer would be.
    assert dt / n <= max_step * (1 + 1e-9)
    assert n == 1 or dt / (n - 1) > max_step
    assert n == max(1, math.ceil(exact - Fraction(1, 10 ** 9)))


def test_integrate_with_zero_dt_returns_the_state():
    state = (1.0, 2.0, 3.0)
    assert integrate(state, (5.0, 5.0), 0.0, 0.0, paper_disturbance, 1e-3) == state


@pytest.mark.parametrize('dt', [-1e-12, -0.005, math.nan, math.inf])
def test_integrate_refuses_negative_or_non_finite_dt(dt):
    with pytest.raises(ValueError):
        integrate((0.0, 0.0, 0.0), (1.0, 0.0), 0.0, dt, no_disturbance, 1e-3)


@pytest.mark.parametrize('state,u', [((math.nan, 0.0, 0.0), (1.0, 0.0)),
                                     ((0.0, 0.0, math.inf), (1.0, 0.0)),
                                     ((0.0, 0.0, 0.0), (math.nan, 0.0)),
                                     ((0.0, 0.0, 0.0), (0.0, -math.inf))])
def test_integrate_refuses_non_finite_state_or_command(state, u):
    with pytest.raises(ValueError):
        integrate(state, u, 0.0, 0.005, no_disturbance, 1e-3)


@pytest.mark.parametrize('t0', [math.nan, math.inf])
def test_integrate_refuses_non_finite_start_time(t0):
    # Documented: "raises ValueError if dt < 0 or an input is not finite"; t0 is an input, and a
    # NaN t0 otherwise turns the state into NaN silently through p(t).
    with pytest.raises(ValueError):
        integrate((0.0, 0.0, 0.0), (1.0, 0.0), t0, 0.005,
                  DisturbanceModel(paper_profile('both')), 1e-3)


def test_plant_defaults_are_the_papers_start():
    params = PlantParams()
    assert (params.initial_x, params.initial_y) == (2.0, 0.5)
    assert params.initial_theta == pytest.approx(20.0 * math.pi / 180.0, rel=1e-15)


# ----------------------------------------------------------------------------- loop timing
@pytest.mark.parametrize('nanoseconds', [0, 1, 5_000_000, 999_999_999, 1_000_000_000,
                                         10 ** 18 + 7, 123_456_789_012, -5_000_000])
def test_seconds_is_the_correctly_rounded_quotient(nanoseconds):
    assert seconds(nanoseconds) == float(Fraction(nanoseconds, NANOSECONDS_PER_SECOND))


def test_seconds_of_the_control_instants_equal_k_times_the_period_exactly():
    # t_k = seconds(k·T), not a running sum: at 200 Hz the last of 2001 samples is 10.0 s.
    times = [seconds(k * 5_000_000) for k in range(2001)]
    assert times[-1] == 10.0
    assert all(t == k / 200 for k, t in enumerate(times))


@pytest.mark.parametrize('rate', [1.0, 3.0, 50.0, 60.0, 200.0, 333.0, 1000.0, 7.0, 10000.0])
def test_period_nanoseconds_is_the_nearest_integer_period(rate):
    period = period_nanoseconds(rate)
    assert isinstance(period, int)
    exact = Fraction(NANOSECONDS_PER_SECOND) / Fraction(rate)
    assert abs(period - exact) <= Fraction(1, 2)


@pytest.mark.parametrize('duration,rate', [(10.0, 200.0), (10.0, 50.0), (2.0, 1000.0),
                                           (1.0, 3.0), (0.0, 200.0), (0.1, 60.0)])
def test_step_count_covers_the_duration_with_whole_periods(duration, rate):
    period = period_nanoseconds(rate)
    steps = step_count(duration, period)
    assert isinstance(steps, int)
    # The nearest whole number of periods: within half a period of the duration.
    assert abs(steps * period - duration * NANOSECONDS_PER_SECOND) <= period / 2


# --------------------------------------------------------------- the plant's latency counts
def test_latency_histogram_percentiles_are_within_one_bin_of_the_exact_ones():
    from ismc_controller.core.timing import LatencyHistogram
    rng = np.random.default_rng(3)
    values = rng.lognormal(mean=13.0, sigma=1.0, size=5000).astype(np.int64)  # ~0.4 ms
    histogram = LatencyHistogram(bin_ns=10_000, limit_ns=100_000_000)
    for value in values:
        histogram.add(int(value))
    assert histogram.count == len(values) and histogram.max_ns == int(values.max())
    for q in (0.0, 0.5, 0.9, 0.99, 1.0):
        exact = int(np.sort(values)[max(0, int(np.ceil(q * len(values))) - 1)])
        assert exact <= histogram.percentile(q) <= exact + 10_000, q


def test_latency_histogram_overflow_negatives_and_bad_use():
    from ismc_controller.core.timing import LatencyHistogram
    histogram = LatencyHistogram(bin_ns=1_000, limit_ns=10_000)
    with pytest.raises(ValueError, match='no latency'):
        histogram.percentile(0.5)
    for value in (-5, 500, 2_000_000, 3_000_000):
        histogram.add(value)
    # -5 (a clock step) counts as 0; 0 and 500 share the first bin: its upper edge
    assert histogram.percentile(0.25) == histogram.percentile(0.5) == 1_000
    assert histogram.percentile(0.75) == 3_000_000  # in the overflow bin: the maximum
    assert histogram.percentile(1.0) == 3_000_000
    with pytest.raises(ValueError, match=r'\[0, 1\]'):
        histogram.percentile(1.5)
    for bad in ((0, 10), (3, 10), (10, -10)):
        with pytest.raises(ValueError):
            LatencyHistogram(*bad)
