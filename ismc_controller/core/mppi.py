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
MPPI, ported from Nav2 Jazzy's nav2_mppi_controller (DiffDrive model), in vectorised numpy.

Source (the ``jazzy`` branch of ros-navigation/navigation2, ``nav2_mppi_controller/``):
``src/optimizer.cpp`` (``getParams``, ``optimize``, ``generateNoisedTrajectories``,
``integrateStateVelocities``, ``updateControlSequence``, ``applyControlSequenceConstraints``,
``shiftControlSequence``, ``getControlFromSequenceAsTwist``, ``setOffset``),
``include/.../motion_models.hpp`` (``MotionModel::predict``), ``src/noise_generator.cpp``,
``include/.../tools/utils.hpp`` (``findPathFurthestReachedPoint``, ``findClosestPathPt``,
``withinPositionGoalTolerance``), ``src/path_handler.cpp`` (pruning) and ``src/critics/*.cpp``.
Names and defaults are the code's (``getParam(..., default)``), not the bringup YAML's.

One control step, with B = ``batch_size``, T = ``time_steps``, Δ = ``model_dt`` [s]:

1. Noise ε ~ N(0, diag(σ_v², σ_w²)) (σ_v = ``vx_std``, σ_w = ``wz_std``), shape (B, T), from
   the generator passed in;
   sampled controls c = u + ε around the present sequence u = (u_vx, u_wz).
2. Velocities (``predict``): v_{b,0} = v_meas, w_{b,0} = w_meas; for j = 1 … T−1 the sample
   c_{b,j−1} is clamped to the acceleration limits from the previous velocity
   (v_last > 0: [v_last + ``ax_min``·Δ, v_last + ``ax_max``·Δ]; else
   [v_last − ``ax_max``·Δ, v_last − ``ax_min``·Δ]; w: ±(``az_max``·Δ)) and becomes v_{b,j}.
3. Trajectories (``integrateStateVelocities``): θ_j = θ0 + Σ_{i≤j} w_i Δ,
   x_j = x0 + Σ_{i≤j} v_i cos θ_{i−1} Δ, y likewise (θ_{−1} = θ0).
4. Critic costs S_b (below), plus the control term
   S_b += γ/σ_vx²·Σ_j u_vx,j (c_vx,b,j − u_vx,j) + γ/σ_wz²·Σ_j u_wz,j (c_wz,b,j − u_wz,j).
5. Softmax (``temperature`` λ): q_b = exp(−(S_b − min S)/λ) / Σ exp(…); u ← Σ_b q_b c_b;
   then u is clipped to [``vx_min``, vx_max], |u_wz| ≤ ``wz_max`` and the same acceleration
   clamp is run along u (``applyControlSequenceConstraints``).
6. ``iteration_count`` times 1–5; the command is u[offset], offset = 1 when the controller
   period 1/``controller_frequency`` equals Δ (then u is shifted by one place, the last
   element repeated), else 0 (``setOffset``; a period longer than Δ is refused, as in Nav2).

Critics (Nav2 names; ``<Critic>.cost_weight`` w, ``.cost_power`` p, ``threshold_to_consider``
r_c; "near the goal" = robot within r_c of the goal; d = mean over the trajectory):

* ``ConstraintCritic`` (w 4, p 1): (w·Σ_j (max(v − vx_max, 0) + max(vx_min − v, 0))Δ)^p.
* ``GoalCritic`` (w 5, p 1, r_c 1.4, only near the goal): (w·mean_j ‖p_j − goal‖)^p.
* ``GoalAngleCritic`` (w 3, p 1, r_c 0.5, only near the goal):
  (w·mean_j |wrap(θ_j − θ_goal)|)^p.
* ``PathAlignCritic`` (w 10, p 1, ``offset_from_furthest`` 20, ``trajectory_point_step`` 4,
  r_c 0.5, not near the goal; skipped while the furthest reached path index n_f < the
  offset): every 4th trajectory point is matched to the path point whose integrated length
  is nearest the trajectory's integrated length (``findClosestPathPt``, monotone);
  (w·mean distance)^p.  The path-tracking cost.
* ``PathFollowCritic`` (w 5, p 1, offset 6, r_c 1.4, not near the goal):
  (w·‖p_{T−1} − path[min(n_f + offset, n − 1)]‖)^p.
* ``PathAngleCritic`` (w 2.2, p 1, offset 4, r_c 0.5, ``max_angle_to_furthest`` 0.785398,
  forward mode): if the robot's bearing to path[n_f + offset] exceeds the angle,
  (w·|wrap(θ_{T−1} − atan2(path − p_{T−1}))|)^p.
* ``PreferForwardCritic`` (w 5, p 1, r_c 0.5, not near the goal): (w·Σ_j max(−v_j, 0)Δ)^p.
* ``TwirlingCritic`` (w 10, p 1; off by default, as in the bringup list): (w·mean_j |w_j|)^p
  — the control-effort critic, besides the γ term of step 4.

n_f (``findPathFurthestReachedPoint``): over the batch in order, the index of the path point
nearest each trajectory's end, searched from the largest index found so far.

The path: the reference sampled around t (:func:`~ismc_controller.core.law_interface.
sample_path`, ``path_resolution`` apart), cut before its point closest to the robot (searched
``max_robot_pose_search_dist`` behind and ahead) and after ``prune_distance`` of length
(``path_handler.cpp``); the goal is the reference's end when the path reaches it (an endless
trajectory has none, and the goal critics never act).

Where this port differs, and why:

* vx_max: with ``vx_max_from_reference`` (default) it is |vr(t)| at each step — the speed
  the reference asks, as RPP's ``desired_linear_vel`` — so that every law drives at the same
  speed; otherwise ``vx_max``.  v_meas, w_meas are the last command (Nav2's ``open_loop``),
  the interface carrying the pose only.
* ConstraintCritic uses vx_max and vx_min alone (Nav2 also folds in ``vy_max``, a
  holonomic parameter, also for DiffDrive).
* Left out: the Savitzky–Golay smoothing of u, the fallback/retry, obstacle critics
  (``CostCritic``, ``ObstaclesCritic``: no costmap here), ``VelocityDeadbandCritic``, the
  holonomic and Ackermann models; float64 instead of float32.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, Optional, Tuple

from ismc_controller.core.law_interface import (as_window, LawOutput, ReferenceWindow,
                                                sample_path, SteppedLaw)
from ismc_controller.core.parameters import spec
from ismc_controller.core.pure_pursuit import check_params
import numpy as np

Vector3 = Tuple[float, float, float]


def _weight(default: float, critic: str) -> float:
    return spec(default, f'{critic}: weight of its cost.', '', minimum=0.0, maximum=1e6,
                ros_name=f'{critic}.cost_weight')


def _power(critic: str) -> int:
    return spec(1, f'{critic}: power of its cost.', '', minimum=1, maximum=10,
                ros_name=f'{critic}.cost_power')


def _enabled(default: bool, critic: str) -> bool:
    return spec(default, f'{critic}: whether it scores.', ros_name=f'{critic}.enabled')


def _threshold(default: float, critic: str) -> float:
    return spec(default, f'{critic}: goal distance that switches it.', 'm', minimum=0.0,
                maximum=1e3, ros_name=f'{critic}.threshold_to_consider')


def _offset(default: int, critic: str) -> int:
    return spec(default, f'{critic}: path points beyond the furthest reached one.', '',
                minimum=0, maximum=10000, ros_name=f'{critic}.offset_from_furthest')


@dataclasses.dataclass(frozen=True)
class MppiParams:
    """Parameter table of MPPI: Nav2 Jazzy's names and code defaults (module docstring)."""

    model_dt: float = spec(0.05, 'Time step Δ of the horizon.', 's', minimum=1e-3,
                           maximum=1.0)
    time_steps: int = spec(56, 'Horizon length T in steps.', '', minimum=2, maximum=1000)
    batch_size: int = spec(1000, 'Number B of sampled control sequences.', '', minimum=1,
                           maximum=100000)
    iteration_count: int = spec(1, 'Optimisation iterations per step.', '', minimum=1,
                                maximum=100)
    temperature: float = spec(0.3, 'Softmax temperature λ.', '', minimum=1e-6, maximum=1e6)
    gamma: float = spec(0.015, 'Weight γ of the control cost in the update.', '',
                        minimum=0.0, maximum=1e6)
    vx_max: float = spec(0.5, 'Upper limit of v (used when vx_max_from_reference is off).',
                         'm/s', minimum=0.0, maximum=100.0)
    vx_min: float = spec(-0.35, 'Lower limit of v.', 'm/s', minimum=-100.0, maximum=0.0)
    wz_max: float = spec(1.9, 'Limit of |w|.', 'rad/s', minimum=0.0, maximum=100.0)
    ax_max: float = spec(3.0, 'Acceleration limit.', 'm/s^2', minimum=0.0, maximum=1e4)
    ax_min: float = spec(-3.0, 'Deceleration limit (negative).', 'm/s^2', minimum=-1e4,
                         maximum=0.0)
    az_max: float = spec(3.5, 'Angular acceleration limit.', 'rad/s^2', minimum=0.0,
                         maximum=1e4)
    vx_std: float = spec(0.2, 'Standard deviation of the noise on v.', 'm/s', minimum=1e-6,
                         maximum=100.0)
    wz_std: float = spec(0.4, 'Standard deviation of the noise on w.', 'rad/s',
                         minimum=1e-6, maximum=100.0)
    controller_frequency: float = spec(20.0, 'Nav2 controller_server rate; the sequence is '
                                       'shifted when 1/it equals model_dt.', 'Hz',
                                       minimum=0.1, maximum=1e4)
    vx_max_from_reference: bool = spec(True, "Use the reference's speed |vr| as vx_max "
                                       '(the same speed for every law).')
    prune_distance: float = spec(1.5, 'Length of the path ahead the critics read.', 'm',
                                 minimum=0.01, maximum=1e3)
    max_robot_pose_search_dist: float = spec(1.5, 'How far behind and ahead of the '
                                             "reference's present point the closest point "
                                             'is searched.', 'm', minimum=0.0, maximum=1e3)
    path_resolution: float = spec(0.05, 'Spacing of the reference samples the law reads as '
                                  'its path.', 'm', minimum=1e-3, maximum=1.0)
    seed: int = spec(0, 'Seed of the sampled noise where a node builds the law '
                     '(np.random.default_rng(seed)); a caller of Mppi passes its own rng.', '',
                     minimum=0, maximum=2 ** 63 - 1)
    constraint_critic_enabled: bool = _enabled(True, 'ConstraintCritic')
    constraint_critic_cost_weight: float = _weight(4.0, 'ConstraintCritic')
    constraint_critic_cost_power: int = _power('ConstraintCritic')
    goal_critic_enabled: bool = _enabled(True, 'GoalCritic')
    goal_critic_cost_weight: float = _weight(5.0, 'GoalCritic')
    goal_critic_cost_power: int = _power('GoalCritic')
    goal_critic_threshold_to_consider: float = _threshold(1.4, 'GoalCritic')
    goal_angle_critic_enabled: bool = _enabled(True, 'GoalAngleCritic')
    goal_angle_critic_cost_weight: float = _weight(3.0, 'GoalAngleCritic')
    goal_angle_critic_cost_power: int = _power('GoalAngleCritic')
    goal_angle_critic_threshold_to_consider: float = _threshold(0.5, 'GoalAngleCritic')
    path_align_critic_enabled: bool = _enabled(True, 'PathAlignCritic')
    path_align_critic_cost_weight: float = _weight(10.0, 'PathAlignCritic')
    path_align_critic_cost_power: int = _power('PathAlignCritic')
    path_align_critic_threshold_to_consider: float = _threshold(0.5, 'PathAlignCritic')
    path_align_critic_offset_from_furthest: int = _offset(20, 'PathAlignCritic')
    path_align_critic_trajectory_point_step: int = spec(
        4, 'PathAlignCritic: every how many trajectory points are matched.', '', minimum=1,
        maximum=1000, ros_name='PathAlignCritic.trajectory_point_step')
    path_follow_critic_enabled: bool = _enabled(True, 'PathFollowCritic')
    path_follow_critic_cost_weight: float = _weight(5.0, 'PathFollowCritic')
    path_follow_critic_cost_power: int = _power('PathFollowCritic')
    path_follow_critic_threshold_to_consider: float = _threshold(1.4, 'PathFollowCritic')
    path_follow_critic_offset_from_furthest: int = _offset(6, 'PathFollowCritic')
    path_angle_critic_enabled: bool = _enabled(True, 'PathAngleCritic')
    path_angle_critic_cost_weight: float = _weight(2.2, 'PathAngleCritic')
    path_angle_critic_cost_power: int = _power('PathAngleCritic')
    path_angle_critic_threshold_to_consider: float = _threshold(0.5, 'PathAngleCritic')
    path_angle_critic_offset_from_furthest: int = _offset(4, 'PathAngleCritic')
    path_angle_critic_max_angle_to_furthest: float = spec(
        0.785398, 'PathAngleCritic: bearing to the path point above which it scores.',
        'rad', minimum=0.0, maximum=math.pi, ros_name='PathAngleCritic.max_angle_to_furthest')
    prefer_forward_critic_enabled: bool = _enabled(True, 'PreferForwardCritic')
    prefer_forward_critic_cost_weight: float = _weight(5.0, 'PreferForwardCritic')
    prefer_forward_critic_cost_power: int = _power('PreferForwardCritic')
    prefer_forward_critic_threshold_to_consider: float = _threshold(0.5, 'PreferForwardCritic')
    twirling_critic_enabled: bool = _enabled(False, 'TwirlingCritic')
    twirling_critic_cost_weight: float = _weight(10.0, 'TwirlingCritic')
    twirling_critic_cost_power: int = _power('TwirlingCritic')

    def extra_checks(self) -> list:
        """Cross-field check: Nav2 refuses a controller period longer than model_dt."""
        if 1.0 / self.controller_frequency > self.model_dt + 1e-6:
            return [f'controller_frequency: period {1.0 / self.controller_frequency} s '
                    f'exceeds model_dt {self.model_dt} s (Nav2 refuses it)']
        return []


class MppiDetail(NamedTuple):
    """What one MPPI step found."""

    control_sequence: np.ndarray    # u after the update, shape (T, 2): (v [m/s], w [rad/s])
    min_cost: float                 # lowest sample cost S_b of the last iteration
    vx_max: float                   # the vx_max in force this step [m/s]


class MppiPath(NamedTuple):
    """The path the critics read (world frame) and the goal, if the path reaches it."""

    x: np.ndarray           # [m]
    y: np.ndarray           # [m]
    yaw: np.ndarray         # [rad]
    goal: Optional[Vector3]  # (x, y, θ) of the reference's end, or None


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.remainder(angle + np.pi, 2.0 * np.pi) - np.pi


def _near(pose: Vector3, goal: Optional[Vector3], threshold: float) -> bool:
    """``withinPositionGoalTolerance``: robot within the threshold of the goal."""
    if goal is None:
        return False
    return (goal[0] - pose[0]) ** 2 + (goal[1] - pose[1]) ** 2 < threshold * threshold


def furthest_reached_path_point(end_x: np.ndarray, end_y: np.ndarray, path: MppiPath) -> int:
    """
    ``findPathFurthestReachedPoint``, vectorised: the running-max nearest path index.

    :param end_x: the trajectories' last x, shape (B,) [m].
    :param end_y: the trajectories' last y [m].
    :param path: the path.
    :return: the index n_f.
    """
    distances = (path.x[None, :] - end_x[:, None]) ** 2 + (path.y[None, :] - end_y[:, None]) ** 2
    count = distances.shape[1]
    # suffix[b, m]: the first index of the minimum of distances[b, m:].
    suffix = np.empty(distances.shape, dtype=np.intp)
    suffix[:, -1] = count - 1
    best = distances[:, -1].copy()
    for m in range(count - 2, -1, -1):
        take = distances[:, m] <= best
        best = np.where(take, distances[:, m], best)
        suffix[:, m] = np.where(take, m, suffix[:, m + 1])
    furthest, start = 0, 0
    while start < len(end_x):
        jumps = np.flatnonzero(suffix[start:, furthest] > furthest)
        if jumps.size == 0:
            break
        start += int(jumps[0])
        furthest = int(suffix[start, furthest])
        start += 1
    return furthest


class Mppi(SteppedLaw):
    """Nav2 Jazzy's MPPI (DiffDrive) in numpy (module docstring); ``step`` as every law."""

    def __init__(self, params: Optional[MppiParams] = None, *,
                 rng: np.random.Generator) -> None:
        """
        Create the law.

        :param params: the parameter table; defaults are Nav2 Jazzy's.
        :param rng: the noise source, ``np.random.default_rng(seed)``.
        :raises ParameterError: if the table is invalid.
        :raises TypeError: if rng is not a numpy Generator.
        """
        params = params if params is not None else MppiParams()
        check_params(params, MppiParams, 'mppi parameters')
        if not isinstance(rng, np.random.Generator):
            raise TypeError('rng must be a numpy Generator (np.random.default_rng(seed))')
        self.params = params
        self._rng = rng
        self._shift = abs(1.0 / params.controller_frequency - params.model_dt) < 1e-6
        self.reset()

    def reset(self) -> None:
        """Zero the control sequence and forget the last command."""
        steps = self.params.time_steps
        self._u_vx = np.zeros(steps)
        self._u_wz = np.zeros(steps)
        super().reset()

    def path_for(self, pose: Vector3, reference) -> MppiPath:
        """
        Return the path the critics read: pruned at the closest point and prune_distance.

        :param pose: (x, y, θ).
        :param reference: a ReferenceWindow or ReferenceSample.
        :return: the path and the goal (when it reaches the reference's end).
        """
        params = self.params
        window = as_window(reference)
        reach = params.max_robot_pose_search_dist
        samples = sample_path(window, reach, reach + params.prune_distance,
                              params.path_resolution)
        rows = samples.rows
        begin = int(np.argmin((rows[:, 0] - pose[0]) ** 2 + (rows[:, 1] - pose[1]) ** 2))
        rows = rows[begin:]
        lengths = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(rows[:, :2], axis=0).T))))
        end = int(np.searchsorted(lengths, params.prune_distance, side='right'))
        reaches_end = samples.reaches_end and end >= len(rows)
        rows = rows[:max(end, 1)]
        goal = (float(rows[-1, 0]), float(rows[-1, 1]), float(rows[-1, 2])) \
            if reaches_end else None
        return MppiPath(rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy(), goal)

    def _clamp_accelerations(self, controls_vx: np.ndarray, controls_wz: np.ndarray,
                             v0, w0) -> Tuple[np.ndarray, np.ndarray]:
        """``predict``: the velocities (B, T) from (v0, w0) and the clamped samples."""
        params = self.params
        up, down = params.model_dt * params.ax_max, params.model_dt * params.ax_min
        turn = params.model_dt * params.az_max
        batch, steps = controls_vx.shape
        vx = np.empty((batch, steps))
        wz = np.empty((batch, steps))
        vx[:, 0], wz[:, 0] = v0, w0
        for j in range(1, steps):
            last_v, last_w = vx[:, j - 1], wz[:, j - 1]
            forward = last_v > 0.0
            low = np.where(forward, last_v + down, last_v - up)
            high = np.where(forward, last_v + up, last_v - down)
            np.clip(controls_vx[:, j - 1], low, high, out=controls_vx[:, j - 1])
            np.clip(controls_wz[:, j - 1], last_w - turn, last_w + turn,
                    out=controls_wz[:, j - 1])
            vx[:, j] = controls_vx[:, j - 1]
            wz[:, j] = controls_wz[:, j - 1]
        return vx, wz

    def _integrate(self, pose: Vector3, vx: np.ndarray, wz: np.ndarray):
        """``integrateStateVelocities``: the trajectories (x, y, θ), each (B, T)."""
        dt = self.params.model_dt
        yaw = np.cumsum(wz * dt, axis=1) + pose[2]
        previous = np.empty_like(yaw)
        previous[:, 0] = pose[2]
        previous[:, 1:] = yaw[:, :-1]
        x = pose[0] + np.cumsum(vx * np.cos(previous) * dt, axis=1)
        y = pose[1] + np.cumsum(vx * np.sin(previous) * dt, axis=1)
        return x, y, yaw

    def critic_costs(self, pose: Vector3, path: MppiPath, vx: np.ndarray, wz: np.ndarray,
                     vx_max: float) -> np.ndarray:
        """
        Score trajectories with the enabled critics (module docstring).

        :param pose: the robot's (x, y, θ) at the horizon's start.
        :param path: the path (:meth:`path_for`).
        :param vx: the velocities v_{b,j} (B, T) [m/s].
        :param wz: the angular velocities (B, T) [rad/s].
        :param vx_max: the vx_max in force [m/s].
        :return: S_b (B,), without the control term.
        """
        p = self.params
        dt = p.model_dt
        x, y, yaw = self._integrate(pose, vx, wz)
        costs = np.zeros(vx.shape[0])
        goal = path.goal
        if p.constraint_critic_enabled:
            excess = np.maximum(vx - vx_max, 0.0) + np.maximum(p.vx_min - vx, 0.0)
            costs += (np.sum(excess * dt, axis=1) * p.constraint_critic_cost_weight) \
                ** p.constraint_critic_cost_power
        if p.goal_critic_enabled and _near(pose, goal, p.goal_critic_threshold_to_consider):
            costs += (np.mean(np.hypot(x - goal[0], y - goal[1]), axis=1)
                      * p.goal_critic_cost_weight) ** p.goal_critic_cost_power
        if p.goal_angle_critic_enabled and \
                _near(pose, goal, p.goal_angle_critic_threshold_to_consider):
            costs += (np.mean(np.abs(_wrap(yaw - path.yaw[-1])), axis=1)
                      * p.goal_angle_critic_cost_weight) ** p.goal_angle_critic_cost_power
        furthest = furthest_reached_path_point(x[:, -1], y[:, -1], path)
        if p.path_align_critic_enabled and \
                not _near(pose, goal, p.path_align_critic_threshold_to_consider):
            costs += self._path_align(x, y, path, furthest)
        size = len(path.x)
        if p.path_follow_critic_enabled and size >= 2 and \
                not _near(pose, goal, p.path_follow_critic_threshold_to_consider):
            index = min(furthest + p.path_follow_critic_offset_from_furthest, size - 1)
            costs += (p.path_follow_critic_cost_weight
                      * np.hypot(x[:, -1] - path.x[index], y[:, -1] - path.y[index])) \
                ** p.path_follow_critic_cost_power
        if p.path_angle_critic_enabled and \
                not _near(pose, goal, p.path_angle_critic_threshold_to_consider):
            index = min(furthest + p.path_angle_critic_offset_from_furthest, size - 1)
            bearing = math.atan2(path.y[index] - pose[1], path.x[index] - pose[0])
            limit = p.path_angle_critic_max_angle_to_furthest
            if abs(_wrap(np.array(bearing - pose[2]))) >= limit:
                between = np.arctan2(path.y[index] - y[:, -1], path.x[index] - x[:, -1])
                costs += (np.abs(_wrap(yaw[:, -1] - between))
                          * p.path_angle_critic_cost_weight) ** p.path_angle_critic_cost_power
        if p.prefer_forward_critic_enabled and \
                not _near(pose, goal, p.prefer_forward_critic_threshold_to_consider):
            costs += (np.sum(np.maximum(-vx, 0.0) * dt, axis=1)
                      * p.prefer_forward_critic_cost_weight) \
                ** p.prefer_forward_critic_cost_power
        if p.twirling_critic_enabled:
            costs += (np.mean(np.abs(wz), axis=1) * p.twirling_critic_cost_weight) \
                ** p.twirling_critic_cost_power
        return costs

    def _path_align(self, x: np.ndarray, y: np.ndarray, path: MppiPath,
                    furthest: int) -> np.ndarray:
        """``PathAlignCritic::score`` (module docstring), vectorised over the batch."""
        p = self.params
        count = furthest
        if count < p.path_align_critic_offset_from_furthest or count < 2:
            return 0.0
        px, py = path.x[:count], path.y[:count]
        integrated = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(px), np.diff(py)))))
        step = p.path_align_critic_trajectory_point_step
        tx, ty = x[:, ::step], y[:, ::step]
        travelled = np.cumsum(np.hypot(np.diff(tx, axis=1), np.diff(ty, axis=1)), axis=1)
        point = np.zeros(x.shape[0], dtype=np.intp)
        summed = np.zeros(x.shape[0])
        samples = tx.shape[1] - 1
        for k in range(samples):
            distance = travelled[:, k]
            after = np.maximum(np.searchsorted(integrated, distance, side='right'), point + 1)
            inside = after < count
            safe = np.minimum(after, count - 1)
            nearer_before = distance - integrated[safe - 1] < integrated[safe] - distance
            point = np.where(inside, np.where(nearer_before, safe - 1, safe), count - 1)
            summed += np.hypot(px[point] - tx[:, k + 1], py[point] - ty[:, k + 1])
        cost = summed / samples if samples > 0 else summed
        return (cost * p.path_align_critic_cost_weight) ** p.path_align_critic_cost_power

    def _constrain_sequence(self, vx_max: float) -> None:
        """``applyControlSequenceConstraints`` on u."""
        p = self.params
        np.clip(self._u_vx, p.vx_min, vx_max, out=self._u_vx)
        np.clip(self._u_wz, -p.wz_max, p.wz_max, out=self._u_wz)
        up, down = p.model_dt * p.ax_max, p.model_dt * p.ax_min
        turn = p.model_dt * p.az_max
        u_vx, u_wz = self._u_vx.tolist(), self._u_wz.tolist()
        for i in range(1, len(u_vx)):
            last = u_vx[i - 1]
            low, high = (last + down, last + up) if last > 0.0 else (last - up, last - down)
            u_vx[i] = min(max(u_vx[i], low), high)
            u_wz[i] = min(max(u_wz[i], u_wz[i - 1] - turn), u_wz[i - 1] + turn)
        self._u_vx[:], self._u_wz[:] = u_vx, u_wz

    def command(self, pose: Vector3, window: ReferenceWindow, dt: float) -> LawOutput:
        """Return (v, w, MppiDetail) for one checked sample (:meth:`SteppedLaw.step`)."""
        p = self.params
        vx_max = abs(window.current.v) if p.vx_max_from_reference else p.vx_max
        path = self.path_for(pose, window)
        v0, w0 = (self._last.v, self._last.w) if self._last is not None else (0.0, 0.0)
        shape = (p.batch_size, p.time_steps)
        min_cost = math.nan
        for _ in range(p.iteration_count):
            controls_vx = self._u_vx + self._rng.standard_normal(shape) * p.vx_std
            controls_wz = self._u_wz + self._rng.standard_normal(shape) * p.wz_std
            vx, wz = self._clamp_accelerations(controls_vx, controls_wz, v0, w0)
            costs = self.critic_costs(pose, path, vx, wz, vx_max)
            costs += p.gamma / p.vx_std ** 2 * ((controls_vx - self._u_vx) @ self._u_vx)
            costs += p.gamma / p.wz_std ** 2 * ((controls_wz - self._u_wz) @ self._u_wz)
            min_cost = float(np.min(costs))
            exponents = np.exp(-(costs - min_cost) / p.temperature)
            weights = exponents / np.sum(exponents)
            self._u_vx = weights @ controls_vx
            self._u_wz = weights @ controls_wz
            self._constrain_sequence(vx_max)
        offset = 1 if self._shift else 0
        sequence = np.column_stack((self._u_vx, self._u_wz))
        v, w = float(self._u_vx[offset]), float(self._u_wz[offset])
        if self._shift:
            self._u_vx = np.append(self._u_vx[1:], self._u_vx[-1])
            self._u_wz = np.append(self._u_wz[1:], self._u_wz[-1])
        return LawOutput(v, w, MppiDetail(sequence, min_cost, vx_max))

    def sequence_cost(self, pose: Vector3, reference, sequence: np.ndarray,
                      speed: Tuple[float, float] = (0.0, 0.0)) -> float:
        """
        Score one control sequence as the critics see it (no noise, no control term).

        :param pose: the start (x, y, θ).
        :param reference: a ReferenceWindow or ReferenceSample.
        :param sequence: (T, 2) controls (v, w); clamped as ``predict`` would.
        :param speed: the measured (v, w) at the start.
        :return: the critic cost S.
        """
        window = as_window(reference)
        p = self.params
        vx_max = abs(window.current.v) if p.vx_max_from_reference else p.vx_max
        sequence = np.asarray(sequence, dtype=np.float64).reshape(p.time_steps, 2)
        vx, wz = self._clamp_accelerations(sequence[None, :, 0].copy(),
                                           sequence[None, :, 1].copy(), *speed)
        return float(self.critic_costs(pose, self.path_for(pose, window), vx, wz, vx_max)[0])
