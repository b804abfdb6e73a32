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
The scalar closed loop for any law of the registry (:mod:`ismc_controller.core.peer_laws`).

The step semantics are :func:`ismc_controller.system.simulation.simulate`'s: step k at
t_k = k·T, T = round(10⁹ / odom_rate) ns, k = 0 … N; the plant, the wheel layer and the
disturbance are stepped by the same calls (:func:`sim_plant.wheels.step` with the command held
over [t_k, t_k+1)), the path supervision (:mod:`ismc_controller.core.path_supervisor`) holds a
zero command and resets the law exactly as there.  What differs:

* the law is any registry law, stepped as ``law.step(pose, ReferenceWindow(source, t_k), dt)``
  where ``source.sample(t)`` is the reference with its heading through the message's yaw
  round trip (:func:`~ismc_controller.system.simulation.measured_reference`, what
  ``simulate`` hands the ISMC law) and ``source.sample_many`` the path's own rows, or an
  analytic kind's samples with θ wrapped to (−π, π] as a ``reference_path`` pose's yaw (the
  look-ahead laws read the path ahead);
* the odometry the law sees passes through :class:`ismc_controller.core.faults.OdometryPath`
  with a :class:`~ismc_controller.core.faults.FaultParams` (``odom_delay`` n periods of
  latency, Gaussian ``position_noise`` σ on x and y, ``heading_noise`` σ on θ, seeded by
  ``seed``): the message made from the odometry pose of step k arrives at step k + n, the
  law steps on the newest message arrived; until the first arrives (the first n steps) the
  command is zero and the law is not stepped (a controller node with no odometry yet);
* each ``law.step`` is timed with ``time.perf_counter_ns`` (``compute_ns``).

With no fault, ``law='ismc'`` and the scenario's controller table this loop gives
``simulate``'s series to the last bit (tested to 1e-9): the fault path adds exact zeros and
passes the plant's quaternion on, so the pose is ``simulate``'s ``yaw_round_trip``.

The look-ahead laws get ``controller_frequency`` = the loop's rate (RPP's acceleration
period, MPPI's shift of its sequence when 1/rate = ``model_dt``), as a user sets
``controller_server`` to the rate it runs at; a table that sets it keeps its value.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Mapping, Optional, Tuple, Union

from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.faults import FaultParams, OdometryPath
from ismc_controller.core.geometry import quaternion_to_yaw, yaw_to_quaternion
from ismc_controller.core.law_interface import ReferenceWindow
from ismc_controller.core.parameters import from_mapping
from ismc_controller.core.path_supervisor import PathState
from ismc_controller.core.peer_laws import default_params, LAWS, make_law
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.core.trajectories import ReferenceSample
from ismc_controller.system.references import build_trajectory
from ismc_controller.system.scenarios import Scenario
from ismc_controller.system.simulation import measured_reference, path_supervisor
import numpy as np
from sim_plant.disturbances import DisturbanceModel
from sim_plant.wheels import initial_state, measured_pose, slip_disturbance, step

#: The laws built from the scenario's controller table (its gains, shaping, limits).
CONTROLLER_LAWS = {'ismc': 'ismc', 'kanayama': 'nominal'}
#: The laws whose table has a ``controller_frequency`` set to the loop's rate.
RATE_LAWS = ('regulated_pure_pursuit', 'mppi')


class SeenReference:
    """The reference as the controller node sees it: headings through the yaw round trip."""

    def __init__(self, trajectory: Any) -> None:
        """
        Wrap a trajectory (:func:`~ismc_controller.system.references.build_trajectory`).

        :param trajectory: the run's trajectory; for a path its ``path`` gives
            ``sample_many`` and ``end_time`` (the goal).
        """
        self._trajectory = trajectory
        path = getattr(trajectory, 'path', None)
        self._many = None if path is None else path.sample_many
        if path is not None:
            self.end_time = path.end_time

    def sample_many(self, times) -> np.ndarray:
        """
        Return the rows (x, y, θ, v, w) at times [s], θ wrapped as the message's yaw is.

        :param times: the times [s].
        :return: shape (len(times), 5); a path's own rows, an analytic kind's samples.
        """
        if self._many is not None:
            return self._many(times)
        rows = np.array([tuple(self._trajectory.sample(float(t))) for t in times],
                        dtype=np.float64).reshape(-1, 5)
        rows[:, 2] = np.angle(np.exp(1j * rows[:, 2]))
        return rows

    def sample(self, t: float) -> ReferenceSample:
        """Return the reference at t [s] as the reference message carries it."""
        return measured_reference(self._trajectory.sample(t))


@dataclasses.dataclass
class LawRun:
    """The series of one run of one law, sampled at the control instants."""

    scenario: Scenario
    law: str
    params: Any                 # the law's parameter table in force
    t: np.ndarray               # (N+1,) [s]
    q: np.ndarray               # (N+1, 3) true plant x, y [m], θ continuous [rad]
    qr: np.ndarray              # (N+1, 3) reference pose, θr continuous [rad]
    ur: np.ndarray              # (N+1, 2) reference vr [m/s], wr [rad/s]
    u: np.ndarray               # (N+1, 2) applied command v [m/s], w [rad/s]
    q_odometry: np.ndarray      # (N+1, 3) the pose on ``odom`` (encoder estimate or truth)
    q_seen: np.ndarray          # (N+1, 3) the pose the law stepped on (delayed, noisy; NaN
    #                             before the first message)
    p: np.ndarray               # (N+1, 3) disturbance at t_k, as applied
    wheel_speeds: np.ndarray    # (N+1, 2) ωL, ωR [rad/s]
    compute_ns: np.ndarray      # (N+1,) time of law.step [ns]; 0 where it was not stepped
    stepped: np.ndarray         # (N+1,) the law was stepped (not held, odometry present)
    #: (N+1,) the path supervision's state (PathState), None off a path.
    path_state: Optional[np.ndarray] = None
    #: The path's goal (x, y, θ) and the reference's arrival time there; None off a path.
    goal: Optional[Tuple[float, float, float]] = None
    arrival: Optional[float] = None

    @property
    def goal_time(self) -> Optional[float]:
        """Return the first time the supervision reached the goal [s], or None."""
        if self.path_state is None:
            return None
        reached = np.flatnonzero(self.path_state == int(PathState.GOAL_REACHED))
        return float(self.t[reached[0]]) if reached.size else None

    @property
    def aborted(self) -> bool:
        """Return True if the supervision aborted the path."""
        return self.path_state is not None and \
            bool(np.any(self.path_state == int(PathState.ABORTED)))


def law_params(name: str, scenario: Scenario,
               overrides: Union[None, Mapping[str, Any]] = None) -> Any:
    """
    Return the parameter table a law runs with in a scenario.

    :param name: a registry name.
    :param scenario: the run; ``ismc`` and ``kanayama`` start from its controller table
        (mode set to theirs), the others from their defaults with ``controller_frequency``
        = the loop's rate (module docstring).
    :param overrides: fields over that base (validated).
    :return: the table.
    :raises ValueError: for an unknown law.
    :raises ismc_controller.core.parameters.ParameterError: for a bad field.
    """
    if name not in LAWS:
        raise ValueError(f'unknown law {name!r}; valid laws: {", ".join(LAWS)}')
    overrides = dict(overrides or {})
    if name in CONTROLLER_LAWS:
        base: Any = dataclasses.replace(scenario.controller, mode=CONTROLLER_LAWS[name])
        overrides.pop('mode', None)
    else:
        base = default_params(name)
        if name in RATE_LAWS:
            overrides.setdefault('controller_frequency', scenario.plant.odom_rate)
    if not overrides:
        return base
    return from_mapping(type(base), overrides, base=base, what=f'{name} parameters')


def simulate_law(scenario: Scenario, law: str = 'ismc',
                 params: Union[None, Mapping[str, Any], Any] = None, *, seed: int = 0,
                 faults: Optional[FaultParams] = None) -> LawRun:
    """
    Run the closed loop of a scenario with one law of the registry (module docstring).

    :param scenario: every parameter (control rate = ``plant.odom_rate``).
    :param law: the law's name (:data:`~ismc_controller.core.peer_laws.LAWS`).
    :param params: None (:func:`law_params` of the scenario), a mapping over that, or a full
        table.
    :param seed: seed of the law's randomness (MPPI's ``np.random.default_rng(seed)``).
    :param faults: the odometry's latency and noise (and any other odometry fault of the
        table); None: none.
    :return: the series.
    :raises ValueError: if the scenario's duration is 0 or the law is unknown.
    """
    plant = scenario.plant
    if plant.duration <= 0.0:
        raise ValueError('a simulation needs a duration > 0')
    if isinstance(params, (type(None), Mapping)):
        table = law_params(law, scenario, params)
    else:
        table = params
    controller = make_law(law, table, rng=np.random.default_rng(seed) if law == 'mppi'
                          else None)
    period_ns = period_nanoseconds(plant.odom_rate)
    steps = step_count(plant.duration, period_ns)
    period = seconds(period_ns)
    trajectory = build_trajectory(scenario.trajectory)
    source = SeenReference(trajectory)
    disturbance = DisturbanceModel(scenario.disturbance)
    wheels = scenario.wheels
    drive = initial_state((plant.initial_x, plant.initial_y, plant.initial_theta))
    supervisor = path_supervisor(scenario, trajectory)
    odometry = OdometryPath(faults if faults is not None else FaultParams(), period_ns)
    twists = {}
    last = None
    states, rows, timing, stepped = [], [], [], []
    nan3 = (float('nan'),) * 3
    for k in range(steps + 1):
        t = seconds(k * period_ns)
        reference = trajectory.sample(t)
        state = drive.pose
        measured = measured_pose(wheels, drive)
        twists[k] = drive.odometry_twist
        arrived = odometry.step(k, measured, yaw_to_quaternion(measured[2]))
        if arrived:
            last = arrived[-1]
            for old in [key for key in twists if key < last.step]:
                del twists[old]
        v = w = 0.0
        elapsed, ran, seen_pose = 0, False, nan3
        if last is not None:
            pose = (last.x, last.y, quaternion_to_yaw(*last.quaternion))
            seen_pose = pose
            window = ReferenceWindow(source, t)
            if supervisor is not None and supervisor.step(t, pose, twists[last.step],
                                                          window.current).hold:
                controller.reset()
            else:
                start = time.perf_counter_ns()
                out = controller.step(pose, window, period if k else 0.0)
                elapsed = time.perf_counter_ns() - start
                v, w, ran = out.v, out.w, True
        if supervisor is not None:
            states.append(int(supervisor.state))
        timing.append(elapsed)
        stepped.append(ran)
        rows.append((t, *state, reference.x, reference.y, reference.theta, reference.v,
                     reference.w, v, w, *measured, *seen_pose,
                     *slip_disturbance(wheels, drive.wheel_speeds, disturbance(t)),
                     *drive.wheel_speeds))
        if k < steps:
            drive = step(wheels, drive, (v, w), t, period, disturbance, plant.integration_step)
    data = np.array(rows, dtype=float)
    goal = arrival = None
    path = getattr(trajectory, 'path', None)
    if path is not None:
        end = path.sample(path.end_time)
        goal, arrival = (end.x, end.y, end.theta), float(path.end_time)
    return LawRun(scenario=scenario, law=law, params=table, t=data[:, 0], q=data[:, 1:4],
                  qr=data[:, 4:7], ur=data[:, 7:9], u=data[:, 9:11], q_odometry=data[:, 11:14],
                  q_seen=data[:, 14:17], p=data[:, 17:20], wheel_speeds=data[:, 20:22],
                  compute_ns=np.array(timing, dtype=np.int64),
                  stepped=np.array(stepped, dtype=bool),
                  path_state=np.array(states) if supervisor is not None else None,
                  goal=goal, arrival=arrival)


def controller_table(name: str, scenario: Scenario) -> ControllerParams:
    """
    Return the controller table ``simulate`` would need to run the same law (tests).

    :param name: ``ismc`` or ``kanayama``.
    :param scenario: the run.
    :return: the scenario's controller table with the law's mode.
    """
    return dataclasses.replace(scenario.controller, mode=CONTROLLER_LAWS[name])
