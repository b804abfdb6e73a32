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
Faults between the nodes: one parameter table, seeded schedules, ROS-free.

The fault relay (:mod:`ismc_controller.ros.fault_relay`) and the ROS-free faulty loop
(:mod:`ismc_controller.system.fault_simulation`) both call this module, step by step, so a
lock-step run through the relay and the simulation see the same faults.

Time is the lock-step step k (t_k = k·T).  Each step the plant's odometry q_k enters
:class:`OdometryPath` and leaves as the messages the controller receives in that step; each
command the controller sends enters :class:`CommandPath` and leaves as the command the plant
holds over [t_k, t_k+1).  What a path does, in this order:

Odometry (a sensor fault acts where the message is made, a transport fault on the way):

1. **jump** (an EKF reset): from ``jump_time`` on the pose carries the offset
   (``jump_x``, ``jump_y``, ``jump_theta``);
2. **bias** (``position_bias_x``, ``position_bias_y``, ``heading_bias``) and Gaussian **noise**
   (σ = ``position_noise`` on x and y, ``heading_noise`` on θ);
3. **frozen** for ``freeze_duration`` from ``freeze_time``: the message of the first frozen
   step repeats (same stamp, same pose);
4. per message with its probability: **non-finite** (x becomes NaN, +Inf or −Inf), **bad
   quaternion** (zero, or scaled by 2), stamp **backwards** (one period before the last stamp
   made), **duplicate** stamp (the last stamp made);
5. **loss**: dropped with ``odom_drop_probability``, or inside a **burst** (a burst of
   ``odom_burst_length`` steps starts with ``odom_burst_probability``);
6. **delay**: delivered ``odom_delay`` + U{0 … ``odom_jitter``} steps later; with jitter a later
   message can overtake an earlier one (**reordering**).  Messages arriving in one step come in
   the order they were made.

Commands: loss and delay as above (``cmd_*``); of the commands arriving in one step the plant
holds the last to arrive (with reordering an older one can override a newer one), and when
none arrives it holds what it held (a robot base's zero-order hold).  Then the **actuator**
(inside the robot, so after transport): **stuck** at the command held at ``stuck_time`` for
``stuck_duration``; **scale** (``scale_v``, ``scale_w``: a wheel-radius error);
**dead-zone** (|v| < ``dead_zone_v`` → 0); **saturation** (|v| ≤ ``saturation_v``).

Randomness: each fault draws from its own stream ``default_rng([seed, stream])`` and draws the
same numbers every step whether it is on or not, so turning one fault on does not move
another's schedule, and a schedule is a pure function of (parameters, step).

Standard library and numpy only.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Dict, List, NamedTuple, Optional, Tuple

from ismc_controller.core.geometry import yaw_to_quaternion
from ismc_controller.core.parameters import spec, specs
import numpy as np

_P = {'minimum': 0.0, 'maximum': 1.0}           # a probability
_STEPS = {'minimum': 0, 'maximum': 1000}        # a count of control periods
_LENGTH = {'minimum': -1e4, 'maximum': 1e4}     # [m] or [rad] offsets
_TIME = {'minimum': 0.0, 'maximum': 1e6}        # [s]


@dataclasses.dataclass(frozen=True)
class FaultParams:
    """Every injectable fault, each a set of these parameters (all off by default)."""

    seed: int = spec(0, 'Seed of every fault schedule.', minimum=0, maximum=2 ** 63 - 1)
    odom_drop_probability: float = spec(0.0, 'Probability that an odometry message is lost.',
                                        **_P)
    odom_burst_probability: float = spec(0.0, 'Probability per step that a burst of odometry '
                                         'loss starts.', **_P)
    odom_burst_length: int = spec(10, 'Length of an odometry loss burst [steps].',
                                  minimum=1, maximum=100000)
    odom_delay: int = spec(0, 'Transport delay of odometry [control periods].', **_STEPS)
    odom_jitter: int = spec(0, 'Extra odometry delay, uniform in 0 … this [periods]; '
                            'reorders messages.', **_STEPS)
    cmd_drop_probability: float = spec(0.0, 'Probability that a command is lost.', **_P)
    cmd_burst_probability: float = spec(0.0, 'Probability per step that a burst of command '
                                        'loss starts.', **_P)
    cmd_burst_length: int = spec(10, 'Length of a command loss burst [steps].',
                                 minimum=1, maximum=100000)
    cmd_delay: int = spec(0, 'Transport delay of commands [control periods].', **_STEPS)
    cmd_jitter: int = spec(0, 'Extra command delay, uniform in 0 … this [periods]; reorders '
                           'commands.', **_STEPS)
    position_noise: float = spec(0.0, 'σ of the Gaussian noise on the odometry x and y.', 'm',
                                 minimum=0.0, maximum=100.0)
    heading_noise: float = spec(0.0, 'σ of the Gaussian noise on the odometry heading.', 'rad',
                                minimum=0.0, maximum=10.0)
    position_bias_x: float = spec(0.0, 'Bias on the odometry x.', 'm', **_LENGTH)
    position_bias_y: float = spec(0.0, 'Bias on the odometry y.', 'm', **_LENGTH)
    heading_bias: float = spec(0.0, 'Bias on the odometry heading.', 'rad', **_LENGTH)
    freeze_time: float = spec(0.0, 'Start of frozen odometry (the same message repeated).',
                              's', **_TIME)
    freeze_duration: float = spec(0.0, 'Length of frozen odometry (0 = off).', 's', **_TIME)
    nonfinite_probability: float = spec(0.0, 'Probability that an odometry message carries '
                                        'NaN or ±Inf in x.', **_P)
    bad_quaternion_probability: float = spec(0.0, 'Probability that an odometry message '
                                             'carries a zero or non-unit quaternion.', **_P)
    stamp_back_probability: float = spec(0.0, 'Probability that an odometry stamp goes back '
                                         'one period before the last one.', **_P)
    stamp_duplicate_probability: float = spec(0.0, 'Probability that an odometry message '
                                              'repeats the last stamp.', **_P)
    jump_time: float = spec(0.0, 'Time of an odometry reset (a jump of the pose; 0 = off).',
                            's', **_TIME)
    jump_x: float = spec(0.0, 'x offset of the odometry after the jump.', 'm', **_LENGTH)
    jump_y: float = spec(0.0, 'y offset of the odometry after the jump.', 'm', **_LENGTH)
    jump_theta: float = spec(0.0, 'Heading offset of the odometry after the jump.', 'rad',
                             **_LENGTH)
    saturation_v: float = spec(0.0, 'Actuator limit on |v| (0 = off).', 'm/s',
                               minimum=0.0, maximum=1e4)
    saturation_w: float = spec(0.0, 'Actuator limit on |w| (0 = off).', 'rad/s',
                               minimum=0.0, maximum=1e4)
    dead_zone_v: float = spec(0.0, 'Actuator dead-zone: |v| below this gives 0.', 'm/s',
                              minimum=0.0, maximum=1e4)
    dead_zone_w: float = spec(0.0, 'Actuator dead-zone: |w| below this gives 0.', 'rad/s',
                              minimum=0.0, maximum=1e4)
    scale_v: float = spec(1.0, 'Actuator scale on v (a wheel-radius error; 1 = none).',
                          minimum=-10.0, maximum=10.0)
    scale_w: float = spec(1.0, 'Actuator scale on w (1 = none).', minimum=-10.0, maximum=10.0)
    stuck_time: float = spec(0.0, 'Start of a stuck command (the actuator holds the command '
                             'of this instant).', 's', **_TIME)
    stuck_duration: float = spec(0.0, 'Length of the stuck command (0 = off).', 's', **_TIME)

    @property
    def active(self) -> Tuple[str, ...]:
        """Return the names of the fields not at their defaults (the faults switched on)."""
        return tuple(f.name for f in specs(self) if f.name != 'seed'
                     and getattr(self, f.name) != f.default)


@dataclasses.dataclass(frozen=True)
class RelayNodeParams:
    """ROS-side options of the fault relay node."""

    odom_rate: float = spec(200.0, 'The plant step rate (its odom_rate): step k = stamp / T.',
                            'Hz', minimum=1.0, maximum=10000.0)
    plant_stamped: bool = spec(False, 'Send the plant TwistStamped (stamped t_k) instead of '
                               'Twist.')
    answer_timeout: float = spec(0.05, 'Wall-clock wait for an answer to a message stamped '
                                 'before one already answered (a lock-step controller '
                                 'leaves those unanswered).', 's', minimum=0.0, maximum=60.0)


# The random streams, one per fault (the index is part of the seed).
_STREAMS = ('odom_loss', 'odom_delay', 'noise', 'corruption', 'cmd_loss', 'cmd_delay')


class OdometrySample(NamedTuple):
    """One odometry message as the controller receives it (pose and raw quaternion)."""

    stamp: int                  # [ns]
    x: float                    # [m]
    y: float                    # [m]
    quaternion: Tuple[float, float, float, float]  # (x, y, z, w)
    step: int                   # the plant step it was made from


class Event(NamedTuple):
    """One injected fault, for the record: the step, what, and a detail."""

    step: int
    fault: str
    detail: str = ''


class _Loss:
    """Independent drops plus bursts, from one stream (two draws per step)."""

    def __init__(self, rng: np.random.Generator, probability: float, burst_probability: float,
                 burst_length: int) -> None:
        self._rng, self._p, self._burst_p = rng, probability, burst_probability
        self._burst_length, self._burst_left = burst_length, 0

    def lost(self) -> Optional[str]:
        drop, burst = self._rng.random(2)
        if self._burst_left == 0 and burst < self._burst_p:
            self._burst_left = self._burst_length
        if self._burst_left > 0:
            self._burst_left -= 1
            return 'burst'
        return 'drop' if drop < self._p else None


class _Delay:
    """Delay plus uniform jitter in whole steps, from one stream (one draw per step)."""

    def __init__(self, rng: np.random.Generator, delay: int, jitter: int) -> None:
        self._rng, self._delay, self._jitter = rng, delay, jitter

    def steps(self) -> int:
        draw = self._rng.random()
        return self._delay + min(int(draw * (self._jitter + 1)), self._jitter)


def _rngs(seed: int) -> Dict[str, np.random.Generator]:
    return {name: np.random.default_rng([seed, index]) for index, name in enumerate(_STREAMS)}


class OdometryPath:
    """
    The odometry from the plant to the controller, with its faults.

    :param params: the faults.
    :param period_ns: the control period T [ns].
    """

    def __init__(self, params: FaultParams, period_ns: int) -> None:
        """Seed the streams."""
        rngs = _rngs(params.seed)
        self.params, self._period = params, period_ns
        self._loss = _Loss(rngs['odom_loss'], params.odom_drop_probability,
                           params.odom_burst_probability, params.odom_burst_length)
        self._delay = _Delay(rngs['odom_delay'], params.odom_delay, params.odom_jitter)
        self._noise, self._corruption = rngs['noise'], rngs['corruption']
        self._in_flight: List[Tuple[int, int, OdometrySample]] = []  # (arrival, made, sample)
        self._frozen: Optional[OdometrySample] = None
        self._last_stamp: Optional[int] = None
        self.events: List[Event] = []

    def _in_window(self, t: float, start: float, duration: float) -> bool:
        return duration > 0.0 and start <= t < start + duration

    def _make(self, step: int, pose: Tuple[float, float, float],
              quaternion: Tuple[float, float, float, float]) -> OdometrySample:
        p = self.params
        t = step * self._period * 1e-9
        x, y, theta = pose
        heading = theta
        if p.jump_time > 0.0 and t >= p.jump_time:
            if t - self._period * 1e-9 < p.jump_time:
                self.events.append(Event(step, 'jump', f'({p.jump_x}, {p.jump_y}, '
                                         f'{p.jump_theta})'))
            x, y, theta = x + p.jump_x, y + p.jump_y, theta + p.jump_theta
        noise = self._noise.standard_normal(3)
        x += p.position_bias_x + p.position_noise * noise[0]
        y += p.position_bias_y + p.position_noise * noise[1]
        theta += p.heading_bias + p.heading_noise * noise[2]
        stamp = step * self._period
        nonfinite, kind, bad_q, back, duplicate = self._corruption.random(5)
        if self._in_window(t, p.freeze_time, p.freeze_duration):
            if self._frozen is None:
                q = quaternion if theta == heading else yaw_to_quaternion(theta)
                self._frozen = OdometrySample(stamp, x, y, q, step)
            self.events.append(Event(step, 'frozen', f'stamp {self._frozen.stamp}'))
            self._last_stamp = self._frozen.stamp
            return self._frozen._replace(step=step)
        self._frozen = None
        # The plant's own quaternion when the heading is untouched (no second round trip).
        q = quaternion if theta == heading else yaw_to_quaternion(theta)
        if nonfinite < p.nonfinite_probability:
            x = (math.nan, math.inf, -math.inf)[min(int(kind * 3), 2)]
            self.events.append(Event(step, 'nonfinite', repr(x)))
        if bad_q < p.bad_quaternion_probability:
            q = (0.0, 0.0, 0.0, 0.0) if kind < 0.5 else tuple(2.0 * c for c in q)
            self.events.append(Event(step, 'bad_quaternion', repr(q)))
        if self._last_stamp is not None and back < p.stamp_back_probability:
            stamp = max(self._last_stamp - self._period, 0)
            self.events.append(Event(step, 'stamp_back', str(stamp)))
        elif self._last_stamp is not None and duplicate < p.stamp_duplicate_probability:
            stamp = self._last_stamp
            self.events.append(Event(step, 'stamp_duplicate', str(stamp)))
        self._last_stamp = stamp
        return OdometrySample(stamp, x, y, q, step)

    def step(self, step: int, pose: Tuple[float, float, float],
             quaternion: Tuple[float, float, float, float]) -> List[OdometrySample]:
        """
        Take the plant's odometry of one step; return what the controller receives in it.

        :param step: the plant step k (called for k = 0, 1, 2 … in order).
        :param pose: the plant's measured pose (x, y, θ) at t_k, θ as its quaternion says.
        :param quaternion: the plant's quaternion (x, y, z, w), passed on when no heading
            fault changes θ.
        :return: the messages delivered in this step, in delivery order (possibly none).
        """
        sample = self._make(step, pose, quaternion)
        lost = self._loss.lost()
        delay = self._delay.steps()
        if lost is not None:
            self.events.append(Event(step, f'odom_{lost}'))
        else:
            if delay:
                self.events.append(Event(step, 'odom_delay', f'{delay} steps'))
            self._in_flight.append((step + delay, step, sample))
        arrived = sorted(e for e in self._in_flight if e[0] <= step)
        self._in_flight = [e for e in self._in_flight if e[0] > step]
        return [entry[2] for entry in arrived]


class CommandPath:
    """
    The commands from the controller to the wheels, with transport and actuator faults.

    :param params: the faults.
    :param period_ns: the control period T [ns].
    """

    def __init__(self, params: FaultParams, period_ns: int) -> None:
        """Seed the streams; the wheels hold (0, 0) until a command arrives."""
        rngs = _rngs(params.seed)
        self.params, self._period = params, period_ns
        self._loss = _Loss(rngs['cmd_loss'], params.cmd_drop_probability,
                           params.cmd_burst_probability, params.cmd_burst_length)
        self._delay = _Delay(rngs['cmd_delay'], params.cmd_delay, params.cmd_jitter)
        self._in_flight: List[Tuple[int, int, int, Tuple[float, float]]] = []
        self._sent = 0
        self._held: Tuple[float, float] = (0.0, 0.0)
        self._stuck: Optional[Tuple[float, float]] = None
        self.events: List[Event] = []

    def send(self, step: int, command: Tuple[float, float]) -> None:
        """
        Take one command the controller sent in a step (any number per step, in order).

        :param step: the plant step k it was sent in.
        :param command: (v [m/s], w [rad/s]).
        """
        lost = self._loss.lost()
        delay = self._delay.steps()
        self._sent += 1
        if lost is not None:
            self.events.append(Event(step, f'cmd_{lost}'))
            return
        if delay:
            self.events.append(Event(step, 'cmd_delay', f'{delay} steps'))
        self._in_flight.append((step + delay, step, self._sent, command))

    def applied(self, step: int) -> Tuple[float, float]:
        """
        Return the command the wheels apply over [t_k, t_k+1), after everything sent in step k.

        :param step: the plant step k (called once per step, in order).
        """
        arrived = sorted(e for e in self._in_flight if e[0] <= step)
        self._in_flight = [e for e in self._in_flight if e[0] > step]
        if arrived:
            self._held = arrived[-1][3]
        return self.actuate(step, self._held)

    def actuate(self, step: int, command: Tuple[float, float]) -> Tuple[float, float]:
        """Return what the actuator makes of a command (stuck, scale, dead-zone, saturation)."""
        p = self.params
        t = step * self._period * 1e-9
        v, w = command
        if p.stuck_duration > 0.0 and p.stuck_time <= t < p.stuck_time + p.stuck_duration:
            if self._stuck is None:
                self._stuck = (v, w)
                self.events.append(Event(step, 'stuck', repr(self._stuck)))
            v, w = self._stuck
        else:
            self._stuck = None
        v, w = v * p.scale_v, w * p.scale_w
        if abs(v) < p.dead_zone_v:
            v = 0.0
        if abs(w) < p.dead_zone_w:
            w = 0.0
        if p.saturation_v > 0.0:
            v = min(max(v, -p.saturation_v), p.saturation_v)
        if p.saturation_w > 0.0:
            w = min(max(w, -p.saturation_w), p.saturation_w)
        return (v, w)


#: The controller's conflict rule (:mod:`ismc_controller.ros.intruders`): how many recent
#: (stamp, pose) pairs it remembers — 5 s at 200 Hz, as a second source's messages can lag
#: the plant's by many steps (measured in one process: over 16).
REMEMBERED_STAMPS = 1000


def stamp_conflict(recent: Dict[int, Tuple[float, float, float]], stamp: int,
                   pose: Tuple[float, float, float]) -> bool:
    """
    Tell whether ``stamp`` came recently with another pose (a second source); remember it.

    The one rule of the controller node and of its ROS-free model.

    :param recent: stamp → pose of the last :data:`REMEMBERED_STAMPS` messages (updated).
    :param stamp: the new message's stamp [ns].
    :param pose: its pose.
    """
    seen = recent.get(stamp)
    if seen is not None:
        return seen != pose
    recent[stamp] = pose
    if len(recent) > REMEMBERED_STAMPS:
        del recent[next(iter(recent))]
    return False
