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
Unit tier: reference trajectories and their feed-forward (ismc_controller.core.trajectories).

Independent checks: finite differences of the sampled pose must reproduce the unicycle
kinematics (27) driven by the sampled feed-forward, and the circle must equal eq. (45).
"""

import math

from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.trajectories import Trajectory, TrajectoryParams
import numpy as np
import pytest

CASES = {
    'circle': {'kind': 'circle', 'radius': 2.0, 'angular_frequency': 1.0},
    'circle_clockwise': {'kind': 'circle', 'radius': 1.5, 'angular_frequency': -0.7},
    'circle_fast': {'kind': 'circle', 'radius': 0.5, 'angular_frequency': 4.0},
    'figure_eight': {'kind': 'figure_eight', 'amplitude': 2.0, 'angular_frequency': 0.5},
    'figure_eight_reversed': {'kind': 'figure_eight', 'amplitude': 1.0,
                              'angular_frequency': -1.3},
    'line': {'kind': 'line', 'speed': 1.0, 'heading': 0.5},
    'line_backwards': {'kind': 'line', 'speed': -2.0, 'heading': -2.5},
    'line_at_pi': {'kind': 'line', 'speed': 0.3, 'heading': math.pi},
}


def period(params):
    omega = params.get('angular_frequency', 1.0)
    return 2.0 * math.pi / abs(omega) if params['kind'] != 'line' else 5.0


def samples(trajectory, times):
    return np.array([trajectory.sample(float(t)) for t in times])


@pytest.mark.parametrize('case', CASES.values(), ids=CASES.keys())
def test_feed_forward_drives_the_unicycle_along_the_reference(case):
    # Central differences of (xr, yr, θr) equal (vr cos θr, vr sin θr, wr): eq. (27).
    trajectory = Trajectory.from_mapping(case)
    h = 1e-6
    times = np.linspace(0.0, 3.0 * period(case), 301)
    ahead, behind, now = samples(trajectory, times + h), samples(trajectory, times - h), \
        samples(trajectory, times)
    derivative = (ahead[:, :3] - behind[:, :3]) / (2.0 * h)
    theta, v, w = now[:, 2], now[:, 3], now[:, 4]
    expected = np.column_stack([v * np.cos(theta), v * np.sin(theta), w])
    np.testing.assert_allclose(derivative, expected, atol=1e-7)


@pytest.mark.parametrize('case', CASES.values(), ids=CASES.keys())
def test_feed_forward_is_the_derivative_of_the_path_taken_twice(case):
    # The second derivative of the position is the unicycle's: v̇ (cos, sin) + v w (−sin, cos).
    trajectory = Trajectory.from_mapping(case)
    h = 1e-4
    times = np.linspace(0.1, 3.0 * period(case), 97)
    plus, minus, now = samples(trajectory, times + h), samples(trajectory, times - h), \
        samples(trajectory, times)
    acceleration = (plus[:, :2] - 2.0 * now[:, :2] + minus[:, :2]) / (h * h)
    v_dot = (plus[:, 3] - minus[:, 3]) / (2.0 * h)
    theta, v, w = now[:, 2], now[:, 3], now[:, 4]
    expected = np.column_stack([v_dot * np.cos(theta) - v * w * np.sin(theta),
                                v_dot * np.sin(theta) + v * w * np.cos(theta)])
    np.testing.assert_allclose(acceleration, expected, atol=2e-4)


@pytest.mark.parametrize('case', CASES.values(), ids=CASES.keys())
def test_reference_heading_is_continuous_over_three_periods(case):
    trajectory = Trajectory.from_mapping(case)
    times = np.linspace(0.0, 3.0 * period(case), 30001)
    theta = samples(trajectory, times)[:, 2]
    dt = times[1] - times[0]
    max_rate = max(abs(trajectory.sample(float(t)).w) for t in times[::10])
    # No jump: each step moves θr by at most what the angular rate allows (plus slack).
    assert np.max(np.abs(np.diff(theta))) <= 1.5 * max_rate * dt + 1e-12


@pytest.mark.parametrize('radius,omega', [(2.0, 1.0), (0.5, 3.0), (10.0, 0.1)])
def test_circle_is_equation_45_exactly(radius, omega):
    trajectory = Trajectory(TrajectoryParams(kind='circle', radius=radius,
                                             angular_frequency=omega))
    t = np.linspace(0.0, 20.0, 2001)
    expected = np.column_stack([radius * np.sin(omega * t), radius * (1.0 - np.cos(omega * t)),
                                omega * t, np.full_like(t, radius * omega),
                                np.full_like(t, omega)])
    np.testing.assert_array_equal(samples(trajectory, t), expected)


@pytest.mark.parametrize('omega', [1.0, -1.0])
def test_clockwise_circle_mirrors_the_counter_clockwise_one_in_y(omega):
    ccw = Trajectory.from_mapping({'kind': 'circle', 'radius': 2.0, 'angular_frequency': 1.0})
    turned = Trajectory.from_mapping({'kind': 'circle', 'radius': 2.0,
                                      'angular_frequency': omega})
    t = np.linspace(0.0, 7.0, 71)
    a, b = samples(ccw, t), samples(turned, t)
    mirror = np.sign(omega)
    np.testing.assert_allclose(b[:, 0], a[:, 0], atol=1e-15)
    np.testing.assert_allclose(b[:, 1], mirror * a[:, 1], atol=1e-15)
    np.testing.assert_allclose(b[:, 2], mirror * a[:, 2], atol=1e-15)
    np.testing.assert_allclose(b[:, 3], a[:, 3])     # driven forwards either way
    np.testing.assert_allclose(b[:, 4], mirror * a[:, 4])


@pytest.mark.parametrize('case', CASES.values(), ids=CASES.keys())
def test_every_trajectory_starts_at_the_origin(case):
    start = Trajectory.from_mapping(case).sample(0.0)
    assert (start.x, start.y) == (0.0, 0.0)


@pytest.mark.parametrize('case', [CASES['figure_eight'], CASES['figure_eight_reversed']],
                         ids=['forward', 'reversed'])
def test_figure_eight_is_gerono_lemniscate_driven_forwards(case):
    trajectory = Trajectory.from_mapping(case)
    a, omega = case['amplitude'], case['angular_frequency']
    t = np.linspace(0.0, 3.0 * period(case), 601)
    got = samples(trajectory, t)
    np.testing.assert_allclose(got[:, 0], a * np.sin(omega * t), atol=1e-14)
    np.testing.assert_allclose(got[:, 1], 0.5 * a * np.sin(2.0 * omega * t), atol=1e-14)
    speed = np.hypot(a * omega * np.cos(omega * t), a * omega * np.cos(2.0 * omega * t))
    np.testing.assert_allclose(got[:, 3], speed, rtol=1e-13)
    # The heading stays bounded (no net rotation per period).
    assert np.ptp(got[:, 2]) < 2.0 * math.pi


@pytest.mark.parametrize('mapping,field', [
    ({'kind': 'circle', 'angular_frequency': 0.0}, 'angular_frequency'),
    ({'kind': 'figure_eight', 'angular_frequency': 0.0}, 'angular_frequency'),
    ({'kind': 'line', 'speed': 25.0}, 'speed'),      # (0 is allowed: at rest, waiting)
    ({'kind': 'spiral'}, 'kind'),
    ({'radius': 0.0}, 'radius'),
    ({'radius': math.nan}, 'radius'),
    ({'angular_frequency': '1'}, 'angular_frequency'),
    ({'heading': 4.0}, 'heading'),
    ({'slope': 1.0}, 'slope'),
])
def test_invalid_trajectory_parameters_are_refused_naming_the_field(mapping, field):
    with pytest.raises(ParameterError) as info:
        Trajectory.from_mapping(mapping)
    assert info.value.problems[0].startswith(field + ':')


@pytest.mark.parametrize('t', [math.nan, math.inf, -math.inf])
def test_non_finite_reference_time_is_refused(t):
    trajectory = Trajectory(TrajectoryParams())
    with pytest.raises(ValueError):
        trajectory.sample(t)


@pytest.mark.parametrize('kind', ['circle', 'line'])
@pytest.mark.parametrize('dt', [-0.01, 0.001, 0.01, 0.5])
def test_propagate_is_exact_for_the_circle_and_the_line(kind, dt):
    from ismc_controller.core.trajectories import propagate
    trajectory = Trajectory(TrajectoryParams(kind=kind))
    for t in (0.0, 1.3, 4.0):
        moved = propagate(trajectory.sample(t), dt)
        exact = trajectory.sample(t + dt)
        assert moved.x == pytest.approx(exact.x, abs=1e-9)
        assert moved.y == pytest.approx(exact.y, abs=1e-9)
        assert math.remainder(moved.theta - exact.theta, 2 * math.pi) == \
            pytest.approx(0.0, abs=1e-9)


def test_propagate_on_the_figure_eight_stays_within_its_stated_bound():
    from ismc_controller.core.trajectories import propagate
    trajectory = Trajectory(TrajectoryParams(kind='figure_eight'))
    worst = max(math.hypot(propagate(trajectory.sample(t), 0.01).x
                           - trajectory.sample(t + 0.01).x,
                           propagate(trajectory.sample(t), 0.01).y
                           - trajectory.sample(t + 0.01).y)
                for t in [k * 0.05 for k in range(400)])
    assert 0.0 < worst < 2e-4  # not exact (ur varies): 0.13 mm at 10 ms, the docstring says


def test_a_line_of_speed_zero_rests_at_the_origin_heading_as_given():
    # The reference that waits for a plan on `path` (reference publisher's path_topic).
    line = Trajectory(TrajectoryParams(kind='line', speed=0.0, heading=0.5))
    for t in (0.0, 3.0, 100.0):
        assert tuple(line.sample(t)) == (0.0, 0.0, 0.5, 0.0, 0.0)
