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
Unit tier: one sample of a timed path (core.path_timing, PathTrajectory.sample).

The reference node and the simulation sample the path once per control step, so
``sample(t)`` runs in plain floats (bisect for the piece, the same operations as
``sample_many`` on it).  It must give ``sample_many``'s row to 1e-12 everywhere — timed and
untimed paths, inside pieces, at knots, before the start and after the end — and cost at
most 30 µs, growing like log n.
"""

import math
from pathlib import Path
import time

from ismc_controller.core.path_input import check_points
from ismc_controller.core.path_timing import (PathTimingParams, splice, time_path,
                                              trajectory_from_points)
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.system.path_files import load_path_file
import numpy as np
import pytest

PATHS = Path(__file__).resolve().parents[1] / 'config' / 'paths'
LIMITS = PathTimingParams()
SHIPPED = ('paper_circle_timed.csv', 'warehouse.yaml', 'slalom.csv')
AGREEMENT = 1e-12           # the scalar path against sample_many [m, rad, m/s, rad/s]
BUDGET_US = 30.0            # one sample [µs] of CPU time, the best batch


def shipped(name):
    return trajectory_from_points(load_path_file(PATHS / name), LIMITS)


def spliced():
    """Return a path replaced at a corner of the warehouse route, mid-motion (at speed)."""
    route = shipped('warehouse.yaml')
    now = route.sample(14.0)
    return splice(now, [now.x + 3.0, now.x + 3.0, now.x + 6.0],
                  [now.y, now.y + 3.0, now.y + 3.0], LIMITS)


def probe_times(trajectory):
    """Return times inside pieces, exactly at every knot, and outside the span each side."""
    knots = trajectory.arrays.t
    inside = np.linspace(trajectory.start_time, trajectory.end_time, 2001)
    return np.concatenate(([trajectory.start_time - 1.0, trajectory.end_time + 1.0],
                           knots[::max(1, len(knots) // 200)], knots[-1:], inside))


@pytest.mark.parametrize('build', [*(lambda name=name: shipped(name) for name in SHIPPED),
                                   spliced],
                         ids=[*SHIPPED, 'spliced'])
def test_one_sample_is_the_row_of_sample_many(build):
    trajectory = build()
    times = probe_times(trajectory)
    rows = trajectory.sample_many(times)
    singles = np.array([trajectory.sample(float(t)) for t in times])
    assert singles.shape == rows.shape
    np.testing.assert_allclose(singles, rows, rtol=0, atol=AGREEMENT)
    sample = trajectory.sample(float(times[-1]))
    assert isinstance(sample, ReferenceSample)
    assert all(type(value) is float for value in sample)


def test_outside_the_span_the_sample_holds_the_end_poses_at_rest():
    trajectory = shipped('warehouse.yaml')
    before = trajectory.sample(trajectory.start_time - 5.0)
    after = trajectory.sample(trajectory.end_time + 5.0)
    assert (before.v, before.w, after.v, after.w) == (0.0, 0.0, 0.0, 0.0)
    assert before[:3] == trajectory.sample(trajectory.start_time)[:3]
    goal = trajectory.goal
    assert after[:3] == pytest.approx((goal.x, goal.y, goal.theta), abs=AGREEMENT)


@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_a_non_finite_time_is_refused(value):
    with pytest.raises(ValueError, match='finite'):
        shipped('slalom.csv').sample(value)


def best_microseconds(trajectory, count=2000, batch=100):
    """
    Return the least mean cost of one sample over batches across the span [µs].

    The cost is this thread's CPU time (``time.thread_time``), so that a busy machine, which
    takes the CPU away between samples, does not count; the best batch is the code's cost.
    """
    times = np.linspace(trajectory.start_time, trajectory.end_time, count).tolist()
    best = math.inf
    for _ in range(3):
        for first in range(0, count, batch):
            chunk = times[first:first + batch]
            start = time.thread_time()
            for t in chunk:
                trajectory.sample(t)
            best = min(best, (time.thread_time() - start) / len(chunk) * 1e6)
    return best


@pytest.mark.parametrize('name', SHIPPED)
def test_one_sample_costs_at_most_30_microseconds(name):
    trajectory = shipped(name)
    cost = best_microseconds(trajectory)
    assert cost <= BUDGET_US, f'{name}: {cost:.1f} µs per sample'
    # and the scalar path is what runs: sample_many on one time costs tens of times more
    start = time.thread_time()
    for t in np.linspace(trajectory.start_time, trajectory.end_time, 50):
        trajectory.sample_many([t])
    assert (time.thread_time() - start) / 50 * 1e6 > 3.0 * cost


def test_the_cost_of_a_sample_grows_like_log_n():
    short = time_path(check_points([0.0, 20.0], [0.0, 0.0]), LIMITS)       # ~400 knots
    long = time_path(check_points([0.0, 2000.0], [0.0, 0.0]), LIMITS)     # ~40 000 knots
    assert len(long.arrays.t) > 90 * len(short.arrays.t)
    ratio = best_microseconds(long) / best_microseconds(short)
    assert ratio <= 2.0, f'100x the knots cost {ratio:.2f}x per sample'
