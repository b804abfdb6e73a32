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
What a live viewer gets of a run: a wall-clock throttle per topic, and the robot's trail.

A lock-step run is as fast as its slowest participant; a viewer must not be one.  The bridge
therefore subscribes best-effort (a reliable writer never waits for a best-effort reader),
only to the topics a viewer has asked for, and forwards at most ``max_rate`` messages per
wall-clock second of each topic (:class:`Throttle`): a run at 3× real time reaches the viewer
decimated to every third message or so, a real-time run at 200 Hz as 50 Hz by default.  The
dropped messages cost one callback each, no decoding (the bytes are forwarded as received).

:class:`Trail` keeps the robot's last positions for the 3-D scene, no closer together than
``min_spacing`` (so a robot at rest does not fill it with one point).

Standard library only.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Deque, Dict, List, Optional, Tuple

from ismc_controller.core.parameters import spec

#: The port Foxglove opens by default for a "Foxglove WebSocket" connection.
DEFAULT_PORT = 8765


@dataclasses.dataclass(frozen=True)
class ViewerParams:
    """Options of the ``ismc_foxglove`` bridge node (ROS parameters of the same names)."""

    port: int = spec(DEFAULT_PORT, 'TCP port of the Foxglove WebSocket server (0: any free '
                     'port, printed at start).', minimum=0, maximum=65535)
    host: str = spec('127.0.0.1', 'Address to listen on: 127.0.0.1 serves this machine only; '
                     '0.0.0.0 opens the viewer to the network (no authentication).')
    max_rate: float = spec(50.0, 'At most this many messages per wall-clock second of each '
                           'topic reach the viewer (0: all); the run is never slowed.', 'Hz',
                           minimum=0.0, maximum=10000.0)
    scene_rate: float = spec(20.0, 'Rate of the 3-D scene (reference path, trail, pose) and '
                             'of the time sent to the viewer.', 'Hz', minimum=0.1,
                             maximum=1000.0)
    trail_length: int = spec(4000, 'Points of the robot trail kept in the scene.',
                             minimum=2, maximum=1000000)
    stamped_cmd_vel: bool = spec(False, 'cmd_vel is TwistStamped (use_stamped_cmd_vel of '
                                 'the controller).')


class Throttle:
    """
    At most ``max_rate`` messages per second per key, measured on the caller's clock.

    The first message of a key always passes; a later one passes once ``1 / max_rate`` has
    elapsed since the last one that passed.  ``max_rate`` 0 (or less) lets everything pass.
    """

    def __init__(self, max_rate: float) -> None:
        """
        Start with no message seen.

        :param max_rate: messages per second per key; <= 0: no limit.
        :raises ValueError: if ``max_rate`` is not a finite number.
        """
        if not isinstance(max_rate, (int, float)) or not math.isfinite(max_rate):
            raise ValueError(f'max_rate must be a finite number [Hz], got {max_rate!r}')
        self.period = 1.0 / max_rate if max_rate > 0 else 0.0
        self._last: Dict[str, float] = {}
        self.passed: Dict[str, int] = collections.Counter()
        self.dropped: Dict[str, int] = collections.Counter()

    def admit(self, key: str, now: float) -> bool:
        """
        Tell whether a message of ``key`` arriving at ``now`` [s] is forwarded.

        :param key: the topic.
        :param now: a monotonic time [s].
        :return: True if it passes (and is counted as passed), False if dropped.
        """
        last = self._last.get(key)
        if last is None or now - last >= self.period or now < last:
            self._last[key] = now
            self.passed[key] += 1
            return True
        self.dropped[key] += 1
        return False


class Trail:
    """The robot's last ``length`` positions, at least ``min_spacing`` apart."""

    def __init__(self, length: int = 2000, min_spacing: float = 0.005) -> None:
        """
        Start empty.

        :param length: how many points are kept (the oldest go first).
        :param min_spacing: a point closer than this [m] to the last kept one is skipped.
        :raises ValueError: on a length below 2 or a negative spacing.
        """
        if int(length) < 2:
            raise ValueError(f'trail length must be at least 2, got {length!r}')
        if not min_spacing >= 0.0:
            raise ValueError(f'trail spacing must be >= 0 [m], got {min_spacing!r}')
        self._points: Deque[Tuple[float, float]] = collections.deque(maxlen=int(length))
        self._min_spacing = float(min_spacing)
        self.pose: Optional[Tuple[float, float, float]] = None

    def add(self, x: float, y: float, yaw: float) -> bool:
        """
        Record a pose; return True if its position was added to the trail.

        Non-finite poses are ignored (a viewer must not be sent NaN geometry).
        """
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            return False
        self.pose = (x, y, yaw)
        if self._points:
            last_x, last_y = self._points[-1]
            if math.hypot(x - last_x, y - last_y) < self._min_spacing:
                return False
        self._points.append((x, y))
        return True

    def clear(self) -> None:
        """Forget the trail (a new run started: its time went backwards)."""
        self._points.clear()
        self.pose = None

    @property
    def points(self) -> List[Tuple[float, float]]:
        """:return: the kept positions, oldest first."""
        return list(self._points)
