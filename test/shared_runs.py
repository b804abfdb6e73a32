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
Runs that several test files read, made once per test session (``conftest.py``'s fixtures).

A run of node processes with DDS discovery costs seconds of the suite's budget; files that
only read the same run's bag and logs share it.  A test that changes what a run left copies
it first (into its ``tmp_path``): the run is the session's, every later reader sees it.

- :func:`record_lockstep_run`: case (b) for 2 s in lock-step, the three node processes plus
  the recorder node (``run_processes(..., record=BAG)``), as ``test_recording.py`` and the
  recorder's half of ``test_own_bag.py`` ran it each for itself before.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any

from ismc_controller.system.scenarios import presets, Scenario

LOCKSTEP_DURATION = 2.0   # [s] simulated: 401 steps of case (b) at 200 Hz


@dataclasses.dataclass(frozen=True)
class RecordedRun:
    """
    A recorded run of node processes.

    :ivar scenario: the scenario as given to the runner.
    :ivar bag: the run's bag (``.mcap``), written by the recorder node.
    :ivar outcome: the runner's outcome (``work_dir`` holds the nodes' logs).
    """

    scenario: Scenario
    bag: pathlib.Path
    outcome: Any


def record_lockstep_run(directory: pathlib.Path) -> RecordedRun:
    """
    Run case (b) for 2 s in lock-step, three node processes plus a recorder; assert it passed.

    :param directory: where the run's ``logs`` directory and ``run.mcap`` go.
    :return: the run.
    """
    from ismc_controller.launch.runner import run_processes
    scenario = presets()['paper_b'].replace(plant={'duration': LOCKSTEP_DURATION})
    bag = directory / 'run.mcap'
    outcome = run_processes(scenario, work_dir=directory / 'logs', record=bag, timeout=300)
    assert not outcome.failures, outcome.failures
    return RecordedRun(scenario, bag, outcome)
