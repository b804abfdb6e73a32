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
The sliding health in ``ismc_check``'s report: r over time, the WARN/ERROR intervals, the margin.

On the committed bags (made before the controller published ``ismc/disturbance_estimate``:
the health is computed offline from their internals) and on bags written here from the
ROS-free simulation of case (b) with a ramp on p1 through M, as the nodes publish (the loop's
CDR bytes of :mod:`ismc_controller.ros.wire`, no rclpy, no DDS), with the estimate the
core's :class:`SlidingHealth` gives at each step (what the controller's health tap publishes)
or without it.  The health of a bag is checked against an independent reading: the
simulation's own series stepped through the core.
"""

import math
import pathlib
import re

from ismc_controller.bag.check import check_bag
from ismc_controller.bag.check.health import level_intervals
from ismc_controller.bag.check.html import health_section, render, verdict_text
from ismc_controller.bag.qos import QosProfile
from ismc_controller.bag.writer import BagWriter
from ismc_controller.core.control_law import IsmcController
from ismc_controller.core.sliding_health import HealthLevel, SlidingHealth, SlidingHealthParams
from ismc_controller.core.timing import period_nanoseconds
from ismc_controller.ros import wire
from ismc_controller.system import contract
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
BAGS = ROOT / 'bags'
#: The spec's bound on max(|s1|, |s2|) (config/specs/paper_b.yaml).
SURFACE_BOUND = 0.03


class HealthTap:
    """The law with the health stepped after it, as the controller node's health tap does."""

    def __init__(self, scenario):
        self.law = IsmcController(scenario.controller)
        self.health = SlidingHealth(scenario.sliding_health)
        self.estimates = []

    def step(self, pose, reference, dt):
        out = self.law.step(pose, reference, dt)
        self.estimates.append(self.health.step(out, self.law.gain, dt).estimate)
        return out

    def reset(self):
        self.law.reset()
        self.health.reset()


def ramp_scenario(duration, rate=0.6, start=1.0):
    """Case (b) with the matched sine off and p1 ramping at ``rate`` from ``start``."""
    return presets()['paper_b'].replace(
        name='health_ramp', description='case (b), p1 ramping through M',
        disturbance={'mode': 'matched', 'p1_sine_amplitude': 0.0, 'p3_sine_amplitude': 0.0,
                     'p1_ramp_rate': rate, 'p1_ramp_time': start},
        plant={'duration': duration})


def write_bag(path, scenario, with_estimate=True):
    """
    Write the run's bag as the nodes and the recorder would (the run's topics per step).

    :return: (the SimulationResult, the per-step estimates (N, 2)).
    """
    tap = HealthTap(scenario)
    result = simulate(scenario, controller=tap)
    period = period_nanoseconds(scenario.plant.odom_rate)
    odom, reference = wire.OdometryWriter('odom', 'base_link'), \
        wire.OdometryWriter('odom', 'reference')
    vector, command = wire.Vector3StampedWriter('base_link'), \
        wire.TwistStampedWriter('base_link')
    topics = [contract.CLOCK, contract.ODOM, contract.REFERENCE, contract.DISTURBANCE,
              contract.SLIDING_SURFACE, contract.TRACKING_ERROR, contract.NOMINAL_CMD,
              contract.SWITCHING_CMD, contract.CMD_VEL]
    if with_estimate:
        topics.append(contract.DISTURBANCE_ESTIMATE)
    full = {name: name if name.startswith('/') else '/' + name for name in topics}
    record = contract.RunRecord.for_run(scenario, True, version='test', commit='').encode()
    with BagWriter(path) as bag:
        bag.add_metadata(contract.RUN_RECORD, record)
        for name in topics:
            bag.add_topic(full[name], contract.TOPICS[name].types[0], [QosProfile()])
        estimates = np.array(tap.estimates)
        for k in range(result.t.size):
            stamp = k * period
            held = result.u[k - 1] if k else (0.0, 0.0)
            messages = [
                (contract.CLOCK, wire.clock(stamp)),
                (contract.ODOM, odom.pack(stamp, *result.q[k], held[0] + result.p[k, 0],
                                          held[1] + result.p[k, 2], result.p[k, 1])),
                (contract.DISTURBANCE, vector.pack(stamp, *result.p[k])),
                (contract.REFERENCE, reference.pack(stamp, *result.qr[k], *result.ur[k])),
                (contract.SLIDING_SURFACE, vector.pack(stamp, *result.s[k])),
                (contract.TRACKING_ERROR, vector.pack(stamp, *result.qe[k])),
                (contract.NOMINAL_CMD, command.pack(stamp, *result.uc[k])),
                (contract.SWITCHING_CMD, command.pack(stamp, *result.udisc[k]))]
            if with_estimate:
                messages.append((contract.DISTURBANCE_ESTIMATE,
                                 vector.pack(stamp, estimates[k, 0], 0.0, estimates[k, 1])))
            messages.append((contract.CMD_VEL, wire.twist(*result.u[k])))
            for name, data in messages:
                bag.write(full[name], data, stamp, stamp)
    return result, estimates


@pytest.fixture(scope='module')
def ramp_bags(tmp_path_factory):
    """Write a ramp that stays under M (thin margin, passes) and one that crosses it."""
    out = tmp_path_factory.mktemp('health')
    bags = {}
    for name, duration, estimate in (('thin', 5.3, True), ('thin_internals', 5.3, False),
                                     ('through', 7.0, True)):
        path = out / f'{name}.mcap'
        result, estimates = write_bag(path, ramp_scenario(duration), estimate)
        bags[name] = (path, result, estimates)
    return bags


# ------------------------------------------------------------------------- committed bags
def test_a_committed_bag_gets_its_health_from_the_internals_and_stays_ok():
    report = check_bag(BAGS / 'paper_b.mcap')
    health = report.health
    assert health is not None and health.source == 'internals'
    peak, when = health.peak()
    # The matched disturbance (46) of case (b): ‖(2, 0.8)‖/3 = 0.72 at most, measured 0.67.
    assert 0.6 < peak < health.params.warn_ratio, peak
    assert health.on_surface.min() > health.params.warn_share
    assert health.intervals == [] and int(health.level.max()) == HealthLevel.OK
    assert verdict_text(report) == 'PASS — as the spec expects'   # no margin to name
    assert report.to_json()['health']['health_max_level'] == 'OK'
    section = '\n'.join(health_section(report))   # the whole page: the ramp's test
    assert 'id="health-chart"' in section and 'no WARN or ERROR interval' in section
    assert '<svg' not in section and '<figure' not in section   # the paper's figures stay
    # the page's only SVG and figures


def test_the_nominal_law_of_case_a_shows_its_lost_surface_as_error_intervals():
    report = check_bag(BAGS / 'paper_a.mcap')
    intervals = report.health.intervals
    assert [i.level for i in intervals][-1] == 'ERROR'
    assert intervals[-1].end == pytest.approx(report.health.t[-1])
    assert 'sliding lost' in intervals[-1].reason
    assert verdict_text(report) == 'FAIL — as the spec expects'   # a failed run: unchanged
    section = '\n'.join(health_section(report))
    table = re.search(r'<table id="health-intervals">.*?</table>', section).group(0)
    assert table.count('<tr>') == len(intervals) + 1
    assert 'nominal law: no switching term acts' in section


# ------------------------------------------------------------------------ the ramp bags
def test_the_published_estimate_is_what_the_report_reads(ramp_bags):
    path, result, estimates = ramp_bags['thin']
    health = check_bag(path, 'paper_b').health
    assert health.source == 'topic'
    np.testing.assert_array_equal(health.estimate, estimates)
    gain = result.scenario.controller
    expected = np.hypot(estimates[:, 0] / gain.m1, estimates[:, 1] / gain.m2)
    np.testing.assert_allclose(health.ratio, expected, rtol=1e-12)
    # p̂1 follows the ramp 0.6 (t − 1) with the lag ρ(τh + dt/2) of the core's docstring.
    late = health.t > 3.0
    lag = 0.6 * (0.02 + 0.0025)
    np.testing.assert_allclose(health.estimate[late, 0], result.p[late, 0] - lag, atol=0.01)


def test_an_old_bag_without_the_estimate_gets_the_same_health_offline(ramp_bags):
    online = check_bag(ramp_bags['thin'][0], 'paper_b').health
    offline = check_bag(ramp_bags['thin_internals'][0], 'paper_b').health
    assert offline.source == 'internals'
    np.testing.assert_allclose(offline.ratio, online.ratio, atol=1e-9)
    np.testing.assert_array_equal(offline.level, online.level)


def test_a_passed_run_near_the_edge_names_its_thin_margin(ramp_bags):
    path, result, _ = ramp_bags['thin']
    report = check_bag(path)     # no shipped spec for this scenario: the invariants only
    assert report.passed, report.verdict
    sigma = np.max(np.abs(result.s), axis=1)
    assert sigma.max() < SURFACE_BOUND                # still sliding: passed
    peak, when = report.health.peak()
    assert 0.8 <= peak < 0.95, peak                   # p1 = 2.58 at the end: r ≈ 0.86
    text = verdict_text(report)
    assert text.startswith(f'PASS, thin margin: r reached {peak:.2f} (WARN ≥ 0.8) at '
                           f't = {when:.2f} s'), text
    page = render(report)
    assert text in page and page.index('id="verdict"') < page.index('id="health"')
    assert page.count('<svg') == 4 and page.count('<figure') == 4
    warn = [i for i in report.health.intervals if i.level == 'WARN']
    assert len(warn) == 1 and warn[0].end == pytest.approx(report.health.t[-1])
    assert warn[0].peak_ratio == pytest.approx(peak)
    # It starts where r first reaches 0.8: p̂1 = 2.4, 0.6 (t − 1) = 2.4 + lag → t ≈ 5.02 s.
    assert warn[0].start == pytest.approx(5.0 + 0.0225, abs=0.02)
    row = re.search(r'<table id="health-intervals">.*?</table>', page).group(0)
    assert f'{warn[0].start:.3f}' in row and f'{peak:.3f}' in row


def test_a_ramp_through_m_warns_before_sliding_is_lost(ramp_bags):
    path, result, _ = ramp_bags['through']
    report = check_bag(path, 'paper_b')
    health = report.health
    sigma = np.max(np.abs(result.s), axis=1)
    crossed = result.t[np.argmax(sigma > SURFACE_BOUND)]
    assert sigma.max() > SURFACE_BOUND and not report.passed
    first_warn = health.t[np.argmax(health.level >= HealthLevel.WARN)]
    first_error = health.t[np.argmax(health.level >= HealthLevel.ERROR)]
    # r = 0.8 at p1 = 2.4 (t ≈ 5 s), the surface is lost once p1 passes M = 3 (t ≈ 6 s).
    assert first_warn < first_error < crossed
    assert crossed - first_warn > 0.5, (first_warn, crossed)
    levels = [i.level for i in health.intervals]
    assert levels[:2] == ['WARN', 'ERROR'], levels
    assert verdict_text(report).startswith('FAIL')    # a failed run keeps its verdict line


def test_level_intervals_end_at_the_next_sample_and_carry_their_peak():
    t = np.arange(8) * 0.5
    level = np.array([0, 1, 1, 2, 2, 1, 0, 0])
    ratio = np.array([0.1, 0.85, 0.9, 0.97, 0.96, 0.82, 0.5, 0.4])
    intervals = level_intervals(t, level, ratio, np.ones(8), SlidingHealthParams())
    assert [(i.level, i.start, i.end, i.peak_ratio) for i in intervals] == [
        ('WARN', 0.5, 1.5, 0.9), ('ERROR', 1.5, 2.5, 0.97), ('WARN', 2.5, 3.0, 0.82)]
    assert level_intervals(t, np.zeros(8, dtype=int), ratio, np.ones(8),
                           SlidingHealthParams()) == []
    assert math.isclose(intervals[1].peak_time, 1.5)
