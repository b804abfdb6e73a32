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
The ROS-free closed loop with the faults of :mod:`ismc_controller.core.faults` between the nodes.

It is :func:`ismc_controller.system.simulation.simulate` with an
:class:`~ismc_controller.core.faults.OdometryPath` between plant and controller and a
:class:`~ismc_controller.core.faults.CommandPath` between controller and plant, and with the
lock-step controller node's answers to what arrives (its documented behaviour, modelled here
so that a lock-step run through the fault relay equals this loop; a test compares them):

* each message the controller receives in step n is answered in the order received;
* a non-finite position or a bad quaternion is refused and answered with the last safe
  command (``rejected_odom``);
* a message stamped before the last one the law stepped on has no reference left (lock-step
  prunes them) and is **not answered** (``unanswered``);
* a recent stamp repeated with the same pose (frozen odometry) is a step with dt = 0: the
  law repeats its output; with another pose it is a second source (an intruder,
  :mod:`ismc_controller.ros.intruders`): the robot is held (zero, law reset) until no
  conflict for ``guard_clear_time`` of stamps (``conflicting_odom``);
* the sliding-loss guard (``surface_guard``): max|s| above it → zero command, the law reset,
  zero until ``guard_clear_time`` of stamps has passed;
* no accepted odometry for more than ``odom_timeout`` of simulated time → the law is reset
  (the watchdog's stop), tracking restarts with s(t0) = 0;
* the wheels hold the last command that arrived (zero before the first).

The error figures are the **true** position error ‖(x, y) − (xr, yr)‖ of the plant (not what
the faulty odometry shows the controller), as :class:`RunFigures` over a window; the loop
keeps no per-step series unless asked (the 60-minute soak runs in constant memory).

ROS-free: numpy and the lower layers.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Dict, List, Optional, Tuple

from ismc_controller.core.control_law import IsmcController
from ismc_controller.core.faults import CommandPath, FaultParams, OdometryPath, stamp_conflict
from ismc_controller.core.geometry import quaternion_to_yaw, yaw_to_quaternion
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.system.references import build_trajectory
from ismc_controller.system.scenarios import Scenario
from ismc_controller.system.simulation import measured_reference
from sim_plant.disturbances import DisturbanceModel
from sim_plant.model import integrate


@dataclasses.dataclass
class RunFigures:
    """
    What one faulty run showed.

    :ivar rms_error: RMS of the true position error over the window [m].
    :ivar max_error: its maximum over the window [m].
    :ivar final_error: the true position error at the end of the run [m].
    :ivar max_surface: max(|s1|, |s2|) over the whole run.
    :ivar max_command: (max |v|, max |w|) the wheels were commanded.
    :ivar finite: every command and surface value was finite.
    :ivar counters: what the controller refused, reset, left unanswered; guard trips.
    :ivar injected: fault name → how many times it was injected.
    :ivar applied: the command the wheels held each step (only with ``keep_series``).
    :ivar states: the plant state after each step (only with ``keep_series``).
    :ivar segments: per ``segment`` seconds of the run: (end time [s], RMS error [m],
        max(|s1|, |s2|)) (only with ``segment``).
    """

    rms_error: float
    max_error: float
    final_error: float
    max_surface: float
    max_command: Tuple[float, float]
    finite: bool
    counters: Dict[str, int]
    injected: Dict[str, int]
    applied: List[Tuple[float, float]] = dataclasses.field(default_factory=list)
    states: List[Tuple[float, float, float]] = dataclasses.field(default_factory=list)
    segments: List[Tuple[float, float, float]] = dataclasses.field(default_factory=list)


class LockstepController:
    """
    The lock-step controller node's answers, without ROS (see the module docstring).

    :param scenario: the controller's parameters (law and node options).
    """

    def __init__(self, scenario: Scenario) -> None:
        """Create the law."""
        self.law = IsmcController(scenario.controller)
        self._options = scenario.controller_node
        self._trajectory = build_trajectory(scenario.trajectory)
        self._safe = (0.0, 0.0)
        self._pruned_before: Optional[int] = None  # references older than this are gone
        self._last_stamp: Optional[int] = None
        self._last_receipt: Optional[int] = None
        self._fault_since: Optional[int] = None
        self._recent: Dict[int, Tuple[float, float, float]] = {}
        self._conflict_since: Optional[int] = None
        self.surfaces: List[Tuple[float, float]] = []
        self.counters = {'steps': 0, 'rejected_odom': 0, 'conflicting_odom': 0,
                         'unanswered': 0, 'law_errors': 0, 'guard_trips': 0, 'stale_events': 0}

    def _stop(self) -> None:
        self.law.reset()
        self._last_stamp = None
        self._safe = (0.0, 0.0)

    def watchdog(self, now: int) -> None:
        """Apply the stale-odometry rule at the node clock ``now`` [ns]."""
        if self._last_receipt is not None and \
                seconds(now - self._last_receipt) > self._options.odom_timeout \
                and self.law.started:
            self.counters['stale_events'] += 1
            self._stop()

    def answer(self, sample, now: int) -> Optional[Tuple[float, float]]:
        """
        Return the command answering one odometry message, or None when none is sent.

        :param sample: an :class:`~ismc_controller.core.faults.OdometrySample`.
        :param now: the node clock at receipt [ns].
        """
        try:
            if not (math.isfinite(sample.x) and math.isfinite(sample.y)):
                raise ValueError('position is not finite')
            pose = (sample.x, sample.y, quaternion_to_yaw(*sample.quaternion))
        except ValueError:
            self.counters['rejected_odom'] += 1
            return self._safe
        stamp = sample.stamp
        if stamp_conflict(self._recent, stamp, pose):
            self.counters['conflicting_odom'] += 1  # a second source: hold the robot
            self._conflict_since = stamp
        if self._conflict_since is not None:
            if stamp == self._conflict_since or \
                    seconds(stamp - self._conflict_since) < self._options.guard_clear_time:
                self._stop()
                return (0.0, 0.0)
            self._conflict_since = None
        self._last_receipt = now
        if self._pruned_before is not None and stamp < self._pruned_before:
            self.counters['unanswered'] += 1
            return None
        if self._fault_since is not None:
            if seconds(stamp - self._fault_since) < self._options.guard_clear_time:
                return (0.0, 0.0)
            self._fault_since = None
        reference = measured_reference(self._trajectory.sample(seconds(stamp)))
        dt = 0.0 if (self._last_stamp is None or not self.law.started) \
            else max(seconds(stamp - self._last_stamp), 0.0)
        try:
            out = self.law.step(pose, reference, dt)
        except ValueError:
            self.counters['law_errors'] += 1
            return self._safe
        self._last_stamp = stamp
        self.counters['steps'] += 1
        self.surfaces.append(out.surface)
        bound = self._options.surface_guard
        if bound > 0.0 and self.law.params.mode == 'ismc' and \
                max(abs(out.surface[0]), abs(out.surface[1])) > bound:
            self.counters['guard_trips'] += 1
            self._fault_since = stamp
            self._stop()
            return (0.0, 0.0)
        self._pruned_before = stamp
        self._safe = (out.v, out.w)
        return self._safe


def simulate_faults(scenario: Scenario, faults: FaultParams, *,
                    window: Optional[Tuple[float, float]] = None, keep_series: bool = False,
                    progress: Optional[Callable[[int, 'LockstepController'], None]] = None,
                    segment: Optional[float] = None) -> RunFigures:
    """
    Run the closed loop of a scenario with faults between the nodes.

    :param scenario: every parameter (control rate = ``plant.odom_rate``).
    :param faults: the faults.
    :param window: the RMS window [s]; None: [3, 10] s, or the last 70 % of a shorter run.
    :param keep_series: keep the applied commands and states (for the relay comparison).
    :param progress: called as ``progress(step, controller)`` every 1000 steps (the soak).
    :param segment: also report the figures of each ``segment`` seconds (the soak's drift).
    :return: the figures.
    :raises ValueError: if the duration is 0.
    """
    from ismc_controller.core.metrics import window_for
    plant = scenario.plant
    if plant.duration <= 0.0:
        raise ValueError('a simulation needs a duration > 0')
    period_ns = period_nanoseconds(plant.odom_rate)
    steps = step_count(plant.duration, period_ns)
    window = window_for(seconds(steps * period_ns)) if window is None else window
    trajectory = build_trajectory(scenario.trajectory)
    disturbance = DisturbanceModel(scenario.disturbance)
    controller = LockstepController(scenario)
    odometry, commands = OdometryPath(faults, period_ns), CommandPath(faults, period_ns)
    state = (plant.initial_x, plant.initial_y, plant.initial_theta)
    period = seconds(period_ns)
    squares, count, max_error = 0.0, 0, 0.0
    max_surface, max_v, max_w, finite = 0.0, 0.0, 0.0, True
    figures = RunFigures(0.0, 0.0, 0.0, 0.0, (0.0, 0.0), True, controller.counters, {})
    segment_steps = None if segment is None else max(int(round(segment / period)), 1)
    segment_squares, segment_count, segment_surface = 0.0, 0, 0.0
    for k in range(steps + 1):
        t = seconds(k * period_ns)
        reference = trajectory.sample(t)
        error = math.hypot(state[0] - reference.x, state[1] - reference.y)
        if window[0] <= t <= window[1]:
            squares += error * error
            count += 1
            max_error = max(max_error, error)
        now = k * period_ns
        controller.watchdog(now)
        quaternion = yaw_to_quaternion(state[2])
        pose = (state[0], state[1], quaternion_to_yaw(*quaternion))
        for sample in odometry.step(k, pose, quaternion):
            command = controller.answer(sample, now)
            if command is not None:
                commands.send(k, command)
        for s1, s2 in controller.surfaces:
            finite = finite and math.isfinite(s1) and math.isfinite(s2)
            max_surface = max(max_surface, abs(s1), abs(s2))
            segment_surface = max(segment_surface, abs(s1), abs(s2))
        controller.surfaces.clear()
        if segment_steps is not None and t >= window[0]:  # the transient is not the soak's
            segment_squares += error * error
            segment_count += 1
            if k % segment_steps == 0 and segment_count:
                figures.segments.append((t, math.sqrt(segment_squares / segment_count),
                                         segment_surface))
                segment_squares, segment_count, segment_surface = 0.0, 0, 0.0
        applied = commands.applied(k)
        finite = finite and all(math.isfinite(c) for c in applied)
        max_v, max_w = max(max_v, abs(applied[0])), max(max_w, abs(applied[1]))
        if keep_series:
            figures.applied.append(applied)
        if progress is not None and k % 1000 == 0:
            progress(k, controller)
        if k < steps:
            state = integrate(state, applied, t, period, disturbance, plant.integration_step)
            if keep_series:
                figures.states.append(state)
    injected: Dict[str, int] = {}
    for event in odometry.events + commands.events:
        injected[event.fault] = injected.get(event.fault, 0) + 1
    figures.rms_error = math.sqrt(squares / count) if count else float('nan')
    figures.max_error = max_error
    figures.final_error = error
    figures.max_surface = max_surface
    figures.max_command = (max_v, max_w)
    figures.finite = finite
    figures.injected = injected
    return figures
