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
The kill-gap experiment (issue 25, part 3): survivors' gaps from their stamps.

ROS-free: :func:`~ismc_controller.faults.gaps.largest_gap` on hand-made stamps, and the rows of
:mod:`ismc_controller.faults.kill_gaps` on a synthetic experiment — held on a loop that keeps
its period, failed by a survivor that stalls after a kill or stops, by a victim that did not
come back, by a traceback.  Over DDS (``make test-extended``): one kill of each victim, all
rows held; ``make kill-gaps`` runs the 20 kills each.
"""

import dataclasses

from ismc_controller.faults import kill_gaps as kg
from ismc_controller.faults.gaps import GAP_PERIODS, largest_gap, window_gaps
from ismc_controller.system import contract
import pytest

PERIOD_NS = 10_000_000   # 100 Hz


def test_largest_gap_counts_the_window_edges_and_each_stamp_once():
    stamps = [10, 20, 20, 30, 70, 80]
    assert largest_gap(stamps, 0, 100) == pytest.approx((40e-9, 30))
    # 15→20, 20→30, 30→35
    assert largest_gap(stamps, 15, 35) == pytest.approx((10e-9, 20))
    # Nothing at all: the whole window.
    assert largest_gap([], 0, 50) == pytest.approx((50e-9, 0))
    # Stopped for good: to the end.
    assert largest_gap(stamps, 75, 200) == pytest.approx((120e-9, 80))
    with pytest.raises(ValueError, match='empty window'):
        largest_gap(stamps, 5, 5)
    assert window_gaps(sorted(stamps), [25, 75], 0.0, 1e-8) == pytest.approx([5e-9, 5e-9])


def _series(count, value=(0.0, 0.0, 0.0), start_ns=0):
    return [(start_ns * 1e-9 + k * 0.01, start_ns + k * PERIOD_NS, value) for k in range(count)]


def _experiment(victims=('ismc_controller', 'subscriber'), kills=2):
    """Return a clean synthetic experiment: 20 s at 100 Hz, kills every 4 s from 4 s on."""
    data = {topic: _series(2000) for topic in (contract.ODOM, contract.REFERENCE,
                                               contract.CMD_VEL)}
    records, at = [], 4.0
    for victim in victims:
        for index in range(1, kills + 1):
            records.append(kg.Kill(victim, index, int(at * 1e9), at, up_after_s=1.0))
            at += 4.0
    return kg.GapRun(data, records, kills, tuple(victims), 0.01, [], {})


def _held(result):
    return {(row.level, row.metric): row.held for row in kg.rows(result)}


def test_rows_hold_on_a_loop_that_keeps_its_period():
    result = _experiment()
    held = _held(result)
    assert all(held.values()), held
    metrics = {metric for _, metric in held}
    # The controller is no survivor of its own kill; every survivor has both gaps.
    assert ('ismc_controller SIGKILLed 2x', 'ismc_controller_stamp_gap_s') not in held
    assert ('subscriber SIGKILLed 2x', 'ismc_controller_stamp_gap_s') in held
    assert {'kills', 'node_tracebacks', 'sim_plant_stamp_gap_s',
            'reference_publisher_arrival_gap_s'} <= metrics
    assert kg.floor(result) == {name: 0.01 for name in kg.SURVIVORS}


def test_a_survivor_that_stalls_after_a_kill_fails_its_row_and_only_it():
    result = _experiment()
    kill = result.kills[2].killed_ns                          # the subscriber's first kill
    odom = result.data[contract.ODOM]
    # A hole one period beyond the bound after the kill fails; the bound itself holds.
    for periods, expected in ((GAP_PERIODS + 1, False), (GAP_PERIODS, True)):
        hole = [x for x in odom if not kill < x[1] < kill + periods * PERIOD_NS]
        held = _held(result.with_data(contract.ODOM, hole))
        assert held[('subscriber SIGKILLed 2x', 'sim_plant_stamp_gap_s')] is expected
        assert held[('ismc_controller SIGKILLed 2x', 'sim_plant_stamp_gap_s')]
    # A reference publisher that never publishes again fails at every later kill.
    stopped = [x for x in result.data[contract.REFERENCE] if x[1] <= kill]
    assert not _held(result.with_data(contract.REFERENCE, stopped))[
        ('subscriber SIGKILLed 2x', 'reference_publisher_stamp_gap_s')]
    # The same hole seen only by the observer (stamps intact, arrivals late) is reported,
    # not failed: the stamps are the publisher's.
    late = [(a + 1.0 if kill < s < kill + 50 * PERIOD_NS else a, s, v) for a, s, v in odom]
    rows = {(r.level, r.metric): r for r in kg.rows(result.with_data(contract.ODOM, late))}
    assert rows[('subscriber SIGKILLed 2x', 'sim_plant_arrival_gap_s')].value >= 0.49
    assert rows[('subscriber SIGKILLed 2x', 'sim_plant_stamp_gap_s')].held


def test_a_victim_that_did_not_come_back_or_a_traceback_fails():
    result = _experiment()
    result.kills[1].up_after_s = None
    assert not _held(result)[('ismc_controller SIGKILLed 2x', 'kills')]
    assert not _held(dataclasses.replace(_experiment(), tracebacks={'recorder_3': 1}))[
        ('all victims', 'node_tracebacks')]
    assert not _held(dataclasses.replace(_experiment(), failures=['bridge not up']))[
        ('all victims', 'node_tracebacks')]
    with pytest.raises(ValueError, match='unknown victim'):
        kg.run(None, victims=['plant'])


@pytest.mark.ros
@pytest.mark.extended
def test_one_kill_of_each_victim_leaves_the_survivors_publishing(tmp_path):
    pytest.importorskip('rclpy')
    result = kg.run(tmp_path, kills=1)
    rows = kg.rows(result)
    from ismc_controller.faults.rows import table
    assert all(row.held for row in rows), '\n' + table(rows)
    assert [k.victim for k in result.kills] == list(kg.VICTIMS)
