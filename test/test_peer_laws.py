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

"""The law registry and the interface every law shares (names, bad input, explicit dt)."""

import math

from ismc_controller.core.control_law import (ControllerParams, IsmcController,
                                              nominal_control, tracking_error)
from ismc_controller.core.law_interface import ReferenceWindow, SampledReference
from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.peer_laws import LAWS, make_law
from ismc_controller.core.trajectories import Trajectory, TrajectoryParams
import numpy as np
import pytest

CIRCLE = Trajectory(TrajectoryParams(kind='circle', radius=2.0, angular_frequency=0.25))
SMALL_MPPI = {'batch_size': 64, 'time_steps': 12}


def build(name):
    if name == 'mppi':
        return make_law(name, SMALL_MPPI, rng=np.random.default_rng(0))
    return make_law(name)


def test_the_registry_holds_the_fixed_names():
    assert list(LAWS) == ['ismc', 'kanayama', 'pure_pursuit', 'regulated_pure_pursuit',
                          'mppi']


def test_an_unknown_law_is_refused_with_the_valid_names():
    with pytest.raises(ValueError) as raised:
        make_law('stanley')
    for name in LAWS:
        assert name in str(raised.value)


@pytest.mark.parametrize('name, key, value, expected', [
    ('pure_pursuit', 'lookahead_dist', -1.0, 'below the minimum 0.01'),
    ('regulated_pure_pursuit', 'regulated_linear_scaling_min_radius', 0.0,
     'below the minimum'),
    ('mppi', 'batch_size', 0, 'below the minimum 1'),
    ('mppi', 'temperature', math.inf, 'must be finite'),
    ('kanayama', 'kx', 1e9, 'above the maximum'),
    ('pure_pursuit', 'no_such_parameter', 1.0, 'unknown parameter (known: lookahead_dist'),
])
def test_a_parameter_out_of_range_is_refused_with_the_range(name, key, value, expected):
    rng = np.random.default_rng(0) if name == 'mppi' else None
    with pytest.raises(ParameterError) as raised:
        make_law(name, {key: value}, rng=rng)
    assert expected in str(raised.value)


def test_the_mode_of_a_controller_table_must_match_the_law_name():
    with pytest.raises(ParameterError, match="runs mode 'nominal'"):
        make_law('kanayama', ControllerParams())
    with pytest.raises(ParameterError, match="runs mode 'ismc'"):
        make_law('ismc', ControllerParams(mode='nominal'))


def test_mppi_needs_a_seeded_generator_and_the_others_refuse_one():
    with pytest.raises(ValueError, match='default_rng'):
        make_law('mppi')
    with pytest.raises(ValueError, match='deterministic'):
        make_law('pure_pursuit', rng=np.random.default_rng(0))


@pytest.mark.parametrize('pose, t', [((0.1, -0.05, 0.2), 0.0), ((1.9, 2.2, 1.4), 6.0),
                                     ((-0.3, 0.4, -0.5), 11.0)])
def test_kanayama_is_the_nominal_law_of_the_control_law_module(pose, t):
    reference = CIRCLE.sample(t)
    expected = nominal_control(tracking_error(pose, reference),
                               reference, ControllerParams(mode='nominal'))
    output = make_law('kanayama').step(pose, ReferenceWindow(CIRCLE, t), 0.01)
    assert (output.v, output.w) == expected


def test_ismc_is_the_controller_of_the_control_law_module():
    law, controller = make_law('ismc'), IsmcController(ControllerParams())
    for k in range(5):
        pose = (0.05 * k, 0.02, 0.1)
        expected = controller.step(pose, CIRCLE.sample(0.01 * k), 0.01)
        assert law.step(pose, ReferenceWindow(CIRCLE, 0.01 * k), 0.01).detail == expected


@pytest.mark.parametrize('name', list(LAWS))
def test_dt_zero_repeats_and_a_bad_dt_raises_leaving_the_law_as_it_was(name):
    law = build(name)
    window = ReferenceWindow(CIRCLE, 0.0)
    first = law.step((0.0, 0.05, 0.0), window, 0.05)
    assert law.step((0.3, -0.2, 0.5), ReferenceWindow(CIRCLE, 0.5), 0.0) is first
    for bad in (-0.01, math.nan, math.inf):
        with pytest.raises(ValueError, match='dt'):
            law.step((0.0, 0.05, 0.0), window, bad)
    with pytest.raises(ValueError, match='pose'):
        law.step((math.nan, 0.0, 0.0), window, 0.05)
    assert law.step((0.3, -0.2, 0.5), ReferenceWindow(CIRCLE, 0.5), 0.0) is first


@pytest.mark.parametrize('name', list(LAWS))
def test_every_law_accepts_a_sampled_reference_and_a_bare_sample(name):
    rows = [(0.05 * k, 0.5 * 0.05 * k, 0.0, 0.0, 0.5, 0.0) for k in range(60)]
    law = build(name)
    sampled = law.step((0.0, 0.1, 0.0), ReferenceWindow(SampledReference(rows), 0.0), 0.05)
    law.reset()
    bare = law.step((0.0, 0.1, 0.0), CIRCLE.sample(0.0), 0.05)
    assert all(math.isfinite(value) for value in (*sampled[:2], *bare[:2]))


def test_a_sampled_reference_interpolates_and_stops_at_its_end():
    reference = SampledReference([(0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
                                  (1.0, 1.0, 0.0, 0.2, 1.0, 0.2)])
    window = ReferenceWindow(reference, 0.25)
    assert window.current.x == pytest.approx(0.25)
    assert window.current.theta == pytest.approx(0.05)
    np.testing.assert_allclose(window.sample_many([3.0])[0], (1.0, 0.0, 0.2, 1.0, 0.2))
