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
The plant's end-of-run figures: one summary, as data (a JSON file) and as a line for people.

When a run ends the plant knows what it measured in its own process; a program that wants
those figures reads them as data (STYLE.md, rule 17), never from the ``run finished`` log line,
whose wording is for people and may change.  The figures, the one definition of their keys:

==============================  =====  =============================================  =====
key                             type   meaning                                        unit
==============================  =====  =============================================  =====
``steps``                       int    steps advanced, step 0 to the last             --
``wall_seconds``                float  wall time from step 0 to the last              s
``periods_within_10_percent``   float  real time: share of the odometry periods       1
                                       within 10 % of T (absent in lock-step)
``latency_p50``                 float  real time, once a command came: odometry →     s
                                       the first command after it, median
``latency_p99``                 float  … its 99th percentile                          s
``latency_max``                 float  … its maximum                                  s
``latency_count``               int    … how many such pairs were counted             --
==============================  =====  =============================================  =====

The latency percentiles are the upper edges of their 10-µs bins
(:class:`ismc_controller.core.timing.LatencyHistogram`).  The plant writes the figures to the
file its ``report_file`` parameter names (ismc_run: ``<work_dir>/`` :data:`REPORT_FILE`), once,
when the run ends, atomically (a temporary file in the same folder, then renamed over the
target), so that a plant killed while writing leaves the old file or none, never half of one.

ROS-free: standard library and the core.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import tempfile
from typing import Dict, NamedTuple, Optional, Union

#: The report's file name in a run's work directory (each robot's, in a fleet).
REPORT_FILE = 'sim_plant_report.json'

#: Each figure's key and type (the table above); a report holds a subset of them.
FIGURE_TYPES: Dict[str, type] = {
    'steps': int, 'wall_seconds': float, 'periods_within_10_percent': float,
    'latency_p50': float, 'latency_p99': float, 'latency_max': float, 'latency_count': int}

#: The share of the periods within 10 % below which the rate counts as not held.
RATE_HELD_SHARE = 0.99


class LatencyFigures(NamedTuple):
    """Odometry → the first command after it, at the plant [s]; ``count`` pairs."""

    p50: float
    p99: float
    maximum: float
    count: int


class RunSummary(NamedTuple):
    """
    What the plant measured over one run.

    :ivar steps: steps advanced.
    :ivar simulated_seconds: plant time covered [s].
    :ivar wall_seconds: wall time from step 0 to the last [s].
    :ivar missed_steps: lock-step steps that proceeded without their command.
    :ivar period: the odometry period T [s].
    :ivar periods_within_10_percent: real time: the share of periods within 10 % of T; None
        in lock-step or before a period.
    :ivar latency: real time: odometry → command at the plant; None before a command.
    """

    steps: int
    simulated_seconds: float
    wall_seconds: float
    missed_steps: int
    period: float
    periods_within_10_percent: Optional[float] = None
    latency: Optional[LatencyFigures] = None

    def figures(self) -> Dict[str, Union[int, float]]:
        """Return the figures by the keys of :data:`FIGURE_TYPES` (those that apply)."""
        figures: Dict[str, Union[int, float]] = {'steps': self.steps,
                                                 'wall_seconds': self.wall_seconds}
        if self.periods_within_10_percent is not None:
            figures['periods_within_10_percent'] = self.periods_within_10_percent
            if self.latency is not None:
                figures.update(latency_p50=self.latency.p50, latency_p99=self.latency.p99,
                               latency_max=self.latency.maximum, latency_count=self.latency.count)
        return figures

    def line(self) -> str:
        """Return the ``run finished`` log text (for people: its wording may change)."""
        wall = self.wall_seconds
        speed = self.simulated_seconds / wall if wall > 0 else float('inf')
        held = ''
        if self.periods_within_10_percent is not None:
            within = self.periods_within_10_percent
            held = (f'; {100 * within:.1f} % of the odometry periods within 10 % of '
                    f'{self.period * 1e3:g} ms'
                    + ('' if within >= RATE_HELD_SHARE else ' — the rate was NOT held'))
            if self.latency is not None:
                held += (f'; odometry → command at the plant p50 {self.latency.p50 * 1e3:.2f} '
                         f'ms, p99 {self.latency.p99 * 1e3:.2f} ms, max '
                         f'{self.latency.maximum * 1e3:.2f} ms ({self.latency.count} commands)')
        return (f'run finished: {self.steps} steps, {self.simulated_seconds:g} s simulated in '
                f'{wall:.2f} s wall ({speed:.1f}× real time), {self.missed_steps} missed{held}')


def write_report(path: Union[str, os.PathLike], figures: Dict[str, Union[int, float]]) -> None:
    """
    Write the figures to ``path`` as a JSON object, atomically.

    :param path: the report file; its folder must exist.
    :param figures: as :meth:`RunSummary.figures` returns them.
    :raises OSError: if the file cannot be written (no temporary file is left behind).
    """
    target = pathlib.Path(path)
    descriptor, temporary = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                                             dir=target.parent)
    try:
        with os.fdopen(descriptor, 'w', encoding='utf-8') as handle:
            json.dump(figures, handle, indent=1, sort_keys=True)
            handle.write('\n')
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, target)
    except BaseException:
        pathlib.Path(temporary).unlink(missing_ok=True)
        raise


def read_report(path: Union[str, os.PathLike]) -> Dict[str, Union[int, float]]:
    """
    Return the figures of a plant's report file.

    :param path: the report file.
    :return: the figures (keys of :data:`FIGURE_TYPES`); {} if there is no such file (the
        plant did not finish its run, or was not asked for a report).
    :raises ValueError: naming the file, if it is not a report: not JSON, not an object, an
        unknown key or a value of the wrong type.
    """
    try:
        text = pathlib.Path(path).read_text(encoding='utf-8')
    except FileNotFoundError:
        return {}
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise ValueError(f'{path}: not a plant report (invalid JSON: {exc})') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: not a plant report (a JSON object expected, got '
                         f'{type(data).__name__})')
    figures: Dict[str, Union[int, float]] = {}
    for key, value in data.items():
        kind = FIGURE_TYPES.get(key)
        if kind is None:
            raise ValueError(f'{path}: not a plant report (unknown figure {key!r})')
        numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not numeric or (kind is int and not isinstance(value, int)) \
                or not math.isfinite(value):
            raise ValueError(f'{path}: figure {key!r} must be a finite {kind.__name__}, got '
                             f'{value!r}')
        figures[key] = kind(value)
    return figures
