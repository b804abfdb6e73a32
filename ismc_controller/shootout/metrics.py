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
The figures of one shoot-out run, as Nav2's benchmarks and Autoware's control analysis use them.

Geometry (the **true** pose of the plant, not what the odometry told the law): the
reference's path is the polyline of the reference sampled every ``PATH_STEP`` = 5 ms
(:func:`ismc_controller.bag.check.path_rules.polyline`); each pose at t_k is projected onto it
within ±2 m of the reference's own arc length s_r(t_k)
(:func:`~ismc_controller.bag.check.path_rules.project`), giving

* e_c, the signed cross-track error [m] (+ = robot left of the path, Nav2's sign);
  ``cross_track_rms`` = √mean e_c², ``cross_track_max`` = max |e_c|, ``cross_track_mean``
  = mean e_c (a steady offset, e.g. the unmatched drift);
* e_θ = wrap(θ − path tangent) [rad]: ``heading_rms``;
* e_s = s_foot − s_r(t) [m] (+ = ahead of the reference): ``along_track_rms``,
  ``along_track_max`` = max |e_s|;
* ``position_rms`` = √mean ‖p − p_r(t)‖² — the paper's timed error (it adds e_s to e_c).

The window: t ≥ t_w (after the approach from the offset start,
:func:`~ismc_controller.shootout.conditions.transient`; a path starts on its path, t_w = 0)
and, on a path, t ≤ t_n (the reference's arrival at the goal).

The goal (paths): ``goal_error`` = ‖p(T) − goal‖ of the true final position [m] (off a path:
the final timed error ‖p(T) − p_r(T)‖); ``time_to_goal`` = the first t at which the
controller's path supervision (Nav2's goal checker on the odometry) reached the goal [s]
(NaN if never).

**Success** (``success``): on a path, the supervision reached the goal, never aborted, and
the true final position is within ``GOAL_TOLERANCE`` = 0.25 m (Nav2's xy_goal_tolerance) of
the goal; off a path, every figure finite and ``cross_track_max`` ≤ ``GOAL_TOLERANCE`` in
the window.

The command u_k = (v_k, w_k) at the control instants, T the period, over the whole run:

* control effort ``effort_v`` = √mean v_k², ``effort_w`` = √mean w_k²;
* total variation ``tv_v`` = Σ_k |v_{k+1} − v_k| [m/s], ``tv_w`` [rad/s];
* RMS jerk ``jerk_v_rms`` = √mean ((v_{k+1} − 2v_k + v_{k−1})/T²)² [m/s³], ``jerk_w_rms``
  [rad/s³];
* **chattering index** ``chatter_v`` (``chatter_w``): the number of sign reversals of the
  increments Δv_k = v_{k+1} − v_k per second of run, counting only increments with
  |Δv_k| > ``CHATTER_DEADBAND`` = 1e-6 (a reversal: two such consecutive increments of
  opposite sign).  A smooth command reverses a few times per period of the path; the
  switching term of an unfiltered sliding mode reverses at up to half the control rate.

Compute time: ``step_us_mean`` and ``step_us_p99`` of ``law.step`` [µs] over the steps where
it ran (timing columns: they differ between two runs of the same seed).

ROS-free: numpy and the lower layers.
"""

from __future__ import annotations

import math
from typing import Dict, Optional, Tuple

from ismc_controller.bag.check.path_rules import polyline, project
from ismc_controller.core.timing import period_nanoseconds, seconds
from ismc_controller.system.law_simulation import LawRun
from ismc_controller.system.references import build_trajectory
import numpy as np

#: Sampling step of the reference's path polyline [s].
PATH_STEP = 0.005
#: The success bound on the cross-track error and the final goal error [m].
GOAL_TOLERANCE = 0.25
#: Increments at or below this do not count as a reversal (module docstring).
CHATTER_DEADBAND = 1e-6
#: Columns that measure time (excluded from the reproducibility comparison).
TIMING_COLUMNS = ('step_us_mean', 'step_us_p99', 'wall_s', 'cpu_s')
#: Every figure of :func:`run_metrics`, in table order.
METRICS = ('success', 'cross_track_rms', 'cross_track_max', 'cross_track_mean',
           'heading_rms', 'along_track_rms', 'along_track_max', 'position_rms', 'goal_error',
           'time_to_goal', 'effort_v', 'effort_w', 'tv_v', 'tv_w', 'jerk_v_rms',
           'jerk_w_rms', 'chatter_v', 'chatter_w', 'step_us_mean', 'step_us_p99')


def reference_path(run: LawRun) -> Tuple[np.ndarray, ...]:
    """
    Return the reference's path over the run, sampled every :data:`PATH_STEP`.

    :param run: the run.
    :return: the sample times [s] and the reference's travelled length at them [m]; the
        polyline's points (M, 2), headings (M,) [rad] and arc length (M,) [m] (repeated
        points, a path at rest, dropped).
    """
    trajectory = build_trajectory(run.scenario.trajectory)
    step_ns = period_nanoseconds(1.0 / PATH_STEP)
    end = float(run.t[-1]) if run.arrival is None else min(float(run.t[-1]), run.arrival)
    count = int(math.floor(end / PATH_STEP + 1e-9)) + 1
    times = np.array([seconds(k * step_ns) for k in range(count)])
    samples = [trajectory.sample(float(t)) for t in times]
    x = np.array([s.x for s in samples])
    y = np.array([s.y for s in samples])
    theta = np.array([s.theta for s in samples])
    points, headings, arc = polyline(x, y, theta)
    lengths = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    return times, lengths, points, headings, arc


def signal_figures(t: np.ndarray, u: np.ndarray) -> Dict[str, float]:
    """
    Return the command's effort, total variation, RMS jerk and chattering index.

    :param t: (N,) control instants [s], equally spaced.
    :param u: (N, 2) the command (v, w).
    :return: ``effort_v`` … ``chatter_w`` (module docstring).
    """
    figures: Dict[str, float] = {}
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    period = duration / (len(t) - 1) if len(t) > 1 else math.nan
    for index, name in ((0, 'v'), (1, 'w')):
        signal = np.asarray(u[:, index], dtype=float)
        figures[f'effort_{name}'] = float(np.sqrt(np.mean(signal ** 2)))
        delta = np.diff(signal)
        figures[f'tv_{name}'] = float(np.sum(np.abs(delta)))
        second = np.diff(signal, 2) / period ** 2 if len(signal) > 2 else np.zeros(1)
        figures[f'jerk_{name}_rms'] = float(np.sqrt(np.mean(second ** 2)))
        signs = np.sign(delta[np.abs(delta) > CHATTER_DEADBAND])
        reversals = int(np.count_nonzero(signs[1:] != signs[:-1])) if signs.size > 1 else 0
        figures[f'chatter_{name}'] = reversals / duration if duration > 0.0 else 0.0
    return figures


def tracking_figures(t: np.ndarray, q: np.ndarray, reference_t: np.ndarray,
                     reference_s: np.ndarray, points: np.ndarray, headings: np.ndarray,
                     arc: np.ndarray, qr: np.ndarray, window: Tuple[float, float]
                     ) -> Dict[str, float]:
    """
    Return the cross-track, heading and along-track figures of poses against a path.

    :param t: (N,) pose times [s].
    :param q: (N, 3) true poses (x, y, θ).
    :param reference_t: (M,) times of the reference samples [s].
    :param reference_s: (M,) the reference's travelled length at those times [m].
    :param points: the path polyline (:func:`~ismc_controller.bag.check.path_rules.polyline`).
    :param headings: its headings [rad].
    :param arc: its arc length [m].
    :param qr: (N, 3) the timed reference at the pose times.
    :param window: (start, end) [s] of the figures.
    :return: ``cross_track_rms`` … ``position_rms``.
    """
    mask = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
    hint = np.interp(t[mask], reference_t, reference_s)
    projection = project(points, headings, arc, q[mask, 0], q[mask, 1], q[mask, 2], hint)
    cross, heading = projection.cross_track, projection.heading_error
    along = projection.s - hint
    position = np.hypot(q[mask, 0] - qr[mask, 0], q[mask, 1] - qr[mask, 1])
    return {'cross_track_rms': float(np.sqrt(np.mean(cross ** 2))),
            'cross_track_max': float(np.max(np.abs(cross))),
            'cross_track_mean': float(np.mean(cross)),
            'heading_rms': float(np.sqrt(np.mean(heading ** 2))),
            'along_track_rms': float(np.sqrt(np.mean(along ** 2))),
            'along_track_max': float(np.max(np.abs(along))),
            'position_rms': float(np.sqrt(np.mean(position ** 2)))}


def run_metrics(run: LawRun, window_start: float) -> Dict[str, float]:
    """
    Return every figure of :data:`METRICS` for one run (module docstring).

    :param run: the run.
    :param window_start: t_w [s].
    :return: metric → value (``success`` as 0.0 / 1.0; NaN where a figure does not apply).
    """
    reference_t, reference_s, points, headings, arc = reference_path(run)
    end = float(run.t[-1]) if run.arrival is None else min(float(run.t[-1]), run.arrival)
    start = min(window_start, end)
    figures: Dict[str, float] = {}
    if len(points) >= 2 and np.all(np.isfinite(run.q)):
        figures.update(tracking_figures(run.t, run.q, reference_t, reference_s, points,
                                        headings, arc, run.qr, (start, end)))
    else:
        figures.update({key: math.inf for key in (
            'cross_track_rms', 'cross_track_max', 'cross_track_mean', 'heading_rms',
            'along_track_rms', 'along_track_max', 'position_rms')})
    final = run.q[-1]
    if run.goal is not None:
        figures['goal_error'] = float(math.hypot(final[0] - run.goal[0],
                                                 final[1] - run.goal[1]))
        reached: Optional[float] = run.goal_time
        figures['time_to_goal'] = reached if reached is not None else math.nan
        success = reached is not None and not run.aborted and \
            figures['goal_error'] <= GOAL_TOLERANCE
    else:
        figures['goal_error'] = float(math.hypot(final[0] - run.qr[-1, 0],
                                                 final[1] - run.qr[-1, 1]))
        figures['time_to_goal'] = math.nan
        success = all(math.isfinite(figures[key]) for key in figures
                      if key != 'time_to_goal') and \
            figures['cross_track_max'] <= GOAL_TOLERANCE
    figures['success'] = 1.0 if success else 0.0
    figures.update(signal_figures(run.t, run.u))
    steps = run.compute_ns[run.stepped] / 1e3
    figures['step_us_mean'] = float(np.mean(steps)) if steps.size else math.nan
    figures['step_us_p99'] = float(np.percentile(steps, 99)) if steps.size else math.nan
    return {key: figures[key] for key in METRICS}
