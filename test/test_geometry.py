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
Unit tier: angle wrapping and yaw ↔ quaternion (ismc_controller.core.geometry).

Independent checks: wrapped angles are compared through (cos, sin), and quaternions through the
rotation they apply to the x axis, computed here with the Hamilton product.
"""

import math

from ismc_controller.core.control_law import tracking_error
from ismc_controller.core.geometry import (quaternion_to_yaw, wrap_angle, yaw_round_trip,
                                           yaw_to_quaternion)
from ismc_controller.core.trajectories import ReferenceSample
import numpy as np
import pytest


def hamilton(a, b):
    """Hamilton product of quaternions given as (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def rotate(q, vector):
    """Rotate a 3-vector by the unit quaternion q = (x, y, z, w): q v q*."""
    conjugate = (-q[0], -q[1], -q[2], q[3])
    rotated = hamilton(hamilton(q, (*vector, 0.0)), conjugate)
    return np.array(rotated[:3])


def axis_angle(axis, angle):
    """Quaternion (x, y, z, w) of a rotation by ``angle`` about a unit ``axis``."""
    s = math.sin(0.5 * angle)
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * angle))


@pytest.mark.parametrize('angle', [math.pi, -math.pi])
def test_wrap_angle_maps_both_ends_of_the_circle_to_plus_pi(angle):
    # The interval is half-open, (−π, π]: −π itself is not a member.
    assert wrap_angle(angle) == math.pi


@pytest.mark.parametrize('angle', [3.0 * math.pi, -3.0 * math.pi, 5.0 * math.pi,
                                   -7.0 * math.pi])
def test_wrap_angle_of_odd_multiples_of_pi_is_pi_not_minus_pi(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi
    assert wrapped == pytest.approx(math.pi, abs=1e-14)


@pytest.mark.parametrize('angle', [1e-300, -1e-300, 1e-12, -1e-12, 5e-324, 0.0, -0.0])
def test_wrap_angle_leaves_tiny_angles_untouched(angle):
    assert wrap_angle(angle) == angle


def test_wrap_angle_lands_in_half_open_interval_and_keeps_the_direction():
    angles = np.random.default_rng(7).uniform(-50.0, 50.0, 2000)
    wrapped = np.array([wrap_angle(a) for a in angles])
    assert np.all(wrapped > -math.pi) and np.all(wrapped <= math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-13)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-13)
    # Equivalent angles differ by a whole number of turns.
    turns = (angles - wrapped) / (2.0 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)


@pytest.mark.parametrize('epsilon', [1e-3, 1e-6, 1e-9])
def test_heading_error_across_the_branch_cut_is_small_not_a_full_turn(epsilon):
    # θ = π − ε and θr = −π + ε are 2ε apart, measured the short way: θe = −2ε, not ≈ 2π.
    reference = ReferenceSample(0.0, 0.0, -math.pi + epsilon, 1.0, 0.0)
    error = tracking_error((0.0, 0.0, math.pi - epsilon), reference)
    assert error.theta == pytest.approx(-2.0 * epsilon, abs=1e-15)


@pytest.mark.parametrize('yaw', [0.0, 0.3, -0.3, 1.0, math.pi / 2, -math.pi / 2, 3.0, -3.0,
                                 math.pi, -math.pi, 10.0, -10.0, 1e-12])
def test_yaw_to_quaternion_rotates_the_x_axis_to_the_heading(yaw):
    q = yaw_to_quaternion(yaw)
    assert math.fsum(c * c for c in q) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(rotate(q, (1.0, 0.0, 0.0)), [math.cos(yaw), math.sin(yaw), 0.0],
                               atol=1e-15)
    np.testing.assert_allclose(rotate(q, (0.0, 0.0, 1.0)), [0.0, 0.0, 1.0], atol=1e-15)


def test_yaw_round_trip_returns_the_wrapped_heading_for_many_yaws():
    yaws = np.concatenate([np.linspace(-4.0 * math.pi, 4.0 * math.pi, 4001),
                           np.random.default_rng(3).uniform(-100.0, 100.0, 1000)])
    for yaw in yaws:
        seen = yaw_round_trip(float(yaw))
        assert -math.pi <= seen <= math.pi
        # The same direction, to rounding (compared the short way round, not as numbers).
        assert abs(wrap_angle(seen - yaw)) <= 1e-13
        # And a second trip changes nothing more than rounding.
        assert abs(wrap_angle(yaw_round_trip(seen) - seen)) <= 1e-15


@pytest.mark.parametrize('yaw', [-math.pi, math.pi, 3.0 * math.pi, -3.0 * math.pi])
def test_quaternion_to_yaw_returns_the_documented_half_open_range_at_minus_pi(yaw):
    # quaternion_to_yaw promises (−π, π]; atan2 of (−6e-17·2, −1) rounds to exactly −π.
    seen = quaternion_to_yaw(*yaw_to_quaternion(yaw))
    assert -math.pi < seen <= math.pi
    assert abs(wrap_angle(seen - math.pi)) <= 1e-15     # the same direction as π


def test_quaternion_and_its_negative_give_the_same_yaw():
    for yaw in np.linspace(-3.0, 3.0, 61):
        q = yaw_to_quaternion(float(yaw))
        assert quaternion_to_yaw(*(-c for c in q)) == pytest.approx(quaternion_to_yaw(*q),
                                                                    abs=1e-15)


@pytest.mark.parametrize('yaw,pitch,roll', [(0.7, 0.2, -0.1), (-2.5, -0.4, 0.3),
                                            (3.0, 0.1, 1.2), (-0.1, 1.0, 0.0)])
def test_tilted_quaternion_gives_heading_of_projected_x_axis(yaw, pitch, roll):
    q = hamilton(hamilton(axis_angle((0, 0, 1), yaw), axis_angle((0, 1, 0), pitch)),
                 axis_angle((1, 0, 0), roll))
    x_axis = rotate(q, (1.0, 0.0, 0.0))
    assert quaternion_to_yaw(*q) == pytest.approx(math.atan2(x_axis[1], x_axis[0]), abs=1e-12)
    assert quaternion_to_yaw(*q) == pytest.approx(yaw, abs=1e-12)


@pytest.mark.parametrize('quaternion', [
    (0.0, 0.0, 0.0, 0.0),                       # zero
    (math.nan, 0.0, 0.0, 1.0),                  # NaN
    (0.0, 0.0, math.nan, math.nan),
    (0.0, 0.0, math.inf, 1.0),                  # infinite
    (0.0, 0.0, 0.0, 2.0),                       # not normalised
    (0.0, 0.0, 0.5, 0.5),                       # norm 0.707
    (0.0, 0.0, math.sin(0.2) * 1.01, math.cos(0.2) * 1.01),  # 1 % too long
])
def test_quaternion_to_yaw_refuses_what_is_not_a_rotation(quaternion):
    with pytest.raises(ValueError):
        quaternion_to_yaw(*quaternion)


def test_quaternion_to_yaw_accepts_float32_rounding_of_a_unit_quaternion():
    # A sender using float32 normalises to ~1e-7: that is still a rotation.
    q = np.array(yaw_to_quaternion(1.234), dtype=np.float32).astype(float)
    assert quaternion_to_yaw(*q) == pytest.approx(1.234, abs=1e-6)
