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
The controller's sliding health on the ROS side: the disturbance estimate and the margin.

Thin adapter over :class:`ismc_controller.core.sliding_health.SlidingHealth` for the
controller node (ISMC mode; its ``health.*`` parameters).  Per control step of the law it
publishes ``ismc/disturbance_estimate`` (Vector3Stamped, stamped with the odometry the step
answers, beside the other internals and held with them before the first command): x = p̂1
[m/s], y = 0 (p2 is not observable from the switching term), z = p̂3 [rad/s] — the layout of
``sim_plant/disturbance``.  The health figures — the ratio per channel and combined
r = ‖(p̂1/M1, p̂3/M2)‖, the share of recent steps on the surface, the switching (chattering)
index — and the level (OK / WARN / ERROR at the table's thresholds) join the controller's
``/diagnostics`` status (:meth:`HealthTap.diagnostic`; 1 Hz and at each change of level):
one message more per step, not four (every message of a lock-step step is on its critical
path).  An integral correction (real time, ``use_applied_command``) is taken out of the
surface's drift (:meth:`HealthTap.shift_surface`).  A ``health.time_constant`` below the
control period is refused once the period is known — the median of the first
:data:`PERIOD_SAMPLES` intervals, so that one late period in real time (110 ms once, measured)
does not turn the health off for the rest of the run — logged once with the reason; nothing is
published then, the law runs on; ``ismc_run`` refuses it before start.
"""

from __future__ import annotations

import statistics
from typing import Dict, List, Optional, Tuple

from geometry_msgs.msg import Vector3Stamped
from ismc_controller.core.control_law import ControlOutput
from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.sliding_health import (HealthLevel, HealthStatus, SlidingHealth,
                                                 SlidingHealthParams, time_constant_problems)
from ismc_controller.ros import wire
from ismc_controller.ros.qos import topic_qos
from ismc_controller.system import contract
from rclpy.node import Node


#: Intervals whose median is the control period the time constant is checked against.
PERIOD_SAMPLES = 10


class HealthTap:
    """The sliding health of one controller node (module docstring)."""

    def __init__(self, node: Node, params: SlidingHealthParams, frame_id: str) -> None:
        """
        Create the estimator and the publishers.

        :param node: the controller node.
        :param params: its ``health`` table.
        :param frame_id: the frame of the internals (``base_frame_id``).
        """
        self._node = node
        self._health = SlidingHealth(params)
        self._writer = wire.Vector3StampedWriter(frame_id)
        self._estimate_pub = node.create_publisher(
            Vector3Stamped, contract.DISTURBANCE_ESTIMATE,
            topic_qos(contract.DISTURBANCE_ESTIMATE))
        self._refused: Optional[str] = None
        self._periods: Optional[List[float]] = []   # the first intervals; None once checked
        self.status: Optional[HealthStatus] = None     # of the last step

    def reset(self) -> None:
        """Forget the estimate (the law was reset: a new t0)."""
        self._health.reset()
        self.status = None

    def shift_surface(self, delta: Tuple[float, float]) -> None:
        """Take a correction of the integral out of the estimate (SlidingHealth's)."""
        self._health.shift_surface(delta)

    def step(self, out: ControlOutput, gain: Tuple[float, float], dt: float) -> None:
        """
        Update with one step of the law; :meth:`messages` then gives what to publish.

        :param out: the law's output.
        :param gain: the switching gain in force.
        :param dt: the step's interval [s].
        """
        if self._refused is not None:
            return
        if dt > 0.0 and self._periods is not None:
            self._periods.append(dt)
            problems = []
            if len(self._periods) >= PERIOD_SAMPLES:
                problems = time_constant_problems(self._health.params,
                                                  statistics.median(self._periods))
                self._periods = None
            if problems:
                self._refused = '; '.join(problems)
                self._node.get_logger().error(f'sliding health off: {self._refused}')
                self.status = None
                return
        try:
            self.status = self._health.step(out, gain, dt)
        except (ValueError, ParameterError) as exc:
            self.status = None
            self._node.get_logger().warning(f'sliding health step refused: {exc}',
                                            throttle_duration_sec=1.0)

    @property
    def level(self) -> Optional[int]:
        """Return the level of the last step (None before one, or when refused)."""
        return None if self.status is None else int(self.status.level)

    def messages(self, stamp: int) -> List[tuple]:
        """Return the (topic, publisher, bytes) of the last step, stamped ``stamp``."""
        status = self.status
        if status is None:
            return []
        pack = self._writer.pack
        return [(contract.DISTURBANCE_ESTIMATE, self._estimate_pub,
                 pack(stamp, status.estimate[0], 0.0, status.estimate[1]))]

    def diagnostic(self) -> Tuple[Optional[int], str, Dict[str, str]]:
        """
        Return (level or None, message, values) for the controller's status.

        :return: the level of the last step (None before one, or when refused).
        """
        status = self.status
        if self._refused is not None:
            return None, '', {'health': 'off: ' + self._refused}
        if status is None:
            return None, '', {'health': 'no step yet'}
        values = {'health': HealthLevel(status.level).name,
                  'health_ratio': f'{status.combined_ratio:.3f}',
                  'health_ratio_p1': f'{status.ratio[0]:.3f}',
                  'health_ratio_p3': f'{status.ratio[1]:.3f}',
                  'on_surface_share': f'{status.on_surface:.3f}',
                  'switching_index': f'{status.switching_index:.3f}',
                  'disturbance_estimate': f'({status.estimate[0]:.4g}, '
                                          f'{status.estimate[1]:.4g})'}
        return int(status.level), status.reason, values
