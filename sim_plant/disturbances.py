"""
The disturbance library: p(t) = (p1, p2, p3) of eq. (33), described by plain data.

Each channel — p1 longitudinal [m/s], p2 lateral [m/s], p3 yaw rate [rad/s] — is the sum of

* a sinusoid   a·sin(ω t + φ)              (the paper's (46): p = (2 sin 20t, sin 20t, 0.8 sin 8t))
* a bias       b
* a step       c for t ≥ t_step, else 0
* bounded noise, uniform in [−n, n], held for ``noise_hold`` seconds, seeded

and the profile's ``mode`` selects which part acts: ``both``, ``matched`` (p1 and p3 only: the
channels the input can cancel), ``unmatched`` (p2 only) or ``none``.

The noise is a pure function of time and seed: the value on the hold interval k = ⌊t/hold⌋ is
drawn from ``numpy.random.default_rng((seed, channel, k))``, so the same profile gives the same
p(t) however often and in whatever order it is evaluated (the RK4 substeps, a replay, another
process).

The profile is one flat parameter table (:class:`DisturbanceParams`, fields
``p1_sine_amplitude`` …); as ROS parameters they are ``disturbance.p1.sine_amplitude`` …
(:func:`ros_name`), so a YAML file can hold a profile in nested form.

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Tuple

from ismc_controller.parameters import from_mapping, spec, to_mapping
import numpy as np

CHANNELS = ('p1', 'p2', 'p3')
MATCHED = ('p1', 'p3')
_UNITS = {'p1': 'm/s', 'p2': 'm/s', 'p3': 'rad/s'}
_NAMES = {'p1': 'longitudinal, matched', 'p2': 'lateral, unmatched', 'p3': 'yaw rate, matched'}


def _channel_fields(channel: str) -> list:
    unit, name = _UNITS[channel], f'{channel} ({_NAMES[channel]})'
    big = 1e3
    return [
        (f'{channel}_sine_amplitude', float,
         spec(0.0, f'Amplitude a of the sinusoid on {name}.', unit, minimum=-big, maximum=big)),
        (f'{channel}_sine_frequency', float,
         spec(0.0, f'Angular frequency ω of the sinusoid on {name}.', 'rad/s',
              minimum=0.0, maximum=1e4)),
        (f'{channel}_sine_phase', float,
         spec(0.0, f'Phase φ of the sinusoid on {name}.', 'rad',
              minimum=-2.0 * math.pi, maximum=2.0 * math.pi)),
        (f'{channel}_bias', float,
         spec(0.0, f'Constant bias on {name}.', unit, minimum=-big, maximum=big)),
        (f'{channel}_step_time', float,
         spec(0.0, f'Time at which the step on {name} starts.', 's', minimum=0.0, maximum=1e6)),
        (f'{channel}_step_value', float,
         spec(0.0, f'Height of the step on {name} (0 = no step).', unit,
              minimum=-big, maximum=big)),
        (f'{channel}_noise_amplitude', float,
         spec(0.0, f'Bound of the uniform noise on {name} (0 = no noise).', unit,
              minimum=0.0, maximum=big)),
        (f'{channel}_noise_hold', float,
         spec(0.01, f'How long each noise sample on {name} is held.', 's',
              minimum=1e-4, maximum=1e3)),
    ]


DisturbanceParams = dataclasses.make_dataclass(
    'DisturbanceParams',
    [('mode', str, spec('none', 'Which part of the disturbance acts.',
                        choices=('both', 'matched', 'unmatched', 'none'))),
     ('seed', int, spec(0, 'Seed of the noise.', minimum=0, maximum=2 ** 63 - 1))]
    + [f for channel in CHANNELS for f in _channel_fields(channel)],
    frozen=True)
DisturbanceParams.__module__ = __name__
DisturbanceParams.__doc__ = 'Parameter table of the disturbance profile (all channels).'


def ros_name(field_name: str) -> str:
    """
    Return the ROS parameter name of a disturbance field.

    :param field_name: e.g. ``'p1_sine_amplitude'`` or ``'mode'``.
    :return: e.g. ``'disturbance.p1.sine_amplitude'`` or ``'disturbance.mode'``.
    """
    if field_name[:2] in CHANNELS and field_name[2:3] == '_':
        return f'disturbance.{field_name[:2]}.{field_name[3:]}'
    return f'disturbance.{field_name}'


def from_nested(mapping: dict) -> 'DisturbanceParams':
    """
    Build a profile from nested data ``{mode, seed, p1: {sine_amplitude: …}, …}``.

    :param mapping: the nested mapping (as in a YAML file).
    :return: a validated :class:`DisturbanceParams`.
    :raises ismc_controller.parameters.ParameterError: on an unknown key or a bad value.
    """
    flat = {}
    for key, value in (mapping or {}).items():
        if key in CHANNELS and isinstance(value, dict):
            flat.update({f'{key}_{k}': v for k, v in value.items()})
        else:
            flat[key] = value
    return from_mapping(DisturbanceParams, flat, what='disturbance profile')


def to_nested(params: 'DisturbanceParams') -> dict:
    """
    Return the profile as nested data, omitting fields at their defaults.

    :param params: the profile.
    :return: ``{mode, seed, p1: {...}, ...}``.
    """
    defaults = to_mapping(DisturbanceParams())
    nested: dict = {'mode': params.mode, 'seed': params.seed}
    for key, value in to_mapping(params).items():
        if key[:2] in CHANNELS and value != defaults[key]:
            nested.setdefault(key[:2], {})[key[3:]] = value
    return nested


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
        for (on, amp, freq, phase, bias, step_time, step_value,
             noise_amp, hold, index) in self._terms:
            if not on:
                out.append(0.0)
                continue
            value = bias
            if amp != 0.0:
                value += amp * math.sin(freq * t + phase)
            if step_value != 0.0 and t >= step_time:
                value += step_value
            if noise_amp != 0.0:
                value += self._noise(index, noise_amp, hold, t)
            out.append(value)
        return (out[0], out[1], out[2])
