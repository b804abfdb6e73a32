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
The path supervision (core/path_supervisor.py): the polyline, the states, the held command.

ROS-free: the projection on known geometry (a straight path, a path that crosses itself), the
state machine on scripted poses (arrival, goal reached only once stopped, the aborts, a timed
path that waits, a loop whose goal is its start, a new path after the goal), and the closed
loop of system/simulation.py on a short path: the goal is reached, no overshoot, zero held.
"""

import math

from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.path_supervisor import (PathFollowingParams, PathPolyline,
                                                  PathState, PathSupervisor,
                                                  reference_path_times)
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.system.scenarios import on_path
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest

LINE = PathPolyline(np.linspace(0.0, 2.0, 41), np.zeros(41), np.zeros(41))


def reference(x, y=0.0, theta=0.0, v=0.5, w=0.0):
    return ReferenceSample(x, y, theta, v, w)


@pytest.mark.parametrize('y, cross', [(0.1, 0.1), (-0.1, -0.1), (0.0, 0.0)])
def test_the_cross_track_error_is_signed_plus_left_of_the_path(y, cross):
    projection = LINE.project(1.03, y)
    assert projection.cross_track == pytest.approx(cross, abs=1e-12)
    assert projection.s == pytest.approx(1.03, abs=1e-12)


def test_the_heading_is_interpolated_between_the_poses_and_wrapped():
    path = PathPolyline([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], [3.0, -3.0, -3.0])  # across ±π
    # Halfway from 3.0 to −3.0 the short way round (through π), not through 0.
    assert abs(path.project(0.5, 0.0).theta) == pytest.approx(math.pi, abs=1e-9)


def test_the_window_matches_a_path_that_crosses_itself_on_the_branch_near_the_hint():
    # A loop through (0, 0) twice: first heading +x, later heading +y.
    t = np.linspace(0.0, 2.0 * math.pi, 400)
    x, y = np.sin(t), 0.5 * np.sin(2.0 * t)
    path = PathPolyline(x, y, np.arctan2(np.gradient(y), np.gradient(x)))
    late = path.length / 2.0
    assert path.project(0.0, 0.0, s_hint=0.0, window=0.5).s < 0.5
    assert abs(path.project(0.0, 0.0, s_hint=late, window=0.5).s - late) < 0.5


def test_a_polyline_needs_two_distinct_finite_poses():
    with pytest.raises(ValueError, match='two distinct'):
        PathPolyline([1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='finite'):
        PathPolyline([0.0, math.nan], [0.0, 1.0], [0.0, 0.0])


def supervisor(**changes):
    sup = PathSupervisor(PathFollowingParams(enabled=True, **changes))
    sup.set_path(LINE)
    return sup


def test_without_a_path_nothing_is_held():
    sup = PathSupervisor(PathFollowingParams(enabled=True))
    decision = sup.step(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), reference(0.0))
    assert decision.state is PathState.NO_PATH and not decision.hold


def test_the_goal_is_reached_once_the_reference_is_there_and_the_robot_has_stopped():
    sup = supervisor()
    # Following: the robot 2 cm behind the reference, moving.
    decision = sup.step(1.0, (0.98, 0.01, 0.0), (0.5, 0.0), reference(1.0))
    assert decision.state is PathState.FOLLOWING and not decision.hold
    assert decision.feedback.along_track_error == pytest.approx(0.02)
    assert decision.feedback.cross_track_error == pytest.approx(0.01)
    assert decision.feedback.progress == pytest.approx(0.49)
    # Near the goal while the reference still moves: no arrival.
    decision = sup.step(3.9, (1.9, 0.0, 0.0), (0.5, 0.0), reference(1.95, v=0.1))
    assert decision.state is PathState.FOLLOWING and not decision.hold
    # The reference rests at the goal, the robot is within 0.25 m but still moving: arrived
    # (zero held), not yet reached.
    decision = sup.step(4.0, (1.99, 0.0, 0.0), (0.3, 0.0), reference(2.0, v=0.0))
    assert decision.hold and decision.state is PathState.FOLLOWING
    # Stopped (the zero command was obeyed): reached, with the reason.
    decision = sup.step(4.01, (1.99, 0.0, 0.0), (0.0, 0.0), reference(2.0, v=0.0))
    assert decision.state is PathState.GOAL_REACHED and decision.hold
    assert 'goal reached at t = 4.010 s' in decision.reason
    # It stays reached and held.
    assert sup.step(5.0, (1.99, 0.0, 0.0), (0.0, 0.0), reference(2.0, v=0.0)).hold


def test_the_goal_needs_the_yaw_within_its_tolerance():
    sup = supervisor()
    decision = sup.step(4.0, (2.0, 0.0, 0.5), (0.0, 0.0), reference(2.0, v=0.0))
    assert decision.state is PathState.FOLLOWING and not decision.hold


def test_a_loop_whose_goal_is_its_start_is_not_reached_at_the_start():
    t = np.linspace(0.0, 2.0 * math.pi, 200)
    loop = PathPolyline(np.sin(t), 1.0 - np.cos(t), t)
    sup = PathSupervisor(PathFollowingParams(enabled=True))
    sup.set_path(loop)
    decision = sup.step(0.0, (0.0, 0.0, 0.0), (0.0, 0.0), reference(0.0, v=0.0))
    assert decision.state is PathState.FOLLOWING and not decision.hold


def test_too_far_from_the_path_aborts_and_holds_zero():
    sup = supervisor(max_cross_track_error=0.3)
    assert not sup.step(1.0, (1.0, 0.29, 0.0), (0.5, 0.0), reference(1.0)).hold
    decision = sup.step(1.01, (1.0, -0.31, 0.0), (0.5, 0.0), reference(1.005))
    assert decision.state is PathState.ABORTED and decision.hold
    assert 'max_cross_track_error 0.3' in decision.reason


def test_no_progress_while_the_reference_moves_aborts():
    sup = supervisor(movement_time_allowance=2.0)
    for k in range(30):     # the robot stuck at 0.2 m while the reference moves on
        decision = sup.step(0.1 * k, (0.2, 0.0, 0.0), (0.0, 0.0),
                            reference(min(0.05 * k, 1.0)))
    assert decision.state is PathState.ABORTED and 'no progress' in sup.reason


def test_a_timed_path_that_waits_is_no_lack_of_progress():
    sup = supervisor(movement_time_allowance=2.0)
    for k in range(100):    # 10 s at rest before the goal, as asked
        decision = sup.step(0.1 * k, (0.5, 0.0, 0.0), (0.0, 0.0), reference(0.5, v=0.0))
    assert decision.state is PathState.FOLLOWING and not decision.hold


def test_a_new_path_after_the_goal_releases_the_hold():
    sup = supervisor()
    sup.step(4.0, (2.0, 0.0, 0.0), (0.0, 0.0), reference(2.0, v=0.0))
    assert sup.state is PathState.GOAL_REACHED
    sup.set_path(PathPolyline([2.0, 3.0], [0.0, 0.0], [0.0, 0.0]))
    decision = sup.step(4.1, (2.0, 0.0, 0.0), (0.0, 0.0), reference(2.01))
    assert decision.state is PathState.FOLLOWING and not decision.hold


def test_the_reference_path_ends_at_the_goal_off_the_grid():
    times = reference_path_times(1.23, 50_000_000)
    assert times[0] == 0 and times[-1] == 1_230_000_000 and times[-2] == 1_200_000_000
    assert list(reference_path_times(1.0, 50_000_000)[-2:]) == [950_000_000, 1_000_000_000]


def test_a_bad_tolerance_is_refused_naming_it():
    with pytest.raises(ParameterError, match='xy_goal_tolerance'):
        on_path('config/paths/slalom.csv').replace(path_following={'xy_goal_tolerance': -1.0})


def test_the_closed_loop_reaches_the_goal_without_overshoot_and_holds_zero(tmp_path):
    route = tmp_path / 'route.csv'
    route.write_text('x,y\n0,0\n1.0,0\n1.0,0.6\n', encoding='utf-8')
    result = simulate(on_path(str(route)))
    states = result.path_state
    reached = np.flatnonzero(states == PathState.GOAL_REACHED)
    assert reached.size and states[-1] == PathState.GOAL_REACHED
    assert not (states == PathState.ABORTED).any()
    first = reached[0]
    # Reached within a step or two of the reference's arrival (path end = duration − tail).
    path_end = result.scenario.plant.duration - 1.0
    assert path_end <= result.t[first] <= path_end + 0.02
    # From the arrival on, zero commands; the robot at rest short of the goal by mm.
    held = result.t >= result.t[first]
    np.testing.assert_array_equal(result.u[held], 0.0)
    goal = np.array([1.0, 0.6])
    assert np.hypot(*(result.q[-1, :2] - goal)) < 0.005
    # No overshoot: beyond the goal along the last leg (+y) the robot gets no farther than
    # its tracking error while it followed (simulated: 2.7 mm beyond, 3.3 mm error).
    following_error = result.position_error[:first].max()
    assert following_error < 0.005
    assert result.q[:, 1].max() - 0.6 <= following_error


@pytest.mark.parametrize('rows, failed', [
    ([(1_000_000_000, (0.5, 0.4, 1.0)), (2_000_000_000, (0.002, 1.0, 2.0))], None),
    ([(1_000_000_000, (0.5, 0.4, 1.0))], 'following, 0.500 m from the goal, 40% along'),
    ([(3_000_000_000, (1.5, 0.2, 3.0))], 'at t = 3.000 s: aborted'),
    ([], 'no path feedback'),
], ids=['reached', 'still_following', 'aborted', 'no_feedback'])
def test_a_path_run_fails_unless_the_controller_last_said_goal_reached(rows, failed):
    from ismc_controller.launch.outcome import path_failures
    from ismc_controller.system import contract
    scenario = on_path('config/paths/slalom.csv')
    failures = path_failures(scenario, {contract.PATH_PROGRESS: rows})
    if failed is None:
        assert failures == []
    else:
        assert len(failures) == 1 and failed in failures[0], failures
    # without path_following nothing is judged
    assert path_failures(scenario.replace(path_following={'enabled': False}), {}) == []
