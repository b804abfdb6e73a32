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

"""What a run produced (:class:`RunOutcome`) and when its phases ended (:class:`Timeline`)."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import time
from typing import Dict, List, Optional

from ismc_controller.launch import scheduling
from ismc_controller.system.scenarios import Scenario
from sim_plant.report import read_report, REPORT_FILE


@dataclasses.dataclass
class RunOutcome:
    """
    What a run produced.

    :ivar scenario: the scenario as run (run-mode parameters set).
    :ivar metrics: the run's metrics (comparable between runs).
    :ivar wall: wall-clock figures only (run seconds, speed, steps/s).
    :ivar monitor_data: the series the monitor kept, topic → list (and ``arrivals``).
    :ivar failures: what went wrong, one line each.
    :ivar plant_counters: the plant's counters (in-process runs).
    :ivar controller_counters: the controller's counters (in-process runs).
    :ivar work_dir: where logs and the parameters file went (process runs).
    :ivar bag: the recorded bag, if any.
    """

    scenario: Scenario
    metrics: dict
    wall: dict
    monitor_data: dict
    failures: List[str]
    plant_counters: dict = dataclasses.field(default_factory=dict)
    controller_counters: dict = dataclasses.field(default_factory=dict)
    work_dir: Optional[str] = None
    bag: Optional[str] = None
    timeline: Optional['Timeline'] = None

    def to_json(self) -> dict:
        """Return the JSON report: the scenario, metrics, failures, and wall figures apart."""
        report = {'scenario': self.scenario.name, 'metrics': self.metrics,
                  'failures': self.failures, 'wall': self.wall}
        if self.bag is not None:
            report['bag'] = self.bag
        if self.timeline is not None:
            report['timeline'] = self.timeline.marks()
        return report


class Timeline:
    """
    When each phase of a run ended, on the monotonic clock: where a run's wall time goes.

    ``ismc_run`` starts it at its own process's start (:meth:`since_process_start`: the
    interpreter's start-up and imports count), :func:`run_sequence` marks the run's phases,
    and ``ismc_run`` the check.  :meth:`marks` gives each mark's seconds since the origin (in
    ``metrics.json`` as ``timeline``), :meth:`phases` the seconds between consecutive marks.
    """

    #: The marks, in the order a run passes them: mark → (short name of the phase that ends
    #: there, what it holds).
    PHASES = {'peers_started': ('start-up', "imports, this process's participant, the peers "
                                'spawned'),
              'matched': ('peers', 'the peers up and discovered'),
              'plant_started': ('plant start', "the plant node created, or its process's "
                                'start gate opened'),
              'first_sample': ('first step', "the plant's peers found, its first step"),
              'plant_finished': ('stepping', 'the run'),
              # Ctrl-C/SIGTERM: the phase it cut short ends here (else the run's whole time
              # up to it read as the next marked phase, "node stop").
              'interrupted': ('until interrupted', 'the phase a Ctrl-C or SIGTERM ended'),
              'settled': ('last samples', "the monitor's last samples"),
              'nodes_stopped': ('node stop', 'the nodes stopped, their last command '
                                'acknowledged'),
              'stopped': ('recorder stop', 'the recorder and extras stopped, the bag written'),
              'summarised': ('metrics', "metrics; this process's participant closed"),
              'merged': ('bag merge', "the nodes' own bags merged into the run's bag"),
              'checked': ('check', 'the bag checked, the report written')}

    def __init__(self, origin: Optional[float] = None):
        """Start at ``origin`` (a ``time.monotonic()`` value; None: now)."""
        self.origin = time.monotonic() if origin is None else origin
        self._marks: Dict[str, float] = {}
        self._counters: Dict[str, Optional[tuple]] = {}

    @classmethod
    def since_process_start(cls) -> 'Timeline':
        """Start at this process's start (``/proc/self/stat``; now where that is unknown)."""
        try:
            fields = pathlib.Path('/proc/self/stat').read_text().rsplit(')', 1)[1].split()
            started = int(fields[19]) / os.sysconf('SC_CLK_TCK')  # since boot [s]
            age = time.clock_gettime(time.CLOCK_BOOTTIME) - started
            return cls(time.monotonic() - max(0.0, age))
        except (OSError, ValueError, IndexError, AttributeError):
            return cls()

    def mark(self, name: str) -> None:
        """Mark that the phase ending with ``name`` ended now (the first mark of a name holds)."""
        if name not in self._marks:
            self._marks[name] = time.monotonic()
            self._counters[name] = scheduling.cpu_counters()

    def steal_percent(self, start: str, end: str) -> Optional[float]:
        """
        Return the hypervisor's share of the CPU between two marks [%] (None: not both made).

        Over ``first_sample`` → ``plant_finished`` it is the share taken from a real-time
        run's stepping alone, not from its start-up or its stop (``wall['steal_percent']``).
        """
        return scheduling.steal_percent(self._counters.get(start), self._counters.get(end))

    def marks(self) -> Dict[str, float]:
        """Return each mark's seconds since the origin, in the order they were made."""
        return {name: at - self.origin for name, at in self._marks.items()}

    def phases(self) -> Dict[str, float]:
        """Return the seconds of each phase that was marked (from the previous mark)."""
        out, last = {}, 0.0
        for name, at in self.marks().items():   # in the order made: in time order
            out[name] = at - last
            last = at
        return out

    def summary(self) -> str:
        """Return one line: the total and each phase's seconds, by its short name."""
        marks = self.marks()
        total = max(marks.values(), default=0.0)
        parts = [f'{self.PHASES.get(name, (name,))[0]} {seconds:.2f}'
                 for name, seconds in self.phases().items()]
        return f'wall time {total:.2f} s: ' + ', '.join(parts)


def plant_report(work_dir) -> dict:
    """
    Return the figures of the plant's report file in a run's work directory.

    Steps and wall time; in real time what the plant measures in its own process (its
    periods, odometry → command at the robot): the keys of :data:`sim_plant.report.FIGURE_TYPES`,
    read from ``<work_dir>/`` :data:`~sim_plant.report.REPORT_FILE`, which the plant writes
    when its run ends.

    :return: the figures; {} without such a file (no process run, or one that did not end).
    :raises ValueError: if the file is there but is not a plant report.
    """
    return read_report(pathlib.Path(work_dir or '.') / REPORT_FILE)


def path_failures(scenario: Scenario, data: Dict[str, list]) -> List[str]:
    """
    Return why a path run failed its goal, from the controller's ``ismc/path_progress``.

    A run whose controller supervises a path (``path_following``) succeeds only when the last
    state the monitor received is *goal reached* (core/path_supervisor.py): aborted, still
    following, or no feedback at all is a failure, said with the distance and progress then.

    :param scenario: the run's scenario.
    :param data: the monitor's data (``ismc/path_progress``: (stamp, (distance, progress,
        state)) rows).
    :return: one line, or none.
    """
    from ismc_controller.core.path_supervisor import PathState   # noqa: PLC0415 - numpy
    from ismc_controller.system import contract                  # noqa: PLC0415
    if not scenario.path_following.enabled:
        return []
    progress = data.get(contract.PATH_PROGRESS) or []
    if not progress:
        return ['path: the controller published no path feedback (ismc/path_progress): '
                'no reference_path reached it']
    stamp, (distance, fraction, code) = progress[-1]
    state = PathState(round(code))
    if state is PathState.GOAL_REACHED:
        return []
    return [f'path: goal not reached (the last state, at t = {stamp * 1e-9:.3f} s: '
            f'{state.label}, {distance:.3f} m from the goal, {fraction:.0%} along the path; '
            "the controller's log and /diagnostics say why)"]
