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
A degraded link between two hosts, in real time: a one-way delay and Bernoulli loss, ROS-free.

The real-time counterpart of :mod:`ismc_controller.core.faults` (whose paths count in
lock-step periods).  This kernel has no ``netem`` queueing discipline, so the link relay
(:mod:`ismc_controller.ros.link_relay`) stands in for the degraded network between the robot
(the plant) and the controller's host: every message that crosses it — ``odom`` and
``sim_plant/applied_cmd`` towards the controller, ``cmd_vel`` towards the robot — goes through
one :class:`DelayLine` per direction and topic.

A message handed in at wall time t_in (steady clock, ns) is

* **lost** with probability p (``loss_probability``): one uniform draw u ∈ [0, 1) per message
  from the line's own stream, lost iff u < p — so the schedule of one line is a pure function
  of (seed, line index, message index), whatever the timing;
* otherwise **delivered** at t_out = t_in + d (``delay`` [s]), unchanged (its stamp too: the
  receiver sees the age d on arrival, as over a slow network).

With one constant d per line, deliveries keep the order of arrival (no reordering: a network
with a queue does not reorder either).  Over a closed loop the round trip adds 2·d to the
odometry-to-command latency; the controller measures the odometry's age on arrival (d plus
the transport) but not the command path's d, which only ``command_transport`` can tell it
(:mod:`ismc_controller.core.latency`).

Symbols: d ↔ ``delay`` [s], p ↔ ``loss_probability`` [1], stream ``default_rng([seed, i])``
for line i (:data:`LINES`).

Standard library and numpy only.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Any, Deque, List, Optional, Tuple

from ismc_controller.core.parameters import spec
import numpy as np

#: The lines of the link, in stream order (the index is part of each line's seed).
LINES = ('odom', 'cmd_vel', 'applied_cmd')


@dataclasses.dataclass(frozen=True)
class LinkParams:
    """The degraded link: one-way delay and loss, the same both ways."""

    delay: float = spec(0.0, 'One-way delay of every message crossing the link (wall clock).',
                        's', minimum=0.0, maximum=10.0)
    loss_probability: float = spec(0.0, 'Probability that a message crossing the link is lost '
                                   '(independent per message).', minimum=0.0, maximum=1.0)
    seed: int = spec(0, 'Seed of the loss draws (line i draws from default_rng([seed, i])).',
                     minimum=0, maximum=2 ** 63 - 1)


@dataclasses.dataclass(frozen=True)
class LinkRelayNodeParams:
    """ROS-side options of the link relay node."""

    report_file: str = spec('', "Write the lines' counters (sent, lost, delivered, in flight) "
                            'to this JSON file on shutdown, atomically (the link runs set '
                            '<work_dir>/link_relay_report.json); empty: none.')


class DelayLine:
    """
    One direction of the link for one topic: a time-ordered queue with seeded loss.

    :param delay_ns: the one-way delay d [ns] (≥ 0).
    :param loss_probability: p ∈ [0, 1].
    :param rng: the line's own generator (one draw per message handed in).
    :raises ValueError: for a negative delay or p outside [0, 1].
    """

    def __init__(self, delay_ns: int, loss_probability: float,
                 rng: np.random.Generator) -> None:
        """Check the figures; the line starts empty."""
        if delay_ns < 0:
            raise ValueError(f'delay must be >= 0, got {delay_ns} ns')
        if not 0.0 <= loss_probability <= 1.0:
            raise ValueError(f'loss_probability must be in [0, 1], got {loss_probability}')
        self._delay, self._p, self._rng = int(delay_ns), float(loss_probability), rng
        self._queue: Deque[Tuple[int, Any]] = collections.deque()  # (due [ns], message)
        self.sent = 0
        self.lost = 0
        self.delivered = 0

    def push(self, now_ns: int, message: Any) -> bool:
        """
        Hand one message to the line at ``now_ns``.

        :return: False if it is lost, True if it will be delivered at now + d.
        :raises ValueError: if ``now_ns`` is before the last message handed in (the wall
            clock is steady: an earlier time is a caller's error).
        """
        if self._queue and now_ns + self._delay < self._queue[-1][0]:
            raise ValueError(f'time went back: {now_ns} ns after a message due at '
                             f'{self._queue[-1][0] - self._delay} ns')
        self.sent += 1
        if self._rng.random() < self._p:
            self.lost += 1
            return False
        self._queue.append((now_ns + self._delay, message))
        return True

    def due(self, now_ns: int) -> List[Any]:
        """Return (and remove) the messages due at or before ``now_ns``, in order."""
        out = []
        while self._queue and self._queue[0][0] <= now_ns:
            out.append(self._queue.popleft()[1])
        self.delivered += len(out)
        return out

    def next_due(self) -> Optional[int]:
        """Return when the next message is due [ns], or None if the line is empty."""
        return self._queue[0][0] if self._queue else None

    @property
    def in_flight(self) -> int:
        """Return how many messages are on their way."""
        return len(self._queue)

    def counters(self) -> dict:
        """Return sent, lost, delivered and in flight."""
        return {'sent': self.sent, 'lost': self.lost, 'delivered': self.delivered,
                'in_flight': self.in_flight}


def link_lines(params: LinkParams) -> dict:
    """Return line name → :class:`DelayLine` for every line of :data:`LINES`, seeded."""
    delay_ns = int(round(params.delay * 1e9))
    return {name: DelayLine(delay_ns, params.loss_probability,
                            np.random.default_rng([params.seed, index]))
            for index, name in enumerate(LINES)}
