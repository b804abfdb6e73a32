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
The sliding health of a recorded run: r over time, the WARN and ERROR intervals, the margin.

What :mod:`ismc_controller.core.sliding_health` computes online, rebuilt from a bag, so the
report (``ismc_check --html``) can show how close the run came to losing its guarantee:

* the disturbance estimate d̂ = (p̂1, p̂3): from ``ismc/disturbance_estimate`` when the bag has
  it (``source = 'topic'``, what the controller published), otherwise computed offline from
  the recorded internals — ``ismc/switching_cmd`` (ud), ``ismc/sliding_surface`` (s) and
  ``ismc/tracking_error`` (qe, for the coupling b of (H3)) — by stepping the same
  :class:`~ismc_controller.core.sliding_health.SlidingHealth` over the samples, dt = the
  stamps' differences (``source = 'internals'``: a bag made before the estimate was
  published);
* the combined ratio r = ‖(p̂1/M1, p̂3/M2)‖ (H5), with M the run's gains from the ``ismc_run``
  parameters (with ``gain_adaptation`` on, the gain in force is not recorded: r is then
  against the fixed M1, M2, and a note says so);
* the on-surface share (always from s, with the same exponential average) and the level of
  (H6) at every sample, by :func:`~ismc_controller.core.sliding_health.classify` with the
  run's ``health.*`` thresholds;
* :func:`level_intervals`: the maximal runs of samples at WARN and at ERROR, each with its
  start, end (the first sample back below that level, or the last sample) and peak r.

ROS-free: numpy and the core.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ismc_controller.core.control_law import ControlOutput, TrackingError
from ismc_controller.core.sliding_health import (classify, HealthLevel, SlidingHealth,
                                                 SlidingHealthParams)
from ismc_controller.core.timing import seconds
import numpy as np

#: Where the estimate came from.
SOURCES = ('topic', 'internals')


@dataclasses.dataclass(frozen=True)
class HealthInterval:
    """
    One maximal run of samples at one level.

    :ivar level: ``WARN`` or ``ERROR``.
    :ivar start: time of its first sample [s].
    :ivar end: time of the first sample after it, or of the run's last sample [s].
    :ivar peak_ratio: the largest r in it.
    :ivar peak_time: when r peaked [s].
    :ivar reason: the level's reason at the peak (:func:`classify`'s words).
    """

    level: str
    start: float
    end: float
    peak_ratio: float
    peak_time: float
    reason: str


@dataclasses.dataclass
class HealthSeries:
    """
    The health of a run at every control sample.

    :ivar t: (N,) sample times from the first [s].
    :ivar estimate: (N, 2) d̂ = (p̂1 [m/s], p̂3 [rad/s]).
    :ivar ratio: (N,) r of (H5).
    :ivar on_surface: (N,) the on-surface share.
    :ivar level: (N,) the level (0 OK, 1 WARN, 2 ERROR).
    :ivar gain: (M1, M2) the ratios are against.
    :ivar source: ``topic`` or ``internals`` (:data:`SOURCES`).
    :ivar params: the thresholds used.
    :ivar notes: remarks (the gain of an adaptive run).
    """

    t: np.ndarray
    estimate: np.ndarray
    ratio: np.ndarray
    on_surface: np.ndarray
    level: np.ndarray
    gain: Tuple[float, float]
    source: str
    params: SlidingHealthParams
    notes: Tuple[str, ...] = ()

    @property
    def intervals(self) -> List[HealthInterval]:
        """Return :func:`level_intervals` of this series."""
        return level_intervals(self.t, self.level, self.ratio, self.on_surface, self.params)

    def peak(self) -> Tuple[float, float]:
        """Return (the largest r, when) — (0, 0) for an empty series."""
        if not self.t.size:
            return 0.0, 0.0
        index = int(np.argmax(self.ratio))
        return float(self.ratio[index]), float(self.t[index])

    def figures(self) -> Dict[str, Any]:
        """
        Return the run's health figures.

        :return: ``health_source``, ``health_max_ratio``, ``health_max_ratio_time``,
            ``health_min_on_surface``, ``health_max_level`` (``OK``/``WARN``/``ERROR``),
            ``health_warn_time``, ``health_error_time`` (time spent at each level [s]).
        """
        peak, when = self.peak()
        durations = {level: 0.0 for level in ('WARN', 'ERROR')}
        for interval in self.intervals:
            durations[interval.level] += interval.end - interval.start
        worst = int(self.level.max()) if self.level.size else 0
        return {'health_source': self.source, 'health_max_ratio': peak,
                'health_max_ratio_time': when,
                'health_min_on_surface': float(self.on_surface.min())
                if self.on_surface.size else None,
                'health_max_level': HealthLevel(worst).name,
                'health_warn_time': durations['WARN'],
                'health_error_time': durations['ERROR']}

    def to_json(self) -> Dict[str, Any]:
        """Return the figures, the gain and the intervals (no series) for the JSON report."""
        data = self.figures()
        data['health_gain'] = list(self.gain)
        data['health_intervals'] = [dataclasses.asdict(i) for i in self.intervals]
        return data


def health_series(t: np.ndarray, surface: np.ndarray, error: np.ndarray,
                  switching: Optional[np.ndarray], gain: Tuple[float, float],
                  params: Optional[SlidingHealthParams] = None,
                  estimate: Optional[np.ndarray] = None,
                  notes: Sequence[str] = ()) -> HealthSeries:
    """
    Step the core's health over recorded samples.

    :param t: (N,) sample times [s], increasing.
    :param surface: (N, 2) s1 [rad], s2 [m].
    :param error: (N, 3) xe, ye [m], θe [rad].
    :param switching: (N, 2) ud as applied; None with ``estimate`` given (then ud = 0: only
        the on-surface share is computed, the estimate is the topic's).
    :param gain: (M1, M2) the ratios are against.
    :param params: the thresholds (default: the module's of the core).
    :param estimate: (N, 2) (p̂1, p̂3) as published; None: computed from the internals.
    :param notes: remarks to carry.
    :return: the series.
    :raises ValueError: if neither ``switching`` nor ``estimate`` is given, or the lengths
        differ.
    """
    params = params if params is not None else SlidingHealthParams()
    t = np.asarray(t, dtype=float)
    count = t.size
    if switching is None and estimate is None:
        raise ValueError('the health needs ismc/switching_cmd or ismc/disturbance_estimate')
    arrays = [np.asarray(a, dtype=float) for a in (surface, error)
              + tuple(a for a in (switching, estimate) if a is not None)]
    if any(a.shape[0] != count for a in arrays):
        raise ValueError(f'the health series differ in length: {[a.shape for a in arrays]}')
    monitor = SlidingHealth(params)
    # Python floats (``tolist``) and lists: stepping the core with numpy scalars, and writing
    # numpy rows one at a time, costs twice the time.
    times, surfaces, errors = t.tolist(), arrays[0].tolist(), arrays[1].tolist()
    uds = [(0.0, 0.0)] * count if switching is None else arrays[2].tolist()
    published = None if estimate is None else arrays[-1].tolist()
    gain = (float(gain[0]), float(gain[1]))
    estimates, ratio, share, level = [], [], [], []
    previous = times[0] if count else 0.0
    for k in range(count):
        s1, s2 = surfaces[k][:2]
        xe, ye, theta_e = errors[k][:3]
        output = ControlOutput(0.0, 0.0, (0.0, 0.0), tuple(uds[k][:2]), (s1, s2),
                               TrackingError(xe, ye, theta_e), False)
        status = monitor.step(output, gain, max(0.0, times[k] - previous))
        previous = times[k]
        share.append(status.on_surface)
        if published is None:
            estimates.append(status.estimate)
            ratio.append(status.combined_ratio)
            level.append(int(status.level))
        else:
            value = combined_ratio(published[k], gain)
            estimates.append(published[k][:2])
            ratio.append(value)
            level.append(int(classify(value, status.on_surface, params)[0]))
    return HealthSeries(t=t, estimate=np.array(estimates, dtype=float).reshape(-1, 2),
                        ratio=np.array(ratio, dtype=float), on_surface=np.array(share),
                        level=np.array(level, dtype=int), gain=gain,
                        source='internals' if estimate is None else 'topic', params=params,
                        notes=tuple(notes))


def combined_ratio(estimate: Sequence[float], gain: Tuple[float, float]) -> float:
    """
    Eq. (H5): r = ‖(|p̂1|/M1, |p̂3|/M2)‖ (a zero gain with a nonzero estimate: ∞).

    :param estimate: (p̂1, p̂3).
    :param gain: (M1, M2).
    :return: r.
    """
    parts = []
    for value, m in zip(estimate, gain):
        parts.append(abs(value) / m if m > 0.0 else (0.0 if value == 0.0 else math.inf))
    return math.hypot(*parts)


def level_intervals(t: np.ndarray, level: np.ndarray, ratio: np.ndarray,
                    on_surface: np.ndarray,
                    params: SlidingHealthParams) -> List[HealthInterval]:
    """
    Return the maximal runs of samples at WARN and at ERROR, in time order.

    :param t: (N,) times [s].
    :param level: (N,) levels.
    :param ratio: (N,) r.
    :param on_surface: (N,) on-surface share (for the reason at the peak).
    :param params: the thresholds (for the reason).
    :return: the intervals.
    """
    intervals = []
    count = len(t)
    k = 0
    while k < count:
        value = int(level[k])
        j = k
        while j + 1 < count and int(level[j + 1]) == value:
            j += 1
        if value > HealthLevel.OK:
            peak = k + int(np.argmax(ratio[k:j + 1]))
            end = float(t[j + 1]) if j + 1 < count else float(t[j])
            intervals.append(HealthInterval(
                level=HealthLevel(value).name, start=float(t[k]), end=end,
                peak_ratio=float(ratio[peak]), peak_time=float(t[peak]),
                reason=classify(float(ratio[peak]), float(on_surface[peak]), params)[1]))
        k = j + 1
    return intervals


def from_recording(recording: Any, parameters: Any) -> Tuple[Optional[HealthSeries], str]:
    """
    Build the health of a recorded run (see the module docstring).

    :param recording: an :class:`~ismc_controller.bag.check.extract.Recording`.
    :param parameters: the run's :class:`~ismc_controller.system.scenarios.Scenario`, or None.
    :return: (the series, '') or (None, why it cannot be built).
    """
    if parameters is None:
        return None, 'no run parameters in the bag: the switching gain M is unknown'
    stamps = sorted({stamp for stamp, _ in recording.error})
    if not stamps:
        return None, 'no tracking-error samples'
    surfaces, errors = dict(recording.surface), dict(recording.error)
    estimates = dict(recording.estimate)
    switching = dict(recording.switching)
    use_topic = bool(estimates) and all(s in estimates for s in stamps)
    if not use_topic and not all(s in switching for s in stamps):
        missing = 'ismc/switching_cmd' if not switching else 'some ismc/switching_cmd samples'
        return None, f'{missing} missing and no ismc/disturbance_estimate: no health'
    if not all(s in surfaces for s in stamps):
        return None, 'some sliding-surface samples are missing: no health'
    controller = parameters.controller
    notes = []
    if getattr(controller, 'gain_adaptation', False):
        notes.append('gain adaptation was on: the gain in force is not recorded, r is '
                     f'against the fixed M1 = {controller.m1:g}, M2 = {controller.m2:g}')
    origin = stamps[0]
    t = np.array([seconds(s - origin) for s in stamps])
    surface = np.array([surfaces[s][:2] for s in stamps], dtype=float)
    error = np.array([errors[s][:3] for s in stamps], dtype=float)
    ud = None if use_topic else np.array([switching[s] for s in stamps], dtype=float)
    estimate = np.array([(estimates[s][0], estimates[s][2]) for s in stamps],
                        dtype=float) if use_topic else None
    return health_series(t, surface, error, ud, (controller.m1, controller.m2),
                         getattr(parameters, 'sliding_health', None), estimate,
                         notes), ''


def margin_text(series: Optional[HealthSeries]) -> str:
    """
    Say how thin the margin was, for the verdict line; '' when the run stayed OK.

    :param series: the run's health, or None.
    :return: e.g. ``thin margin: r reached 0.87 (WARN ≥ 0.8) at t = 4.21 s``.
    """
    if series is None or not series.level.size or int(series.level.max()) == HealthLevel.OK:
        return ''
    params = series.params
    worst = int(series.level.max())
    first = int(np.argmax(series.level == worst))
    name, words = ('ERROR', 'at the limit') if worst == HealthLevel.ERROR else \
        ('WARN', 'thin margin')
    threshold = params.error_ratio if worst == HealthLevel.ERROR else params.warn_ratio
    peak, when = series.peak()
    if peak >= threshold:
        return f'{words}: r reached {peak:.2f} ({name} ≥ {threshold:g}) at t = {when:.2f} s'
    share_threshold = params.error_share if worst == HealthLevel.ERROR else params.warn_share
    low = int(np.argmin(series.on_surface))
    return (f'{words}: on the surface {series.on_surface[low]:.0%} of recent steps '
            f'({name} < {share_threshold:.0%}) at t = {series.t[low]:.2f} s '
            f'(first {name} at t = {series.t[first]:.2f} s)')
