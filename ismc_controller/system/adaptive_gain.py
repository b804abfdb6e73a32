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
Adaptive against fixed switching gain, on the same seeds: the three claims of eq. (A1).

:mod:`ismc_controller.core.gain_adaptation` claims, against the fixed M = 3 of Table 1:

1. **beyond the fixed reach** — a matched disturbance with ‖(p1, p3)‖ above 3 (so fixed M
   loses sliding) is held by the adapted gain: max |s| stays under the spec's
   ``surface_bound`` (0.03);
2. **small disturbance** — less chattering (the switching term's reversal rate) and a lower
   total variation of the command than fixed M = 3;
3. **no wind-up** under saturation (``v_max``): while the command is clipped the gain does not
   grow (it stays below M_max), and after the saturation ends it comes back down.

Each condition is run with the fixed gain and with ``gain_adaptation`` on, on the same
seeds (the seed of the disturbance's noise: the two gains see the same disturbance), by the
ROS-free scalar loop :func:`ismc_controller.system.simulation.simulate` — one run per row:
the batched loop (:mod:`ismc_controller.system.batch`) refuses gain adaptation, and is left
unchanged so that its rows stay bit-identical.  The gain in force at each step is read from
the law (:attr:`IsmcController.gain`) by a thin wrapper (:class:`GainRecorder`).

The base is the paper's case (b) (circle r = 2 m, ω = 1 rad/s, 200 Hz, Table 1 gains, the
default adaptation: ε = 0.02, ρ↑ = 20 /s, ρ↓ = 0.5 /s, M ∈ [0.1, 10]) with the disturbance of
the condition (:data:`CONDITIONS`); every condition adds seeded noise (amplitude 0.2 per
matched channel, held 0.05 s), so seeds differ.

Figures per row (:func:`run_row`), with t ≥ ``settle`` for the chattering and the variation
(the start-up transient, vc(0) = −38 m/s, is the same for both gains and would swamp them):

* ``max_abs_s`` — max over the run of max(|s1|, |s2|) (the bag spec's measure);
* ``reversal_rate`` — steps whose Δud reverses sign in either channel, per second [Hz]
  (the switching index of :mod:`ismc_controller.core.sliding_health`, not averaged);
* ``total_variation`` — Σ (|Δv| + |Δw|) over t ≥ ``settle``;
* ``gain_max``, ``gain_end`` — max and last of max(M1, M2); ``gain_max_saturated`` — its
  max over the clipped steps in [``settle``, ``PULSE_END``) (the start-up transient is
  clipped too, and so is the catch-up after the pulse: the robot fell behind);
  ``growth_after_clipped`` — the largest step of the gain right after a clipped command
  (the freeze of (A1) makes it ≤ 0); ``saturated_share`` — the share of clipped steps;
* ``recovered_after`` — for the saturation condition: time from the end of the disturbance
  pulse until s is back within ε and the gain back at or below its value when the pulse
  ended [s] (None if never); ``max_abs_s_end`` — max(|s1|, |s2|) over the last 2 s.

ROS-free: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Mapping, Optional, Sequence

from ismc_controller.core.control_law import ControlOutput, IsmcController
from ismc_controller.system.scenarios import presets, Scenario
from ismc_controller.system.simulation import simulate
import numpy as np

#: The fixed gain the claims compare against (Table 1).
FIXED_GAIN = 3.0
#: The noise every condition adds per matched channel [m/s, rad/s] and its hold [s].
NOISE = {'amplitude': 0.2, 'hold': 0.05}
#: When the saturation condition's disturbance pulse ends [s].
PULSE_END = 4.0


@dataclasses.dataclass(frozen=True)
class Condition:
    """
    One disturbance condition of the comparison.

    :ivar name: its key.
    :ivar description: what it shows.
    :ivar disturbance: the disturbance table's fields (on top of the matched mode, the noise).
    :ivar controller: the controller fields both gains run with (limits).
    :ivar duration: the run's length [s].
    """

    name: str
    description: str
    disturbance: Mapping[str, Any]
    controller: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    duration: float = 10.0


#: The three conditions, one per claim.
CONDITIONS = (
    Condition('beyond_reach', 'matched disturbance above the fixed M = 3: '
              'p1 = 1 + 3 sin 2t, p3 = 2 sin 3t (peak ‖(p1, p3)‖ ≈ 4.5) plus noise',
              {'p1_bias': 1.0, 'p1_sine_amplitude': 3.0, 'p1_sine_frequency': 2.0,
               'p3_sine_amplitude': 2.0, 'p3_sine_frequency': 3.0}),
    Condition('small', 'small matched disturbance: p1 = 0.3 sin 2t, p3 = 0.2 sin 3t plus '
              'noise (‖(p1, p3)‖ ≤ 0.9)',
              {'p1_sine_amplitude': 0.3, 'p1_sine_frequency': 2.0,
               'p3_sine_amplitude': 0.2, 'p3_sine_frequency': 3.0}),
    Condition('saturation', f'p1 = −3 m/s until t = {PULSE_END:g} s (a pulse: bias −3, step +3) '
              'plus noise, with v_max = 4.5 m/s: the law needs v ≈ 5 m/s, the command is '
              'clipped while the pulse lasts',
              {'p1_bias': -3.0, 'p1_step_time': PULSE_END, 'p1_step_value': 3.0},
              {'v_max': 4.5}),
)


class GainRecorder:
    """The law, with the gain in force recorded after each step (the simulation's controller)."""

    def __init__(self, law: IsmcController) -> None:
        """
        Wrap a law.

        :param law: the ISMC law.
        """
        self.law = law
        self.gains: List[tuple] = []

    def step(self, pose, reference, dt: float) -> ControlOutput:
        """Step the law; record its gain (see :meth:`IsmcController.step`)."""
        out = self.law.step(pose, reference, dt)
        self.gains.append(self.law.gain)
        return out

    def reset(self) -> None:
        """Reset the law."""
        self.law.reset()


def scenario_for(condition: Condition, adaptive: bool, seed: int,
                 duration: Optional[float] = None, fixed_gain: float = FIXED_GAIN) -> Scenario:
    """
    Return the run of one row.

    :param condition: the condition.
    :param adaptive: ``gain_adaptation`` on (from M = ``fixed_gain``) or off.
    :param seed: the noise's seed.
    :param duration: the run's length [s]; None: the condition's.
    :param fixed_gain: M1 = M2 of the fixed gain, and the adapted one's start.
    :return: the scenario.
    """
    base = presets()['paper_b']
    disturbance = {'mode': 'matched', 'seed': seed, 'p1_sine_amplitude': 0.0,
                   'p1_sine_frequency': 0.0, 'p3_sine_amplitude': 0.0,
                   'p3_sine_frequency': 0.0, 'p1_bias': 0.0, 'p3_bias': 0.0,
                   'p1_noise_amplitude': NOISE['amplitude'], 'p1_noise_hold': NOISE['hold'],
                   'p3_noise_amplitude': NOISE['amplitude'], 'p3_noise_hold': NOISE['hold']}
    disturbance.update(condition.disturbance)
    controller = {'m1': fixed_gain, 'm2': fixed_gain, 'gain_adaptation': adaptive}
    controller.update(condition.controller)
    return base.replace(
        name=f'adaptive_gain_{condition.name}', description=condition.description,
        controller=controller, disturbance=disturbance,
        plant={'duration': condition.duration if duration is None else duration})


def run_row(condition: Condition, adaptive: bool, seed: int, duration: Optional[float] = None,
            settle: float = 2.0, band: Optional[float] = None) -> Dict[str, Any]:
    """
    Run one row and measure it (module docstring).

    :param condition: the condition.
    :param adaptive: adapted or fixed gain.
    :param seed: the noise's seed.
    :param duration: the run's length [s]; None: the condition's.
    :param settle: the chattering and variation count from this time on [s].
    :param band: the band of ``recovered_after``; None: the law's ``adaptation_band``.
    :return: the row.
    """
    scenario = scenario_for(condition, adaptive, seed, duration)
    law = GainRecorder(IsmcController(scenario.controller))
    result = simulate(scenario, controller=law)
    t = result.t
    sigma = np.max(np.abs(result.s), axis=1)
    gains = np.max(np.array(law.gains, dtype=float), axis=1)
    late = t >= settle
    ud = result.udisc[late]
    increments = np.diff(ud, axis=0)
    reversed_ = np.any(increments[1:] * increments[:-1] < 0.0, axis=1)
    span = float(t[late][-1] - t[late][0]) if np.count_nonzero(late) > 1 else 0.0
    variation = float(np.abs(np.diff(result.u[late], axis=0)).sum())
    saturated = result.saturated
    band = scenario.controller.adaptation_band if band is None else band
    recovered: Optional[float] = None
    if condition.name == 'saturation' and t[-1] > PULSE_END:
        end = int(np.searchsorted(t, PULSE_END))
        back = np.nonzero((t >= PULSE_END) & (sigma <= band) & (gains <= gains[end]))[0]
        back = back[back > end]
        recovered = float(t[back[0]] - PULSE_END) if back.size else None
    clipped_late = saturated & late & (t < PULSE_END)
    growth = np.diff(gains)[saturated[:-1]]
    return {
        'condition': condition.name, 'gain': 'adaptive' if adaptive else 'fixed',
        'seed': seed, 'duration': float(t[-1]),
        'max_abs_s': float(sigma.max()),
        'reversal_rate': float(np.count_nonzero(reversed_) / span) if span else 0.0,
        'total_variation': variation,
        'gain_max': float(gains.max()), 'gain_end': float(gains[-1]),
        'gain_max_saturated': float(gains[clipped_late].max()) if clipped_late.any()
        else None,
        'growth_after_clipped': float(growth.max()) if growth.size else None,
        'saturated_share': float(np.count_nonzero(saturated) / saturated.size),
        'recovered_after': recovered,
        'max_abs_s_end': float(sigma[t >= t[-1] - 2.0].max()),
    }


def run_comparison(seeds: Sequence[int] = range(5), conditions: Sequence[Condition] = CONDITIONS,
                   duration: Optional[float] = None) -> List[Dict[str, Any]]:
    """
    Run every condition with both gains on every seed.

    :param seeds: the noise seeds (the same for both gains).
    :param conditions: the conditions.
    :param duration: every run's length [s]; None: each condition's.
    :return: the rows, condition by condition, fixed then adaptive, seed by seed.
    """
    return [run_row(condition, adaptive, seed, duration)
            for condition in conditions for adaptive in (False, True) for seed in seeds]


def summarize(rows: Sequence[Mapping[str, Any]], surface_bound: float,
              gain_max: float) -> Dict[str, Any]:
    """
    Judge the three claims over the rows (every seed must hold, not a mean).

    :param rows: :func:`run_comparison`'s rows.
    :param surface_bound: the spec's max |s| bound.
    :param gain_max: M_max of the adaptation (the ceiling the gain must stay under).
    :return: per condition, both gains' worst and mean figures, and ``claims`` → bool.
    """
    def pick(condition, gain):
        return [r for r in rows if r['condition'] == condition and r['gain'] == gain]

    summary: Dict[str, Any] = {'surface_bound': surface_bound, 'gain_max_allowed': gain_max,
                               'conditions': {}}
    for condition in sorted({r['condition'] for r in rows}):
        entry = {}
        for gain in ('fixed', 'adaptive'):
            chosen = pick(condition, gain)
            entry[gain] = {
                'seeds': [r['seed'] for r in chosen],
                'max_abs_s_worst': max(r['max_abs_s'] for r in chosen),
                'reversal_rate_mean': float(np.mean([r['reversal_rate'] for r in chosen])),
                'total_variation_mean': float(np.mean([r['total_variation'] for r in chosen])),
                'gain_max': max(r['gain_max'] for r in chosen),
                'gain_end_max': max(r['gain_end'] for r in chosen)}
        summary['conditions'][condition] = entry
    claims = {}
    conditions = summary['conditions']
    if 'beyond_reach' in conditions:
        fixed, adaptive = pick('beyond_reach', 'fixed'), pick('beyond_reach', 'adaptive')
        claims['sliding_kept_beyond_reach'] = (
            all(r['max_abs_s'] <= surface_bound for r in adaptive)
            and all(r['max_abs_s'] > surface_bound for r in fixed))
    if 'small' in conditions:
        pairs = list(zip(pick('small', 'fixed'), pick('small', 'adaptive')))
        claims['less_chattering_when_small'] = all(
            a['reversal_rate'] < f['reversal_rate'] for f, a in pairs)
        claims['lower_variation_when_small'] = all(
            a['total_variation'] < f['total_variation'] for f, a in pairs)
    if 'saturation' in conditions:
        adaptive = pick('saturation', 'adaptive')
        claims['no_wind_up_under_saturation'] = all(
            r['saturated_share'] > 0.0 and r['gain_max_saturated'] is not None
            and r['gain_max_saturated'] <= FIXED_GAIN + 1e-9
            and r['gain_max_saturated'] < gain_max and r['gain_max'] <= gain_max
            and r['growth_after_clipped'] <= 1e-12
            and r['recovered_after'] is not None and r['gain_end'] < FIXED_GAIN
            and r['max_abs_s_end'] <= surface_bound
            for r in adaptive)
    summary['claims'] = claims
    return summary
