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
Delay compensation for a robot that latches its command at its own control ticks.

The delay model
---------------
A robot base samples its command at its own ticks t_k (ros2_control's update cycle, Gazebo's
DiffDrive system, this package's plant in real time): a command that arrives in (t_{k−1}, t_k]
is applied at t_k and held until t_{k+1}.  The command the controller computes from the
odometry stamped t_k reaches the robot after the loop latency L (odometry transport, compute,
command transport), so it is applied at

    t_{k+n},   n = ⌊L / T⌋ + 1   (T the tick period; n = 1 whenever L < T)        (P1)

and held over [t_{k+n}, t_{k+n+1}).  The loop is then a delay of exactly n periods, not a
random L: deterministic as long as the latency stays within its bin.

The predictor
-------------
The law is evaluated for t_{k+n} instead of t_k.  The pose at t_{k+n} follows from the pose
at t_k and the body twists in force until then:

* over [t_k, t_{k+1}): the twist the odometry reports at t_k — the command latched at t_k
  plus the disturbance p(t_k) = (p1, p2, p3) (REP 105: the odometry's twist is the body
  velocity in the child frame);
* over [t_{k+j}, t_{k+j+1}), 1 ≤ j < n: the commands already sent but not yet in force, plus
  the disturbance estimate p̂ = twist(t_k) − command in force at t_k.

Each period is integrated exactly for a constant body twist (vx, vy, w)
(:func:`body_propagate`): θ moves by w·T and (x, y) by R(θ)·[sin(wT)/w, −(1 − cos wT)/w;
(1 − cos wT)/w, sin(wT)/w]·(vx, vy).

Error bound: with the twist held over each period the prediction is exact for a constant
disturbance; for a varying one the error is ≤ ½·max‖ṗ‖·(nT)² in position (the paper's p1 at
(46): ṗ1 ≤ 0.6·2π·1 = 3.8 m/s², so 0.05 mm at n·T = 5 ms) and, with the commands' changes
between t_k and t_{k+n} known exactly, the law sees the pose the robot will have when its
command takes effect.  The reference is evaluated at the same instant.  ROS-free simulation of
case (b) (tests/test_latency.py), RMS[3, 10] in mm, lock-step (n = 0) against a robot
latching at its ticks with n = 1 and 2 periods of delay:

=====  ========  ===============  ====================  ====================
rate   n = 0     n = 1, no pred.  n = 1, predicted      n = 2, predicted
=====  ========  ===============  ====================  ====================
100    8.1       30.4             8.3                   11.7
200    3.5       16.1             3.6                   4.0
500    2.6       6.2              2.5                   2.5
1000   2.5       3.8              2.5                   2.4
=====  ========  ===============  ====================  ====================

Predicting with the commands only (no measured twist, p̂ = 0) leaves the disturbance's share
of the motion unpredicted: 8.4 mm at 200 Hz, n = 1.

The integral of (10) then also counts what happened: command k is held exactly over the
interval between its law time and the next one, which is what the integral assumes.

When it was not (a command late by a tick, one superseded before it took effect, a stall):
the robot held u(t) ≠ u_k over part of [L_k, L_{k+1}), and s = s0 − s0(t0) − ∫H(f + g·uc)
would grow as Hg·(u(t) − u_k) — a transport glitch read as a disturbance, which the switching
term then fights (and the sliding-loss guard may trip on).  Where the robot reports what it
applied and when (this package's plant: ``sim_plant/applied_cmd``), the integral is corrected
by

    Δ_k = Hg(qe_k) · ∫_{L_k}^{L_{k+1}} (u(t) − u_k) dt,   Hg = [[0, 1], [1, b]],
    b = −xe sin θe + ye cos θe                                                      (P2)

(:func:`integral_correction`), so that ṡ = Hg·(udisc + d) holds over every period, whatever
the transport did.

ROS-free core: standard library only.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

Pose = Tuple[float, float, float]
Twist = Tuple[float, float, float]   # body frame: (vx [m/s], vy [m/s], w [rad/s])
Command = Tuple[float, float]        # (v [m/s], w [rad/s])


def body_propagate(pose: Pose, twist: Twist, dt: float) -> Pose:
    """
    Move a pose by dt under a constant body twist, exactly.

    :param pose: (x, y, θ) at t.
    :param twist: (vx, vy, w) in the body frame, held over [t, t + dt].
    :param dt: the duration [s] (may be negative).
    :return: the pose at t + dt.
    """
    vx, vy, w = twist
    wdt = w * dt
    if abs(wdt) < 1e-6:
        # Taylor: sin(wdt)/w ≈ dt(1 − wdt²/6), (1 − cos wdt)/w ≈ dt·wdt/2·(1 − wdt²/12)
        a = dt * (1.0 - wdt * wdt / 6.0)
        b = dt * 0.5 * wdt * (1.0 - wdt * wdt / 12.0)
    else:
        a = math.sin(wdt) / w
        b = (1.0 - math.cos(wdt)) / w
    dx, dy = a * vx - b * vy, b * vx + a * vy
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (pose[0] + c * dx - s * dy, pose[1] + s * dx + c * dy, pose[2] + wdt)


def latch_periods(latency: float, period: float, maximum: int) -> int:
    """
    Return n of (P1): the tick at which a command sent after ``latency`` takes effect.

    :param latency: the estimated loop latency L ≥ 0 [s].
    :param period: the robot's tick period T > 0 [s].
    :param maximum: the largest n considered (a longer delay is held at it).
    :return: n in [1, maximum].
    """
    if not (period > 0.0 and math.isfinite(latency)):
        return 1
    return max(1, min(maximum, int(math.floor(max(latency, 0.0) / period)) + 1))


def predict_pose(pose: Pose, measured_twist: Twist, pending: Sequence[Command],
                 in_force: Command, period: float) -> Pose:
    """
    Predict the pose at t_k + n·T (n = len(pending) + 1) for a tick-latching robot.

    :param pose: the measured pose at t_k.
    :param measured_twist: the body twist the odometry reports at t_k (command in force +
        disturbance).
    :param pending: the commands sent but not yet in force, oldest first (they take effect at
        t_{k+1}, t_{k+2}, …).
    :param in_force: the command the model says is in force at t_k (gives p̂).
    :param period: T [s].
    :return: the predicted pose.
    """
    p1 = measured_twist[0] - in_force[0]
    p3 = measured_twist[2] - in_force[1]
    p2 = measured_twist[1]
    predicted = body_propagate(pose, measured_twist, period)
    for v, w in pending:
        predicted = body_propagate(predicted, (v + p1, p2, w + p3), period)
    return predicted


Gain = Tuple[Tuple[float, float], Tuple[float, float]]


def input_gain(error: Tuple[float, float, float]) -> Gain:
    """
    Return Hg of (P2) for the error (xe, ye, θe): the rows for s1 and s2.

    :param error: qe at the law step.
    :return: ((0, 1), (1, b)) with b = −xe sin θe + ye cos θe.
    """
    xe, ye, theta = error
    return ((0.0, 1.0), (1.0, -xe * math.sin(theta) + ye * math.cos(theta)))


def integral_correction(start: int, end: int, assumed: Command, gain: Gain,
                        applied: Sequence[Tuple[int, Command]]) -> Tuple[float, float]:
    """
    Return Δ of (P2) for one law interval.

    :param start: L_k [ns].
    :param end: L_{k+1} [ns].
    :param assumed: u_k, the command the law assumed held over [start, end).
    :param gain: Hg at step k (:func:`input_gain`).
    :param applied: (tick [ns], command) the robot applied from each tick on, oldest first;
        the command in force at ``start`` must be known (a tick at or before it), else the
        part before the first tick counts as the assumed command.
    :return: (Δ for s1, Δ for s2).
    """
    if end <= start:
        return (0.0, 0.0)
    dv = dw = 0.0
    for index, (tick, command) in enumerate(applied):
        if tick >= end:
            break
        following = applied[index + 1][0] if index + 1 < len(applied) else end
        lo, hi = max(tick, start), min(following, end)
        if hi <= lo:
            continue
        span = (hi - lo) * 1e-9
        dv += (command[0] - assumed[0]) * span
        dw += (command[1] - assumed[1]) * span
    return (gain[0][0] * dv + gain[0][1] * dw, gain[1][0] * dv + gain[1][1] * dw)
