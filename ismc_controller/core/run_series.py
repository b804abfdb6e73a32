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


def real_time_figures(stamps: Sequence[int], nominal_period: int, odom_stamps: Sequence[int],
                      odom_arrivals: Sequence[int], command_arrivals: Sequence[int]) -> dict:
    """
    Return what a real-time run reached: the control rate, how regular it was, the latency.

    :param stamps: sorted stamps [ns] of the answered samples (``ismc/tracking_error``
        carries the odometry stamp it answers) — not the wall time, which would count the
        start-up and the shutdown.
    :param nominal_period: the requested period [ns].
    :param odom_stamps: stamps [ns] of the odometry a monitor received, in arrival order.
    :param odom_arrivals: their arrival times [ns] at the monitor (same clock as the stamps).
    :param command_arrivals: sorted arrival times [ns] of ``cmd_vel`` at the monitor.
    :return: ``rate_reached`` [Hz], ``periods_within_10_percent`` (share), and, when odometry
        was monitored, ``latency_p50`` / ``latency_p99`` / ``latency_max`` [s]: odometry stamp
        → the first command that arrives after it.
    """
    import bisect
    figures: dict = {}
    if len(stamps) < 2:
        return figures
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    figures['rate_reached'] = len(periods) / seconds(stamps[-1] - stamps[0])
    figures['periods_within_10_percent'] = sum(
        1 for p in periods if abs(p - nominal_period) <= 0.1 * nominal_period) / len(periods)
    latencies = []
    for stamp, arrival in zip(odom_stamps, odom_arrivals):
        index = bisect.bisect_left(command_arrivals, arrival)
        if index < len(command_arrivals):
            latencies.append(seconds(command_arrivals[index] - stamp))
    if latencies:
        latencies.sort()
        figures['latency_p50'] = latencies[len(latencies) // 2]
        figures['latency_p99'] = latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))]
        figures['latency_max'] = latencies[-1]
    return figures
