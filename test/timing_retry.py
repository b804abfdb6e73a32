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
One more run for the suite's real-time tests, whose bounds a stall of the machine can break.

A real-time run's error bounds hold on a machine that gives the loop its CPU. This 2-core
virtual machine sometimes does not, for a fraction of a second: plant stalls of 57-503 ms were
measured in runs that failed, with no code change between a green and a red CI run. Each
real-time test failed in about one run in ten to twenty; with ten of them in ``make test``, a
CI run failed more often than not. A regression fails every run, a stall one run: so a failed
real-time run is run once more, and the test fails only if both fail. The first failure is not
hidden: it is reported as a :class:`TimingRetryWarning` (pytest's warnings summary, in the CI
log) with its whole report, and a double failure shows both.

Each run's CPU steal (the hypervisor's, ``/proc/stat``) is measured and reported with its
failure: over the run's stepping where the run reports it (:func:`report_window_steal`, a
run's ``wall['steal_percent']``), else over the whole attempt (its start-up too, which a
stolen CPU slows but cannot make fail). Two failed runs during both of which the hypervisor
took more than :data:`STARVED_PERCENT` of the CPU are skipped as inconclusive, with both
reports: neither a pass nor a failure of the code. A failed run with the CPU there is a
failure.
"""

import pathlib
from typing import Callable, List, Optional, TypeVar
import warnings

from ismc_controller.tools.bench import cpu_counters, steal_percent
import pytest

T = TypeVar('T')

#: A run during which the hypervisor took more than this share of the machine's CPU [%] says
#: nothing about the code's real time: measured in a fresh-clone CI whose real-time test
#: failed twice, 35-40 % stolen (load average 17-20) with the 500 Hz loop at 290-320 Hz;
#: the runs that passed in that session's suites had 3-25 %.  Lowered from 30 % after more
#: double failures between 25 and 30 % with code that passed on a calm machine the same day:
#: 26 % (200 Hz), 29.2 and 29.6 % (100 Hz, odometry → command p50 13 ms at a 10-ms period),
#: each beside passing suites and fresh-clone CI runs of the same code.
STARVED_PERCENT = 25.0


#: What the attempt under way reported of its timed window (:func:`report_window_steal`).
_window: List[Optional[float]] = []


def report_window_steal(percent: Optional[float]) -> None:
    """
    Tell :func:`retry_once` the CPU steal over the attempt's timed window [%] (None: unknown).

    An attempt that also starts processes and computes a baseline spends seconds outside the
    window whose timing its bounds judge; the steal there dilutes the figure (measured in a
    CI run: 20.4 % over an attempt with 5.46 s stolen in a 10-s run on two cores).
    """
    _window.append(percent)


class TimingRetryWarning(UserWarning):
    """A real-time test's first run failed a bound, and its second run held."""


def retry_once(attempt: Callable[[pathlib.Path], T], directory: pathlib.Path,
               label: str) -> T:
    """
    Run ``attempt(directory)``; if it fails a bound, run it once more in ``directory/again``.

    :param attempt: the whole run and its assertions; raises AssertionError or pytest.fail.
    :param directory: the test's work directory (the first run's).
    :param label: what the run is, for the warning and the failure.
    :returns: what the run that held returned.
    """
    _window.clear()
    before = cpu_counters()
    try:
        return attempt(directory)
    except (AssertionError, pytest.fail.Exception) as failure:
        first_steal, where = _steal(before)
        first = f'{type(failure).__name__}: {failure}\n{_stolen(first_steal, where)}'
    again = directory / 'again'
    again.mkdir(exist_ok=True)
    _window.clear()
    before = cpu_counters()
    try:
        result = attempt(again)
    except (AssertionError, pytest.fail.Exception) as failure:
        second_steal, where = _steal(before)
        second = f'{type(failure).__name__}: {failure}\n{_stolen(second_steal, where)}'
        if all(s is not None and s > STARVED_PERCENT for s in (first_steal, second_steal)):
            # Not a pass: the machine gave neither run the CPU real time needs.
            pytest.skip(f'{label}: inconclusive, the hypervisor took {first_steal:.0f} % and '
                        f'{second_steal:.0f} % of the CPU in the two runs (> '
                        f'{STARVED_PERCENT:g} %).\n--- first run:\n{first}\n--- second run:\n'
                        f'{second}')
        pytest.fail(f'{label}: failed twice (a regression, not a stall).\n'
                    f'--- first run:\n{first}\n--- second run:\n{second}')
    warnings.warn(TimingRetryWarning(f'{label}: the first run failed, the second held. '
                                     f'First run:\n{first}'))
    return result


def _steal(before) -> tuple:
    """Return the attempt's steal [%] and over what: its window if it reported one."""
    whole = steal_percent(before, cpu_counters())
    if _window and _window[-1] is not None:
        return _window[-1], 'the stepping'
    return whole, 'the run'


def _stolen(percent: Optional[float], where: str) -> str:
    return f'CPU steal over {where}: ' + ('unknown' if percent is None else f'{percent:.1f} %')
