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
Process faults (issue 9): a node of the loop killed, restarted or stopped mid-run.

Each scenario runs the nodes as **processes** over DDS (as ``ismc_run`` does, the command
lines of :mod:`ismc_controller.launch.runner`), case (b) at 100 Hz with stamped commands and
the real-time command limits (4 m/s, 6 rad/s), an observer node in this process; a run
(``run_<scenario>``) returns an :class:`Observed` — the observer's series, the instants of
the faults, the logs' figures — and ``<scenario>_rows`` turns it into rows of
:class:`~.robustness.Row`.  The rows are computed from the observed data only, so a test can
damage the data and see each bound fail.  Every scenario also has the rows
``node_tracebacks`` (== 0 in every node's log, the scenario ran to its end) and, where the
controller commands, ``max_abs_command`` (every command finite and within the limits).
The real-time scenarios also have ``survivor_max_gap_s``: the largest gap between the stamps
of the nodes left running (the plant's odometry, the reference, the controller's commands),
from 0.25 s before the kill on, within :data:`~.gaps.GAP_PERIODS` periods (:mod:`.gaps`;
:mod:`.kill_gaps` kills each node 20 times and measures the same).

* ``controller_restart`` (real time): the controller is SIGKILLed after ``kill_after`` s of
  tracking (no last zero command) and started again ``hold`` s later.  The plant keeps
  running; with no command it comes to rest after its ``cmd_timeout`` (0.5 s, as
  diff_drive_controller's ``cmd_vel_timeout``).  The reference is a line (:func:`scenario`).
  Bounds: every command the plant applied at a tick stamped from kill + ``cmd_timeout`` + 3
  periods + 0.1 s on until the new controller is started is zero (``stop_delay_s``, the first
  zero's delay, between system-clock stamps; the margin is for the load); the new
  controller's first sliding surface is s(t0) = 0 exactly (and it is its first step: stamped
  before the first command the plant applied from it); tracking resumed: the largest
  position error over the last 0.5 s below half the error when tracking restarted.
* ``plant_restart`` (lock-step): the plant is SIGKILLed at ``kill_at`` s of sim time and a new
  plant started: ``/clock`` and the odometry stamps jump back to 0.  Bounds: the controller
  logs "time jumped back" and the reference publisher "clock jumped back" exactly once each;
  the restarted run's commands equal those of a clean run (the ROS-free loop,
  :func:`~ismc_controller.system.fault_simulation.simulate_faults`) within 1e-9 at every
  step: the law was reset, nothing of the first run leaked in.
* ``reference_stop`` (real time): the reference publisher is SIGKILLed after ``kill_after``
  s of tracking.  Bounds: every command stamped (with the odometry it answers) from the last
  reference stamp + ``reference_timeout`` + 3 periods + 0.1 s on is zero; its
  ``/diagnostics`` say WARN "no fresh reference" with ``reference_stale_events`` ≥ 1.
  (Tracking restarting with s(t0) = 0 when a reference returns: ``test_node_safety.py``.)
* ``recorder_kill`` (real time): the recorder (``ismc_record``, closing its chunk every
  ``flush_period`` = 0.5 s) is SIGKILLed at a seeded random moment; the bag is then
  unreadable as it is and :func:`~ismc_controller.bag.recover.recover` returns its complete
  chunks.  Bounds: the recovered odometry has no gap in what the plant published before the
  kill (as the observer got it: stamped before the kill on the system clock), and lacks at
  most the chunk in flight at its end: ``odom_rate`` · ``flush_period`` + 10 messages (the
  recorder's queue at the kill).

Timing figures vary with the load on the machine; the bounds are on states and commands with
margins, never on how fast anything ran (the ``resumed_after_s`` rows, from the restart to
the first tracking step — mostly DDS discovery — are reported, not bounded).  Usage:
:func:`process_fault_rows` (the rows of all four, for ``make robustness``) or
``python -m ismc_controller.faults.process_faults [--out DIR] [SCENARIO ...]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pathlib
import random
import sys
import tempfile
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from ismc_controller.core.faults import FaultParams
from ismc_controller.faults.gaps import BEFORE, GAP_PERIODS, largest_gap
from ismc_controller.faults.process_loop import ProcessLoop
from ismc_controller.faults.rows import Row
from ismc_controller.launch import runner as launch
from ismc_controller.launch.environment import DISCOVERY_VARIABLE, require_discovery_range
from ismc_controller.system import contract
from ismc_controller.system.fault_simulation import simulate_faults
from ismc_controller.system.scenarios import presets, Scenario

RATE = 100.0             # [Hz] the control rate of every scenario
MATCH_TIMEOUT = 30.0     # [s] wall: processes start and discover each other on a loaded host
RUN_TIMEOUT = 90.0       # [s] wall: the longest a scenario may take before it counts as failed
STOP_MARGIN = 0.1        # [s] scheduling margin of the stop bounds (plus 3 periods)
DRAIN_LIMIT = 2.0        # [s] wall: the longest the observer is spun for a lagging sample
CHUNK_SLACK = 10         # messages: the recorder's queue at the kill
RESUME_WINDOW = 0.5      # [s] the end of the run whose error shows that tracking resumed
ZERO = (0.0, 0.0)


def scenario(duration: float, line: bool = False) -> Scenario:
    """
    Return case (b) at :data:`RATE` for ``duration`` s, stamped commands, with limits.

    :param line: the reference a line at 1 m/s from the robot's start instead of the circle:
        after a restart the robot has stood still for seconds while the reference went on,
        and from the circle's far side the limited loop takes 6-8 s to converge (the
        ROS-free loop from 4 m off: the error grows to 8 m first); behind a line it closes
        4.5 m in 2 s.
    """
    case = presets()['paper_b'].replace(plant={'duration': duration, 'odom_rate': RATE},
                                        controller=launch.REAL_TIME_LIMITS,
                                        controller_node={'use_stamped_cmd_vel': True},
                                        plant_node={'use_stamped_cmd_vel': True})
    if line:
        case = case.replace(trajectory={'kind': 'line', 'speed': 1.0, 'heading': 0.0},
                            plant={'initial_x': 0.0, 'initial_y': 0.2, 'initial_theta': 0.2})
    return case


# ------------------------------------------------------------------------------ what a run left
@dataclasses.dataclass
class Observed:
    """
    What one scenario's run left, everything its rows are computed from.

    :ivar fault: the scenario's name (the rows' ``fault``).
    :ivar level: what was done, for the rows' ``level``.
    :ivar scenario: the scenario as run (run-mode parameters and limits set).
    :ivar data: topic → [(arrival [s, monotonic], stamp [ns], value)] as the observer got it.
    :ivar failures: what kept the scenario from running to its end, one line each.
    :ivar tracebacks: node log name → how many Python tracebacks it holds.
    :ivar marks: the scenario's own figures: the instants of the faults (``killed_ns``,
        system clock; ``restarted``, monotonic), log counts, the recovered bag's.
    :ivar wall: wall seconds the scenario took.
    """

    fault: str
    level: str
    scenario: Scenario
    data: Dict[str, list]
    failures: List[str]
    tracebacks: Dict[str, int]
    marks: Dict[str, Any]
    wall: float = 0.0

    def with_data(self, topic: str, series: list) -> 'Observed':
        """Return a copy with one topic's series replaced (the tests damage data so)."""
        return dataclasses.replace(self, data={**self.data, topic: list(series)})

    def with_marks(self, **marks) -> 'Observed':
        """Return a copy with some marks replaced."""
        return dataclasses.replace(self, marks={**self.marks, **marks})


def _observed(fault: str, level: str, loop: ProcessLoop, failures: List[str], started: float,
              **marks) -> Observed:
    return Observed(fault, level, loop.scenario, loop.observer.data, failures,
                    loop.tracebacks(), marks, time.monotonic() - started)


# ------------------------------------------------------------------------------ shared rows
def _traceback_row(observed: Observed) -> Row:
    total = sum(observed.tracebacks.values())
    failures = observed.failures
    bound = '== 0, scenario complete' + (f' ({"; ".join(failures)})' if failures else '')
    return Row(observed.fault, observed.level, 'node_tracebacks', total, bound,
               total == 0 and not failures)


def _limits_row(observed: Observed) -> Row:
    limits = observed.scenario.controller
    v_max, w_max = limits.v_max, limits.w_max
    values = [value for _, _, value in observed.data[contract.CMD_VEL]]
    finite = bool(values) and all(math.isfinite(c) for value in values for c in value)
    if values and finite:
        largest = max(max(abs(v) for v, _ in values) / v_max,
                      max(abs(w) for _, w in values) / w_max)
    else:
        largest = math.nan
    return Row(observed.fault, observed.level, 'max_abs_command', round(largest, 4),
               f'<= 1 of the limits ({v_max:g} m/s, {w_max:g} rad/s), all finite '
               f'({len(values)} commands)', finite and largest <= 1.0 + 1e-12)


def _survivor_gap_row(observed: Observed, survivors: Dict[str, str], after: float) -> Row:
    """
    Row of the survivors' largest stamp gap around the kill (:mod:`.gaps`).

    :param survivors: node → the topic whose stamps are its own (the plant's odometry, the
        reference, the controller's commands: the odometry each answers).
    :param after: [s] of the window after the kill, cut at the last stamp observed on any
        topic (the run's end; a survivor that stopped for good leaves the gap to it).
    """
    kill = observed.marks['killed_ns']
    last = max((stamp for series in observed.data.values() for _, stamp, _ in series),
               default=kill)
    start, end = kill - int(BEFORE * 1e9), min(kill + int(after * 1e9), last)
    bound = GAP_PERIODS / observed.scenario.plant.odom_rate
    gaps = {name: largest_gap((stamp for _, stamp, _ in observed.data[topic]), start,
                              max(end, start + 1))[0]
            for name, topic in survivors.items()}
    worst = max(gaps.values())
    named = ', '.join(f'{name} {gap:.3f}' for name, gap in gaps.items())
    return Row(observed.fault, observed.level, 'survivor_max_gap_s', round(worst, 4),
               f'<= {GAP_PERIODS} periods ({bound:g} s), stamps over [kill - {BEFORE:g}, '
               f'kill + {(end - kill) * 1e-9:.2f}] s: {named}', worst <= bound + 1e-9)


def _position_error(sample) -> float:
    return math.hypot(sample[2][0], sample[2][1])


def _restart_rows(observed: Observed, since: float, since_ns: int) -> List[Row]:
    """
    Rows of a restart of tracking: s(t0) = 0, and the error at the end well below the start.

    :param since: the monotonic instant after which what arrives is the restarted loop's.
    :param since_ns: the same instant on the system clock (the plant's stamps).
    """
    fault, level, data = observed.fault, observed.level, observed.data
    surfaces = [s for s in data[contract.SLIDING_SURFACE] if s[0] >= since]
    first = max(abs(surfaces[0][2][0]), abs(surfaces[0][2][1])) if surfaces else math.nan
    # The first step's command is latched at a later tick: a first surface stamped at or
    # after the first non-zero command the plant applied is not the first step.
    moved = next((stamp for _, stamp, value in data[contract.APPLIED_CMD]
                  if stamp >= since_ns and value != ZERO), math.inf)
    seen_first = bool(surfaces) and surfaces[0][1] < moved
    rows = [Row(fault, level, 'surface_at_restart', first,
                '== 0 (s(t0) = 0: the integral starts anew), at the first step '
                f'(observed: {seen_first})', first == 0.0 and seen_first)]
    errors = [e for e in data[contract.TRACKING_ERROR] if e[0] >= since]
    if errors:
        at_restart = _position_error(errors[0])
        end = errors[-1][1]
        final = max(_position_error(e) for e in errors if e[1] >= end - int(RESUME_WINDOW * 1e9))
        resumed_after = errors[0][0] - since
    else:
        at_restart = final = resumed_after = math.nan
    rows.append(Row(fault, level, 'final_error_mm', round(final * 1e3, 3),
                    f'< 0.5 x the error when tracking restarted ({at_restart * 1e3:.1f} mm), '
                    f'max over the last {RESUME_WINDOW:g} s: tracking resumed',
                    math.isfinite(final) and final < 0.5 * at_restart))
    rows.append(Row(fault, level, 'resumed_after_s', round(resumed_after, 2),
                    'reported (restart → first tracking step: start-up and DDS discovery)',
                    True))
    return rows


def _zero_from(commands: List[Tuple[int, Tuple[float, float]]]) -> Optional[int]:
    """Return the stamp from which every command is zero (None: the last one is not)."""
    moving = [i for i, (_, value) in enumerate(commands) if value != ZERO]
    if not moving:
        return commands[0][0] if commands else None
    return commands[moving[-1] + 1][0] if moving[-1] + 1 < len(commands) else None


# ------------------------------------------------------------------------------ run helpers
def _peers_up(loop: ProcessLoop, failures: List[str]) -> bool:
    """Wait until the observer sees the controller's and reference's outputs."""
    if loop.spin_until(lambda: loop.matched((contract.CMD_VEL, contract.REFERENCE)),
                       MATCH_TIMEOUT):
        return True
    failures.append('the controller and reference publisher were not seen')
    return False


def _tracking_for(loop: ProcessLoop, duration: float, failures: List[str],
                  topic: str = contract.TRACKING_ERROR) -> bool:
    """
    Wait until ``topic`` has been arriving at the observer for ``duration`` s.

    The topic the scenario's bounds read: the observer learns of a node started after it
    (the plant) up to seconds after the loop does, and the fault must come once it sees.
    """
    samples = loop.observer.data[topic]
    if not loop.spin_until(lambda: bool(samples), MATCH_TIMEOUT):
        failures.append(f'nothing arrived on {topic}')
        return False
    begun = samples[0][0]
    return loop.spin_until(lambda: time.monotonic() - begun >= duration, duration + 1.0)


def _finish(loop: ProcessLoop, failures: List[str]) -> None:
    """Wait for the plant's run to end, then for the last messages."""
    if not loop.spin_until(lambda: not loop.running('sim_plant'), RUN_TIMEOUT):
        failures.append(f'the plant did not finish within {RUN_TIMEOUT:g} s')
    loop.spin_for(0.3)


# ------------------------------------------------------------------------ controller restart
def run_controller_restart(work_dir: pathlib.Path, duration: float = 12.0,
                           kill_after: float = 1.5, hold: float = 0.75) -> Observed:
    """SIGKILL the controller while tracking (real time), restart it; see the module doc."""
    started = time.monotonic()
    level = f'SIGKILL after {kill_after:g} s, {hold:g} s down (line)'
    loop = ProcessLoop(scenario(duration, line=True), False, work_dir)
    failures: List[str] = []
    marks: Dict[str, Any] = {}
    try:
        loop.start('reference_publisher')
        loop.start('ismc_controller')
        if _peers_up(loop, failures):
            loop.start('sim_plant')
            if _tracking_for(loop, kill_after, failures, contract.APPLIED_CMD):
                marks['killed_ns'] = loop.kill('ismc_controller')
                loop.spin_for(hold)
                # What the plant applied meanwhile must reach the observer before it is
                # renewed: samples still queued in the old one are lost with it.  Under a full
                # suite's load the window from the kill + the stop bound to the restart held
                # no tick at the observer (2 of 4 suites, the run alone passing 9 of 9).
                applied = loop.observer.data[contract.APPLIED_CMD]
                until = marks['killed_ns'] + int(hold * 1e9)
                marks['drained'] = loop.spin_until(
                    lambda: bool(applied) and applied[-1][1] >= until, DRAIN_LIMIT)
                # A new observer first, then the new controller: the observer is in the graph
                # when the controller announces itself, and matches its writers as the plant
                # does.  (Renewed after the start, it lost the race to the first step when
                # the controller became quicker to its first step: 4 of 6 runs.)
                loop.renew_observer()
                marks['restarted'] = time.monotonic()
                marks['restarted_ns'] = time.time_ns()
                loop.start('ismc_controller', 'ismc_controller_restarted')
                _finish(loop, failures)
    finally:
        loop.close()
    return _observed('controller_restart', level, loop, failures, started, **marks)


def controller_restart_rows(observed: Observed) -> List[Row]:
    """Return the rows of a controller restart (see the module doc)."""
    rows = [_traceback_row(observed)]
    if 'restarted' not in observed.marks:
        return rows
    fault, level, data = observed.fault, observed.level, observed.data
    killed, restarted = observed.marks['killed_ns'], observed.marks['restarted']
    restarted_ns = observed.marks['restarted_ns']
    period = 1.0 / observed.scenario.plant.odom_rate
    timeout = observed.scenario.plant_node.cmd_timeout
    # The plant's applied command from the kill until the new controller is started (no
    # controller meanwhile: anything but zero at the end is the robot driving on its own).
    between = [(stamp, value) for _, stamp, value in data[contract.APPLIED_CMD]
               if killed <= stamp < restarted_ns]
    zero_from = _zero_from(between)
    delay = (zero_from - killed) * 1e-9 if zero_from is not None else math.inf
    bound = timeout + 3 * period + STOP_MARGIN
    # Every tick from kill + bound on applies zero (a plant that stalled under the load ticks
    # late, and its first zero with it: the bound is on what its ticks applied, not when).
    held = [value for stamp, value in between if stamp >= killed + int(bound * 1e9)]
    # What the observer had, for a run with no tick to judge: a plant that stalled, or an
    # observer that did not hear it, is not a robot that drove on.
    last = f'{(between[-1][0] - killed) * 1e-9:.3f} s' if between else 'none'
    seen = '' if held else (f'; observed: False: {len(between)} ticks after the kill, the '
                            f'last at +{last}, restart at +{(restarted_ns - killed) * 1e-9:.3f} '
                            f's, drained: {observed.marks.get("drained")}')
    rows.append(Row(fault, level, 'stop_delay_s', round(delay, 3),
                    f'first zero; every tick from kill + cmd_timeout {timeout:g} + 3 periods + '
                    f'{STOP_MARGIN:g} = {bound:g} s until the new controller zero '
                    f'({len(held)} ticks{seen})',
                    timeout > 0.0 and bool(held) and all(v == ZERO for v in held)))
    rows += _restart_rows(observed, restarted, restarted_ns)
    rows.append(_limits_row(observed))
    # The plant and the reference publisher go on while the controller is down (the
    # observer is renewed at the restart: the window ends 0.1 s before it).
    rows.append(_survivor_gap_row(observed, {'sim_plant': contract.ODOM,
                                             'reference_publisher': contract.REFERENCE},
                                  (restarted_ns - killed) * 1e-9 - 0.1))
    return rows


# ----------------------------------------------------------------------------- plant restart
def run_plant_restart(work_dir: pathlib.Path, duration: float = 3.0,
                      kill_at: float = 1.5) -> Observed:
    """SIGKILL the plant mid-run (lock-step) and start a new one; see the module doc."""
    started = time.monotonic()
    level = f'SIGKILL at {kill_at:g} s sim, /clock back to 0'
    loop = ProcessLoop(scenario(duration), True, work_dir)
    failures: List[str] = []
    marks: Dict[str, Any] = {}
    try:
        loop.start('reference_publisher')
        loop.start('ismc_controller')
        if _peers_up(loop, failures):
            loop.start('sim_plant')
            odom = loop.observer.data[contract.ODOM]
            if loop.spin_until(lambda: odom and odom[-1][1] >= int(kill_at * 1e9),
                               RUN_TIMEOUT):
                marks['killed_ns'] = loop.kill('sim_plant')
                marks['restarted'] = time.monotonic()
                loop.start('sim_plant', 'sim_plant_restarted')
                _finish(loop, failures)
            else:
                failures.append(f'the plant did not reach {kill_at:g} s')
    finally:
        codes = loop.close()
    if codes.get('sim_plant') not in (None, 0):
        failures.append(f'the restarted plant exited with {codes["sim_plant"]}')
    if 'restarted' in marks:
        marks['jumps_logged'] = (loop.log_count('ismc_controller', 'time jumped back'),
                                 loop.log_count('reference_publisher', 'clock jumped back'))
    return _observed('plant_restart', level, loop, failures, started, **marks)


def plant_restart_rows(observed: Observed) -> List[Row]:
    """Return the rows of a plant restart (see the module doc)."""
    rows = [_traceback_row(observed)]
    if 'restarted' not in observed.marks:
        return rows
    fault, level = observed.fault, observed.level
    jumps = tuple(observed.marks['jumps_logged'])
    rows.append(Row(fault, level, 'jump_logged_controller_reference', max(jumps),
                    f'== 1 each (controller {jumps[0]}, reference {jumps[1]})',
                    jumps == (1, 1)))
    commands = [c for c in observed.data[contract.CMD_VEL] if c[0] >= observed.marks['restarted']]
    period_ns = int(round(1e9 / observed.scenario.plant.odom_rate))
    second: Dict[int, Tuple[float, float]] = {}
    for _, stamp, value in commands:
        second.setdefault(stamp, value)   # the plant takes the first command of each step
    expected = simulate_faults(observed.scenario, FaultParams(), keep_series=True).applied
    compared = [max(abs(a - b) for a, b in zip(second[k * period_ns], command))
                for k, command in enumerate(expected) if k * period_ns in second]
    difference = max(compared, default=math.inf)
    complete = len(compared) == len(expected)
    rows.append(Row(fault, level, 'max_abs_command_difference', difference,
                    f'<= 1e-9 vs a clean run, every step ({len(compared)} of {len(expected)})',
                    complete and difference <= 1e-9))
    rows.append(_limits_row(observed))
    return rows


# ---------------------------------------------------------------------------- reference stop
def run_reference_stop(work_dir: pathlib.Path, duration: float = 4.0,
                       kill_after: float = 1.5) -> Observed:
    """SIGKILL the reference publisher while tracking (real time); see the module doc."""
    started = time.monotonic()
    level = f'SIGKILL after {kill_after:g} s'
    loop = ProcessLoop(scenario(duration), False, work_dir)
    failures: List[str] = []
    marks: Dict[str, Any] = {}
    try:
        loop.start('reference_publisher')
        loop.start('ismc_controller')
        if _peers_up(loop, failures):
            loop.start('sim_plant')
            if _tracking_for(loop, kill_after, failures):
                marks['killed_ns'] = loop.kill('reference_publisher')
                marks['killed'] = time.monotonic()
                _finish(loop, failures)
    finally:
        loop.close()
    return _observed('reference_stop', level, loop, failures, started, **marks)


def reference_stop_rows(observed: Observed) -> List[Row]:
    """Return the rows of a reference publisher stopped (see the module doc)."""
    rows = [_traceback_row(observed)]
    if 'killed' not in observed.marks:
        return rows
    fault, level, data = observed.fault, observed.level, observed.data
    timeout = observed.scenario.controller_node.reference_timeout
    period = 1.0 / observed.scenario.plant.odom_rate
    last_reference = max((stamp for _, stamp, _ in data[contract.REFERENCE]), default=None)
    commands = [(stamp, value) for _, stamp, value in data[contract.CMD_VEL]
                if last_reference is not None and stamp > last_reference]
    zero_from = _zero_from(commands)
    delay = (zero_from - last_reference) * 1e-9 if zero_from is not None else math.inf
    bound = timeout + 3 * period + STOP_MARGIN
    late = [value for stamp, value in commands
            if stamp >= last_reference + int(bound * 1e9)]
    rows.append(Row(fault, level, 'zero_command_after_s', round(delay, 3),
                    f'first zero; every command stamped from the last reference + '
                    f'reference_timeout {timeout:g} + 3 periods + {STOP_MARGIN:g} = {bound:g} s '
                    f'on zero ({len(late)} commands)',
                    bool(late) and all(v == ZERO for v in late)))
    warned = [values for _, _, statuses in data[contract.DIAGNOSTICS]
              for name, status_level, message, values in statuses
              if name.startswith('ismc_controller') and status_level == 1
              and 'no fresh reference' in message]
    events = max((int(v.get('reference_stale_events', 0)) for v in warned), default=0)
    rows.append(Row(fault, level, 'diagnostics_reference_stale_events', events,
                    '>= 1 with WARN "no fresh reference"', events >= 1))
    rows.append(_limits_row(observed))
    rows.append(_survivor_gap_row(observed, {'sim_plant': contract.ODOM,
                                             'ismc_controller': contract.CMD_VEL}, 1.5))
    return rows


# ----------------------------------------------------------------------------- recorder kill
def run_recorder_kill(work_dir: pathlib.Path, seed: int = 0, duration: float = 4.0) -> Observed:
    """SIGKILL the recorder at a seeded random moment (real time); see the module doc."""
    from ismc_controller.bag.reader import BagError, open_bag
    from ismc_controller.bag.recover import recover
    from ismc_controller.ros.conversions import stamp_to_ns
    from ismc_controller.ros.recorder_node import OPTIONS
    started = time.monotonic()
    after = random.Random(seed).uniform(1.0, duration - 1.5)
    level = f'SIGKILL after {after:.2f} s (seed {seed})'
    bag = work_dir / 'killed.mcap'
    loop = ProcessLoop(scenario(duration), False, work_dir, recorder=bag)
    failures: List[str] = []
    marks: Dict[str, Any] = {'flush_period': OPTIONS['flush_period'][0]}
    try:
        loop.start('recorder')
        loop.start('reference_publisher')
        loop.start('ismc_controller')
        if _peers_up(loop, failures):
            loop.start('sim_plant')
            if _tracking_for(loop, after, failures, contract.ODOM):
                marks['killed_ns'] = loop.kill('recorder')
                _finish(loop, failures)
    finally:
        loop.close()
    if 'killed_ns' in marks:
        try:
            open_bag(bag).close()
            marks['readable'] = True
        except BagError:
            marks['readable'] = False
        odom = '/' + contract.ODOM   # as the recorder names it (resolved in the root)
        try:
            report = recover(bag, work_dir / 'repaired.mcap', overwrite=True)
            with open_bag(work_dir / 'repaired.mcap') as contents:
                marks['recovered'] = [stamp_to_ns(m.message.header.stamp)
                                      for m in contents.messages([odom])] \
                    if odom in contents.topics() else []
            marks['messages_recovered'] = report.messages_recovered
        except BagError as exc:
            failures.append(f'nothing to recover: {exc}')
            marks.update(recovered=[], messages_recovered=0)
    return _observed('recorder_kill', level, loop, failures, started, **marks)


def recorder_kill_rows(observed: Observed) -> List[Row]:
    """Return the rows of a recorder killed mid-run (see the module doc)."""
    rows = [_traceback_row(observed)]
    if 'killed_ns' not in observed.marks:
        return rows
    fault, level, marks = observed.fault, observed.level, observed.marks
    recovered = marks['recovered']
    # What the plant published before the kill (its stamps are its system time), as far as
    # the observer got it: the recorder cannot have had anything later.
    seen = [stamp for _, stamp, _ in observed.data[contract.ODOM] if stamp < marks['killed_ns']]
    first, last = min(recovered, default=0), max(recovered, default=-1)
    # A gap inside what was recovered is a loss; messages before its first one are not the
    # kill's (a recorder whose reader matched the plant's writer after the plant started:
    # DDS matching is per side) and are reported.
    holes = len({s for s in seen if first <= s <= last} - set(recovered))
    before = sum(1 for s in seen if s < first)
    lost = sum(1 for s in seen if s > last)
    rate = observed.scenario.plant.odom_rate
    bound = int(rate * marks['flush_period']) + CHUNK_SLACK
    rows.append(Row(fault, level, 'odom_messages_lost', lost,
                    f'<= the chunk in flight ({bound}: {rate:g} Hz x flush_period '
                    f'{marks["flush_period"]:g} s + {CHUNK_SLACK}), no gap before it ({holes}); '
                    f'{len(recovered)} recovered; the observer got {len(seen)} published '
                    f'before the kill ({before} before the first recorded)',
                    bool(recovered) and lost <= bound and holes == 0))
    rows.append(Row(fault, level, 'bag_unreadable_until_recovered', int(not marks['readable']),
                    f'== 1 (killed: no summary; --recover kept {marks["messages_recovered"]} '
                    'messages)', not marks['readable'] and marks['messages_recovered'] > 0))
    rows.append(_survivor_gap_row(observed, {'sim_plant': contract.ODOM,
                                             'reference_publisher': contract.REFERENCE,
                                             'ismc_controller': contract.CMD_VEL}, 1.5))
    return rows


# ------------------------------------------------------------------------------- the suite
#: name → (run, rows): run(work_dir) → Observed, rows(Observed) → rows.
SCENARIOS: Dict[str, Tuple[Callable[[pathlib.Path], Observed],
                           Callable[[Observed], List[Row]]]] = {
    'controller_restart': (run_controller_restart, controller_restart_rows),
    'plant_restart': (run_plant_restart, plant_restart_rows),
    'reference_stop': (run_reference_stop, reference_stop_rows),
    'recorder_kill': (run_recorder_kill, recorder_kill_rows),
}


def plain(rows: Sequence[Row]) -> List[Row]:
    """Return the rows with plain JSON types (numpy's float64 and bool_ made float, bool)."""
    return [dataclasses.replace(row, value=float(row.value), held=bool(row.held))
            for row in rows]


def process_fault_rows(work_dir: Optional[pathlib.Path] = None,
                       names: Sequence[str] = tuple(SCENARIOS)) -> List[Row]:
    """Return the rows of the process-fault scenarios (``make robustness``'s)."""
    require_discovery_range()
    root = pathlib.Path(work_dir or tempfile.mkdtemp(prefix='ismc_process_faults_'))
    rows: List[Row] = []
    for name in names:
        directory = root / name
        directory.mkdir(parents=True, exist_ok=True)
        run, evaluate = SCENARIOS[name]
        rows += evaluate(run(directory))
    return plain(rows)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the scenarios, print the rows, write them as JSON; 1 if a bound failed."""
    from ismc_controller.faults.rows import table
    parser = argparse.ArgumentParser(prog='process_faults', description=__doc__.split('\n')[1])
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('runs/process_faults'))
    parser.add_argument('scenarios', nargs='*', metavar='SCENARIO',
                        help=f'any of {", ".join(SCENARIOS)} (default: all)')
    args = parser.parse_args(argv)
    unknown = [name for name in args.scenarios if name not in SCENARIOS]
    if unknown:
        parser.error(f'unknown scenario(s) {", ".join(unknown)}: choose from '
                     f'{", ".join(SCENARIOS)}')
    os.environ.setdefault(DISCOVERY_VARIABLE, 'LOCALHOST')
    rows = process_fault_rows(args.out, args.scenarios or tuple(SCENARIOS))
    (args.out / 'process_faults.json').write_text(
        json.dumps([row.to_json() for row in rows], indent=1) + '\n', encoding='utf-8')
    print(table(rows))
    return 0 if all(row.held for row in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
