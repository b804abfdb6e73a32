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
"""

import pathlib
from typing import Callable, TypeVar
import warnings

import pytest

T = TypeVar('T')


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
    try:
        return attempt(directory)
    except (AssertionError, pytest.fail.Exception) as failure:
        first = f'{type(failure).__name__}: {failure}'
    again = directory / 'again'
    again.mkdir(exist_ok=True)
    try:
        result = attempt(again)
    except (AssertionError, pytest.fail.Exception) as failure:
        pytest.fail(f'{label}: failed twice (a regression, not a stall).\n'
                    f'--- first run:\n{first}\n--- second run:\n'
                    f'{type(failure).__name__}: {failure}')
    warnings.warn(TimingRetryWarning(f'{label}: the first run failed, the second held. '
                                     f'First run:\n{first}'))
    return result
