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
The disturbance library: p(t) = (p1, p2, p3) of eq. (33), described by plain data.

Each channel — p1 longitudinal [m/s], p2 lateral [m/s], p3 yaw rate [rad/s] — is the sum of

* a sinusoid   a·sin(ω t + φ)              (the paper's (46): p = (2 sin 20t, sin 20t, 0.8 sin 8t))
* a bias       b
* a step       c for t ≥ t_step, else 0
* a ramp       r·(t − t_ramp) for t ≥ t_ramp, else 0 (an amplitude that passes through the
  switching gain M during a run: the test of the sliding health's warning)
* bounded noise, uniform in [−n, n], held for ``noise_hold`` seconds, seeded

and the profile's ``mode`` selects which part acts: ``both``, ``matched`` (p1 and p3 only: the
channels the input can cancel), ``unmatched`` (p2 only) or ``none``.

The noise is a pure function of time and seed: the value on the hold interval k = ⌊t/hold⌋ is
drawn from ``numpy.random.default_rng((seed, channel, k))``, so the same profile gives the same
p(t) however often and in whatever order it is evaluated (the RK4 substeps, a replay, another
process).

The profile is one flat parameter table (:class:`DisturbanceParams`, fields
``p1_sine_amplitude`` …); as ROS parameters they are ``disturbance.p1.sine_amplitude`` …
(each field's ``ros_name`` in its spec), so a YAML file can hold a profile in nested form.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Tuple

from ismc_controller.core.parameters import (from_mapping, from_ros_mapping, nest, spec,
                                             to_ros_mapping)
import numpy as np

CHANNELS = ('p1', 'p2', 'p3')
MATCHED = ('p1', 'p3')
# Fields a parameters file always holds; the channel terms only when they are not zero.
ALWAYS_WRITTEN = ('mode', 'seed')
_BIG = 1e3


@dataclasses.dataclass(frozen=True)
class DisturbanceParams:
    """
    Parameter table of the disturbance profile (all channels).

    As ROS parameters (below the plant's ``disturbance.`` prefix) the channel fields are
    nested: ``p1_sine_amplitude`` is ``disturbance.p1.sine_amplitude`` (its ``ros_name``).
    """

    mode: str = spec('none', 'Which part of the disturbance acts.',
                     choices=('both', 'matched', 'unmatched', 'none'))
    seed: int = spec(0, 'Seed of the noise.', minimum=0, maximum=2 ** 63 - 1)
    p1_sine_amplitude: float = spec(
        0.0, 'Amplitude a of the sinusoid on p1 (longitudinal, matched).', 'm/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p1.sine_amplitude')
    p1_sine_frequency: float = spec(
        0.0, 'Angular frequency ω of the sinusoid on p1 (longitudinal, matched).', 'rad/s',
        minimum=0.0, maximum=1e4, ros_name='p1.sine_frequency')
    p1_sine_phase: float = spec(
        0.0, 'Phase φ of the sinusoid on p1 (longitudinal, matched).', 'rad',
        minimum=-2.0 * math.pi, maximum=2.0 * math.pi, ros_name='p1.sine_phase')
    p1_bias: float = spec(
        0.0, 'Constant bias on p1 (longitudinal, matched).', 'm/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p1.bias')
    p1_step_time: float = spec(
        0.0, 'Time at which the step on p1 (longitudinal, matched) starts.', 's',
        minimum=0.0, maximum=1e6, ros_name='p1.step_time')
    p1_step_value: float = spec(
        0.0, 'Height of the step on p1 (longitudinal, matched) (0 = no step).', 'm/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p1.step_value')
    p1_ramp_rate: float = spec(
        0.0, 'Slope of the ramp on p1 (longitudinal, matched) (0 = no ramp).', 'm/s/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p1.ramp_rate')
    p1_ramp_time: float = spec(
        0.0, 'Time at which the ramp on p1 (longitudinal, matched) starts.', 's',
        minimum=0.0, maximum=1e6, ros_name='p1.ramp_time')
    p1_noise_amplitude: float = spec(
        0.0, 'Bound of the uniform noise on p1 (longitudinal, matched) (0 = no noise).', 'm/s',
        minimum=0.0, maximum=_BIG, ros_name='p1.noise_amplitude')
    p1_noise_hold: float = spec(
        0.01, 'How long each noise sample on p1 (longitudinal, matched) is held.', 's',
        minimum=1e-4, maximum=1e3, ros_name='p1.noise_hold')
    p2_sine_amplitude: float = spec(
        0.0, 'Amplitude a of the sinusoid on p2 (lateral, unmatched).', 'm/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p2.sine_amplitude')
    p2_sine_frequency: float = spec(
        0.0, 'Angular frequency ω of the sinusoid on p2 (lateral, unmatched).', 'rad/s',
        minimum=0.0, maximum=1e4, ros_name='p2.sine_frequency')
    p2_sine_phase: float = spec(
        0.0, 'Phase φ of the sinusoid on p2 (lateral, unmatched).', 'rad',
        minimum=-2.0 * math.pi, maximum=2.0 * math.pi, ros_name='p2.sine_phase')
    p2_bias: float = spec(
        0.0, 'Constant bias on p2 (lateral, unmatched).', 'm/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p2.bias')
    p2_step_time: float = spec(
        0.0, 'Time at which the step on p2 (lateral, unmatched) starts.', 's',
        minimum=0.0, maximum=1e6, ros_name='p2.step_time')
    p2_step_value: float = spec(
        0.0, 'Height of the step on p2 (lateral, unmatched) (0 = no step).', 'm/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p2.step_value')
    p2_ramp_rate: float = spec(
        0.0, 'Slope of the ramp on p2 (lateral, unmatched) (0 = no ramp).', 'm/s/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p2.ramp_rate')
    p2_ramp_time: float = spec(
        0.0, 'Time at which the ramp on p2 (lateral, unmatched) starts.', 's',
        minimum=0.0, maximum=1e6, ros_name='p2.ramp_time')
    p2_noise_amplitude: float = spec(
        0.0, 'Bound of the uniform noise on p2 (lateral, unmatched) (0 = no noise).', 'm/s',
        minimum=0.0, maximum=_BIG, ros_name='p2.noise_amplitude')
    p2_noise_hold: float = spec(
        0.01, 'How long each noise sample on p2 (lateral, unmatched) is held.', 's',
        minimum=1e-4, maximum=1e3, ros_name='p2.noise_hold')
    p3_sine_amplitude: float = spec(
        0.0, 'Amplitude a of the sinusoid on p3 (yaw rate, matched).', 'rad/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p3.sine_amplitude')
    p3_sine_frequency: float = spec(
        0.0, 'Angular frequency ω of the sinusoid on p3 (yaw rate, matched).', 'rad/s',
        minimum=0.0, maximum=1e4, ros_name='p3.sine_frequency')
    p3_sine_phase: float = spec(
        0.0, 'Phase φ of the sinusoid on p3 (yaw rate, matched).', 'rad',
        minimum=-2.0 * math.pi, maximum=2.0 * math.pi, ros_name='p3.sine_phase')
    p3_bias: float = spec(
        0.0, 'Constant bias on p3 (yaw rate, matched).', 'rad/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p3.bias')
    p3_step_time: float = spec(
        0.0, 'Time at which the step on p3 (yaw rate, matched) starts.', 's',
        minimum=0.0, maximum=1e6, ros_name='p3.step_time')
    p3_step_value: float = spec(
        0.0, 'Height of the step on p3 (yaw rate, matched) (0 = no step).', 'rad/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p3.step_value')
    p3_ramp_rate: float = spec(
        0.0, 'Slope of the ramp on p3 (yaw rate, matched) (0 = no ramp).', 'rad/s/s',
        minimum=-_BIG, maximum=_BIG, ros_name='p3.ramp_rate')
    p3_ramp_time: float = spec(
        0.0, 'Time at which the ramp on p3 (yaw rate, matched) starts.', 's',
        minimum=0.0, maximum=1e6, ros_name='p3.ramp_time')
    p3_noise_amplitude: float = spec(
        0.0, 'Bound of the uniform noise on p3 (yaw rate, matched) (0 = no noise).', 'rad/s',
        minimum=0.0, maximum=_BIG, ros_name='p3.noise_amplitude')
    p3_noise_hold: float = spec(
        0.01, 'How long each noise sample on p3 (yaw rate, matched) is held.', 's',
        minimum=1e-4, maximum=1e3, ros_name='p3.noise_hold')


def from_nested(mapping: dict) -> 'DisturbanceParams':
    """
    Build a profile from nested data ``{mode, seed, p1: {sine_amplitude: …}, …}``.

    :param mapping: the nested mapping (as in a YAML file), keyed by the fields' ROS names.
    :return: a validated :class:`DisturbanceParams`.
    :raises ismc_controller.core.parameters.ParameterError: on an unknown key or a bad value.
    """
    return from_ros_mapping(DisturbanceParams, mapping or {}, what='disturbance profile')


def to_nested(params: 'DisturbanceParams') -> dict:
    """
    Return the profile as nested data, omitting channel fields at their defaults.

    :param params: the profile.
    :return: ``{mode, seed, p1: {...}, ...}``.
    """
    return nest(to_ros_mapping(params, written=ALWAYS_WRITTEN))


def paper_profile(mode: str) -> 'DisturbanceParams':
    """
    Return eq. (46), p = (2 sin 20t, sin 20t, 0.8 sin 8t), with the given mode.

    :param mode: ``both``, ``matched``, ``unmatched`` or ``none``.
    :return: the profile.
    """
    return from_mapping(DisturbanceParams, {
        'mode': mode,
        'p1_sine_amplitude': 2.0, 'p1_sine_frequency': 20.0,
        'p2_sine_amplitude': 1.0, 'p2_sine_frequency': 20.0,
        'p3_sine_amplitude': 0.8, 'p3_sine_frequency': 8.0,
    }, what='disturbance profile')


class DisturbanceModel:
    """p(t) of a profile; call the instance with a time in seconds."""

    def __init__(self, params: 'DisturbanceParams') -> None:
        """Prepare the evaluation of a validated profile."""
        self.params = params
        active = {'both': CHANNELS, 'matched': MATCHED, 'unmatched': ('p2',),
                  'none': ()}[params.mode]
        self._terms = []
        for index, channel in enumerate(CHANNELS):
            get = (lambda name, c=channel: getattr(params, f'{c}_{name}'))
            on = channel in active
            self._terms.append((
                on,
                get('sine_amplitude'), get('sine_frequency'), get('sine_phase'),
                get('bias'), get('step_time'), get('step_value'),
                get('ramp_rate'), get('ramp_time'),
                get('noise_amplitude'), get('noise_hold'), index))
        self._noise_cache: dict = {}

    def _noise(self, channel_index: int, amplitude: float, hold: float, t: float) -> float:
        k = math.floor(t / hold)
        cached = self._noise_cache.get(channel_index)
        if cached is not None and cached[0] == k:
            return cached[1]
        rng = np.random.default_rng((self.params.seed, channel_index, k + 2 ** 40))
        value = amplitude * (2.0 * float(rng.random()) - 1.0)
        self._noise_cache[channel_index] = (k, value)
        return value

    def __call__(self, t: float) -> Tuple[float, float, float]:
        """Return (p1, p2, p3) at time t [s]."""
        out = []
        for (on, amp, freq, phase, bias, step_time, step_value, ramp_rate, ramp_time,
             noise_amp, hold, index) in self._terms:
            if not on:
                out.append(0.0)
                continue
            value = bias
            if amp != 0.0:
                value += amp * math.sin(freq * t + phase)
            if step_value != 0.0 and t >= step_time:
                value += step_value
            if ramp_rate != 0.0 and t >= ramp_time:
                value += ramp_rate * (t - ramp_time)
            if noise_amp != 0.0:
                value += self._noise(index, noise_amp, hold, t)
            out.append(value)
        return (out[0], out[1], out[2])
