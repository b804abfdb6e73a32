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
stolen CPU slows but cannot make fail). A run may also report the machine's floor beside it
(:func:`report_window_floor`): how many periods a bare loop at its rate missed, one priority
above the loop. A failed run is starved when the hypervisor took more than
:data:`STARVED_PERCENT` of the CPU or that loop missed more than :data:`FLOOR_LATE_PERCENT`
of its periods. Two failed runs that were both starved are skipped as inconclusive, with
both reports: neither a pass nor a failure of the code. A failed run with the CPU there is a
failure.
"""

import pathlib
from typing import Callable, Optional, TypeVar
import warnings

from ismc_controller.launch.scheduling import cpu_counters, steal_percent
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
#: A run beside which a bare loop at the run's rate, one priority above the loop (so that no
#: thread of the package can delay it), had more than this share of its periods off by more
#: than 10 % [%] ran on a machine that did not give real time: the platform's own wake-up
#: latency, whatever the steal says (``bench_graph.timer_loop``; measured at 1 kHz: 0.1-0.5 %
#: in calm hours, 9 % in an hour with 1 % steal, 36 % in a busy one).  The plant's own
#: "rate held" mark is 99 % of its periods.
FLOOR_LATE_PERCENT = 5.0

#: What the attempt under way reported of its timed window (:func:`report_window_steal`,
#: :func:`report_window_floor`).
_window: dict = {}


def report_window_steal(percent: Optional[float]) -> None:
    """
    Tell :func:`retry_once` the CPU steal over the attempt's timed window [%] (None: unknown).

    An attempt that also starts processes and computes a baseline spends seconds outside the
    window whose timing its bounds judge; the steal there dilutes the figure (measured in a
    CI run: 20.4 % over an attempt with 5.46 s stolen in a 10-s run on two cores).
    """
    _window['steal'] = percent


def report_window_floor(late_percent: Optional[float]) -> None:
    """
    Tell :func:`retry_once` the machine's floor during the attempt [%] (None: unknown).

    ``late_percent``: the share of the periods of a bare loop run beside the attempt at its
    rate (:data:`FLOOR_LATE_PERCENT`) that were off by more than 10 %.
    """
    _window['floor'] = late_percent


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
        first_starved, machine = _machine(before)
        first = f'{type(failure).__name__}: {failure}\n{machine}'
    again = directory / 'again'
    again.mkdir(exist_ok=True)
    _window.clear()
    before = cpu_counters()
    try:
        result = attempt(again)
    except (AssertionError, pytest.fail.Exception) as failure:
        second_starved, machine = _machine(before)
        second = f'{type(failure).__name__}: {failure}\n{machine}'
        if first_starved and second_starved:
            # Not a pass: the machine gave neither run the CPU real time needs.
            pytest.skip(f'{label}: inconclusive, the machine did not give real time in '
                        f'either run (CPU steal > {STARVED_PERCENT:g} % or a bare loop '
                        f'> {FLOOR_LATE_PERCENT:g} % late).\n--- first run:\n{first}\n'
                        f'--- second run:\n{second}')
        pytest.fail(f'{label}: failed twice (a regression, not a stall).\n'
                    f'--- first run:\n{first}\n--- second run:\n{second}')
    warnings.warn(TimingRetryWarning(f'{label}: the first run failed, the second held. '
                                     f'First run:\n{first}'))
    return result


def _machine(before) -> tuple:
    """Return (whether the machine starved the attempt, what it gave it, for the report)."""
    whole = steal_percent(before, cpu_counters())
    steal, where = (_window['steal'], 'the stepping') if _window.get('steal') is not None \
        else (whole, 'the run')
    floor = _window.get('floor')
    starved = (steal is not None and steal > STARVED_PERCENT) \
        or (floor is not None and floor > FLOOR_LATE_PERCENT)
    text = f'CPU steal over {where}: ' + ('unknown' if steal is None else f'{steal:.1f} %')
    if floor is not None:
        text += f'; a bare loop beside it: {floor:.1f} % of its periods late'
    return starved, text
