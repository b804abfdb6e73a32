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
The ROS-free closed loop, with exactly the discrete-time semantics of the lock-step nodes.

Time is counted in integer nanoseconds, as in ROS messages: step k is at
t_k = k·T with T = round(10⁹ / odom_rate) ns, converted to seconds by
:func:`~ismc_controller.core.timing.seconds` (one function, used by the nodes too, so both see the
same floats).  For k = 0 … N
(N = round(duration / T)):

1. the plant's pose q_k is measured as a receiver of the odometry message sees it (heading
   through yaw → quaternion → yaw, :func:`~ismc_controller.core.geometry.yaw_round_trip`);
   with the wheel layer on (:mod:`sim_plant.wheels`) the measured pose is what ``odom``
   carries, the encoder estimate (or the true pose with ``odometry_source: ground_truth``);
2. the reference qr(t_k), ur(t_k) likewise (its heading through the same round trip);
3. the controller steps with dt = seconds(t_k − t_{k−1}) and returns u_k;
4. for k < N, the plant integrates from t_k to t_{k+1} with u_k held (RK4 substeps, the
   disturbance evaluated at the substep times) — through the wheel layer's
   :func:`sim_plant.wheels.step`, which is :func:`sim_plant.model.integrate` when the layer is
   off, exactly as the plant node calls it.

The recorded series are the true plant state (continuous heading), the measured pose, the
wheel speeds and the controller's outputs at every t_k, so a run of 10 s at 200 Hz has 2001
samples, the last at t = 10 s.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
import random
from typing import Optional, Protocol

from ismc_controller.core.control_law import ControlOutput, IsmcController, tracking_error
from ismc_controller.core.geometry import yaw_round_trip
from ismc_controller.core.latency import input_gain, integral_correction, predict_pose
from ismc_controller.core.law_interface import path_rows, ReferenceWindow, SampledReference
from ismc_controller.core.metrics import compute_metrics, position_error, window_for
from ismc_controller.core.node_law import (CONTROLLER_LAWS, controller_table, LOOK_AHEAD_LAWS,
                                           NodeLaw)
from ismc_controller.core.path_supervisor import (PathPolyline, PathSupervisor,
                                                  reference_path_times)
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.system.references import build_trajectory
from ismc_controller.system.scenarios import Scenario
import numpy as np
from sim_plant.disturbances import DisturbanceModel
from sim_plant.model import integrate
from sim_plant.wheels import initial_state, measured_pose, slip_disturbance, step


def measured_reference(reference: ReferenceSample) -> ReferenceSample:
    """Return the reference as a receiver of the reference message sees it (heading round trip)."""
    return reference._replace(theta=yaw_round_trip(reference.theta))


class Controller(Protocol):
    """Anything with the controller's step signature (the printed-law test uses its own)."""

    def step(self, pose, reference: ReferenceSample, dt: float) -> ControlOutput:
        """Compute one command."""


@dataclasses.dataclass
class SimulationResult:
    """The series of one run, sampled at the control instants."""

    scenario: Scenario
    t: np.ndarray             # (N+1,) [s]
    q: np.ndarray             # (N+1, 3) true plant x, y [m], θ continuous [rad]
    qr: np.ndarray            # (N+1, 3) reference pose, θr continuous [rad]
    ur: np.ndarray            # (N+1, 2) feed-forward vr [m/s], wr [rad/s]
    u: np.ndarray             # (N+1, 2) applied command v, w
    uc: np.ndarray            # (N+1, 2) nominal command
    udisc: np.ndarray         # (N+1, 2) switching command (filtered)
    s: np.ndarray             # (N+1, 2) sliding variable s1 [rad], s2 [m]
    qe: np.ndarray            # (N+1, 3) tracking error xe, ye [m], θe [rad]
    p: np.ndarray             # (N+1, 3) disturbance at t_k, as applied
    q_measured: np.ndarray    # (N+1, 3) the pose on ``odom`` (= q without the wheel layer)
    wheel_speeds: np.ndarray  # (N+1, 2) ωL, ωR [rad/s] at t_k
    saturated: np.ndarray     # (N+1,) the controller clipped or scaled the command
    #: (N+1,) the path supervision's state (core/path_supervisor.py PathState); None when
    #: it is off (the paper's curves).
    path_state: Optional[np.ndarray] = None

    @property
    def position_error(self) -> np.ndarray:
        """‖(x, y) − (xr, yr)‖ of the measured pose at each sample [m] (what the law sees)."""
        return position_error(self.q_measured, self.qr)

    @property
    def true_position_error(self) -> np.ndarray:
        """‖(x, y) − (xr, yr)‖ of the true pose at each sample [m]."""
        return position_error(self.q, self.qr)

    @property
    def odometry_drift(self) -> np.ndarray:
        """‖odom − ground truth‖ of the position at each sample [m]."""
        return np.hypot(self.q_measured[:, 0] - self.q[:, 0],
                        self.q_measured[:, 1] - self.q[:, 1])

    def metrics(self, window=None) -> dict:
        """
        Return :func:`~ismc_controller.core.metrics.compute_metrics` of this run.

        :param window: the RMS window; None: [3, 10] s, or the last 70 % of a shorter run.
        """
        window = window_for(float(self.t[-1])) if window is None else window
        return compute_metrics(self.t, self.position_error, self.u, self.s, window=window)


def simulate(scenario: Scenario, controller: Optional[Controller] = None,
             stop_error: Optional[float] = None) -> SimulationResult:
    """
    Run the closed loop of a scenario.

    :param scenario: every parameter (control rate = ``plant.odom_rate``).
    :param controller: replaces the law ``controller.law`` names
        (:class:`~ismc_controller.core.node_law.NodeLaw`, as the controller node runs it; a
        law that looks ahead reads the trajectory itself as its path ahead).
    :param stop_error: stop early once the position error exceeds this [m] (divergence
        tests); None runs to the end.
    :return: the series.
    :raises ValueError: if the scenario's duration is 0 (a simulation must end).
    """
    plant = scenario.plant
    if plant.duration <= 0.0:
        raise ValueError('a simulation needs a duration > 0')
    period_ns = period_nanoseconds(plant.odom_rate)
    steps = step_count(plant.duration, period_ns)
    trajectory = build_trajectory(scenario.trajectory)
    disturbance = DisturbanceModel(scenario.disturbance)
    law = controller if controller is not None else NodeLaw(
        scenario.controller, {name: getattr(scenario, name) for name in LOOK_AHEAD_LAWS})
    ahead = path_ahead(scenario, trajectory) if getattr(law, 'looks_ahead', False) else None
    wheels = scenario.wheels
    drive = initial_state((plant.initial_x, plant.initial_y, plant.initial_theta))
    supervisor = path_supervisor(scenario, trajectory)
    states = []
    rows = []
    period = seconds(period_ns)
    for k in range(steps + 1):
        t = seconds(k * period_ns)
        reference = trajectory.sample(t)
        state = drive.pose
        measured = measured_pose(wheels, drive)
        pose = (measured[0], measured[1], yaw_round_trip(measured[2]))
        seen = measured_reference(reference)
        if supervisor is not None and supervisor.step(t, pose, drive.odometry_twist,
                                                      seen).hold:
            # The controller node holds a zero command and resets the law (a new t0 if a
            # new path comes).
            law.reset()
            out = ControlOutput(0.0, 0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0),
                                tracking_error(pose, seen), False)
        elif ahead:     # the path ahead, as the node reads it from reference_path
            out = law.step(pose, seen, period if k else 0.0,
                           ReferenceWindow(ahead, t, current=seen))
        else:
            out = law.step(pose, seen, period if k else 0.0)
        if supervisor is not None:
            states.append(int(supervisor.state))
        rows.append((t, *state, reference.x, reference.y, reference.theta, reference.v,
                     reference.w, out.v, out.w, *out.nominal, *out.switching, *out.surface,
                     *out.error, *slip_disturbance(wheels, drive.wheel_speeds, disturbance(t)),
                     *measured, *drive.wheel_speeds, float(out.saturated)))
        if stop_error is not None and math.hypot(state[0] - reference.x,
                                                 state[1] - reference.y) > stop_error:
            break
        if k < steps:
            drive = step(wheels, drive, (out.v, out.w), t, period, disturbance,
                         plant.integration_step)
    data = np.array(rows, dtype=float)
    return SimulationResult(scenario=scenario, t=data[:, 0], q=data[:, 1:4], qr=data[:, 4:7],
                            ur=data[:, 7:9], u=data[:, 9:11], uc=data[:, 11:13],
                            udisc=data[:, 13:15], s=data[:, 15:17], qe=data[:, 17:20],
                            p=data[:, 20:23], q_measured=data[:, 23:26],
                            wheel_speeds=data[:, 26:28], saturated=data[:, 28] > 0.0,
                            path_state=np.array(states) if supervisor is not None else None)


def path_ahead(scenario: Scenario, trajectory) -> SampledReference:
    """
    Return the path ahead a look-ahead law reads in the node: ``reference_path``'s poses.

    The reference publisher's poses lie on one grid, every ``path_resolution`` from the
    trajectory's t = 0 (a path: up to its goal, once; an analytic curve: re-published
    previews that agree where they overlap, ros/reference_node.py), headings through the
    quaternion, v and w from the poses' differences
    (:func:`~ismc_controller.core.law_interface.path_rows`); its last pose a goal only with
    ``path_following`` (ros/path_preview.py).  Here the grid is laid over the whole run.

    :param scenario: the run's tables.
    :param trajectory: the run's trajectory (``build_trajectory``).
    """
    options = scenario.reference_node
    step_ns = period_nanoseconds(1.0 / options.path_resolution)
    path = getattr(trajectory, 'path', None)
    if path is not None:
        times_ns = reference_path_times(path.duration, step_ns)
    else:
        span = scenario.plant.duration + options.path_duration
        times_ns = np.arange(int(span * 1e9 // step_ns) + 2, dtype=np.int64) * step_ns
    samples = [trajectory.sample(seconds(int(t_ns))) for t_ns in times_ns]
    rows = path_rows([seconds(int(t_ns)) for t_ns in times_ns], [s.x for s in samples],
                     [s.y for s in samples], [yaw_round_trip(s.theta) for s in samples])
    return SampledReference(rows, goal=path is not None and scenario.path_following.enabled)


def path_supervisor(scenario: Scenario, trajectory) -> Optional[PathSupervisor]:
    """
    Return the controller's path supervision of a run, or None (off, or not a path).

    Its path is the polyline the reference publisher publishes on ``reference_path`` (the
    trajectory sampled at ``path_resolution`` up to its goal, headings through the message's
    yaw round trip), so a lock-step run and this loop decide alike.

    :param scenario: the run's tables.
    :param trajectory: the run's trajectory (``build_trajectory``).
    """
    path = getattr(trajectory, 'path', None)
    if not scenario.path_following.enabled or path is None:
        return None
    step_ns = period_nanoseconds(1.0 / scenario.reference_node.path_resolution)
    samples = [trajectory.sample(seconds(int(t_ns)))
               for t_ns in reference_path_times(path.duration, step_ns)]
    supervisor = PathSupervisor(scenario.path_following)
    supervisor.set_path(PathPolyline([p.x for p in samples], [p.y for p in samples],
                                     [yaw_round_trip(p.theta) for p in samples]))
    return supervisor


def simulate_latched(scenario: Scenario, delay_periods: int, predict: str = 'twist',
                     late: float = 0.0, correct: bool = False, seed: int = 0) -> dict:
    """
    Run the closed loop against a robot that latches its command n periods late.

    The delay model of :mod:`ismc_controller.core.latency`: the command computed from the
    pose at t_k takes effect at t_{k+n} (n = ``delay_periods``); before the first one the
    robot holds zero.  With ``late`` > 0 each command misses its tick with that probability
    (seeded) and arrives one tick later, where a newer command may supersede it — the
    glitches of a real transport.  This is the ideal of the real-time loop and the check of
    its predictor and of the integral's correction (P2).

    :param scenario: the scenario (rate = ``plant.odom_rate``).
    :param delay_periods: n ≥ 0; 0 is the lock-step loop.
    :param predict: ``twist`` (the measured body twist, then the pending commands plus p̂:
        what the controller node does), ``command`` (the commands only, p̂ = 0) or ``none``
        (the law sees t_k).
    :param late: probability that a command misses its tick (n ≥ 1 only).
    :param correct: correct the integral by what the robot applied (P2).
    :param seed: seed of the late draws.
    :return: {'rms_position_error', 'max_surface', 'steps', 'late_commands'} over [3, 10] s
        (or :func:`~ismc_controller.core.metrics.window_for` of a shorter run).
    """
    if delay_periods < 0 or predict not in ('twist', 'command', 'none') or \
            not 0.0 <= late < 1.0 or (late and not delay_periods):
        raise ValueError(f'bad delay_periods {delay_periods!r}, predict {predict!r} or late '
                         f'{late!r}')
    rng = random.Random(seed)
    plant = scenario.plant
    period_ns = period_nanoseconds(plant.odom_rate)
    steps = step_count(plant.duration, period_ns)
    period = seconds(period_ns)
    trajectory = build_trajectory(scenario.trajectory)
    disturbance = DisturbanceModel(scenario.disturbance)
    if scenario.controller.law not in CONTROLLER_LAWS:
        raise ValueError(f'simulate_latched runs the ISMC law (ismc, kanayama), not '
                         f'{scenario.controller.law!r}')
    law = IsmcController(controller_table(scenario.controller))
    state = (plant.initial_x, plant.initial_y, plant.initial_theta)
    sent = [(0.0, 0.0)] * delay_periods     # what the controller sent, oldest first
    arrivals = {}                           # tick → [(index, command)] that arrive by it
    held, held_index = (0.0, 0.0), -1
    applied, intervals = [], []             # (tick ns, command); (law ns, command, Hg)
    times, errors, surface, late_count = [], [], 0.0, 0
    for k in range(steps + 1):
        t = seconds(k * period_ns)
        if delay_periods:
            for index, command in arrivals.pop(k, []):
                if index > held_index:
                    held, held_index = command, index
            applied.append((k * period_ns, held))
        reference = trajectory.sample(t)
        times.append(t)
        errors.append(math.hypot(state[0] - reference.x, state[1] - reference.y))
        pose = (state[0], state[1], yaw_round_trip(state[2]))
        law_time = t
        if delay_periods and predict != 'none':
            p = disturbance(t) if predict == 'twist' else (0.0, 0.0, 0.0)
            twist = (held[0] + p[0], p[1], held[1] + p[2])
            believed = sent[-delay_periods]
            if predict == 'command':
                twist = (believed[0], 0.0, believed[1])
            pose = predict_pose(pose, twist, sent[len(sent) - delay_periods + 1:], believed,
                                period)
            law_time = t + delay_periods * period
        if correct:
            # An interval whose start a logged tick has reached: the command latched then is
            # held to the interval's end (the next law time), as the prediction assumes.
            law_ns = int(round(law_time * 1e9))
            while intervals and intervals[0][0] <= applied[-1][0]:
                start, command, gain = intervals.pop(0)
                end = intervals[0][0] if intervals else law_ns
                law.adjust_integral(integral_correction(start, end, command, gain, applied))
        out = law.step(pose, measured_reference(trajectory.sample(law_time)),
                       period if k else 0.0)
        surface = max(surface, abs(out.surface[0]), abs(out.surface[1]))
        if delay_periods:
            sent.append((out.v, out.w))
            tick = k + delay_periods
            if late and rng.random() < late:
                tick += 1
                late_count += 1
            arrivals.setdefault(tick, []).append((k, (out.v, out.w)))
            intervals.append((int(round(law_time * 1e9)), (out.v, out.w),
                              input_gain(out.error)))
        else:
            held = (out.v, out.w)
        if k < steps:
            state = integrate(state, held, t, period, disturbance, plant.integration_step)
    t_array, e_array = np.asarray(times), np.asarray(errors)
    start, end = window_for(float(t_array[-1]))
    mask = (t_array >= start) & (t_array <= end)
    return {'rms_position_error': float(np.sqrt(np.mean(e_array[mask] ** 2))),
            'max_surface': surface, 'steps': steps, 'late_commands': late_count}
