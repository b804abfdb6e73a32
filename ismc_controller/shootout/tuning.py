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

r"""
Each law tuned once, on the tuning set only: a small grid over its key gains, one score.

The grids (1–3 key gains per law; the first point of each is the law's defaults):

==========================  ===========================================================
law                         grid
==========================  ===========================================================
``ismc``                    (kx, kθ) scaled by {1, 0.5, 2} × ky ∈ {5, 2.5, 10} ×
                            (M1 = M2, φ) ∈ {(3, 0), (3, 0.05), (6, 0.05)}: the nominal
                            gains as Kanayama's, the switching gain and boundary layer
``kanayama``                (kx, kθ) scaled by {1, 0.5, 2} × ky ∈ {5, 2.5, 10}
``pure_pursuit``            lookahead_dist ∈ {0.6, 0.3, 1.0, 1.5} m ×
                            max_robot_pose_search_dist ∈ {1.5, 5} m
``regulated_pure_pursuit``  the same
``mppi``                    prune_distance ∈ {1.5, 4} m × max_robot_pose_search_dist ∈
                            {1.5, 5} m × PathAlignCritic weight ∈ {10, 30}
==========================  ===========================================================

The search distance is on the grid because the look-ahead laws read the path within it of
the reference's present point: a robot that lags the timed reference by more (they drive at
vr and never catch up an along-track loss) loses the path.  MPPI's prune distance because
Nav2's 1.5 m is under a second of path at the paper's 2 m/s, while its horizon is 2.8 s.

The score of a grid point (lower is better), over the tuning cases
(:func:`~ismc_controller.shootout.conditions.tuning_cases`):

    score = mean(cross_track_rms) + 0.1·mean(heading_rms) + 1.0·(1 − success rate)

[m, with the heading in rad weighted so that 0.1 rad counts as 1 cm, a failed run as 1 m].
Ties go to the earlier point of the grid (the defaults come first where they are a point).
The chosen values go into ``summary.json`` (``tuned``) and the table's ``params`` column.

ROS-free: the standard library.
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Dict, List, Mapping, Sequence

#: The heading's weight in the score [m/rad] and a failed run's [m].
HEADING_WEIGHT, FAILURE_WEIGHT = 0.1, 1.0


def _grid(**axes: Sequence[Any]) -> List[Dict[str, Any]]:
    names = list(axes)
    return [dict(zip(names, values)) for values in itertools.product(*axes.values())]


def grids() -> Dict[str, List[Dict[str, Any]]]:
    """Return law name → its grid points (each a mapping of parameter overrides)."""
    nominal = [{'kx': 10.0 * scale, 'k_theta': 10.0 * scale, 'ky': ky}
               for scale, ky in itertools.product((1.0, 0.5, 2.0), (5.0, 2.5, 10.0))]
    ismc = [dict(point, m1=m, m2=m, phi=phi) for point in nominal
            for m, phi in ((3.0, 0.0), (3.0, 0.05), (6.0, 0.05))]
    kanayama = [dict(point) for point in nominal]
    lookahead = _grid(lookahead_dist=(0.6, 0.3, 1.0, 1.5),
                      max_robot_pose_search_dist=(1.5, 5.0))
    mppi = _grid(prune_distance=(1.5, 4.0), max_robot_pose_search_dist=(1.5, 5.0),
                 path_align_critic_cost_weight=(10.0, 30.0))
    return {'ismc': ismc, 'kanayama': kanayama, 'pure_pursuit': lookahead,
            'regulated_pure_pursuit': [dict(point) for point in lookahead], 'mppi': mppi}


def score(rows: Sequence[Mapping[str, float]]) -> float:
    """
    Return the tuning score of one grid point's runs (module docstring).

    :param rows: the metrics of its runs on the tuning set.
    :return: the score; inf if a figure is not finite.
    """
    if not rows:
        return math.inf
    cross = [float(row['cross_track_rms']) for row in rows]
    heading = [float(row['heading_rms']) for row in rows]
    if not all(math.isfinite(value) for value in cross + heading):
        return math.inf
    success = sum(float(row['success']) for row in rows) / len(rows)
    return (sum(cross) / len(cross) + HEADING_WEIGHT * sum(heading) / len(heading)
            + FAILURE_WEIGHT * (1.0 - success))


def choose(points: Sequence[Mapping[str, Any]], scores: Sequence[float]) -> int:
    """
    Return the index of the best point: the lowest score, the first on ties.

    :param points: the grid.
    :param scores: their scores.
    :return: the index.
    """
    best = 0
    for index, value in enumerate(scores):
        if value < scores[best]:
            best = index
    return best
