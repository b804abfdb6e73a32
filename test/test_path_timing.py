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
Unit tier: timing a user's path under the base's limits (ismc_controller.core.path_timing).

Independent checks: the analytic circle (45) of core/trajectories.py, the spline bounds (E) of
the module docstring, finite differences of the samples against the unicycle kinematics,
a plain-loop forward/backward pass, and every limit measured on the samples themselves.
"""

import math
from pathlib import Path

from hypothesis import given, settings, strategies as st
from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.path_input import check_points, PathError
from ismc_controller.core.path_timing import (
    follow_timed_path, PathTimingParams, profile_speeds, speed_limit, splice, time_path,
    trajectory_from_points)
from ismc_controller.core.trajectories import ReferenceSample, Trajectory, TrajectoryParams
from ismc_controller.system.path_files import load_path_file
import numpy as np
import pytest

PATHS = Path(__file__).resolve().parents[1] / 'config' / 'paths'
PAPER_CIRCLE = TrajectoryParams(kind='circle', radius=2.0, angular_frequency=1.0)
LIMITS = PathTimingParams()


def timed_circle(step, turns=1.5):
    reference = Trajectory(PAPER_CIRCLE)
    stamps = np.arange(0.0, 2.0 * math.pi * turns + 1e-12, step)
    poses = np.array([reference.sample(float(t)) for t in stamps])
    return reference, stamps, follow_timed_path(check_points(poses[:, 0], poses[:, 1], stamps))


def circle_errors(step, margin_knots=0):
    reference, stamps, path = timed_circle(step)
    times = np.linspace(stamps[margin_knots], stamps[-1 - margin_knots], 4001)
    exact = np.array([reference.sample(float(t)) for t in times])
    got = path.sample_many(times)
    return (np.max(np.hypot(*(got[:, :2] - exact[:, :2]).T)),
            np.max(np.abs(got[:, 2] - exact[:, 2])), np.max(np.abs(got[:, 3] - exact[:, 3])),
            np.max(np.abs(got[:, 4] - exact[:, 4])))


@pytest.mark.parametrize('step', [0.05, 0.1])
def test_timed_circle_reproduces_the_analytic_reference(step):
    # (E) with f⁗ = Rω⁴ = 2 m/s⁴ and v = Rω = 2 m/s.  Over the whole span the end slopes
    # come from a cubic through four poses, off by h³|f⁗|/4, which gives position h⁴|f⁗|/16,
    # heading (h³|f⁗|/4)/v, speed h³|f⁗|/4 and turn rate ((2/h)·h³|f⁗|/4 + 3/8·h²|f⁗|)/v at
    # the ends; a factor 1.5 covers the sum of both error sources.
    f4, v = 2.0, 2.0
    position, heading, speed, turn = circle_errors(step)
    assert position <= 1.5 * step ** 4 * f4 / 16.0
    assert heading <= 1.5 * step ** 3 * f4 / 4.0 / v
    assert speed <= 1.5 * step ** 3 * f4 / 4.0
    assert turn <= 1.5 * (0.5 + 3.0 / 8.0) * step ** 2 * f4 / v


def test_timed_circle_interior_meets_the_clamped_spline_bounds():
    # Ten knots from the ends the end slopes' error has decayed by (2 − √3)¹⁰ ≈ 2e-6: the
    # clamped bounds (E) hold, pose 5/384·h⁴|f⁗|, speed h³|f⁗|/24, turn rate 3/8·h²|f⁗|/v.
    step, f4, v = 0.05, 2.0, 2.0
    position, heading, speed, turn = circle_errors(step, margin_knots=10)
    assert position <= 5.0 / 384.0 * step ** 4 * f4
    assert heading <= step ** 3 * f4 / 24.0 / v
    assert speed <= step ** 3 * f4 / 24.0
    assert turn <= 3.0 / 8.0 * step ** 2 * f4 / v


def test_timed_circle_error_falls_at_fourth_order():
    coarse, fine = circle_errors(0.1)[0], circle_errors(0.05)[0]
    assert coarse / fine > 12.0          # 2⁴ = 16 in the limit


def test_shipped_timed_circle_file_is_the_paper_circle():
    path = trajectory_from_points(load_path_file(PATHS / 'paper_circle_timed.csv'), LIMITS)
    reference = Trajectory(PAPER_CIRCLE)
    times = np.linspace(path.start_time, path.end_time, 501)
    exact = np.array([reference.sample(float(t)) for t in times])
    # the end-heading bound of the test above at h = 50 ms: 1.5·(h³·2/4)/2 = 4.7e-5 rad
    np.testing.assert_allclose(path.sample_many(times)[:, :4], exact[:, :4], atol=4.7e-5)
    assert path.timed and path.duration == pytest.approx(6.3)


def measured(trajectory, count=4001):
    times = np.linspace(trajectory.start_time, trajectory.end_time, count)
    return times, trajectory.sample_many(times)


def assert_within_limits(trajectory, params):
    times, rows = measured(trajectory)
    v, w = rows[:, 3], rows[:, 4]
    slack = 1.0 + 1e-9
    assert np.all(v >= 0.0) and np.max(v) <= params.v_max * slack
    assert np.max(np.abs(w)) <= params.w_max * slack
    assert np.max(v * np.abs(w)) <= params.lateral_acceleration_max * slack    # v²|κ|
    wheel = (v + 0.5 * params.wheel_separation * np.abs(w)) / params.wheel_radius
    assert np.max(wheel) <= params.wheel_speed_max * slack
    acceleration = np.diff(v) / np.diff(times)          # mean value: |a| ≤ a_max between
    assert np.max(np.abs(acceleration)) <= params.a_max * (1.0 + 1e-6)
    assert v[0] == 0.0 and abs(v[-1]) < 1e-9          # from rest, to rest


def assert_feed_forward_is_exact(trajectory, count=400):
    # central differences of (x, y, θ) equal (v cos θ, v sin θ, w): the unicycle (27).
    h = 1e-6
    times = np.linspace(trajectory.start_time + 1e-3, trajectory.end_time - 1e-3, count)
    rows = trajectory.sample_many(times)
    derivative = (trajectory.sample_many(times + h) - trajectory.sample_many(times - h))
    derivative = derivative[:, :3] / (2.0 * h)
    theta, v, w = rows[:, 2], rows[:, 3], rows[:, 4]
    np.testing.assert_allclose(derivative, np.column_stack(
        (v * np.cos(theta), v * np.sin(theta), w)), atol=1e-6)


polylines = st.lists(st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0)),
                     min_size=2, max_size=8)


@settings(max_examples=30, deadline=None)
@given(points=polylines, speed=st.floats(0.2, 2.0), corner=st.floats(0.1, 2.0))
def test_every_sample_of_a_random_polyline_respects_every_limit(points, speed, corner):
    params = PathTimingParams(v_max=speed, corner_radius=corner)
    xs, ys = zip(*points)
    try:
        trajectory = time_path(check_points(xs, ys), params)
    except PathError as error:         # one point, or a corner too sharp: said so
        assert 'radius' in str(error) or 'one point' in str(error)
        return
    assert_within_limits(trajectory, params)
    assert_feed_forward_is_exact(trajectory, count=50)


def loop_profile(lengths, limits, a_max, v_start=0.0):
    v = np.array(limits, dtype=float)
    v[0] = v_start
    v[-1] = 0.0
    for i in range(len(lengths)):
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] ** 2 + 2.0 * a_max * lengths[i]))
    for i in range(len(lengths) - 1, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * a_max * lengths[i]))
    return v


def test_vectorised_passes_equal_the_plain_forward_backward_loop():
    rng = np.random.default_rng(26)
    lengths = rng.uniform(0.01, 0.5, 300)
    limits = rng.uniform(0.05, 2.0, 301)
    for v_start in (0.0, 0.7):
        np.testing.assert_allclose(profile_speeds(lengths, limits, 0.4, v_start),
                                   loop_profile(lengths, limits, 0.4, v_start), rtol=1e-9,
                                   atol=1e-12)


def test_speed_limit_is_the_tightest_of_the_four():
    curvature = np.array([0.0, 0.5, 2.0, 10.0])
    expected = [min(0.5, 6.0 * 0.1), min(0.5, math.sqrt(0.5 / 0.5), 1.0 / 0.5, 0.6 / 1.125),
                min(math.sqrt(0.25), 0.5, 0.6 / 1.5), min(math.sqrt(0.05), 0.1, 0.6 / 3.5)]
    np.testing.assert_allclose(speed_limit(curvature, LIMITS), expected)


@pytest.mark.parametrize('name', ['warehouse.yaml', 'slalom.csv'])
def test_shipped_examples_are_timed_within_the_default_limits(name):
    trajectory = trajectory_from_points(load_path_file(PATHS / name), LIMITS)
    assert not trajectory.timed
    assert_within_limits(trajectory, LIMITS)
    assert_feed_forward_is_exact(trajectory)


def test_warehouse_corners_are_rounded_by_the_corner_radius():
    # A 90° corner rounded by an arc of radius ρ passes ρ(√2 − 1) from the corner; the spline
    # through the arc sampled every Δ stays within a few Δ²/ρ of it.
    points = load_path_file(PATHS / 'warehouse.yaml')
    trajectory = time_path(points, LIMITS)
    rho, step = LIMITS.corner_radius, LIMITS.resample_step
    curve = np.column_stack((trajectory.arrays.x, trajectory.arrays.y))
    for corner in zip(points.x[1:-1], points.y[1:-1]):
        nearest = np.min(np.hypot(*(curve - corner).T))
        assert nearest == pytest.approx(rho * (math.sqrt(2.0) - 1.0), abs=2.0 * step ** 2 / rho)
    np.testing.assert_allclose(trajectory.goal[:2], (8.0, 1.5), atol=1e-9)
    # turns +90°, +90°, −90°, −90°, −90° from heading 0: the last aisle heads −π/2
    assert trajectory.goal.theta == pytest.approx(-math.pi / 2.0)


def test_curvature_is_continuous_through_a_rounded_corner():
    trajectory = time_path(check_points([0.0, 3.0, 3.0], [0.0, 0.0, 3.0]), LIMITS)
    times, rows = measured(trajectory, 20001)
    moving = rows[:, 3] > 1e-3
    curvature = rows[moving, 4] / rows[moving, 3]
    ds = np.diff(trajectory.arrays.s).max()
    # κ jumps from 0 to 1/ρ on the arcs, but the C² spline ramps it over about one Δ:
    # between samples 0.1 mm apart it changes by a small part of 1/ρ.
    assert np.max(np.abs(np.diff(curvature))) < 0.05 / LIMITS.corner_radius
    assert ds <= LIMITS.resample_step


def test_splice_starts_at_the_current_reference_state():
    current = ReferenceSample(1.0, 2.0, 0.3 + 4.0 * math.pi, 0.4, 0.2)
    trajectory = splice(current, [1.0, 5.0, 5.0], [2.0, 4.0, 8.0], LIMITS)
    start = trajectory.sample(0.0)
    np.testing.assert_allclose(start[:4], current[:4], atol=1e-9)
    assert_within_limits_after_start(trajectory, LIMITS)


def assert_within_limits_after_start(trajectory, params):
    times, rows = measured(trajectory)
    assert np.max(rows[:, 3]) <= max(params.v_max, rows[0, 3]) * (1.0 + 1e-9)
    acceleration = np.diff(rows[:, 3]) / np.diff(times)
    assert np.max(np.abs(acceleration)) <= params.a_max * (1.0 + 1e-6)
    assert abs(rows[-1, 3]) < 1e-9


def test_splice_from_a_faster_reference_brakes_at_the_acceleration_limit():
    current = ReferenceSample(0.0, 0.0, -1.0, 1.5, 0.0)       # 1.5 m/s > v_max = 0.5 m/s
    trajectory = splice(current, [0.0, 5.0], [-6.0, -6.0], LIMITS)
    assert trajectory.sample(0.0).v == pytest.approx(1.5)
    assert_within_limits_after_start(trajectory, LIMITS)


@pytest.mark.parametrize('points, message', [
    (([0.0, 1.0, 0.0], [0.0, 0.0, 0.0]), 'turns by 180.0°'),
    (([0.0, 1.0, 1.0], [0.0, 0.0, 0.05]), 'radius'),
])
def test_a_corner_too_sharp_for_its_segments_is_refused(points, message):
    with pytest.raises(PathError, match=message):
        time_path(check_points(*points), LIMITS)


def test_a_path_too_long_for_the_knot_cap_is_refused():
    with pytest.raises(PathError, match='cap of 1000000'):
        time_path(check_points([0.0, 2000.0], [0.0, 0.0]),
                  PathTimingParams(resample_step=0.001, corner_radius=0.01))


def test_a_timed_path_that_stops_is_refused():
    stamps = [0.0, 1.0, 2.0, 3.0, 4.0]
    with pytest.raises(PathError, match='stops'):
        # x = (t − 2)²: the speed vanishes at t = 2 s
        follow_timed_path(check_points([(t - 2.0) ** 2 for t in stamps],
                                       [0.0] * 5, stamps))


def test_parameter_table_refuses_a_corner_the_spline_cannot_resolve():
    assert PathTimingParams().extra_checks() == []
    with pytest.raises(ParameterError, match='corner_radius'):
        PathTimingParams.from_mapping({'corner_radius': 0.05, 'resample_step': 0.05})
    with pytest.raises(ParameterError, match='v_max'):
        PathTimingParams.from_mapping({'v_max': -1.0})
