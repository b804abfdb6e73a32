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
The shoot-out's scenarios and conditions: what a robot meets, each a pure function of names.

A **case** is (scenario, condition, odometry rate, seed).  The scenario gives the reference
and the start; the condition the disturbance, the odometry faults and the base.

Scenarios (the test set):

========================  ==========================================================
``circle``                the paper's circle: R = 2 m, ω = 1 rad/s (vr = 2 m/s), start
                          (2 m, 0.5 m, 20°), 10 s
``figure_eight``          xr = A sin ωt, yr = (A/2) sin 2ωt, A = 2 m, ω = 0.5 rad/s
                          (vr ≤ 1.41 m/s), start (0, −0.3 m, 0), 14 s
``path_<stem>``           the shipped paths (``config/paths``: ``paper_circle_timed``,
                          ``slalom``, ``warehouse``), timed by the package, the robot on
                          the path's first pose, the goal checked
                          (:func:`~ismc_controller.system.scenarios.on_path`)
``small_circle``          the small base's feasible circle of ``diff_drive_limits`` (R =
                          0.5 m asked at 0.3 m/s, 20 s): only with ``small_base_limits``
========================  ==========================================================

Conditions (p = (p1, p2, p3) of eq. (33), :mod:`sim_plant.disturbances`):

=====================  ===============================================================
``ideal``              no disturbance, perfect odometry (the rate conditions: 20, 50,
                       200 Hz)
``latency``            odometry ``LATENCY_PERIODS`` = 2 control periods late
                       (:class:`~ismc_controller.core.faults.FaultParams` ``odom_delay``)
``noise``              Gaussian odometry noise σ = 0.01 m on x, y and 0.01 rad on θ
                       (``position_noise``, ``heading_noise``), seeded
``encoder_slip``       the ``diff_drive_slip`` base: (46) as wheel slip and skid, the pose
                       from encoder odometry (4096 ticks, radii ±0.2 %, separation +1 %)
``matched_sine``       (46)'s matched part: p1 = 2 sin 20t, p3 = 0.8 sin 8t
``matched_bias_step``  p1 = 0.3 + 0.7·[t ≥ t_s], p3 = 0.3 − 0.6·[t ≥ t_s] (t_s = 40 % of
                       the run): a slope and a load change
``unmatched``          the lateral slip p2 = 0.1 + sin 20t (a steady drift plus (46)'s p2)
``small_base_limits``  TurtleBot3-Burger wheels (r 0.033 m, b 0.16 m, ≤ 6.67 rad/s,
                       ≤ 60 rad/s²), encoder odometry, asked for 0.3 m/s (> 0.22 m/s):
                       the ISMC and Kanayama laws shape to the limits (as the preset),
                       the others are clipped by the wheels
=====================  ===============================================================

The **tuning set** (:func:`tuning_cases`) is disjoint: a circle R = 1.5 m at ω = 0.7 rad/s
and a figure-eight A = 1.5 m at ω = 0.6 rad/s, 50 Hz, a matched sine of other frequencies
(p1 = sin 10t, p3 = 0.5 sin 5t) and seed 1000 — no test scenario, condition or seed.

ROS-free: numpy and the lower layers.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Dict, List, Optional, Tuple

from ismc_controller.core.faults import FaultParams
from ismc_controller.core.parameters import from_mapping
from ismc_controller.system.scenarios import on_path, presets, Scenario
from sim_plant.disturbances import DisturbanceParams, paper_profile

#: Odometry latency of the ``latency`` condition [control periods].
LATENCY_PERIODS = 2
#: σ of the ``noise`` condition's odometry noise: position [m], heading [rad].
NOISE_POSITION, NOISE_HEADING = 0.01, 0.01
#: The shipped path files of the test set.
PATH_FILES = ('paper_circle_timed.csv', 'slalom.csv', 'warehouse.yaml')
#: Where the path files are (the repository's, or the installed share directory's).
PATH_DIRECTORY = 'config/paths'
#: Conditions whose only randomness is the law's (MPPI) get one seed per case.
NOISY_CONDITIONS = ('noise',)
#: Seed of the tuning set (no test case uses it).
TUNING_SEED = 1000


@dataclasses.dataclass(frozen=True)
class Case:
    """One run's situation (without the law): picklable, its scenario built on demand."""

    scenario: str           # a name of :func:`scenario_names` or ``tune_*``
    condition: str          # a name of :data:`CONDITIONS`
    odom_rate: float        # [Hz]
    seed: int
    duration: Optional[float] = None    # [s]; None: the scenario's own

    def build(self) -> Tuple[Scenario, Optional[FaultParams]]:
        """Return the scenario and the odometry faults of this case."""
        return build_case(self)


def _circle_base() -> Scenario:
    return presets()['paper_b'].replace(controller={'mode': 'ismc'},
                                        disturbance={'mode': 'none'})


def base_scenario(name: str) -> Scenario:
    """
    Return a scenario of the test or tuning set, undisturbed, ISMC's table at 200 Hz.

    :param name: ``circle``, ``figure_eight``, ``small_circle``, ``path_<stem>``,
        ``tune_circle`` or ``tune_figure_eight``.
    :return: the scenario.
    :raises ValueError: for an unknown name.
    """
    circle = _circle_base()
    if name == 'circle':
        return dataclasses.replace(circle, name=name)
    if name == 'figure_eight':
        return dataclasses.replace(circle.replace(
            trajectory={'kind': 'figure_eight', 'amplitude': 2.0, 'angular_frequency': 0.5},
            plant={'initial_x': 0.0, 'initial_y': -0.3, 'initial_theta': 0.0,
                   'duration': 14.0}), name=name)
    if name == 'tune_circle':
        return dataclasses.replace(circle.replace(
            trajectory={'radius': 1.5, 'angular_frequency': 0.7},
            plant={'initial_x': 1.5, 'initial_y': -0.4, 'initial_theta': 1.2,
                   'duration': 8.0}), name=name)
    if name == 'tune_figure_eight':
        return dataclasses.replace(circle.replace(
            trajectory={'kind': 'figure_eight', 'amplitude': 1.5, 'angular_frequency': 0.6},
            plant={'initial_x': 0.2, 'initial_y': 0.2, 'initial_theta': 0.3,
                   'duration': 10.0}), name=name)
    if name == 'small_circle':
        return dataclasses.replace(presets()['diff_drive_limits'], name=name)
    if name.startswith('path_'):
        stem = name[len('path_'):]
        for file in PATH_FILES:
            if file.rsplit('.', 1)[0] == stem:
                return on_path(f'{PATH_DIRECTORY}/{file}', circle, name=name)
    raise ValueError(f'unknown shoot-out scenario {name!r}')


def scenario_names() -> List[str]:
    """Return the test set's scenarios (``small_circle`` aside: its condition's own)."""
    return ['circle', 'figure_eight'] + \
        [f'path_{file.rsplit(".", 1)[0]}' for file in PATH_FILES]


def _disturbance(condition: str, duration: float) -> Dict[str, object]:
    if condition == 'matched_sine':
        return dataclasses.asdict(paper_profile('matched'))
    if condition == 'matched_bias_step':
        step = round(0.4 * duration, 3)
        return {'mode': 'matched', 'p1_bias': 0.3, 'p1_step_time': step, 'p1_step_value': 0.7,
                'p3_bias': 0.3, 'p3_step_time': step, 'p3_step_value': -0.6}
    if condition == 'unmatched':
        return {'mode': 'unmatched', 'p2_bias': 0.1, 'p2_sine_amplitude': 1.0,
                'p2_sine_frequency': 20.0}
    if condition == 'tune_matched':
        return {'mode': 'matched', 'p1_sine_amplitude': 1.0, 'p1_sine_frequency': 10.0,
                'p3_sine_amplitude': 0.5, 'p3_sine_frequency': 5.0}
    return {'mode': 'none'}


#: Condition name → one line (the docs page's legend).
CONDITIONS = {
    'ideal': 'no disturbance, perfect odometry',
    'latency': f'odometry {LATENCY_PERIODS} control periods late',
    'noise': f'odometry noise σ = {NOISE_POSITION} m, {NOISE_HEADING} rad',
    'encoder_slip': 'wheel slip and skid (46), encoder odometry (diff_drive_slip)',
    'matched_sine': 'matched p1 = 2 sin 20t, p3 = 0.8 sin 8t',
    'matched_bias_step': 'matched bias and step on p1, p3',
    'unmatched': 'lateral slip p2 = 0.1 + sin 20t',
    'small_base_limits': 'small base wheel limits, 0.3 m/s asked (0.22 m/s possible)',
    'tune_matched': 'tuning set: matched p1 = sin 10t, p3 = 0.5 sin 5t',
}


def build_case(case: Case) -> Tuple[Scenario, Optional[FaultParams]]:
    """
    Return the scenario and the odometry faults of a case (module docstring).

    :param case: the case.
    :return: (scenario, faults or None).
    :raises ValueError: for an unknown condition or scenario.
    """
    if case.condition not in CONDITIONS:
        raise ValueError(f'unknown condition {case.condition!r}; known: {", ".join(CONDITIONS)}')
    scenario = base_scenario(case.scenario)
    plant = {'odom_rate': float(case.odom_rate)}
    if case.duration is not None:
        plant['duration'] = float(case.duration)
    scenario = scenario.replace(plant=plant)
    faults = None
    if case.condition == 'encoder_slip':
        slip = presets()['diff_drive_slip']
        scenario = scenario.replace(wheels=dataclasses.asdict(slip.wheels),
                                    controller={key: getattr(slip.controller, key) for key in
                                                ('wheel_radius', 'wheel_separation',
                                                 'wheel_speed_max',
                                                 'wheel_acceleration_max')})
        disturbance = dataclasses.asdict(paper_profile('both'))
    else:
        disturbance = _disturbance(case.condition, scenario.plant.duration)
    disturbance['seed'] = int(case.seed)
    scenario = dataclasses.replace(scenario, disturbance=from_mapping(
        DisturbanceParams, disturbance, what='disturbance profile'))
    if case.condition == 'latency':
        faults = FaultParams(seed=int(case.seed), odom_delay=LATENCY_PERIODS)
    elif case.condition == 'noise':
        faults = FaultParams(seed=int(case.seed), position_noise=NOISE_POSITION,
                             heading_noise=NOISE_HEADING)
    return dataclasses.replace(scenario, name=f'{case.scenario}/{case.condition}'), faults


#: Rates of the rate conditions [Hz] (what bases publish: 20, 50 = diff_drive_controller's
#: default, and the paper's 200).
RATES = (20.0, 50.0, 200.0)


def test_cases(quick: bool, seeds: int = 3) -> List[Case]:
    """
    Return the test set.

    Full: every scenario under ``ideal`` at 20, 50 and 200 Hz; ``latency`` and ``noise`` at
    50 Hz; ``encoder_slip`` and the disturbances at 50 and 200 Hz (the paths, minutes long,
    at 50 Hz only); ``small_base_limits`` at 50 Hz; the ``noise`` condition with ``seeds``
    seeds.  Quick: the circle (5 s) under every condition at one rate each (the
    disturbances at 200 Hz, ``matched_sine`` also at 50 Hz), the figure-eight (6 s) and the
    timed paper circle path (its 8.3 s) ideal at 50 Hz, the small base for 8 s; one seed.

    :param quick: the quick pass.
    :param seeds: the noise condition's seed count (full set).
    :return: the cases, in a fixed order.
    """
    if quick:
        circle = [('ideal', 200.0), ('ideal', 50.0), ('ideal', 20.0), ('latency', 50.0),
                  ('noise', 50.0), ('encoder_slip', 200.0), ('matched_sine', 200.0),
                  ('matched_sine', 50.0), ('matched_bias_step', 200.0), ('unmatched', 200.0)]
        cases = [Case('circle', condition, rate, 0, 5.0) for condition, rate in circle]
        cases += [Case('figure_eight', 'ideal', 50.0, 0, 6.0),
                  Case('path_paper_circle_timed', 'ideal', 50.0, 0),
                  Case('small_circle', 'small_base_limits', 50.0, 0, 8.0)]
        return cases
    cases = []
    for scenario in scenario_names():
        on_path = scenario.startswith('path_')
        rates = (50.0,) if on_path else (50.0, 200.0)
        for rate in RATES:
            cases.append(Case(scenario, 'ideal', rate, 0))
        cases.append(Case(scenario, 'latency', 50.0, 0))
        cases += [Case(scenario, 'noise', 50.0, seed) for seed in range(seeds)]
        for condition in ('encoder_slip', 'matched_sine', 'matched_bias_step', 'unmatched'):
            cases += [Case(scenario, condition, rate, 0) for rate in rates]
    cases.append(Case('small_circle', 'small_base_limits', 50.0, 0))
    return cases


def tuning_cases(quick: bool) -> List[Case]:
    """
    Return the tuning set (module docstring): disjoint from :func:`test_cases`.

    :param quick: shorter runs (5 s) for the quick pass.
    :return: the cases.
    """
    duration = 5.0 if quick else None
    return [Case('tune_circle', 'tune_matched', 50.0, TUNING_SEED, duration),
            Case('tune_figure_eight', 'tune_matched', 50.0, TUNING_SEED, duration)]


def transient(case: Case, duration: float) -> float:
    """
    Return when a run's metrics window starts [s]: after the approach from the offset start.

    :param case: the case (a path starts on its path: 0).
    :param duration: the run's length [s].
    :return: min(3 s, 30 % of the run) off a path, else 0.
    """
    if case.scenario.startswith('path_'):
        return 0.0
    return min(3.0, 0.3 * duration) if math.isfinite(duration) else 3.0
