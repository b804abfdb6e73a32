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

"""Unit tier: run metrics (ismc_controller.core.metrics), against small series computed by hand."""

import math

from ismc_controller.core.metrics import compute_metrics, METRIC_KEYS, position_error
import numpy as np
import pytest

# Eleven samples, 0 … 5 s every 0.5 s. The error falls below 0.05 m at t = 2.0, goes back
# above at t = 3.0, and stays below from t = 3.5 on.
T = np.arange(11) * 0.5
ERROR = np.array([0.5, 0.4, 0.3, 0.1, 0.04, 0.03, 0.06, 0.02, 0.01, 0.01, 0.03])
V = np.array([-38.0, 1.0, 2.0, 2.0, 3.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0])
W = np.array([4.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
S = np.column_stack([np.linspace(0.0, 0.01, 11), -np.linspace(0.0, 0.03, 11)])


def metrics(**kwargs):
    arguments = {'t': T, 'error': ERROR, 'u': np.column_stack([V, W]), 's': S,
                 'window': (3.0, 5.0)}
    arguments.update(kwargs)
    return compute_metrics(arguments.pop('t'), arguments.pop('error'), arguments.pop('u'),
                           arguments.pop('s'), **arguments)


def test_metrics_of_a_small_series_equal_the_hand_computed_values():
    m = metrics()
    assert set(m) == set(METRIC_KEYS)
    # Window [3, 5] s holds samples 6 … 10: 0.06, 0.02, 0.01, 0.01, 0.03.
    window = [0.06, 0.02, 0.01, 0.01, 0.03]
    assert m['rms_position_error'] == pytest.approx(math.sqrt(sum(e * e for e in window) / 5))
    assert m['max_position_error'] == 0.06
    assert m['final_position_error'] == 0.03
    assert m['first_time_below_threshold'] == 2.0
    assert m['settling_time'] == 3.5
    assert m['max_abs_s1'] == pytest.approx(0.01) and m['max_abs_s2'] == pytest.approx(0.03)
    assert m['max_abs_v'] == 38.0 and m['max_abs_w'] == 4.0
    assert m['max_abs_v_after_0_5s'] == 3.0 and m['max_abs_w_after_0_5s'] == 1.0
    # |Δv|: 39 + 1 + 0 + 1 + 2 + 1 + 0 … = 44; |Δw|: 3 + 0 + 2 + 2 + 0 … = 7.
    assert m['control_total_variation_v'] == 44.0
    assert m['control_total_variation_w'] == 7.0
    assert m['control_total_variation'] == 51.0
    assert m['samples'] == 11


def test_settling_time_is_none_when_the_last_sample_is_above_the_threshold():
    error = ERROR.copy()
    error[-1] = 0.05          # "below" is strict: 0.05 m is not below a 0.05 m threshold
    m = metrics(error=error)
    assert m['settling_time'] is None
    assert m['first_time_below_threshold'] == 2.0


def test_a_run_that_is_never_below_the_threshold_has_no_times():
    m = metrics(error=np.full(11, 0.2))
    assert m['settling_time'] is None and m['first_time_below_threshold'] is None


def test_a_run_always_below_the_threshold_settles_at_its_first_sample():
    m = metrics(error=np.full(11, 0.001), t=T + 1.0, window=(3.0, 6.0))
    assert m['settling_time'] == 1.0 and m['first_time_below_threshold'] == 1.0


@pytest.mark.parametrize('threshold,first,settled', [(0.35, 1.0, 1.0), (0.05, 2.0, 3.5),
                                                     (0.015, 4.0, None), (0.005, None, None)])
def test_threshold_moves_the_settling_metrics(threshold, first, settled):
    m = metrics(threshold=threshold)
    assert m['first_time_below_threshold'] == first
    assert m['settling_time'] == settled


@pytest.mark.parametrize('window,members', [((0.0, 5.0), range(11)), ((1.0, 2.0), [2, 3, 4]),
                                            ((2.9, 3.1), [6]), ((3.0, 3.0), [6]),
                                            ((4.5, 10.0), [9, 10])])
def test_window_selects_the_samples_between_its_ends_inclusive(window, members):
    m = metrics(window=window)
    chosen = ERROR[list(members)]
    assert m['rms_position_error'] == pytest.approx(float(np.sqrt(np.mean(chosen ** 2))))
    assert m['max_position_error'] == chosen.max()


def test_window_ends_tolerate_rounding_of_the_sample_times():
    # t = 0.1 · 30 is 3.0000000000000004 in floats; it still belongs to a window from 3.0.
    t = np.arange(61) * 0.1
    m = compute_metrics(t, t, np.zeros((61, 2)), np.zeros((61, 2)), window=(3.0, 3.0))
    assert m['max_position_error'] == pytest.approx(3.0)


def test_total_variation_measures_chattering():
    t = np.arange(101) * 0.01
    calm = np.column_stack([np.full(101, 2.0), np.full(101, 1.0)])
    chatter = calm + 0.5 * np.column_stack([(-1.0) ** np.arange(101), np.zeros(101)])
    assert metrics(t=t, error=np.zeros(101), u=calm, s=np.zeros((101, 2)),
                   window=(0.0, 1.0))['control_total_variation'] == 0.0
    assert metrics(t=t, error=np.zeros(101), u=chatter, s=np.zeros((101, 2)),
                   window=(0.0, 1.0))['control_total_variation'] == pytest.approx(100.0)


def test_position_error_is_the_planar_distance():
    rng = np.random.default_rng(0)
    q, qr = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    expected = [math.dist(a[:2], b[:2]) for a, b in zip(q, qr)]
    np.testing.assert_allclose(position_error(q, qr), expected, rtol=1e-14)


@pytest.mark.parametrize('name', ['t', 'error', 'u', 's'])
@pytest.mark.parametrize('value', [math.nan, math.inf])
def test_non_finite_input_is_refused(name, value):
    arrays = {'t': T.copy(), 'error': ERROR.copy(), 'u': np.column_stack([V, W]), 's': S.copy()}
    arrays[name].flat[3] = value
    with pytest.raises(ValueError):
        metrics(**arrays)


@pytest.mark.parametrize('name,length', [('t', 10), ('error', 12), ('u', 10), ('s', 9)])
def test_mismatched_lengths_are_refused(name, length):
    arrays = {'t': T, 'error': ERROR, 'u': np.column_stack([V, W]), 's': S}
    arrays[name] = np.resize(arrays[name], (length,) + arrays[name].shape[1:])
    with pytest.raises(ValueError):
        metrics(**arrays)


def test_empty_series_are_refused():
    with pytest.raises(ValueError):
        compute_metrics([], [], np.zeros((0, 2)), np.zeros((0, 2)))


def test_a_window_with_no_sample_is_refused():
    with pytest.raises(ValueError):
        metrics(window=(6.0, 8.0))


def test_a_transposed_command_array_is_refused_not_misread():
    # u is documented as (N, 2); a (2, N) array (v and w as rows) must not be silently
    # reshaped into N bogus (v, w) pairs.
    with pytest.raises(ValueError):
        metrics(u=np.vstack([V, W]))


def test_real_time_figures_count_the_rate_the_regularity_and_the_latency():
    from ismc_controller.core.run_series import real_time_figures
    period = 5_000_000  # 200 Hz
    # 11 samples over 50 ms, one period late by 30 % (and the next one short by 30 %).
    stamps = [k * period for k in range(11)]
    stamps[5] += 1_500_000
    odom = [k * period for k in range(4)]
    arrivals = [s + 1_000_000 for s in odom]             # odometry 1 ms in transit
    commands = [s + 3_000_000 for s in odom]             # each answered 3 ms after its stamp
    figures = real_time_figures(stamps, period, odom, arrivals, commands)
    assert figures['rate_reached'] == pytest.approx(200.0)
    assert figures['periods_within_10_percent'] == pytest.approx(8 / 10)
    assert figures['latency_p50'] == pytest.approx(0.003)
    assert figures['latency_max'] == pytest.approx(0.003)
    assert real_time_figures(stamps[:1], period, [], [], []) == {}
    assert 'latency_p50' not in real_time_figures(stamps, period, [], [], [])
