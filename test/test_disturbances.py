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
Unit tier: the disturbance library (sim_plant.disturbances).

Independent solutions: eq. (46) and every term of a channel are written out here as formulas;
the noise is checked by its properties (bounded, held, reproducible, seed-dependent).
"""

import math

from ismc_controller.core.parameters import ParameterError, specs
from ismc_controller.system.registry import role_of
import numpy as np
import pytest
from sim_plant.disturbances import (CHANNELS, DisturbanceModel, DisturbanceParams, from_nested,
                                    paper_profile, to_nested)

TIMES = [0.0, 0.01, 0.0785, 0.5, 1.0, math.pi / 20, 3.3, 9.999, 10.0]


def equation_46(t):
    return (2.0 * math.sin(20.0 * t), math.sin(20.0 * t), 0.8 * math.sin(8.0 * t))


@pytest.mark.parametrize('t', TIMES)
def test_paper_profile_is_equation_46(t):
    np.testing.assert_allclose(DisturbanceModel(paper_profile('both'))(t), equation_46(t),
                               rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize('mode,active', [('both', (1, 1, 1)), ('matched', (1, 0, 1)),
                                         ('unmatched', (0, 1, 0)), ('none', (0, 0, 0))])
def test_mode_zeroes_exactly_the_channels_it_excludes(mode, active):
    model = DisturbanceModel(paper_profile(mode))
    for t in TIMES:
        got = model(t)
        for value, full, on in zip(got, equation_46(t), active):
            assert value == (full if on else 0.0)
    # And a profile with every term set: the excluded channels are exactly 0.0.
    terms = ('bias', 'step_value', 'noise_amplitude')
    loaded = {f'{c}_{term}': 0.7 for c in CHANNELS for term in terms}
    model = DisturbanceModel(from_nested({'mode': mode, **_nest(loaded)}))
    for t in TIMES:
        for value, on in zip(model(t), active):
            assert (value != 0.0) if on else (value == 0.0)


def _nest(flat):
    nested = {}
    for key, value in flat.items():
        nested.setdefault(key[:2], {})[key[3:]] = value
    return nested


@pytest.mark.parametrize('channel', CHANNELS)
def test_bias_sine_and_step_add_up_on_their_own_channel(channel):
    terms = {'sine_amplitude': 0.4, 'sine_frequency': 3.0, 'sine_phase': 0.5, 'bias': -0.25,
             'step_time': 2.0, 'step_value': 1.5}
    model = DisturbanceModel(from_nested({'mode': 'both', channel: terms}))
    index = CHANNELS.index(channel)
    for t in np.linspace(0.0, 4.0, 81):
        expected = -0.25 + 0.4 * math.sin(3.0 * t + 0.5) + (1.5 if t >= 2.0 else 0.0)
        got = model(float(t))
        assert got[index] == pytest.approx(expected, abs=1e-15)
        assert all(v == 0.0 for i, v in enumerate(got) if i != index)


def test_step_starts_exactly_at_step_time():
    step = {'step_time': 1.5, 'step_value': 2.0}
    model = DisturbanceModel(from_nested({'mode': 'both', 'p1': step}))
    assert model(math.nextafter(1.5, 0.0))[0] == 0.0
    assert model(1.5)[0] == 2.0
    assert model(100.0)[0] == 2.0


def noisy(seed=0, hold=0.01, amplitude=0.5, mode='both'):
    return from_nested({'mode': mode, 'seed': seed,
                        **{c: {'noise_amplitude': amplitude, 'noise_hold': hold}
                           for c in CHANNELS}})


@pytest.mark.parametrize('amplitude', [0.01, 0.5, 3.0])
def test_noise_is_bounded_by_its_amplitude_and_fills_the_range(amplitude):
    model = DisturbanceModel(noisy(amplitude=amplitude, hold=0.001))
    values = np.array([model(float(t)) for t in np.arange(0.0, 2.0, 0.001) + 0.0005])
    assert np.all(np.abs(values) <= amplitude)
    # Uniform on [−n, n]: 2000 samples per channel reach close to both ends, mean near 0.
    assert np.all(values.max(axis=0) > 0.95 * amplitude)
    assert np.all(values.min(axis=0) < -0.95 * amplitude)
    np.testing.assert_allclose(values.mean(axis=0), 0.0, atol=0.1 * amplitude)


@pytest.mark.parametrize('hold', [0.01, 0.05, 0.3])
def test_noise_is_piecewise_constant_over_its_hold(hold):
    model = DisturbanceModel(noisy(hold=hold))
    for k in range(0, 40, 3):
        inside = [model(float(t)) for t in np.linspace(k * hold, (k + 1) * hold, 12)[:-1]
                  if math.floor(t / hold) == k]
        assert len(inside) >= 10
        assert all(v == inside[0] for v in inside)
        assert model((k + 1.5) * hold) != inside[0]       # and changes on the next interval


def test_noise_is_the_same_for_two_models_in_any_evaluation_order():
    times = np.random.default_rng(1).uniform(0.0, 5.0, 300)
    first, second = DisturbanceModel(noisy(seed=42)), DisturbanceModel(noisy(seed=42))
    forward = [first(float(t)) for t in times]
    backward = [second(float(t)) for t in times[::-1]][::-1]
    assert forward == backward
    # Re-evaluating the first model out of order changes nothing either.
    assert [first(float(t)) for t in sorted(times)] == \
        [f for _, f in sorted(zip(times, forward))]


def test_noise_differs_between_seeds_and_between_channels():
    times = np.arange(0.0, 1.0, 0.01) + 0.005
    a = np.array([DisturbanceModel(noisy(seed=1))(float(t)) for t in times])
    b = np.array([DisturbanceModel(noisy(seed=2))(float(t)) for t in times])
    assert np.mean(a != b) > 0.99
    assert np.mean(a[:, 0] != a[:, 1]) > 0.99 and np.mean(a[:, 1] != a[:, 2]) > 0.99


def test_noise_is_defined_before_time_zero():
    model = DisturbanceModel(noisy())
    assert np.all(np.abs(model(-1.234)) <= 0.5)


def test_nested_form_round_trips():
    profile = from_nested({'mode': 'matched', 'seed': 7,
                           'p1': {'sine_amplitude': 2.0, 'sine_frequency': 20.0, 'bias': 0.1},
                           'p2': {'noise_amplitude': 0.3, 'noise_hold': 0.02},
                           'p3': {'step_time': 4.0, 'step_value': -0.5, 'sine_phase': 1.0}})
    nested = to_nested(profile)
    assert from_nested(nested) == profile
    # Defaults are omitted; mode and seed always written.
    assert nested['p2'] == {'noise_amplitude': 0.3, 'noise_hold': 0.02}
    assert to_nested(DisturbanceParams()) == {'mode': 'none', 'seed': 0}
    for mode in ('both', 'matched', 'unmatched', 'none'):
        assert from_nested(to_nested(paper_profile(mode))) == paper_profile(mode)


def test_ros_name_maps_every_field_to_a_dotted_parameter_and_back():
    ros_name = role_of(DisturbanceParams).ros_name  # the plant's prefix + each spec's ros_name
    names = [s.name for s in specs(DisturbanceParams)]
    assert ros_name('p1_sine_amplitude') == 'disturbance.p1.sine_amplitude'
    assert ros_name('p3_noise_hold') == 'disturbance.p3.noise_hold'
    assert ros_name('mode') == 'disturbance.mode' and ros_name('seed') == 'disturbance.seed'
    ros_names = [ros_name(n) for n in names]
    assert len(set(ros_names)) == len(names)
    for name, dotted in zip(names, ros_names):
        parts = dotted.split('.')
        assert parts[0] == 'disturbance'
        assert '_'.join(parts[1:]) == name
        assert len(parts) == (3 if name[:2] in CHANNELS else 2)


@pytest.mark.parametrize('nested,field', [
    ({'p1': {'sine_frequency': -1.0}}, 'p1_sine_frequency'),
    ({'p2': {'noise_amplitude': -0.1}}, 'p2_noise_amplitude'),
    ({'p3': {'noise_hold': 0.0}}, 'p3_noise_hold'),
    ({'p1': {'sine_amplitude': 'big'}}, 'p1_sine_amplitude'),
    ({'p2': {'bias': True}}, 'p2_bias'),
    ({'p1': {'bias': math.nan}}, 'p1_bias'),
    ({'p1': {'amplitude': 1.0}}, 'p1.amplitude'),  # named as written: the ROS name
    ({'p4': {'bias': 1.0}}, 'p4'),
    ({'mode': 'all'}, 'mode'),
    ({'seed': -1}, 'seed'),
    ({'seed': 1.5}, 'seed'),
    ({'seed': True}, 'seed'),
    ({'gain': 2.0}, 'gain'),
])
def test_bad_profiles_are_refused_naming_the_field(nested, field):
    with pytest.raises(ParameterError) as info:
        from_nested(nested)
    assert len(info.value.problems) == 1
    assert info.value.problems[0].startswith(field)


def test_paper_profile_refuses_an_unknown_mode():
    with pytest.raises(ParameterError):
        paper_profile('partly')
