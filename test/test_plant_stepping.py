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
The plant's stepping (sim_plant/stepping.py) and its report (sim_plant/report.py), no ROS.

The physics is a recording stand-in: each test sees exactly which intervals were integrated
with which command, on the explicit times it passed.
"""

import json
import math

import numpy as np
import pytest
from sim_plant import stepping
from sim_plant.disturbances import DisturbanceModel, DisturbanceParams
from sim_plant.report import (FIGURE_TYPES, LatencyFigures, read_report, REPORT_FILE,
                              RunSummary, write_report)
from sim_plant.wheels import initial_state, WheelParams

T = 10_000_000          # [ns] 100 Hz
V = (0.5, 0.1)          # a command (v [m/s], w [rad/s])
W = (0.2, -0.3)


class Physics:
    """Records each integration (command, t0, dt); refuses the ones it is told to."""

    def __init__(self, refuse=()):
        self.calls = []
        self.refuse = set(refuse)

    def __call__(self, command, t0, dt):
        self.calls.append((command, t0, dt))
        return len(self.calls) - 1 not in self.refuse


def lockstep(steps=3, **options):
    physics = Physics(options.pop('refuse', ()))
    machine = stepping.LockStep(T, steps, physics, **options)
    return machine, physics


def started(machine, wall=100.0):
    stamp = machine.start(wall)
    machine.published(wall)
    return stamp


# --------------------------------------------------------------------------------- lock-step
def test_a_command_answers_the_awaited_step_and_advances_it_by_one_period():
    machine, physics = lockstep()
    assert started(machine) == 0
    advance = machine.command(V, None, 100.1)
    assert advance == stepping.Advance(0, V, None, False, T)
    assert physics.calls == [(V, 0.0, 0.01)]
    assert machine.step == 1 and machine.held == V and machine.counters['steps'] == 1
    assert not machine.awaiting      # until step 1 is out
    machine.published(100.2)
    assert machine.command(W, None, 100.3).stamp == 2 * T
    assert physics.calls[-1] == (W, 0.01, 0.01)


def test_a_command_while_no_step_is_awaited_is_ignored_and_counted():
    machine, physics = lockstep()
    assert machine.command(V, None, 1.0) is None          # before the start
    started(machine)
    machine.command(V, None, 100.1)                        # answers step 0
    assert machine.command(W, None, 100.1) is None        # step 1 not yet published
    assert machine.counters['ignored_commands'] == 2
    assert len(physics.calls) == 1 and machine.held == V


def test_stamped_commands_answer_only_the_step_of_their_stamp():
    machine, physics = lockstep(stamped=True)
    started(machine)
    assert machine.command(V, T, 100.1) is None            # a stamp of the future
    assert machine.command(V, -T, 100.1) is None           # a late one
    assert machine.counters['ignored_commands'] == 2 and physics.calls == []
    assert machine.command(W, 0, 100.1).step == 0
    assert physics.calls == [(W, 0.0, 0.01)]


def test_the_run_ends_when_step_n_is_answered_without_integrating_further():
    machine, physics = lockstep(steps=2)
    started(machine, wall=50.0)
    for k in range(2):
        assert not machine.command(V, None, 50.0 + k).finished
        machine.published(50.0 + k)
    last = machine.command(V, None, 53.5)
    assert last.finished and last.step == 2 and last.stamp is None
    assert machine.finished and machine.wall_time == pytest.approx(3.5)
    assert len(physics.calls) == 2 and machine.counters['steps'] == 2


@pytest.mark.parametrize('policy, expected', [('hold', V), ('zero', stepping.ZERO)])
def test_a_step_without_its_command_proceeds_after_the_timeout_with_the_policy_command(
        policy, expected):
    machine, physics = lockstep(lockstep_timeout=0.5, missed_command_policy=policy)
    started(machine)
    machine.command(V, None, 100.0)
    machine.published(200.0)
    assert machine.poll(200.5) is None                     # exactly the timeout: still waits
    advance = machine.poll(200.51)
    assert advance.missed_after == 0.5 and advance.step == 1 and advance.command == expected
    assert physics.calls[-1] == (expected, 0.01, 0.01)
    assert machine.counters['missed_steps'] == 1 and machine.held == expected
    assert machine.poll(300.0) is None                     # step 2 not yet published


def test_step_zero_waits_for_the_start_timeout_not_the_step_timeout():
    machine, _ = lockstep(lockstep_timeout=0.5, start_timeout=5.0)
    started(machine, wall=0.0)
    assert machine.poll(4.9) is None
    assert machine.poll(5.1).missed_after == 5.0


def test_a_refused_command_that_answers_its_step_advances_it_with_the_held_command():
    machine, physics = lockstep()
    started(machine)
    machine.command(V, None, 100.0)
    machine.published(100.0)
    advance = machine.refused(None, 100.1)                 # a Twist: answers the step
    assert advance.command == V and advance.missed_after is None
    assert physics.calls[-1] == (V, 0.01, 0.01)
    assert machine.counters['rejected_commands'] == 1


def test_a_stamped_refused_command_advances_only_with_a_readable_matching_stamp():
    machine, physics = lockstep(stamped=True)
    started(machine)
    assert machine.refused(None, 100.1) is None            # no readable stamp: no step
    assert machine.refused(T, 100.1) is None               # another step's stamp
    assert machine.refused(0, 100.1).step == 0             # NaN stamped t_0: answered
    assert machine.counters['rejected_commands'] == 3 and len(physics.calls) == 1


def test_a_refused_integration_counts_as_rejected_and_holds_zero():
    machine, physics = lockstep(refuse={0})
    started(machine)
    machine.command(V, None, 100.0)
    assert machine.counters['rejected_commands'] == 1 and machine.held == stepping.ZERO
    assert machine.step == 1    # the step still happened: the robot stayed where it was


def test_a_lock_step_summary_has_steps_and_wall_time_only():
    machine, _ = lockstep(steps=1)
    started(machine, wall=10.0)
    machine.command(V, None, 10.0)
    machine.published(10.0)
    machine.command(V, None, 12.0)
    summary = machine.summary()
    assert summary.figures() == {'steps': 1, 'wall_seconds': 2.0}
    assert summary.line() == ('run finished: 1 steps, 0.01 s simulated in 2.00 s wall '
                              '(0.0× real time), 0 missed')


def test_the_start_verdict_waits_then_refuses_lock_step_and_starts_real_time_anyway():
    verdict = stepping.start_verdict
    assert verdict(False, 99.0, 1.0, True) == stepping.START
    assert verdict(True, 0.5, 1.0, True) == stepping.WAIT
    assert verdict(True, 1.0, 1.0, True) == stepping.REFUSE
    assert verdict(True, 1.0, 1.0, False) == stepping.START_ANYWAY


def test_unknown_policies_and_periods_are_refused():
    with pytest.raises(ValueError):
        stepping.LockStep(T, 1, Physics(), missed_command_policy='guess')
    with pytest.raises(ValueError):
        stepping.RealTime(T, 1.0, Physics(), command_latch='never')
    with pytest.raises(ValueError):
        stepping.LockStep(0, 1, Physics())


# --------------------------------------------------------------------------------- real time
def real_time(duration=None, **options):
    physics = Physics(options.pop('refuse', ()))
    return stepping.RealTime(T, duration, physics, **options), physics


def test_the_first_tick_starts_plant_time_without_integrating():
    machine, physics = real_time()
    tick = machine.tick(5 * T, 1.0)
    assert tick.kind == machine.RESTART and tick.t == 0.0 and not tick.jumped_back
    assert physics.calls == [] and machine.started


def test_each_tick_integrates_the_elapsed_time_and_counts_periods_off_by_over_10_percent():
    machine, physics = real_time(cmd_timeout=0.0)
    machine.tick(0, 0.0)
    machine.tick(T, 0.01)                      # on time
    machine.tick(2 * T + T // 20, 0.02)        # 5 % late
    machine.tick(3 * T + T // 5, 0.03)         # 15 % late
    assert [dt for _, _, dt in physics.calls] == pytest.approx([0.01, 0.0105, 0.0115])
    assert [t0 for _, t0, _ in physics.calls] == pytest.approx([0.0, 0.01, 0.0205])
    assert machine.counters == {'steps': 3, 'missed_steps': 0, 'rejected_commands': 0,
                                'ignored_commands': 0, 'off_rate_periods': 1}
    assert machine.periods_within() == pytest.approx(2 / 3)


def test_tick_latch_applies_a_command_at_the_next_tick_and_holds_it_a_period():
    machine, physics = real_time(cmd_timeout=0.0)
    machine.tick(0, 0.0)
    arrival = machine.command(V, T // 2)
    assert not arrival.applied and machine.held == stepping.ZERO
    tick = machine.tick(T, 0.01)
    assert physics.calls == [(stepping.ZERO, 0.0, 0.01)]    # the interval before: the old one
    assert tick.command == V and machine.held == V
    machine.tick(2 * T, 0.02)
    assert physics.calls[-1] == (V, 0.01, 0.01)


def test_arrival_latch_integrates_up_to_the_arrival_then_applies_the_command():
    machine, physics = real_time(command_latch='arrival', cmd_timeout=0.0)
    machine.tick(0, 0.0)
    arrival = machine.command(V, T // 4)
    assert arrival.applied and machine.held == V
    assert physics.calls == [(stepping.ZERO, 0.0, 0.0025)]
    machine.tick(T, 0.01)
    assert physics.calls[-1] == (V, 0.0025, 0.0075)


def test_a_stale_command_brings_the_robot_to_rest_once_and_a_new_one_ends_the_rest():
    machine, physics = real_time(cmd_timeout=0.02)
    machine.tick(0, 0.0)
    machine.command(V, 0)
    machine.tick(T, 0.01)                       # V from here
    assert machine.held == V
    tick = machine.tick(3 * T + 1, 0.03)        # the command is 30 ms old: rest
    assert tick.came_to_rest and tick.command == stepping.ZERO
    assert physics.calls[-1][0] == stepping.ZERO and machine.resting
    assert not machine.tick(4 * T, 0.04).came_to_rest   # said once
    arrival = machine.command(W, 4 * T + 5)
    assert arrival.back and not machine.resting
    assert machine.tick(5 * T, 0.05).command == W


def test_a_clock_that_jumps_back_restarts_plant_time():
    machine, physics = real_time(cmd_timeout=0.0)
    machine.tick(10 * T, 0.0)
    machine.tick(11 * T, 0.01)
    tick = machine.tick(2 * T, 0.02)
    assert tick.kind == machine.RESTART and tick.jumped_back and tick.t == 0.0
    machine.tick(3 * T, 0.03)
    assert physics.calls[-1][1:] == (0.0, pytest.approx(0.01))


def test_latency_counts_the_first_command_after_each_odometry_only():
    machine, _ = real_time(cmd_timeout=0.0)
    machine.command(V, 0)                       # before any odometry: nothing to answer
    machine.tick(0, 0.0)
    machine.command(V, 300_000)                 # 0.3 ms after the odometry at 0
    machine.command(V, 400_000)                 # a second one: not counted
    machine.tick(T, 0.01)
    machine.command(V, T + 2_000_000)           # 2 ms
    assert machine.latency.count == 2 and machine.latency.max_ns == 2_000_000


def test_a_real_time_run_ends_at_its_duration_with_rate_and_latency_in_its_summary():
    machine, _ = real_time(duration=0.03, cmd_timeout=0.0)
    machine.tick(0, 1.0)
    machine.command(V, 500_000)
    finished = [machine.tick(k * T, 1.0 + 0.01 * k).finished for k in (1, 2, 3)]
    assert finished == [False, False, True] and machine.finished and machine.step == 3
    assert machine.tick(4 * T, 2.0).kind == machine.IDLE
    summary = machine.summary()
    assert summary.steps == 3 and summary.simulated_seconds == pytest.approx(0.03)
    assert summary.wall_seconds == pytest.approx(0.03)
    assert summary.periods_within_10_percent == 1.0
    assert summary.latency == LatencyFigures(5e-4, 5e-4, 5e-4, 1)
    assert set(summary.figures()) == set(FIGURE_TYPES)


# ------------------------------------------------------------------------------------ report
SUMMARY = RunSummary(steps=9990, simulated_seconds=10.0, wall_seconds=10.004, missed_steps=0,
                     period=0.001, periods_within_10_percent=0.987,
                     latency=LatencyFigures(0.00057, 0.0009, 0.00129, 9988))


def test_the_finished_line_for_people_carries_the_same_figures_as_the_data():
    assert SUMMARY.line() == (
        'run finished: 9990 steps, 10 s simulated in 10.00 s wall (1.0× real time), 0 missed; '
        '98.7 % of the odometry periods within 10 % of 1 ms — the rate was NOT held; '
        'odometry → command at the plant p50 0.57 ms, p99 0.90 ms, max 1.29 ms (9988 commands)')
    assert SUMMARY.figures() == {
        'steps': 9990, 'wall_seconds': 10.004, 'periods_within_10_percent': 0.987,
        'latency_p50': 0.00057, 'latency_p99': 0.0009, 'latency_max': 0.00129,
        'latency_count': 9988}


def test_a_report_written_is_read_back_exactly_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / REPORT_FILE
    write_report(path, SUMMARY.figures())
    assert read_report(path) == SUMMARY.figures()
    assert isinstance(read_report(path)['steps'], int)
    assert [p.name for p in tmp_path.iterdir()] == [REPORT_FILE]


def test_a_failed_write_keeps_the_previous_report_whole(tmp_path):
    path = tmp_path / REPORT_FILE
    write_report(path, {'steps': 1, 'wall_seconds': 1.0})
    with pytest.raises(TypeError):
        write_report(path, {'steps': object()})          # fails half-way through the dump
    assert read_report(path) == {'steps': 1, 'wall_seconds': 1.0}
    assert [p.name for p in tmp_path.iterdir()] == [REPORT_FILE]


def test_a_missing_report_reads_as_no_figures(tmp_path):
    assert read_report(tmp_path / REPORT_FILE) == {}


@pytest.mark.parametrize('text', ['{"steps": 3, "wall', '[1, 2]', '{"steps": 1.5}',
                                  '{"speed": 1.0}', '{"wall_seconds": NaN}',
                                  '{"steps": true}'])
def test_a_file_that_is_no_report_is_a_clear_error(tmp_path, text):
    path = tmp_path / REPORT_FILE
    path.write_text(text, encoding='utf-8')
    with pytest.raises(ValueError, match=REPORT_FILE):
        read_report(path)


def test_the_report_is_plain_json_with_the_documented_keys(tmp_path):
    path = tmp_path / REPORT_FILE
    write_report(path, SUMMARY.figures())
    assert set(json.loads(path.read_text(encoding='utf-8'))) == set(FIGURE_TYPES)


# ------------------------------------------------------------------------------------ physics
def test_advance_drive_refuses_a_state_that_leaves_the_finite_range():
    wheels_off = WheelParams()
    disturbance = DisturbanceModel(DisturbanceParams())
    drive = initial_state((0.0, 0.0, 0.0))
    moved = stepping.advance_drive(wheels_off, drive, (1.0, 0.0), 0.0, 0.1, disturbance, 0.01)
    np.testing.assert_allclose(moved.pose[:2], (0.1, 0.0), atol=1e-3)
    # one RK4 substep whose weighted sum overflows (what a node's refusal test sends)
    assert stepping.advance_drive(wheels_off, drive, (1e308, 1e308), 0.0, 0.01, disturbance,
                                  0.01) is None
    assert all(math.isfinite(v) for v in drive.pose)
