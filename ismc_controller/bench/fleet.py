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

"""The fleet-scale figure: robots as processes on one DDS graph, 1 to 16, their step rates."""

from __future__ import annotations

import tempfile
from typing import List, Sequence

from ismc_controller.launch.fleet import run_fleet


def bench_fleet_scale(duration: float = 5.0, sizes: Sequence[int] = (1, 2, 4, 8, 16),
                      scenario_name: str = 'paper_b', timeout: float = 300.0) -> List[str]:
    """
    ``make bench``'s scale figure: lock-step steps/s of a fleet against its size N.

    Each fleet runs as processes (three per robot, one monitor per robot in this process, no
    recorder), every robot ``scenario_name`` for ``duration`` s.  The figure is the fleet's
    rate from its first command to its last (:func:`active_rate`; the plants start one
    process after the other, so at large N the robots overlap only partly — "all running" is
    the rate while every robot ran, :func:`concurrent_rate`, when there was such a time), and
    its ratio to N times the single robot's rate measured in the same call: 1 would be
    perfect scaling; on a machine with C cores it cannot stay near 1 beyond the N whose 3N
    processes keep C cores busy.

    :param timeout: the wall-clock limit of each fleet's run [s] (a fleet whose robots do not
        all finish is a row with its failure, not a bench that hangs).
    :return: the printed lines (a table).
    """
    from ismc_controller.system.fleet import fleet_of
    from ismc_controller.system.scenarios import presets
    scenario = presets()[scenario_name].replace(plant={'duration': duration})
    rows, single = [], None
    with tempfile.TemporaryDirectory() as directory:
        for count in sizes:
            outcome = run_fleet(fleet_of(scenario, count), work_dir=f'{directory}/n{count}',
                                timeout=timeout)
            failed = outcome.failures + [f for _, o in outcome.robots for f in o.failures]
            missed = sum(o.metrics.get('missed_steps', 0) for _, o in outcome.robots)
            rate = outcome.wall.get('active_steps_per_second')
            if count == 1:
                single = rate
            ratio = rate / (count * single) if rate and single else None
            rows.append((count, rate, outcome.wall.get('concurrent_steps_per_second'), ratio,
                         outcome.wall['run_seconds'], missed, '; '.join(failed)[:70]))
    lines = [f'fleet scale: {scenario_name}, {duration:g} s per robot, lock-step, 3 processes '
             'per robot, each robot on its own clock',
             '  robots  fleet steps/s  per robot  all running  of N x single  wall [s]  '
             'missed  failures']
    nan = float('nan')
    for count, rate, together, ratio, wall, missed, failed in rows:
        lines.append(f'  {count:6d}  {rate or nan:13.0f}  {(rate or nan) / count:9.0f}  '
                     f'{together or nan:11.0f}  {ratio if ratio is not None else nan:13.2f}  '
                     f'{wall:8.1f}  {missed:6d}  {failed or "-"}')
    return lines
