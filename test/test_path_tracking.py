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
Unit tier: arriving and progress (ismc_controller.core.path_tracking).

The checkers are compared with Nav2's rules written out here (simple_goal_checker.cpp,
stopped_goal_checker.cpp, simple_progress_checker.cpp); the feedback with geometry computed
by hand on a straight path, where the nearest point is known exactly.
"""

import math

from ismc_controller.core.path_input import check_points
from ismc_controller.core.path_timing import PathTimingParams, time_path
from ismc_controller.core.path_tracking import (
    GoalChecker, ProgressChecker, tracking_feedback)
import numpy as np
import pytest


def nav2_goal_reached(pose, goal, velocity, xy=0.25, yaw=0.25, trans=0.25, rot=0.25):
    # the stateless rule (stateful=false) of SimpleGoalChecker + StoppedGoalChecker
    dx, dy = pose[0] - goal[0], pose[1] - goal[1]
    if dx * dx + dy * dy > xy * xy:
        return False
    dyaw = math.remainder(goal[2] - pose[2], 2.0 * math.pi)
    return abs(dyaw) <= yaw and abs(velocity[1]) <= rot and abs(velocity[0]) <= trans


def test_goal_checker_agrees_with_nav2_rules_on_random_poses():
    rng = np.random.default_rng(7)
    checker = GoalChecker(stateful=False)
    goal = (1.0, 2.0, 3.0)
    for _ in range(2000):
        pose = (1.0 + rng.normal(0, 0.2), 2.0 + rng.normal(0, 0.2), 3.0 + rng.normal(0, 0.3))
        velocity = (rng.uniform(0.0, 0.4), rng.uniform(-0.4, 0.4))
        assert checker.is_goal_reached(*pose, *goal, *velocity) == \
            nav2_goal_reached(pose, goal, velocity)


def test_stateful_goal_checker_latches_xy_until_reset():
    checker = GoalChecker()
    goal = (0.0, 0.0, 0.0)
    assert not checker.is_goal_reached(0.1, 0.0, 1.0, *goal)       # in xy, yaw off: latch
    assert checker.is_goal_reached(0.4, 0.0, 0.1, *goal)            # drifted out: still ok
    checker.reset()
    assert not checker.is_goal_reached(0.4, 0.0, 0.1, *goal)


def test_goal_checker_requires_the_robot_stopped():
    checker = GoalChecker()
    assert not checker.is_goal_reached(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, v=0.3)
    assert not checker.is_goal_reached(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, w=-0.3)
    assert GoalChecker(trans_stopped_velocity=None, rot_stopped_velocity=None) \
        .is_goal_reached(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, v=0.3, w=0.3)
    with pytest.raises(ValueError, match='xy_goal_tolerance'):
        GoalChecker(xy_goal_tolerance=-1.0)


def test_progress_checker_fails_after_the_allowance_without_movement():
    checker = ProgressChecker(required_movement_radius=0.5, movement_time_allowance=10.0)
    assert checker.check(0.0, 0.0, now=0.0)          # baseline set
    assert checker.check(0.4, 0.0, now=9.9)          # inside the radius, within time
    assert not checker.check(0.4, 0.0, now=10.1)     # inside the radius, too long
    assert checker.check(0.6, 0.0, now=10.2)         # moved out: a new baseline
    assert checker.check(0.6, 0.0, now=20.2)
    assert not checker.check(0.6, 0.0, now=20.3)
    checker.reset()
    assert checker.check(0.6, 0.0, now=30.0)


def test_feedback_on_a_straight_path_is_the_plain_geometry():
    trajectory = time_path(check_points([0.0, 10.0], [0.0, 0.0]), PathTimingParams())
    t = trajectory.duration / 2.0
    s_reference = trajectory.arc_length_at(t)
    assert s_reference == pytest.approx(5.0, abs=1e-9)          # symmetric profile
    feedback = tracking_feedback(4.0, 0.3, 0.2, trajectory, t)
    assert feedback.cross_track_error == pytest.approx(0.3, abs=1e-9)     # left: +
    assert feedback.heading_error == pytest.approx(0.2, abs=1e-9)
    assert feedback.along_track_error == pytest.approx(1.0, abs=1e-9)     # behind: +
    assert feedback.distance_to_goal == pytest.approx(math.hypot(6.0, 0.3))
    assert feedback.progress == pytest.approx(0.4, abs=1e-9)
    assert feedback.remaining_length == pytest.approx(6.0, abs=1e-9)
    right = tracking_feedback(4.0, -0.3, 0.0, trajectory, t)
    assert right.cross_track_error == pytest.approx(-0.3, abs=1e-9)


def test_feedback_on_a_circle_matches_the_radial_distance():
    # a closed-ish polygon of 200 waypoints on a circle of 3 m: the nearest point of the
    # smoothed curve is radially inward/outward; the cross-track error is R − r (+ = left =
    # inside, the path turning left).
    angles = np.linspace(0.0, 1.5 * math.pi, 200)
    radius = 3.0
    trajectory = time_path(check_points(radius * np.sin(angles),
                                        radius * (1.0 - np.cos(angles))), PathTimingParams())
    t = trajectory.duration / 2.0
    reference = trajectory.sample(t)
    phase = math.atan2(reference.x, radius - reference.y)
    for offset in (-0.2, 0.0, 0.3):
        r = radius - offset
        x, y = r * math.sin(phase), radius - r * math.cos(phase)
        feedback = tracking_feedback(x, y, reference.theta, trajectory, t)
        assert feedback.cross_track_error == pytest.approx(offset, abs=2e-3)
        assert abs(feedback.along_track_error) < 2e-2
