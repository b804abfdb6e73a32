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

"""Pure pursuit and Nav2's RPP against geometry and Nav2's formulas at chosen points."""

import math

from ismc_controller.core.law_interface import ReferenceWindow, sample_path, SampledReference
from ismc_controller.core.pure_pursuit import (calculate_curvature,
                                               circle_segment_intersection,
                                               path_in_robot_frame, PurePursuit,
                                               PurePursuitParams)
from ismc_controller.core.regulated_pure_pursuit import (apply_constraints,
                                                         curvature_constraint,
                                                         RegulatedPurePursuit,
                                                         RegulatedPurePursuitParams)
from ismc_controller.core.trajectories import Trajectory, TrajectoryParams
import pytest


def circle(radius, speed):
    return Trajectory(TrajectoryParams(kind='circle', radius=radius,
                                       angular_frequency=speed / radius))


def line_to(length, speed=0.5, step=0.02):
    """Return a straight reference along +x that ends (its goal) at x = length."""
    count = int(round(length / (speed * step)))
    return SampledReference([(k * step, speed * k * step, 0.0, 0.0, speed, 0.0)
                             for k in range(count + 1)])


@pytest.mark.parametrize('radius, chord', [(2.0, 0.6), (0.5, 0.3), (5.0, 1.0)])
def test_the_curvature_to_a_point_of_a_circle_is_one_over_its_radius(radius, chord):
    # From the origin heading +x on the circle of centre (0, R), the point at chord L is at
    # angle φ = 2 asin(L / 2R) around the centre: (R sin φ, R (1 − cos φ)).
    phi = 2.0 * math.asin(chord / (2.0 * radius))
    carrot = (radius * math.sin(phi), radius * (1.0 - math.cos(phi)))
    assert math.hypot(*carrot) == pytest.approx(chord)
    assert calculate_curvature(carrot) == pytest.approx(1.0 / radius)


def test_the_circle_segment_intersection_is_on_the_circle_and_the_segment():
    point = circle_segment_intersection((0.1, 0.2), (1.0, 0.7), 0.6)
    assert math.hypot(*point) == pytest.approx(0.6)
    cross = (1.0 - 0.1) * (point[1] - 0.2) - (0.7 - 0.2) * (point[0] - 0.1)
    assert cross == pytest.approx(0.0, abs=1e-12)
    assert 0.1 < point[0] < 1.0


@pytest.mark.parametrize('radius', [2.0, 1.0])
def test_pure_pursuit_on_a_circle_steers_its_curvature_at_the_reference_speed(radius):
    reference = circle(radius, 0.5)
    # The carrot is interpolated on the chord between path samples, off the circle by the
    # sagitta s²/8R: 1 cm samples keep that below 1e-5 m.
    law = PurePursuit(PurePursuitParams(lookahead_dist=0.6, path_resolution=0.01))
    t = 3.0
    sample = reference.sample(t)
    output = law.step((sample.x, sample.y, sample.theta), ReferenceWindow(reference, t), 0.05)
    assert output.v == pytest.approx(0.5)
    assert output.w / output.v == pytest.approx(1.0 / radius, rel=1e-3)


@pytest.mark.parametrize('speed, curvature, expected', [
    (0.5, 2.0, 0.5 * (1.0 - abs(0.5 - 0.9) / 0.9)),      # r = 0.5 < 0.9: scaled
    (0.5, -4.0, 0.5 * (1.0 - abs(0.25 - 0.9) / 0.9)),    # sign of κ does not matter
    (0.5, 1.0, 0.5),                                     # r = 1 ≥ 0.9: untouched
    (0.5, 0.0, 0.5),                                     # straight
])
def test_rpp_curvature_regulation_is_nav2s_formula(speed, curvature, expected):
    assert curvature_constraint(speed, curvature, 0.9) == pytest.approx(expected)


def test_rpp_regulation_keeps_the_minimum_speed_and_never_exceeds_the_desired_one():
    params = RegulatedPurePursuitParams()
    far = ReferenceWindow(line_to(5.0), 0.0)
    robot_path = path_in_robot_frame((0.0, 0.0, 0.0), sample_path(far, 1.5, 2.0, 0.05))
    # κ = 4: 0.5 (1 − 0.65/0.9) = 0.139 < regulated_linear_scaling_min_speed 0.25.
    assert apply_constraints(0.5, 4.0, robot_path, params) == pytest.approx(0.25)
    # desired 0.1 < min speed: clamped to the desired speed.
    assert apply_constraints(0.1, 4.0, robot_path, params) == pytest.approx(0.1)


def test_rpp_on_a_tight_circle_slows_down_by_nav2s_formula():
    reference = circle(0.5, 0.5)
    law = RegulatedPurePursuit()
    t = 1.0
    sample = reference.sample(t)
    output = law.step((sample.x, sample.y, sample.theta), ReferenceWindow(reference, t), 0.05)
    curvature = output.detail.curvature
    assert curvature == pytest.approx(2.0, rel=2e-3)
    expected = 0.5 * (1.0 - abs(1.0 / curvature - 0.9) / 0.9)
    assert output.v == pytest.approx(expected)
    assert output.w == pytest.approx(expected * curvature)


def test_rpp_slows_on_the_approach_to_the_goal_by_nav2s_formula():
    # The path ends 0.4 m ahead (< approach_velocity_scaling_dist 0.6): the carrot is the
    # goal, κ = 0, v = max(0.5·0.4/0.6, 0.05).
    output = RegulatedPurePursuit().step((0.0, 0.0, 0.0),
                                         ReferenceWindow(line_to(0.4), 0.0), 0.05)
    assert output.v == pytest.approx(0.5 * 0.4 / 0.6)
    assert output.w == pytest.approx(0.0, abs=1e-12)


def test_rpp_rotates_on_the_spot_within_its_acceleration_limit():
    # Path along +x, robot facing +y: angle to the carrot ≈ −π/2 > 0.785: v = 0 and
    # w = −1.8 clamped to 0 ± 3.2 · (1/20) = −0.16.
    law = RegulatedPurePursuit()
    output = law.step((0.0, 0.0, 0.5 * math.pi), ReferenceWindow(line_to(5.0), 0.0), 0.05)
    assert output.detail.rotating_to_heading
    assert (output.v, output.w) == (0.0, pytest.approx(-3.2 / 20.0))
    second = law.step((0.0, 0.0, 0.5 * math.pi), ReferenceWindow(line_to(5.0), 0.0), 0.05)
    assert second.w == pytest.approx(-2.0 * 3.2 / 20.0)


@pytest.mark.parametrize('speed, expected', [(0.4, 0.6), (1.0, 0.9), (0.1, 0.3)])
def test_rpp_velocity_scaled_lookahead_is_clamped_speed_times_time(speed, expected):
    law = RegulatedPurePursuit(RegulatedPurePursuitParams(
        use_velocity_scaled_lookahead_dist=True))
    assert law.lookahead_distance(speed) == pytest.approx(expected)   # 1.5 s · |v|


def test_rpp_defaults_are_nav2_jazzys():
    params = RegulatedPurePursuitParams()
    assert (params.lookahead_dist, params.min_lookahead_dist, params.max_lookahead_dist,
            params.lookahead_time, params.rotate_to_heading_angular_vel,
            params.min_approach_linear_velocity, params.approach_velocity_scaling_dist,
            params.regulated_linear_scaling_min_radius,
            params.regulated_linear_scaling_min_speed, params.rotate_to_heading_min_angle,
            params.max_angular_accel) == (0.6, 0.3, 0.9, 1.5, 1.8, 0.05, 0.6, 0.90, 0.25,
                                          0.785, 3.2)
    assert params.use_regulated_linear_velocity_scaling and params.use_rotate_to_heading
    assert not params.use_velocity_scaled_lookahead_dist
