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
No false alarm: the paper's presets stepped through the sliding health for 10 minutes.

The ROS-free scalar loop of each preset (cases (a)–(c) of the paper and the package's (d),
undisturbed, and (e)), its series stepped through the core's
:class:`~ismc_controller.core.sliding_health.SlidingHealth` as the controller's health tap
steps it (:func:`ismc_controller.bag.check.health.health_series`, the offline path, equal to
the online one to 1e-9: ``test_report_health.py``).  A preset whose law slides (ISMC: (b),
(c)) or that has nothing to reject ((d)) must stay OK for all of it; under the nominal law
with a matched disturbance ((a), (e)) nothing keeps s on the surface, so the on-surface share
falls and ERROR is the true alarm — but r, the disturbance's share of an ISMC gain's reach,
must stay below WARN (‖(2, 0.8)‖/3 = 0.72 at most).

600 s at 200 Hz is 120 001 steps per preset, about a minute each on the 2-core development
machine: ``@pytest.mark.extended``; the default suite runs 60 s of (b) and (d).
"""

import time

from ismc_controller.bag.check.health import health_series
from ismc_controller.core.sliding_health import HealthLevel
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import pytest

#: Presets whose law slides or that have nothing to reject: OK throughout.
QUIET = ('paper_b', 'paper_c', 'paper_d')
#: Nominal law under a matched disturbance: s leaves the surface (a true ERROR), r stays low.
UNREJECTED = ('paper_a', 'paper_e')


def soak(name, duration):
    """
    Run a preset for ``duration`` and step its series through the health.

    :return: (the health figures, the health series, seconds it took).
    """
    start = time.monotonic()
    scenario = presets()[name].replace(plant={'duration': duration})
    result = simulate(scenario)
    gain = (scenario.controller.m1, scenario.controller.m2)
    health = health_series(result.t, result.s, result.qe, result.udisc, gain,
                           scenario.sliding_health)
    return health.figures(), health, time.monotonic() - start


def check(name, figures, health):
    params = health.params
    assert health.t[-1] > 0.0
    if name in QUIET:
        assert figures['health_max_level'] == 'OK', (name, health.intervals[:3])
        assert figures['health_max_ratio'] < params.warn_ratio
        assert figures['health_min_on_surface'] >= params.warn_share
    else:
        assert figures['health_max_ratio'] < params.warn_ratio, name
        assert int(health.level.max()) == HealthLevel.ERROR
        assert all('sliding lost' in i.reason or 'on the surface' in i.reason
                   for i in health.intervals), name


# (b) under its disturbance is make test-extended's (2.8 s): test_guard runs the paper's
# presets over DDS without an alarm; the undisturbed loop stays here.
@pytest.mark.parametrize('name', (pytest.param('paper_b', marks=pytest.mark.extended),
                                  'paper_d'))
def test_a_minute_of_the_paper_cases_raises_no_false_alarm(name):
    figures, health, _ = soak(name, 60.0)
    check(name, figures, health)


@pytest.mark.extended
@pytest.mark.timeout(1800)
@pytest.mark.parametrize('name', QUIET + UNREJECTED)
def test_ten_minutes_of_the_paper_cases_raise_no_false_alarm(name):
    figures, health, seconds = soak(name, 600.0)
    print(f'{name}: max r {figures["health_max_ratio"]:.4f} at '
          f't = {figures["health_max_ratio_time"]:.2f} s, lowest on-surface share '
          f'{figures["health_min_on_surface"]:.4f}, worst {figures["health_max_level"]}, '
          f'{seconds:.1f} s')
    check(name, figures, health)
