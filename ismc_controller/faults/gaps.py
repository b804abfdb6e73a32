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
The gaps a survivor leaves when another node is killed: from its messages' stamps.

A node that publishes at a rate stamps each message when it publishes it (the real-time
plant's odometry: its tick, stamped now; the reference publisher's: its timer), so the largest
difference between consecutive stamps in a window is the largest time its timer or its
``publish()`` did not come round: a writer blocked on a dead reader, a shared-memory port
waiting on a dead listener, an executor stalled.  The stamps are the publisher's clock, so a
reader that lags (the observer, under load) does not make a gap; a message lost on its way
does.  The controller answers each odometry with a command stamped as that odometry: a gap in
its commands' stamps that the odometry does not have is the controller's.

The window's edges count as stamps: a publisher that stops at the kill and never resumes
within the window leaves the gap from its last stamp to the window's end.
"""

from __future__ import annotations

import bisect
from typing import Iterable, List, Optional, Sequence, Tuple

#: The survivors' stamp-gap bound in control periods (0.1 s at 100 Hz).  The stalls a kill
#: caused over shared memory were 33-100 periods (0.33, 0.55, 1.0 s; 2.0 s once before); the
#: loop's own jitter, its nodes on the normal scheduler of a loaded 2-core machine, is 1-3
#: periods (quiet floor 11-14 ms) and once 9 (90 ms, 0.3 s after a kill of the reference
#: publisher: 1 of 100 kills with the topics over UDP, ``make kill-gaps``).
GAP_PERIODS = 10
#: [s] of a kill's window before the kill: what the survivor did unharmed.
BEFORE = 0.25


def largest_gap(stamps: Iterable[int], start: int, end: int) -> Tuple[float, Optional[int]]:
    """
    Return the largest gap [s] between stamps within ``[start, end]`` [ns], and where.

    :param stamps: the publisher's stamps [ns], in any order (duplicates count once).
    :param start: the window's start [ns] (an edge counts as a stamp).
    :param end: the window's end [ns].
    :return: (the gap [s], the stamp [ns] it starts from; ``start`` for an empty window).
    """
    if end <= start:
        raise ValueError(f'an empty window: end {end} <= start {start}')
    inside: List[int] = sorted({s for s in stamps if start <= s <= end})
    points = [start] + inside + [end]
    best, at = 0, start
    for a, b in zip(points, points[1:]):
        if b - a > best:
            best, at = b - a, a
    return best * 1e-9, at


def window_gaps(stamps: Sequence[int], kills: Sequence[int], before: float,
                after: float) -> List[float]:
    """
    Return the largest gap [s] of ``stamps`` around each kill: ``[kill - before, kill + after]``.

    :param stamps: the survivor's stamps [ns], sorted.
    :param kills: the kills' instants on the same clock [ns].
    :param before: [s] of the window before each kill (what the survivor did unharmed).
    :param after: [s] after it.
    """
    gaps = []
    for kill in kills:
        start, end = kill - int(before * 1e9), kill + int(after * 1e9)
        lo, hi = bisect.bisect_left(stamps, start), bisect.bisect_right(stamps, end)
        gaps.append(largest_gap(stamps[lo:hi], start, end)[0])
    return gaps
