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

"""MPPI: Nav2's defaults, reproducible by seed, lowering its cost, Nav2's furthest point."""

import dataclasses

from ismc_controller.core.law_interface import ReferenceWindow, SampledReference
from ismc_controller.core.mppi import furthest_reached_path_point, Mppi, MppiParams, MppiPath
from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.trajectories import Trajectory, TrajectoryParams
import numpy as np
import pytest

LINE = Trajectory(TrajectoryParams(kind='line', speed=0.5))
SMALL = MppiParams(batch_size=200, time_steps=20)


def run(seed, steps=4, params=SMALL):
    law = Mppi(params, rng=np.random.default_rng(seed))
    pose = (0.0, 0.1, 0.0)
    return law, [law.step(pose, ReferenceWindow(LINE, 0.05 * k), 0.05) for k in range(steps)]


def test_the_defaults_are_nav2_jazzys():
    params = MppiParams()
    assert (params.time_steps, params.model_dt, params.batch_size, params.vx_std,
            params.wz_std, params.temperature, params.gamma, params.vx_max, params.vx_min,
            params.wz_max, params.ax_max, params.ax_min, params.az_max) == \
        (56, 0.05, 1000, 0.2, 0.4, 0.3, 0.015, 0.5, -0.35, 1.9, 3.0, -3.0, 3.5)


def test_a_controller_period_longer_than_model_dt_is_refused_as_nav2_does():
    with pytest.raises(ParameterError, match='exceeds model_dt'):
        Mppi(dataclasses.replace(SMALL, controller_frequency=10.0),
             rng=np.random.default_rng(0))


def test_the_same_seed_gives_the_same_commands_and_another_seed_others():
    _, first = run(5)
    _, again = run(5)
    _, other = run(6)
    assert [(o.v, o.w) for o in first] == [(o.v, o.w) for o in again]
    assert [(o.v, o.w) for o in first] != [(o.v, o.w) for o in other]


def test_the_optimised_sequence_costs_less_than_standing_still():
    # A path ending 1 m ahead: the robot is within GoalCritic's 1.4 m, so the goal critic
    # scores (the mean distance to the goal over the horizon), which driving toward lowers.
    goal_line = SampledReference([(0.02 * k, 0.01 * k, 0.0, 0.0, 0.5, 0.0)
                                  for k in range(101)])
    law = Mppi(SMALL, rng=np.random.default_rng(1))
    pose, window = (0.0, 0.1, 0.0), ReferenceWindow(goal_line, 0.0)
    for _ in range(6):
        output = law.step(pose, window, 0.05)
    optimised = law.sequence_cost(pose, window, output.detail.control_sequence)
    zero = law.sequence_cost(pose, window, np.zeros((SMALL.time_steps, 2)))
    assert optimised < 0.9 * zero
    assert 0.0 < output.v <= 0.5 + 1e-12       # vx_max = the reference's speed


def nav2_furthest_reached(end_x, end_y, path_x, path_y):
    """Transcribe utils::findPathFurthestReachedPoint's two loops as they are."""
    furthest = 0
    for i in range(len(end_x)):
        best, best_index = np.inf, 0
        for j in range(furthest, len(path_x)):
            distance = (path_x[j] - end_x[i]) ** 2 + (path_y[j] - end_y[i]) ** 2
            if distance < best:
                best, best_index = distance, j
        furthest = max(furthest, best_index)
    return furthest


@pytest.mark.parametrize('seed', range(5))
def test_the_furthest_reached_point_is_nav2s_loop(seed):
    rng = np.random.default_rng(seed)
    path_x = np.cumsum(rng.uniform(0.0, 0.1, 40))
    path_y = np.sin(path_x)
    end_x, end_y = rng.uniform(0.0, 4.0, 300), rng.uniform(-1.0, 1.0, 300)
    path = MppiPath(path_x, path_y, np.zeros(40), None)
    assert furthest_reached_path_point(end_x, end_y, path) == \
        nav2_furthest_reached(end_x, end_y, path_x, path_y)
