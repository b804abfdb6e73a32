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
The interface every tracking law shares: ``law.step(pose, reference, dt) -> LawOutput``.

pose = (x [m], y [m], θ [rad]) in the reference's frame; dt [s] the time since the previous
step (STYLE rule 5: ignored on the first step after ``reset()``, 0 repeats the last output,
< 0 or non-finite raises and leaves the law as it was).

The reference: a :class:`ReferenceWindow` — the reference *as seen at time t*
---------------------------------------------------------------------------------
The ISMC and Kanayama laws need only qr(t), ur(t); pure pursuit, RPP and MPPI read the path
ahead.  One argument serves both: ``ReferenceWindow(source, t)`` where ``source`` is

* anything with ``sample(t) -> ReferenceSample`` — the analytic
  :class:`~ismc_controller.core.trajectories.Trajectory` (endless) and the
  :class:`~ismc_controller.core.path_timing.PathTrajectory` of a path (its ``sample_many``
  is used when present, and its ``end_time`` marks the goal);
* a plain callable ``reference(t) -> ReferenceSample``;
* a :class:`SampledReference` — an array of future reference rows (t, x, y, θ, v, w),
  interpolated linearly in time, ending (the goal) at its last row.

``window.current`` is the sample at t; ``window.sample_many(times)`` the rows (x, y, θ, v, w)
at absolute times, clamped to ``end_time`` when the source has one (the reference stops at its
goal).  A bare :class:`ReferenceSample` is accepted by :func:`as_window` too: its future is the
unicycle arc of its own feed-forward (:func:`~ismc_controller.core.trajectories.propagate`),
exact for the circle and the line.

Timed look-ahead: :func:`sample_path` samples the reference at equal time steps
h = ``resolution`` / max(|vr(t)|, ``resolution``/1 s) around t — behind by ``behind`` [m] and
ahead by ``ahead`` [m] at the current speed — so the path a look-ahead law reads is the
reference's own, spaced ≈ ``resolution`` metres apart while the speed is steady (more coarsely
while a path accelerates from rest, at most 1 s apart).

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple, Optional, Sequence, Tuple, Union

from ismc_controller.core.trajectories import propagate, ReferenceSample
import numpy as np

Vector3 = Tuple[float, float, float]


class LawOutput(NamedTuple):
    """One step's command, the same for every law, and the law's own record of the step."""

    v: float        # linear velocity [m/s]
    w: float        # angular velocity [rad/s]
    detail: Any     # the law's internals (ControlOutput, PursuitDetail, MppiDetail)


class SampledReference:
    """A reference given as rows (t, x, y, θ, v, w), linearly interpolated in time."""

    def __init__(self, rows: Sequence[Sequence[float]], goal: bool = True) -> None:
        """
        Store the rows.

        :param rows: shape (n, 6), n ≥ 1, times strictly increasing, θ continuous
            (unwrapped), all finite.
        :param goal: True: the last row is the reference's goal (``end_time`` is its time);
            False: a preview of an endless reference (``end_time`` None: no goal; samples
            past the last row are still clamped to it).
        :raises ValueError: on a wrong shape, a non-finite value or times not increasing.
        """
        table = np.asarray(rows, dtype=np.float64)
        if table.ndim != 2 or table.shape[1] != 6 or table.shape[0] < 1:
            raise ValueError(f'rows must have shape (n, 6) with n >= 1, got {table.shape}')
        if not np.all(np.isfinite(table)):
            raise ValueError('reference rows must be finite')
        if np.any(np.diff(table[:, 0]) <= 0.0):
            raise ValueError('reference times must be strictly increasing')
        self._table = table
        self.start_time = float(table[0, 0])    # [s]
        self.last_time = float(table[-1, 0])    # [s]
        self.end_time: Optional[float] = self.last_time if goal else None   # [s]

    def sample_many(self, times: Sequence[float]) -> np.ndarray:
        """
        Return the rows (x, y, θ, v, w) at the given times, clamped to the rows' span.

        :param times: [s], finite.
        :return: shape (len(times), 5).
        """
        times = np.clip(np.asarray(times, dtype=np.float64).reshape(-1),
                        self.start_time, self.last_time)
        return np.column_stack([np.interp(times, self._table[:, 0], self._table[:, k])
                                for k in range(1, 6)])

    def sample(self, t: float) -> ReferenceSample:
        """Return the reference at time t [s] (clamped to the rows' span)."""
        if not math.isfinite(t):
            raise ValueError(f'reference time must be finite, got {t!r}')
        return ReferenceSample(*(float(value) for value in self.sample_many([t])[0]))


def path_rows(times: Sequence[float], xs: Sequence[float], ys: Sequence[float],
              yaws: Sequence[float]) -> np.ndarray:
    """
    Return reference rows (t, x, y, θ, v, w) of a timed path's poses (a ``reference_path``).

    θ is unwrapped; v and w are the path's own forward differences, v_k = ±‖p_{k+1} − p_k‖ /
    (t_{k+1} − t_k) (− where the step points backwards against θ_k) and w_k = (θ_{k+1} − θ_k)
    / (t_{k+1} − t_k); the last pose repeats the previous row's (v, w) — its goal, if it is
    one, is where the reference comes to rest.  On a circle sampled every h the chord speed is
    v·(1 − (ωh)²/24): 1.04e-4 relative at h = 0.05 s on the paper's circle (ω = 1 rad/s).

    :param times: [s], strictly increasing, at least two.
    :param xs: [m].
    :param ys: [m].
    :param yaws: [rad].
    :return: shape (n, 6), for :class:`SampledReference`.
    :raises ValueError: fewer than two poses, a non-finite value, or times not increasing.
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    x = np.asarray(xs, dtype=np.float64).reshape(-1)
    y = np.asarray(ys, dtype=np.float64).reshape(-1)
    theta = np.unwrap(np.asarray(yaws, dtype=np.float64).reshape(-1))
    if not len(t) == len(x) == len(y) == len(theta) or len(t) < 2:
        raise ValueError(f'a timed path needs at least two poses with a time each, got '
                         f'{len(t)} times for {len(x)} poses')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x)) and np.all(np.isfinite(y))
            and np.all(np.isfinite(theta))):
        raise ValueError('a timed path must be finite')
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        raise ValueError('the poses of a timed path need strictly increasing stamps')
    dx, dy = np.diff(x), np.diff(y)
    forward = np.where(dx * np.cos(theta[:-1]) + dy * np.sin(theta[:-1]) < 0.0, -1.0, 1.0)
    v = np.append(forward * np.hypot(dx, dy) / dt, 0.0)
    w = np.append(np.diff(theta) / dt, 0.0)
    v[-1], w[-1] = v[-2], w[-2]
    return np.column_stack([t, x, y, theta, v, w])


class ReferenceWindow:
    """The reference seen at time t: the present sample and the reference at any time."""

    def __init__(self, source: Union[Callable[[float], ReferenceSample], Any],
                 t: float, current: Optional[ReferenceSample] = None) -> None:
        """
        Wrap a reference source at time t.

        :param source: an object with ``sample(t)`` (and optionally ``sample_many`` and
            ``end_time``), or a callable ``reference(t) -> ReferenceSample``.
        :param t: the present time on the reference's clock [s], finite.
        :param current: the present sample when it is known better than the source knows it
            (a node: the ``reference`` message itself, the source its ``reference_path``);
            None: ``source.sample(t)``.
        :raises ValueError: if t is not finite or the source has no way to be sampled.
        """
        if not math.isfinite(t):
            raise ValueError(f'reference time must be finite, got {t!r}')
        if hasattr(source, 'sample'):
            self._sample = source.sample
        elif callable(source):
            self._sample = source
        else:
            raise ValueError(f'a reference needs sample(t) or to be callable, got {source!r}')
        self._many = getattr(source, 'sample_many', None)
        end = getattr(source, 'end_time', None)
        self.end_time: Optional[float] = None if end is None else float(end)   # [s]
        self.t = float(t)
        self.current: ReferenceSample = self._sample(self.t) if current is None else current

    def sample_many(self, times: Sequence[float]) -> np.ndarray:
        """
        Return the reference rows (x, y, θ, v, w) at absolute times [s].

        :param times: finite times [s]; clamped to ``end_time`` when the source has one.
        :return: shape (len(times), 5).
        """
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        if self.end_time is not None:
            times = np.minimum(times, self.end_time)
        if self._many is not None:
            return np.asarray(self._many(times), dtype=np.float64).reshape(-1, 5)
        return np.array([tuple(self._sample(float(t))) for t in times],
                        dtype=np.float64).reshape(-1, 5)


class _ArcSource:
    """The future of a bare ReferenceSample: the unicycle arc of its feed-forward."""

    def __init__(self, sample: ReferenceSample) -> None:
        self._origin = sample

    def sample(self, t: float) -> ReferenceSample:
        return propagate(self._origin, t)


def as_window(reference: Union[ReferenceWindow, ReferenceSample]) -> ReferenceWindow:
    """
    Return the reference as a window: a window as it is, a bare sample as its own arc.

    :param reference: a :class:`ReferenceWindow` or a :class:`ReferenceSample` (its time is
        0 on the arc's clock).
    :return: a window.
    :raises TypeError: for anything else.
    """
    if isinstance(reference, ReferenceWindow):
        return reference
    if isinstance(reference, ReferenceSample):
        return ReferenceWindow(_ArcSource(reference), 0.0)
    raise TypeError('reference must be a ReferenceWindow or a ReferenceSample, got '
                    f'{type(reference).__name__}')


class PathSamples(NamedTuple):
    """The reference sampled around t (see :func:`sample_path`)."""

    times: np.ndarray       # [s], increasing, shape (n,)
    rows: np.ndarray        # (x, y, θ, v, w) per time, shape (n, 5)
    reaches_end: bool       # True if the last row is the reference's end (its goal)


def sample_path(window: ReferenceWindow, behind: float, ahead: float, resolution: float,
                max_points: int = 4000) -> PathSamples:
    """
    Sample the reference at equal time steps around the window's time (module docstring).

    :param window: the reference.
    :param behind: distance to cover behind t at the current speed [m], ≥ 0.
    :param ahead: distance to cover ahead of t at the current speed [m], > 0.
    :param resolution: spacing at the current speed [m], > 0.
    :param max_points: cap on the number of samples.
    :return: the samples; times past the end are dropped (the end itself is kept).
    """
    speed = max(abs(window.current.v), resolution)          # [m/s] (≥ resolution / 1 s)
    step = resolution / speed                               # [s]
    count_behind = min(int(math.ceil(behind / resolution)), max_points // 2)
    count_ahead = min(int(math.ceil(ahead / resolution)), max_points - count_behind)
    times = window.t + step * np.arange(-count_behind, count_ahead + 1, dtype=np.float64)
    reaches_end = False
    if window.end_time is not None and times[-1] >= window.end_time:
        times = np.append(times[times < window.end_time], window.end_time)
        reaches_end = True
    return PathSamples(times, window.sample_many(times), reaches_end)


def check_step(pose: Vector3, dt: float) -> None:
    """
    Refuse a step whose pose or dt is unusable (STYLE rule 5).

    :param pose: (x, y, θ).
    :param dt: [s].
    :raises ValueError: if a pose value or dt is not finite, or dt < 0.
    """
    if len(pose) != 3 or not all(math.isfinite(value) for value in pose):
        raise ValueError(f'pose must be three finite numbers, got {tuple(pose)!r}')
    if not math.isfinite(dt):
        raise ValueError(f'dt must be finite, got {dt!r}')
    if dt < 0.0:
        raise ValueError(f'dt must not be negative, got {dt!r}')


class SteppedLaw:
    """
    The step of every law that looks ahead: check the inputs, repeat at dt = 0, else compute.

    A subclass implements :meth:`command` (the law itself) and calls :meth:`reset` from its
    constructor; its own ``reset`` calls this one.
    """

    _last: Optional[LawOutput] = None

    def reset(self) -> None:
        """Forget the last command; the next step ignores its dt."""
        self._last = None

    def step(self, pose: Vector3, reference, dt: float) -> LawOutput:
        """
        Compute the command for one sample.

        :param pose: measured (x [m], y [m], θ [rad]).
        :param reference: a :class:`ReferenceWindow` (or a bare ReferenceSample: its own arc).
        :param dt: time since the previous step [s]; 0 repeats the last output.
        :return: (v, w, the law's detail of the step).
        :raises ValueError: if dt < 0 or an input is not finite.
        """
        check_step(pose, dt)
        if dt == 0.0 and self._last is not None:
            return self._last
        self._last = self.command(pose, as_window(reference), dt)
        return self._last

    def command(self, pose: Vector3, window: ReferenceWindow, dt: float) -> LawOutput:
        """Return the law's command for checked inputs (the last output is ``self._last``)."""
        raise NotImplementedError
