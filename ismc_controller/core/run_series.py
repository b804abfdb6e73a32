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
Series of a run rebuilt from what the nodes published (by a live monitor or from a bag).

The controller stamps ``ismc/tracking_error`` and ``ismc/sliding_surface`` with the stamp of the
odometry they answer, so they give the samples t_k (counted from the first one: 0 in
lock-step, where sim time starts at 0).  The position error is ‖(xe, ye)‖, equal
to ‖(x − xr, y − yr)‖ (eq. (30) is a rotation).  ``cmd_vel`` is taken in the order received:
one command per sample in lock-step.  The metrics are then those of
:func:`ismc_controller.core.metrics.compute_metrics`, as for the ROS-free simulation.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

from typing import Dict, List, Sequence, Tuple

from ismc_controller.core.metrics import compute_metrics, window_for
from ismc_controller.core.timing import seconds
import numpy as np


def samples_by_stamp(messages: Sequence[Tuple[int, Sequence[float]]]) -> Dict[int, tuple]:
    """
    Index stamped samples by stamp; a repeated stamp keeps its last value.

    :param messages: (stamp [ns], values) in arrival order.
    :return: stamp → values.
    """
    return {stamp: tuple(values) for stamp, values in messages}


def series_metrics(error: Sequence[Tuple[int, Sequence[float]]],
                   surface: Sequence[Tuple[int, Sequence[float]]],
                   commands: Sequence[Sequence[float]], *,
                   window=None) -> dict:
    """
    Compute the run metrics from the controller's published series.

    :param error: (stamp [ns], (xe, ye, θe)) from ``ismc/tracking_error``.
    :param surface: (stamp [ns], (s1, s2, 0)) from ``ismc/sliding_surface``.
    :param commands: (v, w) from ``cmd_vel``, in order; if there are more than samples (a
        zero command at shutdown, a watchdog zero) only the first len(samples) count.
    :param window: the RMS window [s]; None: :func:`~ismc_controller.core.metrics.window_for`.
    :return: the metrics dict, plus ``commands_received`` and ``samples_missing_surface``.
    :raises ValueError: when there are no samples or fewer commands than samples.
    """
    errors = samples_by_stamp(error)
    surfaces = samples_by_stamp(surface)
    stamps: List[int] = sorted(errors)
    if not stamps:
        raise ValueError('no tracking-error samples')
    if len(commands) < len(stamps):
        raise ValueError(f'{len(commands)} commands for {len(stamps)} samples')
    t = np.array([seconds(s - stamps[0]) for s in stamps])  # from the first sample
    e = np.array([np.hypot(errors[s][0], errors[s][1]) for s in stamps])
    s_values = np.array([surfaces.get(s, (0.0, 0.0))[:2] for s in stamps], dtype=float)
    u = np.array([tuple(c)[:2] for c in commands[:len(stamps)]], dtype=float)
    window = window_for(float(t[-1])) if window is None else window
    metrics = compute_metrics(t, e, u, s_values, window=window)
    metrics['commands_received'] = len(commands)
    metrics['samples_missing_surface'] = sum(1 for s in stamps if s not in surfaces)
    return metrics
