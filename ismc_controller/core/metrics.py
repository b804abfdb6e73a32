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
Run metrics: how well a run tracked, how hard it worked, and whether it stayed sliding.

All metrics are computed from sampled series at the control instants t_k (the same arrays
whether they come from the ROS-free simulation or from a recorded bag):

* position error e_k = ‖(x_k − xr_k, y_k − yr_k)‖ [m];
* ``rms_position_error`` / ``max_position_error``: RMS and max of e over the window
  t ∈ [t_a, t_b] (default [3, 10] s, after the transient);
* ``final_position_error``: e at the last sample;
* ``first_time_below_threshold``: the first t with e < threshold (default 5 cm), or None;
* ``settling_time``: the first t after which e stays below the threshold to the end, or None
  (a run that "never settles below 5 cm" has None);
* ``max_abs_s1``, ``max_abs_s2``: max |s1|, |s2| over the whole run [rad], [m];
* ``max_abs_v``, ``max_abs_w``: max |v|, |w| over the whole run, and ``…_after_0_5s`` over
  t ≥ 0.5 s (the paper's Fig. 7 clips the start-up spike);
* ``control_total_variation``: Σ_k (|v_k − v_{k−1}| + |w_k − w_{k−1}|), with the two
  channels also given apart (``…_v``, ``…_w``) — a chattering measure.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

DEFAULT_WINDOW = (3.0, 10.0)   # [s]
DEFAULT_THRESHOLD = 0.05       # [m]
METRIC_KEYS = (
    'rms_position_error', 'max_position_error', 'final_position_error',
    'first_time_below_threshold', 'settling_time',
    'max_abs_s1', 'max_abs_s2', 'max_abs_v', 'max_abs_w',
    'max_abs_v_after_0_5s', 'max_abs_w_after_0_5s',
    'control_total_variation', 'control_total_variation_v', 'control_total_variation_w',
    'samples',
)


def window_for(end_time: float, window: Tuple[float, float] = DEFAULT_WINDOW
               ) -> Tuple[float, float]:
    """
    Return the RMS window for a run ending at ``end_time``.

    The default [3, 10] s when the run reaches 3 s; a shorter run (a quick test) uses its
    last 70 %.

    :param end_time: the last sample time [s].
    :param window: the preferred window [s].
    :return: a window that holds samples.
    """
    if end_time >= window[0]:
        return window
    return (0.3 * end_time, end_time)


def position_error(position: np.ndarray, reference_position: np.ndarray) -> np.ndarray:
    """
    Return ‖p − pr‖ per sample.

    :param position: (N, ≥2) robot x, y [m].
    :param reference_position: (N, ≥2) reference x, y [m].
    :return: (N,) distances [m].
    """
    position = np.asarray(position, dtype=float)
    reference_position = np.asarray(reference_position, dtype=float)
    return np.hypot(position[:, 0] - reference_position[:, 0],
                    position[:, 1] - reference_position[:, 1])


def _first_below(t: np.ndarray, error: np.ndarray, threshold: float) -> Optional[float]:
    below = np.nonzero(error < threshold)[0]
    return float(t[below[0]]) if below.size else None


def _settling(t: np.ndarray, error: np.ndarray, threshold: float) -> Optional[float]:
    above = np.nonzero(error >= threshold)[0]
    if above.size == 0:
        return float(t[0])
    if above[-1] + 1 >= t.size:
        return None
    return float(t[above[-1] + 1])


def compute_metrics(t: Sequence[float], error: Sequence[float], u: np.ndarray,
                    s: np.ndarray, *, window: Tuple[float, float] = DEFAULT_WINDOW,
                    threshold: float = DEFAULT_THRESHOLD) -> dict:
    """
    Compute the metrics of one run.

    :param t: (N,) sample times [s], increasing.
    :param error: (N,) position error [m] (see :func:`position_error`).
    :param u: (N, 2) applied command (v [m/s], w [rad/s]).
    :param s: (N, 2) sliding variable (s1 [rad], s2 [m]); zeros for a nominal run.
    :param window: (t_a, t_b) of the RMS and max error [s].
    :param threshold: the error threshold of the settling metrics [m].
    :return: a dict with the keys of :data:`METRIC_KEYS` (floats, None where undefined).
    :raises ValueError: on empty, mismatched or non-finite input, or an empty window.
    """
    t = np.asarray(t, dtype=float)
    error = np.asarray(error, dtype=float)
    u = np.asarray(u, dtype=float)
    s = np.asarray(s, dtype=float)
    n = t.size
    if n == 0 or error.shape != (n,) or u.shape != (n, 2) or s.shape != (n, 2):
        raise ValueError(f'series shapes differ or are empty: t {t.shape}, error '
                         f'{error.shape}, u {u.shape} (want ({n}, 2)), s {s.shape}')
    for name, values in (('t', t), ('error', error), ('u', u), ('s', s)):
        if not np.all(np.isfinite(values)):
            raise ValueError(f'{name} contains NaN or Inf')
    in_window = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    if not np.any(in_window):
        raise ValueError(f'no sample in the window {window} (run spans {t[0]}..{t[-1]} s)')
    late = t >= 0.5 - 1e-9
    du = np.abs(np.diff(u, axis=0))
    windowed = error[in_window]
    return {
        'rms_position_error': float(np.sqrt(np.mean(windowed ** 2))),
        'max_position_error': float(np.max(windowed)),
        'final_position_error': float(error[-1]),
        'first_time_below_threshold': _first_below(t, error, threshold),
        'settling_time': _settling(t, error, threshold),
        'max_abs_s1': float(np.max(np.abs(s[:, 0]))),
        'max_abs_s2': float(np.max(np.abs(s[:, 1]))),
        'max_abs_v': float(np.max(np.abs(u[:, 0]))),
        'max_abs_w': float(np.max(np.abs(u[:, 1]))),
        'max_abs_v_after_0_5s': float(np.max(np.abs(u[late, 0]))) if np.any(late) else None,
        'max_abs_w_after_0_5s': float(np.max(np.abs(u[late, 1]))) if np.any(late) else None,
        'control_total_variation': float(du.sum()),
        'control_total_variation_v': float(du[:, 0].sum()),
        'control_total_variation_w': float(du[:, 1].sum()),
        'samples': int(n),
    }
