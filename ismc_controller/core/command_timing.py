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
A running controller's command timing: when its command takes effect, what the robot held.

:mod:`ismc_controller.core.latency` states the delay model of a robot that latches its command
at its own ticks, (P1), the pose predictor and the integral correction (P2), as pure functions
of known inputs: the tick period T, the latency L, the commands pending, what was applied.  A
controller running against a real robot knows none of these exactly; it estimates them from
what it has seen.  This module is that estimate and its bookkeeping — the state a controller
carries from one odometry message to the next — so that the ROS node
(``ros/controller_node.py``) only converts messages, reads its clock and calls it.

Why a module of its own, not more of ``latency.py``: ``latency.py`` is stateless math shared
with the ROS-free simulation (``system/simulation.py``), which knows n and the plant exactly
and keeps its own, exact, bookkeeping; what is here is stateful and estimated, and only a
controller that has to guess n needs it.  The two classes are independent: the predictor
chooses the instant the law is evaluated for, the corrector repairs the integral afterwards
by what the robot reports it applied.

Symbols
-------
=============  =====  ==========================================================================
symbol         unit   meaning
=============  =====  ==========================================================================
t_k            ns     stamp of the k-th odometry message (the robot's tick)
a_k            s      its age on arrival: node clock at receipt − t_k
c_k            s      compute time of step k: odometry receipt → command published
T̂              s      running mean of the robot's tick period
Ĉ              s      running mean of the compute time
τ_c            s      ``command_transport``: publishing a command → the robot applying it
L̂_k            s      estimated loop latency
n_k            —      ticks until the command answering t_k takes effect, 1 … N (N = 8)
u_j            m/s,   the commands sent, (v, w), newest last (the last N kept)
               rad/s
λ_k            ns     the law time: the instant step k is evaluated for
ū_i, τ_i       —, ns  the command the robot reports it applied from its tick τ_i on
=============  =====  ==========================================================================

The latency predictor (:class:`LatencyPredictor`)
-------------------------------------------------
Tick period, from the odometry stamps (an interval outside (0, 0.2] s — a repeated stamp, a
gap, a restart — is no period and leaves T̂ as it is; time constant ≈ 20 ticks)::

    T̂ ← Δt_1 (the first interval),   T̂ ← T̂ + 0.05·(Δt_k − T̂),   Δt_k = t_k − t_{k−1}   (C1)

Compute time (Ĉ_0 = 0, time constant ≈ 10 steps)::

    Ĉ ← Ĉ + 0.1·(c_k − Ĉ)                                                               (C2)

Latency and delay, the latter by (P1)::

    L̂_k = max(a_k, 0) + Ĉ + τ_c,   n_k = min(N, ⌊L̂_k / T̂⌋ + 1)                          (C3)

With m commands sent, u_1 … u_m, the one in force at t_k is the n-th newest, u_{m−n+1}
(zero if fewer than n were sent), and the pending ones, sent but not in force yet, are the
n − 1 newest, u_{m−n+2} … u_m.  The law is evaluated for the tick the command takes effect at::

    λ_k = t_k + round(n_k·T̂·10⁹) ns                                                     (C4)

with the pose there from :func:`~ismc_controller.core.latency.predict_pose` (the measured body
twist over the first period, the pending commands plus p̂ over the others).  Where the
measured twist is unusable — not finite, exactly zero while a non-zero command is in force (an
odometry that leaves it empty), or not wanted (``prediction_twist: command``) — the command in
force stands for it: (v, 0, w) of u_{m−n+1}, so p̂ = 0.

The law's interval is the time between the instants it is evaluated for, never negative (a
shorter lead than last time cannot move the law back in time), and 0 at a new t0::

    dt_k = max(0, λ_k − λ_{k−1}) · 10⁻⁹ s                                                (C5)

The integral correction (:class:`IntegralCorrector`)
----------------------------------------------------
Each step of the law with dt_k > 0 (or the first after a new t0) opens an interval
[λ_k, λ_{k+1}) over which the law assumed u_k held, with its input gain Hg_k
(:func:`~ismc_controller.core.latency.input_gain`).  The robot's reports (τ_i, ū_i) say what it
held.  An interval is corrected by Δ_k of (P2),
:func:`~ismc_controller.core.latency.integral_correction`, once a report has reached its start
(τ_last ≥ λ_k): the command latched then is held to λ_{k+1}, the next interval's start (the
current law time for the newest).  A report stamped before the last one means the robot
restarted: the earlier reports are forgotten.  A new t0 forgets the intervals (nothing before
it is corrected).  Reports before the last one at or before an interval's start are dropped,
and at most eight are read per interval.

ROS-free core: standard library only.
"""

from __future__ import annotations

import collections
import itertools
import math
from typing import Deque, List, NamedTuple, Optional, Tuple

from ismc_controller.core.latency import (Command, Gain, input_gain, integral_correction,
                                          latch_periods, Pose, predict_pose, Twist)
from ismc_controller.core.timing import seconds

#: N of (C3): the longest delay, in robot ticks, the predictor models (a longer one is held
#: at it; odometry older than ``max_odom_age`` is skipped anyway).
MAX_LATCH_PERIODS = 8
#: The longest interval between odometry stamps that counts as a tick period in (C1) [s].
MAX_TICK_PERIOD = 0.2
#: The weight of a new sample in the running means (C1) and (C2).
PERIOD_WEIGHT = 0.05
COMPUTE_WEIGHT = 0.1
#: Reports and law intervals the corrector keeps (a few periods are ever outstanding).
CORRECTION_HISTORY = 256
#: The robot's reports read per interval by (P2) (usually one or two cover it).
REPORTS_PER_INTERVAL = 8

_NO_COMMAND: Command = (0.0, 0.0)


def law_interval(previous: Optional[int], law_time: int) -> float:
    """
    Return dt of (C5): the time the law integrates over, from the last law time to this one.

    :param previous: λ_{k−1}, the instant the last step was evaluated for [ns]; None at a new
        t0 (the law has not stepped since it was reset).
    :param law_time: λ_k [ns].
    :return: dt ≥ 0 [s].
    """
    if previous is None:
        return 0.0
    dt = seconds(law_time - previous)
    return 0.0 if dt < 0.0 else dt


class Prediction(NamedTuple):
    """What the law is evaluated for in step k, (C3) and (C4)."""

    periods: int     #: n_k, ticks until the command takes effect
    lead: float      #: n_k·T̂ [s]: how far ahead of the odometry stamp
    law_time: int    #: λ_k = t_k + lead [ns]
    pose: Pose       #: the pose predicted at λ_k (x [m], y [m], θ [rad])


class LatencyPredictor:
    """
    The estimate of when a command takes effect, and of the pose then: (C1)–(C4).

    Feed it every odometry stamp used (:meth:`observe_stamp`), every command sent
    (:meth:`record_sent`) and every step's compute time (:meth:`record_compute_time`); ask it
    for the instant and pose the law is evaluated for (:meth:`predict`).
    """

    def __init__(self, max_periods: int = MAX_LATCH_PERIODS) -> None:
        """
        Start with nothing seen: T̂ unknown, Ĉ = 0, no command sent.

        :param max_periods: N of (C3), ≥ 1.
        :raises ValueError: if ``max_periods`` < 1.
        """
        if max_periods < 1:
            raise ValueError(f'max_periods must be >= 1, got {max_periods!r}')
        self.max_periods = int(max_periods)
        self._sent: Deque[Command] = collections.deque(maxlen=self.max_periods)
        self._period: Optional[float] = None
        self._compute_time = 0.0
        self._last_stamp: Optional[int] = None

    @property
    def period(self) -> Optional[float]:
        """Return T̂ of (C1) [s], or None before the first interval."""
        return self._period

    @property
    def compute_time(self) -> float:
        """Return Ĉ of (C2) [s]."""
        return self._compute_time

    @property
    def sent(self) -> Tuple[Command, ...]:
        """Return the commands sent that the predictor keeps, oldest first (at most N)."""
        return tuple(self._sent)

    def observe_stamp(self, stamp: int) -> Optional[float]:
        """
        Update T̂ by (C1) with a new odometry stamp.

        :param stamp: t_k [ns].
        :return: T̂ [s], or None while it is not known (the first stamp).
        """
        last, self._last_stamp = self._last_stamp, stamp
        if last is None:
            return self._period
        interval = seconds(stamp - last)
        if 0.0 < interval <= MAX_TICK_PERIOD:
            if self._period is None:
                self._period = interval
            else:
                self._period += PERIOD_WEIGHT * (interval - self._period)
        return self._period

    def record_compute_time(self, spent: float) -> None:
        """
        Update Ĉ by (C2).

        :param spent: c_k, odometry receipt → command published [s].
        """
        self._compute_time += COMPUTE_WEIGHT * (spent - self._compute_time)

    def record_sent(self, command: Command) -> None:
        """
        Remember a command sent to the robot (zero commands too: the robot latches them).

        :param command: (v [m/s], w [rad/s]).
        """
        self._sent.append((float(command[0]), float(command[1])))

    def predict(self, stamp: int, pose: Pose, twist: Twist, age: float, transport: float,
                use_measured_twist: bool = True) -> Prediction:
        """
        Choose the instant the law is evaluated for, (C3)–(C4), and predict the pose there.

        :param stamp: t_k, the odometry stamp [ns].
        :param pose: the measured pose at t_k (x [m], y [m], θ [rad]).
        :param twist: the measured body twist at t_k (vx [m/s], vy [m/s], w [rad/s]).
        :param age: a_k, the odometry's age on arrival [s].
        :param transport: τ_c, the assumed command transport [s].
        :param use_measured_twist: False: predict from the commands alone (p̂ = 0).
        :return: n_k, the lead, λ_k and the predicted pose.
        :raises ValueError: while T̂ is not known (no interval seen yet).
        """
        period = self._period
        if period is None:
            raise ValueError('the tick period is not known yet: no prediction')
        latency = max(age, 0.0) + self._compute_time + transport
        periods = latch_periods(latency, period, self.max_periods)
        sent = list(self._sent)
        in_force = sent[-periods] if len(sent) >= periods else _NO_COMMAND
        pending = sent[len(sent) - periods + 1:] if periods > 1 else []
        if not use_measured_twist or not all(map(math.isfinite, twist)) \
                or (tuple(twist) == (0.0, 0.0, 0.0) and in_force != _NO_COMMAND):
            # No usable twist (an odometry that leaves it empty reads exactly zero while the
            # robot is commanded to move): predict from the commands alone.
            twist = (in_force[0], 0.0, in_force[1])
        lead = periods * period
        moved = predict_pose(pose, twist, pending, in_force, period)
        return Prediction(periods, lead, stamp + int(round(lead * 1e9)), moved)


class IntegralCorrector:
    """
    The law's intervals and the robot's reports of what it applied; Δ of (P2) when both are in.

    Feed it each report (:meth:`record_applied`) and each law step (:meth:`record_step`);
    before a step, apply the corrections :meth:`due` returns (``law.adjust_integral``), and
    call :meth:`restart` at every new t0.
    """

    def __init__(self, history: int = CORRECTION_HISTORY) -> None:
        """
        Start with no report and no interval.

        :param history: reports and intervals kept (the oldest go first), ≥ 1.
        :raises ValueError: if ``history`` < 1.
        """
        if history < 1:
            raise ValueError(f'history must be >= 1, got {history!r}')
        self._applied: Deque[Tuple[int, Command]] = collections.deque(maxlen=history)
        self._intervals: Deque[Tuple[int, Command, Gain]] = collections.deque(maxlen=history)

    @property
    def outstanding(self) -> int:
        """Return the number of law intervals not corrected yet."""
        return len(self._intervals)

    def record_applied(self, tick: int, command: Command) -> bool:
        """
        Remember that the robot applied ``command`` from its tick ``tick`` on.

        :param tick: τ_i [ns]; one before the last report's means the robot restarted.
        :param command: ū_i, (v [m/s], w [rad/s]).
        :return: False if the command is not finite (ignored: what was applied is unknown).
        """
        if not all(map(math.isfinite, command)):
            return False
        if self._applied and tick < self._applied[-1][0]:
            self._applied.clear()  # the robot restarted
        self._applied.append((tick, (command[0], command[1])))
        return True

    def record_step(self, law_time: int, command: Command, error: Tuple[float, float, float],
                    dt: float) -> None:
        """
        Open the interval of a law step, if it has one: dt > 0, or the first after a t0.

        :param law_time: λ_k, the instant the step was evaluated for [ns].
        :param command: u_k, the command the step sent (v [m/s], w [rad/s]).
        :param error: qe at the step (xe [m], ye [m], θe [rad]), for Hg.
        :param dt: the step's dt [s] (a step with dt = 0 repeats the last: no new interval).
        """
        if dt > 0.0 or not self._intervals:
            self._intervals.append((law_time, command, input_gain(error)))

    def restart(self) -> None:
        """Forget the intervals: a new t0, nothing before it is corrected (reports stay)."""
        self._intervals.clear()

    def due(self, law_time: int) -> List[Tuple[float, float]]:
        """
        Return the corrections the reports now allow, and close their intervals.

        :param law_time: λ_k of the step about to run [ns]: the end of the newest interval.
        :return: the non-zero Δ of (P2), (for s1, for s2), oldest interval first.
        """
        corrections: List[Tuple[float, float]] = []
        applied = self._applied
        if not applied:
            return corrections
        while self._intervals and self._intervals[0][0] <= applied[-1][0]:
            start, command, gain = self._intervals.popleft()
            end = self._intervals[0][0] if self._intervals else law_time
            # Reports from the last tick at or before start on (few: usually one or two).
            while len(applied) > 1 and applied[1][0] <= start:
                applied.popleft()
            delta = integral_correction(start, end, command, gain,
                                        list(itertools.islice(applied, 0, REPORTS_PER_INTERVAL)))
            if delta != (0.0, 0.0):
                corrections.append(delta)
        return corrections
