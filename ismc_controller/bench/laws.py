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
The benchmark's figure of the tracking laws: µs per control step of each, against ISMC's.

``law_steps`` (registered in :data:`ismc_controller.bench.suite.FIGURES` when this module is
imported, as ``make bench`` does): every law of :data:`~ismc_controller.core.peer_laws.LAWS`
stepped through :class:`~ismc_controller.core.node_law.NodeLaw` — what the controller node
calls — on the same inputs, the poses and references of a ROS-free case (b) run (the
look-ahead laws with the curve itself as the path ahead), each at its defaults: MPPI at Nav2
Jazzy's batch (1000) and horizon (56 × 0.05 s).  One row per law: the best of a few repeats
[µs/step], the ISMC step of the same run as baseline.  MPPI's row has a target: a step within
50 ms, the period of Nav2's ``controller_frequency`` (20 Hz) it is designed for; the others
are context.
"""

from __future__ import annotations

import time
from typing import List

from ismc_controller.bench.suite import Bench, control_inputs, figure, Row, row

#: MPPI's budget per step [µs]: the period of Nav2's controller_server at 20 Hz.
MPPI_BUDGET_US = 50_000.0


def step_times(count: int, repeats: int, mppi_count: int) -> dict:
    """
    Return law name → the best µs per step over ``repeats`` passes of the same inputs.

    :param count: steps per pass (ISMC, Kanayama, pure pursuit, RPP).
    :param repeats: passes per law.
    :param mppi_count: steps per pass of MPPI (a step costs milliseconds).
    """
    from ismc_controller.core.control_law import ControllerParams
    from ismc_controller.core.law_interface import ReferenceWindow
    from ismc_controller.core.node_law import NodeLaw
    from ismc_controller.core.peer_laws import LAWS
    from ismc_controller.system.references import build_trajectory
    scenario, inputs = control_inputs(count)
    trajectory = build_trajectory(scenario.trajectory)
    times = [k / scenario.plant.odom_rate for k in range(len(inputs))]
    best = {}
    for name in LAWS:
        steps = inputs[:mppi_count] if name == 'mppi' else inputs
        law = NodeLaw(ControllerParams(law=name))
        windows = [ReferenceWindow(trajectory, t) if law.looks_ahead else None
                   for t in times[:len(steps)]]
        result = float('inf')
        for _ in range(repeats):
            law.reset()
            start = time.perf_counter()
            for (pose, sample, dt), window in zip(steps, windows):
                law.step(pose, sample, dt, window)
            result = min(result, (time.perf_counter() - start) / len(steps) * 1e6)
        best[name] = result
    return best


@figure('law_steps')
def law_steps(bench: Bench) -> List[Row]:
    """µs per control step of each law against the ISMC step (module docstring)."""
    best = step_times(500 if bench.quick else 2000, 3 if bench.quick else 5,
                      20 if bench.quick else 100)
    rows = []
    for name, value in best.items():
        target = ('value', '<', MPPI_BUDGET_US) if name == 'mppi' else None
        rows.append(row(f'law_step_{name}', value, 'us/step', 'law_step_ismc', best['ismc'],
                        target))
    return rows
