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
The bag-level figures of a recording: its topics, its steps and its wheels.

Computed from what :func:`ismc_controller.bag.check.extract.read` collected:

* message count and rate of every topic (rate = (n − 1) / log-time span [Hz]), stamp
  monotonicity of every stamped topic, NaN/Inf counts (:func:`topic_statistics`);
* lock-step completeness: expected samples N + 1 (N = duration·control_rate, from the
  ``parameters`` of the bag's ``ismc_run`` metadata record, as
  :func:`ismc_controller.tools.run.expected_samples`) against the samples present
  (``missed_steps``), and gaps in the ``odom`` stamps (a step of more than
  :data:`GAP_FACTOR` periods) (:func:`step_figures`);
* with the wheel layer (``ground_truth`` and ``joint_states`` in the bag,
  :func:`wheel_figures`): the largest wheel speed |ωi| and acceleration |Δωi|/Δt from
  ``joint_states``, the fraction of samples with a wheel at its speed limit or accelerating at
  its acceleration limit (the limits from the ``wheels.`` parameters; a scaled command puts a
  wheel exactly on a limit, a command the motor clips too), the odometry drift
  ‖odom − ground_truth‖ (end and max, matched by stamp) and the position error of the true
  pose against the reference (RMS and max over the window, final), matched by stamp.

ROS-free: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, Optional, Tuple

from ismc_controller.bag.check.extract import Recording, RunContext, SeriesMeasures
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
import numpy as np

#: A stamp step of more than this many periods is a gap in the odometry.
GAP_FACTOR = 1.5


# -------------------------------------------------------------------------- the statistics
@dataclasses.dataclass(frozen=True)
class TopicStatistics:
    """
    Per-topic figures of a bag.

    :ivar message_counts: messages per topic.
    :ivar rates: message rate per topic [Hz] from the log-time span (None below 2 messages).
    :ivar stamps: per stamped run topic: ``monotonic``, ``backwards``, ``repeated``.
    :ivar non_finite: NaN/Inf count per run topic.
    :ivar non_finite_values: their sum.
    :ivar surface_at_start: (s1, s2) of the first sliding-surface sample, or None.
    """

    message_counts: Dict[str, int]
    rates: Dict[str, Optional[float]]
    stamps: Dict[str, Dict[str, Any]]
    non_finite: Dict[str, int]
    non_finite_values: int
    surface_at_start: Optional[Tuple[float, float]]


def topic_statistics(recording: Recording) -> TopicStatistics:
    """
    Count, time and scan every topic of the recording.

    :param recording: what :func:`read` collected.
    :return: counts, rates (n − 1) / log-time span, stamp monotonicity, NaN/Inf counts.
    """
    rates: Dict[str, Optional[float]] = {}
    for topic, count in recording.counts.items():
        span = recording.last_log.get(topic, 0) - recording.first_log.get(topic, 0)
        rates[topic] = (count - 1) / seconds(span) if count >= 2 and span > 0 else None
    stamps: Dict[str, Dict[str, Any]] = {}
    for topic, values in recording.stamps.items():
        steps = np.diff(np.array(values, dtype=np.int64))
        backwards, repeated = int(np.sum(steps < 0)), int(np.sum(steps == 0))
        stamps[topic] = {'monotonic': backwards == 0, 'backwards': backwards,
                         'repeated': repeated}
    surface_at_start = None
    if recording.surface:
        first = min(recording.surface, key=lambda item: item[0])[1]
        surface_at_start = (first[0], first[1])
    return TopicStatistics(message_counts=dict(recording.counts), rates=rates, stamps=stamps,
                           non_finite=dict(recording.non_finite),
                           non_finite_values=sum(recording.non_finite.values()),
                           surface_at_start=surface_at_start)


def step_figures(recording: Recording, measures: SeriesMeasures,
                 context: RunContext) -> Dict[str, Any]:
    """
    Measure the completeness of the run's steps.

    :param recording: what :func:`read` collected.
    :param measures: the series' metrics and the commands that answer samples.
    :param context: the run's rate, duration and mode.
    :return: ``commands_received``, ``samples_missing_surface``, ``expected_samples``
        (lock-step: duration·rate + 1), ``missed_steps`` (expected − present),
        ``odom_stamp_gaps`` (steps over :data:`GAP_FACTOR` periods), ``odom_missing_steps``,
        ``plant_reported_missed_steps``; None where the rate or duration is unknown.
    """
    figures: Dict[str, Any] = {
        'commands_received': len(measures.commands),
        'samples_missing_surface': measures.metrics.get('samples_missing_surface'),
    }
    if figures['samples_missing_surface'] is None:
        surfaces = {s for s, _ in recording.surface}
        figures['samples_missing_surface'] = sum(
            1 for s in {s for s, _ in recording.error} if s not in surfaces)
    figures.update({'expected_samples': None, 'missed_steps': None, 'odom_stamp_gaps': None,
                    'odom_missing_steps': None,
                    'plant_reported_missed_steps': recording.plant_missed_steps,
                    'guard_trips': recording.guard_trips})
    if not context.control_rate or context.control_rate <= 0:
        return figures
    period = period_nanoseconds(context.control_rate)
    odom_stamps = np.array([s for s, _ in recording.odom], dtype=np.int64)
    steps = np.diff(odom_stamps)
    gaps = steps[steps > GAP_FACTOR * period]
    figures['odom_stamp_gaps'] = int(gaps.size)
    figures['odom_missing_steps'] = int(sum(round(g / period) - 1 for g in gaps))
    if context.run_mode == 'lockstep' and context.duration:
        expected = step_count(context.duration, period) + 1
        figures['expected_samples'] = expected
        figures['missed_steps'] = expected - len({s for s, _ in recording.error})
    return figures


# ------------------------------------------------------------------------------- the wheels
#: Figures of the wheel layer (None when the bag has no ``ground_truth`` / ``joint_states``).
WHEEL_FIGURES = ('max_wheel_speed', 'max_wheel_acceleration', 'wheel_saturated_fraction',
                 'odom_drift_end', 'odom_drift_max', 'rms_true_position_error',
                 'max_true_position_error', 'final_true_position_error')
#: A wheel within this relative distance of a limit is at the limit.
AT_LIMIT = 1e-6


def wheel_figures(recording: Recording, context: RunContext,
                  window: Tuple[float, float]) -> Dict[str, Any]:
    """
    Measure the wheels, the odometry drift and the true-pose error (module docstring).

    :param recording: what :func:`read` collected.
    :param context: the run (its ``wheels.`` parameters give the limits).
    :param window: the error window (t_a, t_b) [s], from the first tracking-error sample.
    :return: :data:`WHEEL_FIGURES` → value (None where the topics or limits are missing).
    """
    figures: Dict[str, Any] = {key: None for key in WHEEL_FIGURES}
    wheels = context.parameters.wheels if context.parameters is not None else None
    joints = [(stamp, values) for stamp, values in recording.joint_states
              if len(values) >= 2]
    if joints:
        t = np.array([seconds(stamp) for stamp, _ in joints])
        speeds = np.array([values[:2] for _, values in joints], dtype=float)
        figures['max_wheel_speed'] = float(np.max(np.abs(speeds)))
        dt = np.diff(t)
        change = np.abs(np.diff(speeds, axis=0))
        if dt.size and np.all(dt > 0):
            figures['max_wheel_acceleration'] = float(np.max(change / dt[:, None]))
        if wheels is not None and (wheels.wheel_speed_max > 0.0
                                   or wheels.wheel_acceleration_max > 0.0):
            at_limit = np.zeros(len(joints), dtype=bool)
            if wheels.wheel_speed_max > 0.0:
                at_limit |= np.any(np.abs(speeds) >= wheels.wheel_speed_max * (1 - AT_LIMIT),
                                   axis=1)
            if wheels.wheel_acceleration_max > 0.0 and dt.size:
                allowed = wheels.wheel_acceleration_max * dt[:, None] * (1 - AT_LIMIT)
                at_limit[1:] |= np.any((change >= allowed) & (change > 0.0), axis=1)
            figures['wheel_saturated_fraction'] = float(np.mean(at_limit))
    if recording.ground_truth:
        truth = dict(recording.ground_truth)
        odom = [(stamp, pose) for stamp, pose in recording.odom if stamp in truth]
        if odom:
            drift = np.array([math.hypot(pose[0] - truth[stamp][0], pose[1] - truth[stamp][1])
                              for stamp, pose in odom])
            figures['odom_drift_end'] = float(drift[-1])
            figures['odom_drift_max'] = float(np.max(drift))
        reference = dict(recording.reference)
        origin = min(s for s, _ in recording.error) if recording.error else None
        rows = [(stamp, math.hypot(pose[0] - reference[stamp][0], pose[1] - reference[stamp][1]))
                for stamp, pose in sorted(recording.ground_truth) if stamp in reference]
        if rows and origin is not None:
            t = np.array([seconds(stamp - origin) for stamp, _ in rows])
            error = np.array([e for _, e in rows])
            inside = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
            if np.any(inside):
                figures['rms_true_position_error'] = float(np.sqrt(np.mean(error[inside] ** 2)))
                figures['max_true_position_error'] = float(np.max(error[inside]))
            figures['final_true_position_error'] = float(error[-1])
    return figures
