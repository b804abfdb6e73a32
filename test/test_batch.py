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
The batched closed loop against the scalar one (the reference), and its own guarantees.

Nominal law and ISMC with a boundary layer φ > 0 are smooth loops: a batch of one follows the
scalar series to 1e-9.  With the pure relay (φ = 0) the loop is chaotic in the last bits
(udisc = −M·z/‖z‖ flips on an ulp of z, and a 1e-12 change of the initial pose moves the
scalar path itself by ~1 cm), so there only the metrics are compared (RMS within 5 %).
"""

from ismc_controller.core.batch import MetricsAccumulator, wrap_angle, yaw_round_trip
from ismc_controller.core.geometry import wrap_angle as scalar_wrap
from ismc_controller.core.geometry import yaw_round_trip as scalar_round_trip
from ismc_controller.core.metrics import compute_metrics
from ismc_controller.core.parameters import ParameterError
from ismc_controller.system.batch import (columns_from_scenarios, scenario_from_row,
                                          simulate_batch)
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest

SERIES = ('q', 'u', 'uc', 'udisc', 's', 'qe', 'qr', 'ur', 'p')


def _short(name, duration=2.0, **tables):
    return presets()[name].replace(plant={'duration': duration}, **tables)


def _assert_series_equal(scenario, series, column, tolerance=1e-9):
    reference = simulate(scenario)
    np.testing.assert_allclose(series['t'], reference.t, rtol=0, atol=0)
    for name in SERIES:
        np.testing.assert_allclose(series[name][:, column, :], getattr(reference, name),
                                   rtol=0, atol=tolerance, err_msg=name)


@pytest.mark.parametrize('scenario', [
    _short('paper_a'),                                          # nominal, both disturbances
    _short('paper_c', controller={'phi': 0.05}),                # ISMC, boundary layer
], ids=['nominal', 'ismc_boundary_layer'])
def test_batch_of_one_equals_the_scalar_loop(scenario):
    result = simulate_batch(columns_from_scenarios([scenario]), record=True)
    _assert_series_equal(scenario, result.series[0], 0)
    scalar = simulate(scenario).metrics()
    for key, value in scalar.items():
        if value is None:
            assert np.isnan(result.metrics[key][0]), key
        else:
            assert result.metrics[key][0] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_mixed_batch_equals_the_scalar_loops_row_by_row():
    """
    Different laws, trajectories, limits and every disturbance term in one batch.

    (The limits are chosen where the scalar loop itself is not chaotic: a 1e-12 change of the
    initial pose moves it by 1e-12.  With a_max = 40 m/s² it is: clipped at 20 m/s against
    a 90 m/s nominal command, the heading error grows fivefold per step.)
    """
    noisy = {'mode': 'both', 'seed': 7, 'p1_sine_amplitude': 1.0, 'p1_sine_frequency': 5.0,
             'p1_sine_phase': 0.4, 'p2_bias': 0.1, 'p2_noise_amplitude': 0.2,
             'p2_noise_hold': 0.05, 'p3_step_time': 0.5, 'p3_step_value': 0.3}
    scenarios = [
        _short('paper_d', 1.5, trajectory={'kind': 'figure_eight'},
               controller={'v_max': 3.0, 'w_max': 2.0}),
        _short('paper_b', 1.5, controller={'phi': 0.1, 'tau': 0.0, 'a_max': 400.0,
                                           'alpha_max': 600.0}, disturbance=noisy),
        _short('paper_e', 1.5, trajectory={'kind': 'line', 'speed': 1.5, 'heading': 0.3},
               disturbance=noisy),
    ]
    result = simulate_batch(columns_from_scenarios(scenarios), record=True)
    [group] = result.series
    for column, scenario in enumerate(scenarios):
        _assert_series_equal(scenario, group, column)


def test_pure_relay_agrees_in_the_metrics():
    """φ = 0: RMS within 5 % of the scalar loop's (paths differ by the relay's chaos)."""
    scenario = _short('paper_c', 5.0)
    batch = simulate_batch(columns_from_scenarios([scenario])).metrics
    scalar = simulate(scenario).metrics()
    assert batch['rms_position_error'][0] == pytest.approx(scalar['rms_position_error'],
                                                           rel=0.05)
    assert batch['max_abs_s1'][0] < 0.03 and batch['max_abs_s2'][0] < 0.03


def test_a_row_does_not_depend_on_its_batch():
    base = _short('paper_c', 1.0)
    rng = np.random.default_rng(3)
    columns = {'plant.initial_x': 2.0 + rng.uniform(-0.3, 0.3, 9),
               'disturbance.p1_sine_phase': rng.uniform(-3, 3, 9),
               'controller.m1': rng.uniform(2, 4, 9)}
    whole = simulate_batch(columns, base=base).metrics
    order = np.array([4, 0, 8, 2, 6, 1, 5, 3, 7])
    for piece in np.array_split(order, 3):
        part = simulate_batch({k: v[piece] for k, v in columns.items()}, base=base).metrics
        for key, values in part.items():
            np.testing.assert_array_equal(values, whole[key][piece], err_msg=key)


def test_a_diverging_row_is_flagged_and_leaves_the_others_alone():
    base = presets()['paper_d'].replace(plant={'duration': 100.0, 'odom_rate': 1.0,
                                               'integration_step': 0.1})
    columns = {'controller.kx': np.array([1000.0, 1.0])}
    with pytest.raises(ValueError):
        simulate(base.replace(controller={'kx': 1000.0}))
    result = simulate_batch(columns, base=base)
    assert result.failed.tolist() == [True, False]
    assert np.isnan(result.metrics['rms_position_error'][0])
    scalar = simulate(base.replace(controller={'kx': 1.0})).metrics()
    assert result.metrics['rms_position_error'][1] == pytest.approx(
        scalar['rms_position_error'], rel=1e-9)


def test_bad_rows_are_refused_with_their_reasons():
    with pytest.raises(ParameterError) as error:
        simulate_batch({'controller.m1': np.array([3.0, -1.0]),
                        'trajectory.kind': np.array(['circle', 'spiral'], dtype=object)})
    text = str(error.value)
    assert 'row 1: controller.m1' in text and 'row 1: trajectory.kind' in text
    with pytest.raises(ParameterError, match='unknown parameter column'):
        simulate_batch({'controller.gain': np.array([1.0])})
    with pytest.raises(ParameterError, match='2 rows, expected 3'):
        simulate_batch({'controller.m1': np.ones(3), 'controller.m2': np.ones(2)})


def test_row_round_trips_to_a_scenario():
    scenario = _short('paper_b', 3.0, controller={'m1': 2.5})
    columns = columns_from_scenarios([scenario])
    row = {key: values[0] for key, values in columns.items()}
    assert scenario_from_row(row, name=scenario.name,
                             description=scenario.description) == scenario


def test_vector_helpers_equal_the_scalar_ones():
    angles = np.concatenate([np.linspace(-40.0, 40.0, 2001), [np.pi, -np.pi, 3 * np.pi]])
    np.testing.assert_array_equal(wrap_angle(angles), [scalar_wrap(a) for a in angles])
    np.testing.assert_allclose(yaw_round_trip(angles), [scalar_round_trip(a) for a in angles],
                               rtol=0, atol=1e-15)


def test_accumulated_metrics_equal_compute_metrics():
    rng = np.random.default_rng(5)
    t = np.arange(801) * 0.005
    error = np.abs(rng.normal(0.04, 0.02, (801, 3)))
    error[-1, 1] = 0.2            # never settles
    error[:, 2] = 0.01            # settles at once
    u = rng.normal(0, 1, (801, 3, 2))
    s = rng.normal(0, 0.01, (801, 3, 2))
    accumulator = MetricsAccumulator(3, (1.0, 3.0))
    for k in range(t.size):
        accumulator.add(float(t[k]), error[k], u[k, :, 0], u[k, :, 1], s[k, :, 0], s[k, :, 1])
    batch = accumulator.result()
    for column in range(3):
        scalar = compute_metrics(t, error[:, column], u[:, column], s[:, column],
                                 window=(1.0, 3.0))
        for key, value in scalar.items():
            got = batch[key][column]
            if value is None:
                assert np.isnan(got), key
            else:
                assert got == pytest.approx(value, rel=1e-12), key
