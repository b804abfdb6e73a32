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
Process tier: process faults (issue 9) — nodes killed, restarted, stopped mid-run over DDS.

The scenarios and their bounds are :mod:`ismc_controller.faults.process_faults`'s.  Each test
runs one scenario once and asserts that every row held; then it damages the observed data
the way a wrong node would have left it (a robot still moving after the stop, a surface that
did not start at zero, a command beyond the limits, a lost chunk, a traceback) and asserts
that the bound concerned fails — the rows are computed from the data, not constants.
``make robustness`` runs all four; this file runs the controller restart over DDS (real
time, the most telling of them; about 30 s here); the plant restart, the reference stop and
the recorder kill (60 s more; a killed recorder's bag is also ``test_recording.py``'s) run
in ``make robustness``, and their bounds are checked here on the data of synthetic runs,
without ROS.
"""

import dataclasses
import math
import warnings

from ismc_controller.faults import process_faults as pf
from ismc_controller.launch import runner as launch
from ismc_controller.system import contract
import pytest


def _held(rows):
    return {row.metric: row.held for row in rows}


def _assert_all_held(rows):
    from ismc_controller.faults.rows import table
    assert rows and all(row.held for row in rows), '\n' + table(rows)


def _fails(evaluate, observed, metric):
    """Assert that the rows of ``observed`` have ``metric`` and that it does not hold."""
    held = _held(evaluate(observed))
    assert metric in held, held
    assert not held[metric], held


def _replace_values(series, select, value):
    """Return ``series`` with the value of every sample ``select(sample)`` set to ``value``."""
    return [(arrival, stamp, value if select((arrival, stamp, old)) else old)
            for arrival, stamp, old in series]


def _common_damage(evaluate, observed):
    """Damage what every scenario bounds (tracebacks, limits): assert that each bound fails."""
    _fails(evaluate, dataclasses.replace(observed, tracebacks={'ismc_controller': 1}),
           'node_tracebacks')
    _fails(evaluate, dataclasses.replace(observed, failures=['the plant did not finish']),
           'node_tracebacks')
    commands = observed.data[contract.CMD_VEL]
    arrival, stamp, _ = commands[len(commands) // 2]
    v_max = observed.scenario.controller.v_max
    for bad in ((1.01 * v_max, 0.0), (math.nan, 0.0)):
        damaged = observed.with_data(contract.CMD_VEL, commands + [(arrival, stamp, bad)])
        _fails(evaluate, damaged, 'max_abs_command')


# ---------------------------------------------------------------------------- over DDS
@pytest.mark.ros
def test_a_controller_killed_mid_run_stops_the_robot_and_a_new_one_tracks_from_s0(tmp_path):
    pytest.importorskip('rclpy')
    observed = pf.run_controller_restart(tmp_path)
    rows = pf.controller_restart_rows(observed)
    failed = [row for row in rows if not row.held]
    if failed and all(row.metric in ('surface_at_restart', 'stop_delay_s')
                      and 'observed: False' in row.bound for row in failed):
        # Not a wrong value: what the bound judges never reached the observer (this process,
        # the normal scheduler).  surface_at_restart: it matched the new controller's writer
        # after that controller's first step (once under the whole suite's load; alone 3 of
        # 3).  stop_delay_s: no tick of the plant from the kill + the stop bound on arrived
        # before the restart, though the observer is spun up to DRAIN_LIMIT for one (3 whole
        # suites of about 10, each with 0 ticks; alone 17 of 17 held, with and without CPU
        # burners, and in one run of the test files l* to p*).  One more run, the first's
        # table kept as a warning; a value the observer saw is never retried.
        from ismc_controller.faults.rows import table
        warnings.warn(UserWarning('controller restart: the first run did not observe what '
                                  'it judges; run again. First run:\n' + table(rows)))
        (tmp_path / 'again').mkdir()
        observed = pf.run_controller_restart(tmp_path / 'again')
        rows = pf.controller_restart_rows(observed)
    _assert_all_held(rows)
    assert observed.scenario.plant_node.cmd_timeout == 0.5  # the default, as a base has
    killed, restarted = observed.marks['killed_ns'], observed.marks['restarted']
    restarted_ns = observed.marks['restarted_ns']
    applied = observed.data[contract.APPLIED_CMD]
    # The plant kept driving on the last command for a while, then stopped: a robot moving
    # once more before the new controller started fails the stop bound; so does one that
    # never stopped (cmd_timeout off).
    late = [s for _, s, v in applied if killed <= s < restarted_ns and v == pf.ZERO]
    assert late, 'the plant never came to rest'
    _fails(pf.controller_restart_rows, observed.with_data(
        contract.APPLIED_CMD, _replace_values(applied, lambda x: x[1] == late[-1], (0.3, 0.0))),
        'stop_delay_s')
    _fails(pf.controller_restart_rows, observed.with_data(
        contract.APPLIED_CMD, _replace_values(applied, lambda x: killed <= x[1] < restarted_ns,
                                              (0.3, 0.0))), 'stop_delay_s')
    # No tick left to judge from the kill + the stop bound on: it fails, and says it was not
    # observed (what the retry above keys on); a wrong tick is not "not observed".
    bound_ns = killed + int((0.5 + 3 / pf.RATE + pf.STOP_MARGIN) * 1e9)
    unseen = observed.with_data(contract.APPLIED_CMD,
                                [x for x in applied if not bound_ns <= x[1] < restarted_ns])
    _fails(pf.controller_restart_rows, unseen, 'stop_delay_s')
    reasons = {row.metric: row.bound for row in pf.controller_restart_rows(unseen)}
    assert 'observed: False' in reasons['stop_delay_s'], reasons
    moving = observed.with_data(contract.APPLIED_CMD, _replace_values(
        applied, lambda x: x[1] == late[-1], (0.3, 0.0)))
    reasons = {row.metric: row.bound for row in pf.controller_restart_rows(moving)}
    assert 'observed: False' not in reasons['stop_delay_s'], reasons
    # The first surface of the new controller not zero, or not its first step (the observer
    # missed it), the error not converging: each fails.
    surfaces = observed.data[contract.SLIDING_SURFACE]
    first = next(i for i, s in enumerate(surfaces) if s[0] >= restarted)
    damaged = list(surfaces)
    damaged[first] = (surfaces[first][0], surfaces[first][1], (1e-6, 0.0, 0.0))
    _fails(pf.controller_restart_rows, observed.with_data(contract.SLIDING_SURFACE, damaged),
           'surface_at_restart')
    _fails(pf.controller_restart_rows, observed.with_data(
        contract.SLIDING_SURFACE, surfaces[:first] + surfaces[first + 2:]), 'surface_at_restart')
    errors = observed.data[contract.TRACKING_ERROR]
    first_error = next(e for e in errors if e[0] >= restarted)
    _fails(pf.controller_restart_rows, observed.with_data(
        contract.TRACKING_ERROR, [e if e[0] < restarted else (e[0], e[1], first_error[2])
                                  for e in errors]), 'final_error_mm')
    _common_damage(pf.controller_restart_rows, observed)
    _survivor_gap_damage(pf.controller_restart_rows, observed,
                         (contract.ODOM, contract.REFERENCE))


# ------------------------------------------------------------ the others, on synthetic runs
PERIOD_NS = int(1e9 / pf.RATE)


def _series(start, count, stamp0, value, step=PERIOD_NS):
    """Return ``count`` samples arriving from ``start`` s on, stamped from ``stamp0`` on."""
    return [(start + k * step * 1e-9, stamp0 + k * step, value(k) if callable(value) else value)
            for k in range(count)]


def _synthetic(fault, lockstep, data, marks, level='synthetic'):
    scenario = launch.prepare(pf.scenario(3.0 if lockstep else 4.0), lockstep, 2)
    topics = (contract.ODOM, contract.REFERENCE, contract.CMD_VEL, contract.APPLIED_CMD,
              contract.SLIDING_SURFACE, contract.TRACKING_ERROR, contract.DIAGNOSTICS)
    return pf.Observed(fault, level, scenario, {t: data.get(t, []) for t in topics}, [], {},
                       marks)


def _plant_restart_run():
    """Return a plant restart as it should go: the second run gives a clean run's commands."""
    from ismc_controller.core.faults import FaultParams
    from ismc_controller.system.fault_simulation import simulate_faults
    scenario = launch.prepare(pf.scenario(3.0), True, 2)
    clean = simulate_faults(scenario, FaultParams(), keep_series=True).applied
    first = _series(0.0, 151, 0, lambda k: clean[k])         # up to the kill at 1.5 s
    second = _series(10.0, len(clean), 0, lambda k: clean[k])
    return _synthetic('plant_restart', True, {contract.CMD_VEL: first + second},
                      {'killed_ns': 0, 'restarted': 5.0, 'jumps_logged': (1, 1)})


def test_plant_restart_bounds_hold_on_a_clean_rerun_and_fail_on_a_wrong_one():
    observed = _plant_restart_run()
    _assert_all_held(pf.plant_restart_rows(observed))
    commands = observed.data[contract.CMD_VEL]
    # A law not reset at the jump answers differently: one step 1e-6 off fails; so does a
    # step missing, and a jump not logged or logged twice.
    index = len(commands) - 50
    arrival, stamp, (v, w) = commands[index]
    damaged = list(commands)
    damaged[index] = (arrival, stamp, (v + 1e-6, w))
    _fails(pf.plant_restart_rows, observed.with_data(contract.CMD_VEL, damaged),
           'max_abs_command_difference')
    _fails(pf.plant_restart_rows, observed.with_data(contract.CMD_VEL, commands[:-1]),
           'max_abs_command_difference')
    for jumps in ((0, 1), (1, 0), (2, 1)):
        _fails(pf.plant_restart_rows, observed.with_marks(jumps_logged=jumps),
               'jump_logged_controller_reference')
    _common_damage(pf.plant_restart_rows, observed)


def _reference_stop_run():
    """Return a reference stop as it should go: zero 0.52 s after the last reference."""
    stop = 200                                   # the last reference: step 200 (t = 2 s)
    references = _series(0.0, stop + 1, 0, (0.0, 0.0, 0.0))
    zero_at = stop + 52                          # reference_timeout 0.5 s + 2 periods
    commands = _series(0.0, 400, 0, lambda k: (1.0, 0.5) if k < zero_at else pf.ZERO)
    diagnostics = [(3.0, 0, [('ismc_controller: control', 1, 'no fresh reference: holding the '
                              'robot', {'reference_stale_events': '1'})])]
    odometry = _series(0.0, 400, 0, (0.0, 0.0, 0.0))
    return _synthetic('reference_stop', False, {
        contract.ODOM: odometry, contract.REFERENCE: references, contract.CMD_VEL: commands,
        contract.DIAGNOSTICS: diagnostics}, {'killed_ns': stop * PERIOD_NS, 'killed': 2.0})


def test_reference_stop_bounds_hold_on_a_safe_stop_and_fail_on_an_unsafe_one():
    observed = _reference_stop_run()
    rows = pf.reference_stop_rows(observed)
    _assert_all_held(rows)
    assert {row.metric for row in rows} == {'node_tracebacks', 'zero_command_after_s',
                                            'diagnostics_reference_stale_events',
                                            'max_abs_command', 'survivor_max_gap_s'}
    commands = observed.data[contract.CMD_VEL]
    # Still moving 0.7 s after the last reference, moving once while held, never stopping:
    # each fails the stop bound.
    for select in (lambda x: 2.5e9 <= x[1] < 2.7e9, lambda x: x[1] == 3.5e9,
                   lambda x: True):
        _fails(pf.reference_stop_rows, observed.with_data(
            contract.CMD_VEL, _replace_values(commands, select, (1.0, 0.5))),
            'zero_command_after_s')
    _fails(pf.reference_stop_rows, observed.with_data(contract.DIAGNOSTICS, []),
           'diagnostics_reference_stale_events')
    ok = [(3.0, 0, [('ismc_controller: control', 0, 'tracking',
                     {'reference_stale_events': '0'})])]
    _fails(pf.reference_stop_rows, observed.with_data(contract.DIAGNOSTICS, ok),
           'diagnostics_reference_stale_events')
    _common_damage(pf.reference_stop_rows, observed)
    _survivor_gap_damage(pf.reference_stop_rows, observed, (contract.ODOM, contract.CMD_VEL))


def _survivor_gap_damage(evaluate, observed, topics):
    """Assert that a survivor stopped beyond the bound after the kill, or for good, fails."""
    from ismc_controller.faults.gaps import GAP_PERIODS
    killed = observed.marks['killed_ns']
    for topic in topics:
        series = observed.data[topic]
        for hole in ((killed, killed + (GAP_PERIODS + 1) * PERIOD_NS), (killed, float('inf'))):
            damaged = [x for x in series if not hole[0] < x[1] <= hole[1]]
            _fails(evaluate, observed.with_data(topic, damaged), 'survivor_max_gap_s')
    # A gap of GAP_PERIODS - 2 periods (a real run's jitter on top stays within the bound)
    # holds: the row is no stricter than its bound.
    topic = topics[0]
    held = [x for x in observed.data[topic]
            if not killed < x[1] < killed + (GAP_PERIODS - 2) * PERIOD_NS]
    assert _held(evaluate(observed.with_data(topic, held)))['survivor_max_gap_s']


def test_every_scenario_has_its_rows_and_a_failed_start_fails():
    # A scenario that could not run (nothing seen, the plant never finished) gives its
    # traceback row, not held, and no other: never a row that holds for want of data.
    assert set(pf.SCENARIOS) == {'controller_restart', 'plant_restart', 'reference_stop',
                                 'recorder_kill'}
    for name, (_, evaluate) in pf.SCENARIOS.items():
        observed = dataclasses.replace(_synthetic(name, False, {}, {}),
                                       failures=['the controller was not seen'])
        rows = evaluate(observed)
        assert [(row.metric, row.held) for row in rows] == [('node_tracebacks', False)]


def _recorder_kill_run():
    """Return a recorder kill as it should go: the bag ends 0.3 s before the kill."""
    odometry = _series(0.0, 300, 0, (0.0, 0.0, 0.0))         # kill at 3 s
    recovered = [stamp for _, stamp, _ in odometry[:270]]     # the last 30 in the lost chunk
    return _synthetic('recorder_kill', False, {
        contract.ODOM: odometry, contract.REFERENCE: _series(0.0, 300, 0, (0.0, 0.0, 0.0)),
        contract.CMD_VEL: _series(0.0, 300, 0, (0.0, 0.0))},
                      {'killed_ns': 300 * PERIOD_NS, 'flush_period': 0.5, 'readable': False,
                       'recovered': recovered, 'messages_recovered': 2000})


def test_recorder_kill_bounds_hold_for_a_lost_chunk_and_fail_beyond_it():
    observed = _recorder_kill_run()
    _assert_all_held(pf.recorder_kill_rows(observed))
    recovered = observed.marks['recovered']
    seen = [stamp for _, stamp, _ in observed.data[contract.ODOM]]
    bound = int(pf.RATE * observed.marks['flush_period']) + pf.CHUNK_SLACK
    # A gap in the recovered odometry, more than the chunk in flight lost (cut from the
    # observer's series: one message more than the bound), nothing recovered, a bag
    # readable as it is (the recorder finished it: not a kill): each fails.
    _fails(pf.recorder_kill_rows, observed.with_marks(
        recovered=recovered[:100] + recovered[101:]), 'odom_messages_lost')
    cut = seen[-bound - 2]
    _fails(pf.recorder_kill_rows, observed.with_marks(
        recovered=[s for s in recovered if s <= cut]), 'odom_messages_lost')
    _fails(pf.recorder_kill_rows, observed.with_marks(recovered=[]), 'odom_messages_lost')
    _fails(pf.recorder_kill_rows, observed.with_marks(readable=True),
           'bag_unreadable_until_recovered')
    _fails(pf.recorder_kill_rows, observed.with_marks(messages_recovered=0),
           'bag_unreadable_until_recovered')
    _fails(pf.recorder_kill_rows, dataclasses.replace(observed, tracebacks={'recorder': 1}),
           'node_tracebacks')
    _survivor_gap_damage(pf.recorder_kill_rows, observed.with_marks(
        killed_ns=200 * PERIOD_NS), (contract.ODOM, contract.REFERENCE, contract.CMD_VEL))
