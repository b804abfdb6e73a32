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

r"""
The wheel layer: a differential-drive base under the unicycle (33), with encoder odometry.

Modelled the way ros2_control's ``diff_drive_controller`` and Gazebo's DiffDrive system see a
base: two wheels of radius r on an axle of length b (wheel separation), motors with speed and
acceleration limits, wheels that slip, and a pose estimated from quantized encoder ticks.

Kinematics (inverse and forward)
--------------------------------
A command u = (v [m/s], w [rad/s]) asks the wheels for

    ω*R = (v + w·b/2) / r,   ω*L = (v − w·b/2) / r                                    (W1)

Each motor obeys |ωi| ≤ ω_max (speed limit: the target is clipped per wheel, which changes
the curvature of a command that exceeds it) and |ω̇i| ≤ α_max (acceleration limit: within a
period ωi ramps linearly towards its target and then holds it):

    ωi(t) = ωi(t0) + clip(ω*i − ωi(t0), ±α_max·(t − t0)),   t ∈ [t0, t0 + T].         (W2)

Slip and skid, mapped onto p = (p1, p2, p3)
-------------------------------------------
The contact point of wheel i moves forward at ri·ωi·(1 − σi) + δi: σi is a constant
longitudinal slip ratio (``slip_left`` / ``slip_right``: 0.1 = the wheel makes 10 % less way
than it turns), δi(t) a scheduled slip velocity.  The base also skids sideways at δ⊥(t).
The body moves at

    v_b = (uR + uL)/2,   w_b = (uR − uL)/b,   lateral v⊥ = δ⊥,   ui = r·ωi·(1 − σi) + δi   (W3)

and the pose follows (33) with v = r·(ωR + ωL)/2, w = r·(ωR − ωL)/b (what the wheels turn)
and the disturbance p *as applied*:

    p1 = v_b − r(ωR + ωL)/2 = (δR + δL)/2 − r(σR·ωR + σL·ωL)/2          matched
    p3 = w_b − r(ωR − ωL)/b = (δR − δL)/b − r(σR·ωR − σL·ωL)/b          matched
    p2 = δ⊥                                                            unmatched

So longitudinal slip enters p1 and p3, the channels the input can cancel, and the lateral
skid is p2, the one it cannot.  The scheduled part comes from the disturbance profile
(:mod:`sim_plant.disturbances`, sine / bias / step / seeded noise), read through the same map
backwards: with the wheel layer on, the profile's (p1, p2, p3) at time t *are* the wheels'
slip velocities δR = p1 + (b/2)·p3, δL = p1 − (b/2)·p3 and the skid δ⊥ = p2.  The paper's (46)
is therefore a slip of ±(2 sin 20t ± 0.2 sin 8t) m/s per wheel (b = 0.5 m) and a 1 m/s skid.

Encoder odometry (what a robot publishes on ``odom``)
-----------------------------------------------------
Each wheel's angle φi = ∫ωi dt (exact for the ramp (W2)) is read by an encoder of N ticks
per revolution (``encoder_resolution``; 0 = infinite resolution): ticks = ⌊φi·N/2π⌋.  At
every odometry sample the estimator (as ``diff_drive_controller``'s ``Odometry::update`` from
positions) turns the tick increments into wheel travel with its own, possibly miscalibrated,
r̂L = r·mL, r̂R = r·mR, b̂ = b·mb (the ``*_multiplier`` parameters):

    dL = r̂L·ΔφL,  dR = r̂R·ΔφR,  Δs = (dR + dL)/2,  Δθ = (dR − dL)/b̂
    |Δθ| < 1e-6:  x += Δs·cos(θ + Δθ/2),  y += Δs·sin(θ + Δθ/2)        (second-order RK)
    otherwise:    x += (Δs/Δθ)·(sin(θ + Δθ) − sin θ),  y −= (Δs/Δθ)·(cos(θ + Δθ) − cos θ)
    θ += Δθ

and its twist is (Δs, Δθ)/T.  The encoders see the wheels turn, not the ground: slip and skid
do not enter the estimate, which drifts from the true pose (``ground_truth``).

The exact special case
----------------------
With the layer off, :func:`step` is :func:`sim_plant.model.integrate` itself.  With it on but
no limits, no slip ratio, no profile (p = 0), exact calibration and infinite resolution, the
true pose is (33) integrated by the same RK4, bit for bit (tested: wheels that turn as asked
move the base at the command itself, not at its round trip through (W1), whose rounding the
sliding mode would amplify), and the odometry is the exact arc of each held command.

Symbols and units: r ↔ ``wheel_radius`` [m], b ↔ ``wheel_separation`` [m], ω_max ↔
``wheel_speed_max`` [rad/s], α_max ↔ ``wheel_acceleration_max`` [rad/s²], σi ↔
``slip_left`` / ``slip_right`` [1], N ↔ ``encoder_resolution`` [ticks/rev].

ROS-free core: standard library only.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, Tuple

from ismc_controller.core.parameters import spec
from sim_plant.model import Disturbance, integrate, rhs, State, substep_count

Pair = Tuple[float, float]   # (left, right)


@dataclasses.dataclass(frozen=True)
class WheelParams:
    """
    Parameter table of the wheel layer (ROS prefix ``wheels.``).

    Off by default: the plant is then the paper's unicycle (33).
    """

    enabled: bool = spec(False, 'Drive the unicycle through two wheels: limits, slip, encoder '
                         'odometry (false = the ideal unicycle of (33)).')
    wheel_radius: float = spec(0.1, 'Wheel radius r (true).', 'm', minimum=1e-3, maximum=10.0)
    wheel_separation: float = spec(0.5, 'Distance b between the wheels (true).', 'm',
                                   minimum=1e-3, maximum=100.0)
    wheel_speed_max: float = spec(0.0, 'Motor speed limit |ωi| per wheel; 0 = no limit.',
                                  'rad/s', minimum=0.0, maximum=1e5)
    wheel_acceleration_max: float = spec(0.0, 'Motor acceleration limit |dωi/dt| per wheel; '
                                         '0 = no limit.', 'rad/s^2', minimum=0.0,
                                         maximum=1e7)
    slip_left: float = spec(0.0, 'Longitudinal slip ratio σL of the left wheel: its contact '
                            'point makes (1 − σL)·r·ωL.', '', minimum=-1.0, maximum=1.0)
    slip_right: float = spec(0.0, 'Longitudinal slip ratio σR of the right wheel.', '',
                             minimum=-1.0, maximum=1.0)
    encoder_resolution: int = spec(0, 'Encoder ticks per wheel revolution; 0 = infinite '
                                   'resolution.', 'ticks/rev', minimum=0, maximum=2 ** 31)
    left_wheel_radius_multiplier: float = spec(
        1.0, 'Odometry calibration: the estimator takes the left radius as r·this.', '',
        minimum=0.5, maximum=2.0)
    right_wheel_radius_multiplier: float = spec(
        1.0, 'Odometry calibration: the estimator takes the right radius as r·this.', '',
        minimum=0.5, maximum=2.0)
    wheel_separation_multiplier: float = spec(
        1.0, 'Odometry calibration: the estimator takes the separation as b·this.', '',
        minimum=0.5, maximum=2.0)
    odometry_source: str = spec('encoders', 'What `odom` carries: the encoder estimate, or '
                                'the true pose (an external localisation).',
                                choices=('encoders', 'ground_truth'))
    left_joint_name: str = spec('left_wheel_joint', 'Name of the left wheel joint in '
                                '`joint_states`.')
    right_joint_name: str = spec('right_wheel_joint', 'Name of the right wheel joint in '
                                 '`joint_states`.')

    def extra_checks(self) -> list:
        """Cross-field checks: distinct joint names."""
        if self.left_joint_name == self.right_joint_name:
            return ['left_joint_name, right_joint_name: must differ']
        if not self.left_joint_name or not self.right_joint_name:
            return ['left_joint_name, right_joint_name: must not be empty']
        return []


class DriveState(NamedTuple):
    """Everything the wheel layer carries from one step to the next."""

    pose: State                 # true (x, y, θ), θ continuous
    wheel_speeds: Pair          # (ωL, ωR) [rad/s] at the end of the last step
    wheel_angles: Pair          # true (φL, φR) [rad]
    ticks: Tuple[int, int]      # encoder counts (infinite resolution: unused, 0)
    encoder_angles: Pair        # (φL, φR) as the encoders read them [rad]
    odometry: State             # estimated (x, y, θ)
    odometry_twist: Pair        # estimated (v, w) over the last step


def initial_state(pose: State) -> DriveState:
    """Return the drive at rest at ``pose``, the estimate starting there too."""
    return DriveState(pose=pose, wheel_speeds=(0.0, 0.0), wheel_angles=(0.0, 0.0),
                      ticks=(0, 0), encoder_angles=(0.0, 0.0), odometry=pose,
                      odometry_twist=(0.0, 0.0))


def wheel_speeds(command: Pair, radius: float, separation: float) -> Pair:
    """
    (W1): the wheel speeds (ωL, ωR) [rad/s] of a command (v, w).

    :param command: (v [m/s], w [rad/s]).
    :param radius: r [m].
    :param separation: b [m].
    """
    v, w = command
    half = 0.5 * w * separation
    return ((v - half) / radius, (v + half) / radius)


def body_velocity(speeds: Pair, radius: float, separation: float) -> Pair:
    """
    Invert (W1): return (v, w) of wheel speeds (ωL, ωR).

    :param speeds: (ωL, ωR) [rad/s].
    :param radius: r [m].
    :param separation: b [m].
    """
    left, right = speeds
    return (0.5 * radius * (right + left), radius * (right - left) / separation)


def motor_targets(params: WheelParams, command: Pair) -> Pair:
    """Return the wheel speed targets of a command after the per-wheel speed limit."""
    targets = wheel_speeds(command, params.wheel_radius, params.wheel_separation)
    limit = params.wheel_speed_max
    if limit > 0.0:
        targets = tuple(min(max(value, -limit), limit) for value in targets)
    return targets


def _ramp(start: float, target: float, rate: float, elapsed: float) -> float:
    """(W2): the wheel speed ``elapsed`` seconds into the ramp (rate 0: no limit)."""
    if rate <= 0.0:
        return target
    change = target - start
    reach = rate * elapsed
    return target if abs(change) <= reach else start + math.copysign(reach, change)


def ramp_angle(start: float, target: float, rate: float, dt: float) -> float:
    """∫ of the ramp (W2) over [0, dt]: the wheel's turn [rad], exactly."""
    if rate <= 0.0:
        return target * dt
    change = target - start
    reach_time = abs(change) / rate
    if reach_time >= dt:
        return start * dt + 0.5 * math.copysign(rate, change) * dt * dt
    return start * reach_time + 0.5 * change * reach_time + target * (dt - reach_time)


def slip_disturbance(params: WheelParams, speeds: Pair, profile: Tuple[float, float, float]
                     ) -> Tuple[float, float, float]:
    """
    (W3): p = (p1, p2, p3) as applied, from the wheel speeds, slip ratios and the profile.

    :param params: the wheel layer.
    :param speeds: (ωL, ωR) [rad/s].
    :param profile: the disturbance profile's value at t: the slip velocities and the skid.
    """
    r, b = params.wheel_radius, params.wheel_separation
    p1, p2, p3 = profile
    if params.slip_left == 0.0 and params.slip_right == 0.0:
        return (p1, p2, p3)
    loss_left = r * params.slip_left * speeds[0]
    loss_right = r * params.slip_right * speeds[1]
    return (p1 - 0.5 * (loss_right + loss_left), p2, p3 - (loss_right - loss_left) / b)


def _encoder(params: WheelParams, angle: float) -> Tuple[int, float]:
    """Return (ticks, the angle as read) of a true wheel angle."""
    resolution = params.encoder_resolution
    if resolution == 0:
        return 0, angle
    ticks = math.floor(angle * resolution / (2.0 * math.pi))
    return ticks, ticks * (2.0 * math.pi / resolution)


def odometry_update(params: WheelParams, pose: State, increments: Pair) -> Tuple[State, Pair]:
    """
    Advance the estimated pose by the wheels' turns as read (ΔφL, ΔφR): the estimator.

    :param params: the wheel layer (true r, b and the calibration multipliers).
    :param pose: the estimate before.
    :param increments: (ΔφL, ΔφR) [rad] as the encoders read them.
    :return: (the estimate after, (Δs [m], Δθ [rad])).
    """
    r, b = params.wheel_radius, params.wheel_separation
    left = r * params.left_wheel_radius_multiplier * increments[0]
    right = r * params.right_wheel_radius_multiplier * increments[1]
    ds = 0.5 * (right + left)
    dth = (right - left) / (b * params.wheel_separation_multiplier)
    x, y, th = pose
    if abs(dth) < 1e-6:
        mid = th + 0.5 * dth
        x, y = x + ds * math.cos(mid), y + ds * math.sin(mid)
    else:
        radius = ds / dth
        x += radius * (math.sin(th + dth) - math.sin(th))
        y -= radius * (math.cos(th + dth) - math.cos(th))
    return (x, y, th + dth), (ds, dth)


def step(params: WheelParams, drive: DriveState, command: Pair, t0: float, dt: float,
         disturbance: Disturbance, max_step: float) -> DriveState:
    """
    Advance the base over [t0, t0 + dt] with the command held.

    :param params: the wheel layer; ``enabled`` false: the unicycle (33), the estimate is the
        true pose.
    :param drive: the state at t0.
    :param command: (v, w) held over the period.
    :param t0: start [s].
    :param dt: period [s]; 0 returns the state unchanged.
    :param disturbance: the profile p(t) (with the layer on: slip velocities and skid).
    :param max_step: the largest RK4 substep [s].
    :return: the state at t0 + dt (not committed anywhere: the caller decides).
    :raises ValueError: if dt < 0 or an input is not finite.
    """
    if not params.enabled:
        pose = integrate(drive.pose, command, t0, dt, disturbance, max_step)
        speeds = wheel_speeds(command, params.wheel_radius, params.wheel_separation)
        return drive._replace(pose=pose, odometry=pose, odometry_twist=command,
                              wheel_speeds=speeds)
    if not (math.isfinite(dt) and dt >= 0.0):
        raise ValueError(f'dt must be finite and non-negative, got {dt!r}')
    if not all(math.isfinite(v) for v in (t0, *drive.pose, *command)):
        raise ValueError(f'time, state and command must be finite, got {t0!r}, '
                         f'{drive.pose!r}, {command!r}')
    if dt == 0.0:
        return drive
    r, b = params.wheel_radius, params.wheel_separation
    rate = params.wheel_acceleration_max
    start = drive.wheel_speeds
    targets = motor_targets(params, command)
    wanted = wheel_speeds(command, r, b)

    def inputs(t: float):
        speeds = (_ramp(start[0], targets[0], rate, t - t0),
                  _ramp(start[1], targets[1], rate, t - t0))
        # Wheels turning as asked move the base at the command itself, not at its rounded
        # round trip through (W1): the unlimited layer is then (33) bit for bit.
        body = command if speeds == wanted else body_velocity(speeds, r, b)
        return body, slip_disturbance(params, speeds, disturbance(t))

    n = substep_count(dt, max_step)
    h = dt / n
    x, y, th = drive.pose
    for i in range(n):
        t = t0 + i * h
        (u0, p0), (um, pm), (u1, p1) = inputs(t), inputs(t + 0.5 * h), inputs(t + h)
        k1 = rhs(t, (x, y, th), u0, p0)
        k2 = rhs(t, (x + 0.5 * h * k1[0], y + 0.5 * h * k1[1], th + 0.5 * h * k1[2]), um, pm)
        k3 = rhs(t, (x + 0.5 * h * k2[0], y + 0.5 * h * k2[1], th + 0.5 * h * k2[2]), um, pm)
        k4 = rhs(t, (x + h * k3[0], y + h * k3[1], th + h * k3[2]), u1, p1)
        x += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        y += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        th += h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    speeds = (_ramp(start[0], targets[0], rate, dt), _ramp(start[1], targets[1], rate, dt))
    angles = (drive.wheel_angles[0] + ramp_angle(start[0], targets[0], rate, dt),
              drive.wheel_angles[1] + ramp_angle(start[1], targets[1], rate, dt))
    (ticks_left, read_left), (ticks_right, read_right) = (_encoder(params, angles[0]),
                                                          _encoder(params, angles[1]))
    odometry, (ds, dth) = odometry_update(
        params, drive.odometry, (read_left - drive.encoder_angles[0],
                                 read_right - drive.encoder_angles[1]))
    return DriveState(pose=(x, y, th), wheel_speeds=speeds, wheel_angles=angles,
                      ticks=(ticks_left, ticks_right), encoder_angles=(read_left, read_right),
                      odometry=odometry, odometry_twist=(ds / dt, dth / dt))


def measured_pose(params: WheelParams, drive: DriveState) -> State:
    """Return what ``odom`` carries: the encoder estimate or the true pose."""
    if params.enabled and params.odometry_source == 'encoders':
        return drive.odometry
    return drive.pose


def true_twist(params: WheelParams, drive: DriveState, command: Pair,
               p: Tuple[float, float, float]) -> Tuple[float, float, float]:
    """
    Return the true body twist (forward, lateral, yaw rate) at the end of a step.

    :param params: the wheel layer.
    :param drive: the state.
    :param command: the command held (used when the layer is off).
    :param p: the profile's value at that instant.
    """
    if not params.enabled:
        return (command[0] + p[0], p[1], command[1] + p[2])
    v, w = body_velocity(drive.wheel_speeds, params.wheel_radius, params.wheel_separation)
    applied = slip_disturbance(params, drive.wheel_speeds, p)
    return (v + applied[0], applied[1], w + applied[2])
