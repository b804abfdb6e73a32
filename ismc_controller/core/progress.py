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
Progress of long work on a terminal: steps done, the share, the time left; silent when piped.

``Progress(total, 'run').update(done)`` rewrites one line on the stream (``\r``), at most
every ``min_interval`` seconds; ``close()`` ends the line.  It writes only when the stream is
a terminal (``isatty()``), so a tool whose output goes to a file, a pipe or a CI log prints
nothing extra.  The time left is the elapsed time scaled by the steps still to do (a run that
goes at a constant pace).  Standard library only.
"""

from __future__ import annotations

import sys
import time
from typing import Callable, Optional, TextIO


def format_seconds(value: float) -> str:
    """:return: ``42 s``, ``3 min 05 s`` or ``2 h 01 min``."""
    value = max(0.0, value)
    if value < 60.0:
        return f'{value:.0f} s'
    minutes, seconds = divmod(int(round(value)), 60)
    if minutes < 60:
        return f'{minutes} min {seconds:02d} s'
    hours, minutes = divmod(minutes, 60)
    return f'{hours} h {minutes:02d} min'


class Progress:
    """One self-rewriting progress line (see the module docstring)."""

    def __init__(self, total: int, label: str, unit: str = 'steps',
                 stream: Optional[TextIO] = None, min_interval: float = 0.25,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """
        Start counting now.

        :param total: steps to do (> 0 for a share and a time left).
        :param label: what is being done (``run``, ``paper_b``).
        :param unit: what a step is.
        :param stream: where to write (default ``sys.stderr``).
        :param min_interval: the least time between two writes [s].
        :param clock: the monotonic clock [s] (tests pass their own).
        """
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, 'isatty', None)
        self.enabled = bool(isatty and isatty())
        self.total, self.label, self.unit = int(total), label, unit
        self._clock, self._min_interval = clock, float(min_interval)
        self._start = clock()
        self._last: Optional[float] = None
        self._width = 0

    def line(self, done: int) -> str:
        r""":return: the progress line for ``done`` steps (without ``\r``)."""
        elapsed = self._clock() - self._start
        text = f'{self.label}: {done}/{self.total} {self.unit}' if self.total > 0 \
            else f'{self.label}: {done} {self.unit}'
        if self.total > 0:
            text += f' ({100.0 * min(done, self.total) / self.total:.0f} %)'
        text += f', {format_seconds(elapsed)}'
        if 0 < done < self.total and elapsed > 0:
            text += f', about {format_seconds(elapsed * (self.total - done) / done)} left'
        return text

    def update(self, done: int) -> None:
        """Show ``done`` steps (if on a terminal and the last write is old enough)."""
        if not self.enabled:
            return
        now = self._clock()
        if self._last is not None and now - self._last < self._min_interval:
            return
        self._last = now
        text = self.line(done)
        self.stream.write('\r' + text.ljust(self._width))
        self.stream.flush()
        self._width = len(text)

    def close(self) -> None:
        """Clear the line (again: nothing)."""
        if self.enabled and self._width:
            self.stream.write('\r' + ' ' * self._width + '\r')
            self.stream.flush()
            self._width = 0
