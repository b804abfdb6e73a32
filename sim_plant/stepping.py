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
When the plant steps: the lock-step machine and the real-time latch, on explicit times.

The plant node (:mod:`sim_plant.ros.plant_node`) only converts messages, reads its clocks and
publishes; what it does with a command, a timer tick or a timeout is decided here, as state
transitions that take every time as an argument.  The physics is a callable
``integrate(command, t0, dt) -> bool`` given by the caller (the node's: :func:`advance_drive`
on its drive state); False means the state would have left the finite range, and the command
is refused.

Symbols: T = ``period_ns`` [ns] (1/``odom_rate``), N = ``steps`` = round(duration / T) (None:
until shut down), t_k = k·T the stamp of step k, u = (v [m/s], w [rad/s]) a command, u_held the
command in force.

Lock-step (:class:`LockStep`), the plant owning the clock::

    start(τ)            →  publish step 0 (the node: /clock = t_0, odometry at t_0)
    published(τ)        →  awaiting, since τ
    command(u, s, τ)    →  awaiting and s answers step k: u_held = u, advance
                           else: ignored_commands += 1
    refused(s, τ)       →  rejected_commands += 1; awaiting and s answers k: advance with u_held
    poll(τ)             →  awaiting for longer than L (L = start_timeout for k = 0, else
                           lockstep_timeout): missed_steps += 1, u_held = u_held ('hold') or 0
                           ('zero'), advance
    advance(u)          →  k = N: the run ends (nothing is integrated);
                           else integrate u over [t_k, t_k + T], k += 1, steps += 1, publish k

τ is the wall clock [s] (monotonic): a step's timeout is a wall-clock wait, whatever the
simulated time.  A stamp s answers step k when s = t_k (TwistStamped); an unstamped command
(Twist, s = None, ``stamped`` false) answers whichever step is awaited.  A refused command (not
finite, or unreadable) that answers the awaited step advances it with u_held: the step was
answered, with an unusable value; a stamped one without a readable stamp answers no step, and
its timeout decides.  An integration that is refused counts as a rejected command and sets
u_held = 0.

Real time (:class:`RealTime`), on the node clock t [ns]: each tick at t integrates the state
from the last tick t' over t − t' with the command in force, counts the period as off-rate when
|t − t' − T| > 0.1·T, and publishes odometry stamped t (plant time t − t_origin).  A first tick,
or a tick with t < t' (the clock jumped back), restarts plant time (t_origin = t) without
integrating.  ``command_latch``: ``tick``: a command received is latched at the next tick and
held for one period; ``arrival``: the state is integrated up to the arrival with u_held, then
the command takes over.  ``cmd_timeout`` > 0: once the last command is older than it, u_held =
0 (the robot comes to rest; a later command takes over from zero, never from the stale one).
The run ends at the tick with t − t_origin ≥ duration.  Latency: for each odometry, the time to
the first command that arrives after it (:class:`~ismc_controller.core.timing.LatencyHistogram`).

Before either mode starts, :func:`start_verdict` says whether the run waits for its peers,
starts, or (lock-step, after ``start_timeout``) is refused.

ROS-free: standard library and the core.
"""

from __future__ import annotations

import math
from typing import Callable, Dict, NamedTuple, Optional, Tuple

from ismc_controller.core.timing import LatencyHistogram, seconds
from sim_plant import wheels
from sim_plant.report import LatencyFigures, RunSummary

#: A command (v [m/s], w [rad/s]).
Command = Tuple[float, float]
ZERO: Command = (0.0, 0.0)

#: The physics: integrate ``command`` over [t0, t0 + dt] [s]; False if it was refused.
Integrate = Callable[[Command, float, float], bool]

#: The counters a plant reports (``/diagnostics``), by name.
COUNTER_NAMES = ('steps', 'missed_steps', 'rejected_commands', 'ignored_commands',
                 'off_rate_periods')

#: :func:`start_verdict`'s answers.
WAIT, START, START_ANYWAY, REFUSE = 'wait', 'start', 'start_anyway', 'refuse'

#: A real-time period further than this share of T from T counts as off-rate.
OFF_RATE_SHARE = 0.1


def start_verdict(missing: bool, waited: float, start_timeout: float, lockstep: bool) -> str:
    """
    Return whether a run starts, from what it still misses and how long it waited.

    :param missing: whether a peer (or the start gate) is still missing.
    :param waited: [s] wall since the node was created.
    :param start_timeout: [s] the longest wait.
    :param lockstep: a lock-step run is refused after the wait (it would only count missed
        steps); a real-time one starts anyway.
    :return: :data:`START`, :data:`WAIT`, :data:`REFUSE` or :data:`START_ANYWAY`.
    """
    if not missing:
        return START
    if waited < start_timeout:
        return WAIT
    return REFUSE if lockstep else START_ANYWAY


def advance_drive(params: wheels.WheelParams, drive: wheels.DriveState, command: Command,
                  t0: float, dt: float, disturbance, integration_step: float
                  ) -> Optional[wheels.DriveState]:
    """
    Return the drive state integrated over [t0, t0 + dt], or None if it would not be finite.

    :param params: the wheel layer (off: the unicycle (33) alone).
    :param drive: the state at t0.
    :param command: held over the interval.
    :param t0: [s] plant time.
    :param dt: [s].
    :param disturbance: p(t), a :class:`~sim_plant.disturbances.DisturbanceModel`.
    :param integration_step: [s] the longest RK4 substep.
    """
    stepped = wheels.step(params, drive, command, t0, dt, disturbance, integration_step)
    if all(math.isfinite(v) for v in (*stepped.pose, *stepped.odometry, *stepped.wheel_speeds)):
        return stepped
    return None


class Stepping:
    """What both modes keep: the command in force, the counters, start and end of the run."""

    def __init__(self, period_ns: int, integrate: Integrate) -> None:
        """
        Start before the run.

        :param period_ns: T [ns], > 0.
        :param integrate: the physics (see the module docstring).
        :raises ValueError: on a period that is not positive.
        """
        if period_ns <= 0:
            raise ValueError(f'the period must be > 0 ns, got {period_ns}')
        self.period_ns = int(period_ns)
        self._integrate = integrate
        self.counters: Dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        self.held: Command = ZERO
        self.step = 0
        self.started = False
        self.finished = False
        self.wall_start: Optional[float] = None
        self.wall_time: Optional[float] = None   # [s] step 0 → the end, once finished

    def refuse_start(self) -> None:
        """End the run before its first step (its peers never came)."""
        self.finished = True

    def integrate(self, command: Command, t0: float, dt: float) -> None:
        """Integrate; a refused integration counts as a rejected command and holds zero."""
        if not self._integrate(command, t0, dt):
            self.counters['rejected_commands'] += 1
            self.held = ZERO

    def finish(self, wall: float) -> None:
        """
        End the run.

        :param wall: [s] wall clock now.
        """
        self.finished = True
        self.wall_time = wall - (self.wall_start or wall)

    def summary(self) -> RunSummary:
        """Return the run's figures (call once it has finished)."""
        return RunSummary(self.step, seconds(self.step * self.period_ns), self.wall_time or 0.0,
                          self.counters['missed_steps'], seconds(self.period_ns))


class Advance(NamedTuple):
    """
    A lock-step step k answered (or given up): what the node publishes next.

    :ivar step: k, the step that was answered.
    :ivar command: held over [t_k, t_k + T].
    :ivar missed_after: [s] the wall-clock wait that elapsed without a command; None if
        answered.
    :ivar finished: k was the last step: the run ended, nothing was integrated.
    :ivar stamp: [ns] t_(k+1), the step to publish now (None once finished).
    """

    step: int
    command: Command
    missed_after: Optional[float]
    finished: bool
    stamp: Optional[int]


class LockStep(Stepping):
    """The lock-step machine (module docstring): one step per answered odometry."""

    def __init__(self, period_ns: int, steps: Optional[int], integrate: Integrate,
                 stamped: bool = False, lockstep_timeout: float = 1.0,
                 start_timeout: float = 30.0, missed_command_policy: str = 'hold') -> None:
        """
        Wait for the start.

        :param period_ns: T [ns].
        :param steps: N, or None: until shut down.
        :param integrate: the physics.
        :param stamped: commands carry the stamp of the step they answer (TwistStamped).
        :param lockstep_timeout: [s] wall: the wait for the command of a step k > 0.
        :param start_timeout: [s] wall: the wait for the command of step 0.
        :param missed_command_policy: ``hold`` or ``zero``: what replaces a missed command.
        :raises ValueError: on an unknown policy.
        """
        super().__init__(period_ns, integrate)
        if missed_command_policy not in ('hold', 'zero'):
            raise ValueError(f'missed_command_policy: hold or zero, got '
                             f'{missed_command_policy!r}')
        self.steps = steps
        self.stamped = stamped
        self.lockstep_timeout = lockstep_timeout
        self.start_timeout = start_timeout
        self.missed_command_policy = missed_command_policy
        self.awaiting = False
        self.waiting_since = 0.0

    def start(self, wall: float) -> int:
        """
        Start the run at wall time ``wall`` [s]; return the stamp [ns] of step 0 to publish.

        :raises RuntimeError: if it had started.
        """
        if self.started:
            raise RuntimeError('the lock-step run has started already')
        self.started = True
        self.wall_start = wall
        return self.step * self.period_ns

    def published(self, wall: float) -> None:
        """Step k is out (at wall time ``wall`` [s]): its command is awaited from now."""
        self.awaiting = True
        self.waiting_since = wall

    def answers(self, stamp: Optional[int]) -> bool:
        """Return whether a command stamped ``stamp`` [ns] (None: no stamp) answers step k."""
        if self.stamped:
            return stamp == self.step * self.period_ns
        return True

    def command(self, command: Command, stamp: Optional[int], wall: float) -> Optional[Advance]:
        """
        Take a finite command; return the advance it makes, or None (ignored, counted).

        :param command: (v, w).
        :param stamp: [ns] its stamp (None: a Twist).
        :param wall: [s] wall clock now.
        """
        if not self.awaiting or not self.answers(stamp):
            self.counters['ignored_commands'] += 1
            return None
        self.held = command
        return self._advance(command, wall)

    def refused(self, stamp: Optional[int], wall: float) -> Optional[Advance]:
        """
        Count a refused command (not finite, unreadable); it still answers its step.

        :param stamp: [ns] its stamp, or None (a Twist, or a stamp that could not be read:
            stamped, that answers no step).
        :param wall: [s] wall clock now.
        :return: the advance with the held command, or None.
        """
        self.counters['rejected_commands'] += 1
        if self.awaiting and self.answers(stamp):
            return self._advance(self.held, wall)
        return None

    def poll(self, wall: float) -> Optional[Advance]:
        """
        Give up on the awaited command if its wait is over.

        :param wall: [s] wall clock now.
        :return: the missed advance, or None (not awaiting, or still within the wait).
        """
        if self.finished or not self.awaiting:
            return None
        limit = self.start_timeout if self.step == 0 else self.lockstep_timeout
        if wall - self.waiting_since <= limit:
            return None
        self.counters['missed_steps'] += 1
        if self.missed_command_policy == 'zero':
            self.held = ZERO
        return self._advance(self.held, wall, missed_after=limit)

    def _advance(self, command: Command, wall: float,
                 missed_after: Optional[float] = None) -> Advance:
        self.awaiting = False
        answered = self.step
        if self.steps is not None and self.step >= self.steps:
            self.finish(wall)
            return Advance(answered, command, missed_after, True, None)
        self.integrate(command, seconds(self.step * self.period_ns), seconds(self.period_ns))
        self.step += 1
        self.counters['steps'] += 1
        return Advance(answered, command, missed_after, False, self.step * self.period_ns)


class Tick(NamedTuple):
    """
    A real-time tick: what the node publishes.

    :ivar kind: :data:`RealTime.RESTART` (plant time starts: odometry at 0, nothing
        integrated), :data:`RealTime.STEP` (integrated up to now) or :data:`RealTime.IDLE`
        (the run has finished: nothing).
    :ivar command: in force from now on (the applied command and the odometry's twist).
    :ivar t: [s] plant time of the odometry.
    :ivar jumped_back: a restart because the clock went backwards.
    :ivar came_to_rest: the command timeout struck at this tick.
    :ivar finished: this tick ended the run.
    """

    kind: str
    command: Command
    t: float
    jumped_back: bool = False
    came_to_rest: bool = False
    finished: bool = False


class Arrival(NamedTuple):
    """
    A real-time command taken.

    :ivar applied: ``arrival`` latch, once running: the command is in force from now.
    :ivar came_to_rest: the command timeout struck while integrating up to the arrival.
    :ivar back: commands had timed out and this one ends the rest.
    """

    applied: bool
    came_to_rest: bool
    back: bool


class RealTime(Stepping):
    """The real-time latch (module docstring): integrate over the node clock's time."""

    RESTART, STEP, IDLE = 'restart', 'step', 'idle'

    def __init__(self, period_ns: int, duration: Optional[float], integrate: Integrate,
                 command_latch: str = 'tick', cmd_timeout: float = 0.5) -> None:
        """
        Wait for the first tick.

        :param period_ns: T [ns] (the timer's period).
        :param duration: [s] plant time the run lasts; None: until shut down.
        :param integrate: the physics.
        :param command_latch: ``tick`` or ``arrival``.
        :param cmd_timeout: [s] a command older than this brings the robot to rest; 0 = off.
        :raises ValueError: on an unknown latch.
        """
        super().__init__(period_ns, integrate)
        if command_latch not in ('tick', 'arrival'):
            raise ValueError(f'command_latch: tick or arrival, got {command_latch!r}')
        self.duration = duration
        self.command_latch = command_latch
        self.cmd_timeout = cmd_timeout
        self.received: Command = ZERO           # tick latch: taken at the next tick
        self.last_tick: Optional[int] = None    # [ns] node clock of the last integration
        self.origin: Optional[int] = None       # [ns] node clock at plant time 0
        self.last_receipt: Optional[int] = None  # [ns] node clock at the last command
        self.resting = False
        self.unanswered_odometry: Optional[int] = None   # [ns] stamp of the last odometry
        self.latency = LatencyHistogram()

    def tick(self, now: int, wall: float) -> Tick:
        """
        Take the timer's tick at node-clock time ``now`` [ns], wall time ``wall`` [s].

        The node publishes odometry stamped ``now`` for every tick but an idle one: it is
        counted as unanswered from here.
        """
        if self.last_tick is None or now < self.last_tick:
            jumped_back = self.last_tick is not None
            self.origin = self.last_tick = now
            self.started = True
            self.wall_start = wall
            if self.command_latch == 'tick':
                self.held = self.received
            self.unanswered_odometry = now
            return Tick(self.RESTART, self.held, 0.0, jumped_back=jumped_back)
        if self.finished:
            return Tick(self.IDLE, self.held, seconds(self.last_tick - self.origin))
        interval = now - self.last_tick
        if abs(interval - self.period_ns) > OFF_RATE_SHARE * self.period_ns:
            self.counters['off_rate_periods'] += 1
        command, came_to_rest = self._advance_to(now)
        if self.command_latch == 'tick' and not self.resting:
            # The newest command takes effect now; the odometry reports the twist in force
            # from its stamp on (REP 105: the body velocity at the stamp).
            self.held = command = self.received
        self.counters['steps'] += 1
        t = seconds(now - self.origin)
        self.unanswered_odometry = now
        finished = self.duration is not None and t >= self.duration
        if finished:
            self.step = self.counters['steps']
            self.finish(wall)
        return Tick(self.STEP, command, t, came_to_rest=came_to_rest, finished=finished)

    def command(self, command: Command, now: int) -> Arrival:
        """
        Take a finite command that arrived at node-clock time ``now`` [ns].

        ``tick`` latch: it waits for the next tick; ``arrival``: the state is integrated up to
        now with the old command, and this one is in force from now.  Either way it answers
        the last odometry, if that had no answer yet (the latency).
        """
        came_to_rest = applied = False
        if self.command_latch == 'arrival':
            _, came_to_rest = self._advance_to(now)
            self.held = command
            applied = self.last_tick is not None
        else:
            self.received = command
        self.last_receipt = now
        if self.unanswered_odometry is not None:
            self.latency.add(now - self.unanswered_odometry)
            self.unanswered_odometry = None
        back, self.resting = self.resting, False
        return Arrival(applied, came_to_rest, back)

    def refused(self) -> None:
        """Count a refused command (not finite, unreadable): the held command stays."""
        self.counters['rejected_commands'] += 1

    def periods_within(self) -> Optional[float]:
        """Return the share of periods within 10 % of T so far (None before a period)."""
        steps = self.counters['steps']
        return 1.0 - self.counters['off_rate_periods'] / steps if steps else None

    def summary(self) -> RunSummary:
        """Return the run's figures, its rate and latency included (once finished)."""
        summary = super().summary()
        if self.last_tick is not None:
            # Real time integrates the time that elapsed, ticks skipped in a stall included.
            summary = summary._replace(simulated_seconds=seconds(self.last_tick - self.origin))
        within = self.periods_within()
        latency = None
        if self.latency.count:
            h = self.latency
            latency = LatencyFigures(seconds(h.percentile(0.5)), seconds(h.percentile(0.99)),
                                     seconds(h.max_ns), h.count)
        return summary._replace(periods_within_10_percent=within, latency=latency)

    def _advance_to(self, now: int) -> Tuple[Command, bool]:
        """Integrate from the last integration to ``now``; return (command, came to rest)."""
        command = self.held
        if self.last_tick is None or self.finished or now <= self.last_tick:
            return command, False
        came_to_rest = False
        timeout = self.cmd_timeout
        if timeout > 0.0 and (self.last_receipt is None
                              or seconds(now - self.last_receipt) > timeout):
            came_to_rest = not self.resting and self.last_receipt is not None
            self.resting = self.last_receipt is not None
            # At rest the zero command is the one in force: a command that arrives later
            # takes over from zero, never from the stale one.
            command = self.held = ZERO
        self.integrate(command, seconds(self.last_tick - self.origin),
                       seconds(now - self.last_tick))
        self.last_tick = now
        return command, came_to_rest
