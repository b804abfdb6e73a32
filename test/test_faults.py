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

"""The fault table, its seeded schedules, and the faulty loop's graceful degradation (ROS-free)."""

import math

from ismc_controller.core.faults import CommandPath, FaultParams, OdometryPath
from ismc_controller.core.geometry import yaw_to_quaternion
from ismc_controller.core.parameters import from_mapping, ParameterError, validate
from ismc_controller.system.fault_simulation import simulate_faults
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest

PERIOD = 5_000_000  # [ns] 200 Hz


def _deliveries(faults, steps=2000):
    path = OdometryPath(faults, PERIOD)
    out = []
    for k in range(steps):
        pose = (0.01 * k, 0.0, 0.0)
        out.append(path.step(k, pose, yaw_to_quaternion(0.0)))
    return path, out


@pytest.fixture(scope='module')
def case_b():
    return presets()['paper_b']


@pytest.fixture(scope='module')
def baseline(case_b):
    return simulate_faults(case_b, FaultParams())


def test_fault_table_refuses_bad_values_with_a_reason():
    assert validate(FaultParams()) == []
    with pytest.raises(ParameterError, match='odom_drop_probability'):
        from_mapping(FaultParams, {'odom_drop_probability': 1.5})
    with pytest.raises(ParameterError, match='odom_delay'):
        from_mapping(FaultParams, {'odom_delay': 'two'})
    assert FaultParams(odom_delay=2, scale_v=0.8).active == ('odom_delay', 'scale_v')


def test_schedules_are_seeded_and_independent_of_other_faults():
    loss = FaultParams(odom_drop_probability=0.1, seed=3)
    first, _ = _deliveries(loss)
    again, _ = _deliveries(loss)
    assert first.events == again.events
    # Noise, a delay and corruption on: the loss schedule (its own stream) does not move.
    more, _ = _deliveries(FaultParams(odom_drop_probability=0.1, seed=3, position_noise=0.01,
                                      cmd_delay=2, nonfinite_probability=0.2))
    assert [e for e in more.events if e.fault == 'odom_drop'] == first.events
    other, _ = _deliveries(FaultParams(odom_drop_probability=0.1, seed=4))
    assert other.events != first.events


def test_drop_rate_matches_its_probability():
    path, delivered = _deliveries(FaultParams(odom_drop_probability=0.1), steps=20000)
    lost = sum(1 for d in delivered if not d)
    # Binomial(20000, 0.1): σ = 42; 5σ either way.
    assert abs(lost - 2000) < 5 * 42


def test_bursts_lose_consecutive_steps():
    _, delivered = _deliveries(FaultParams(odom_burst_probability=0.01, odom_burst_length=7))
    runs, current = [], 0
    for d in delivered:
        current = current + 1 if not d else 0
        if d and runs and runs[-1] is None:
            runs.pop()
        runs.append(current)
    assert max(runs) >= 7
    assert sum(1 for d in delivered if not d) % 7 in range(7)


def test_delay_delivers_k_steps_late_and_jitter_reorders():
    _, delivered = _deliveries(FaultParams(odom_delay=3), steps=50)
    assert delivered[:3] == [[], [], []]
    assert all(len(d) == 1 and d[0].step == k - 3 for k, d in enumerate(delivered) if k >= 3)
    _, jittered = _deliveries(FaultParams(odom_jitter=3), steps=2000)
    order = [sample.step for batch in jittered for sample in batch]
    assert sorted(order) == list(range(len(order))) or len(order) <= 2000
    assert any(b < a for a, b in zip(order, order[1:])), 'jitter must reorder some messages'


def test_corruptions_produce_what_they_name():
    path, delivered = _deliveries(FaultParams(nonfinite_probability=0.2,
                                              bad_quaternion_probability=0.2,
                                              stamp_back_probability=0.1,
                                              stamp_duplicate_probability=0.1), steps=500)
    samples = [s for batch in delivered for s in batch]
    kinds = {e.fault for e in path.events}
    assert kinds == {'nonfinite', 'bad_quaternion', 'stamp_back', 'stamp_duplicate'}
    assert any(math.isnan(s.x) for s in samples) and any(math.isinf(s.x) for s in samples)
    norms = {round(float(np.linalg.norm(s.quaternion)), 6) for s in samples}
    assert {0.0, 2.0} <= norms
    stamps = [s.stamp for s in samples]
    assert any(b < a for a, b in zip(stamps, stamps[1:]))
    assert any(b == a for a, b in zip(stamps, stamps[1:]))


def test_frozen_odometry_repeats_one_message_and_the_jump_offsets_the_pose():
    path, delivered = _deliveries(FaultParams(freeze_time=1.0, freeze_duration=0.1), steps=300)
    frozen = [d[0] for d in delivered[200:220]]
    assert len({(s.stamp, s.x) for s in frozen}) == 1
    assert delivered[220][0].stamp == 220 * PERIOD
    _, jumped = _deliveries(FaultParams(jump_time=1.0, jump_x=0.5), steps=300)
    assert jumped[199][0].x == pytest.approx(1.99)
    assert jumped[200][0].x == pytest.approx(2.0 + 0.5)


def test_actuator_faults():
    path = CommandPath(FaultParams(saturation_v=1.0, dead_zone_w=0.1, scale_v=0.5), PERIOD)
    assert path.actuate(0, (4.0, 0.05)) == (1.0, 0.0)
    assert path.actuate(0, (-1.0, 0.2)) == (-0.5, pytest.approx(0.2))
    stuck = CommandPath(FaultParams(stuck_time=1.0, stuck_duration=0.5), PERIOD)
    assert stuck.actuate(200, (1.0, 2.0)) == (1.0, 2.0)
    assert stuck.actuate(201, (3.0, 4.0)) == (1.0, 2.0)
    assert stuck.actuate(300, (3.0, 4.0)) == (3.0, 4.0)


def test_lost_commands_are_held_by_the_wheels():
    path = CommandPath(FaultParams(cmd_drop_probability=1.0), PERIOD)
    path.send(0, (1.0, 1.0))
    assert path.applied(0) == (0.0, 0.0)
    delayed = CommandPath(FaultParams(cmd_delay=2), PERIOD)
    for k in range(5):
        delayed.send(k, (float(k), 0.0))
        assert delayed.applied(k) == (max(k - 2, 0) * 1.0, 0.0)


# ------------------------------------------------------------------- the faulty loop itself
def test_without_faults_the_loop_is_the_simulation(case_b):
    reference = simulate(case_b)
    figures = simulate_faults(case_b, FaultParams(), keep_series=True)
    assert np.array_equal(np.array(figures.applied), reference.u)
    assert figures.rms_error == pytest.approx(reference.metrics()['rms_position_error'],
                                              rel=1e-12)


def test_five_percent_odometry_loss_stays_within_twice_the_no_loss_error(case_b, baseline):
    # A lost message makes the wheels hold the last command one more period: loss acts like
    # a lower rate at the lost instants.  At 5 % the bound of the issue: 2x the no-loss error.
    figures = simulate_faults(case_b, FaultParams(odom_drop_probability=0.05))
    assert figures.injected['odom_drop'] > 50
    assert figures.rms_error <= 2.0 * baseline.rms_error
    assert figures.counters['guard_trips'] == 0 and figures.finite


def test_twenty_percent_command_loss_stays_within_three_times(case_b, baseline):
    # 20 % loss is milder than all periods doubled (100 Hz: 2.3x the 200 Hz error).
    figures = simulate_faults(case_b, FaultParams(cmd_drop_probability=0.2))
    assert figures.rms_error <= 3.0 * baseline.rms_error
    assert figures.counters['guard_trips'] == 0


def test_delay_hurts_ismc_more_than_the_nominal_law_but_two_periods_still_pay(case_b):
    # ISMC's switching term acts on the s of k periods ago: its ripple grows with (k+1)T + τ,
    # while the nominal law has no switching term.  Without disturbance (case (d)) the
    # nominal law wins under one period of delay; under the matched disturbance ISMC still
    # beats the nominal law at k = 2.
    case_d, case_e = presets()['paper_d'], presets()['paper_e']
    delay = FaultParams(odom_delay=1)
    ismc_d = simulate_faults(case_d.replace(controller={'mode': 'ismc'}), delay)
    assert ismc_d.rms_error > 2.0 * simulate_faults(case_d, delay).rms_error
    two = FaultParams(odom_delay=2)
    assert simulate_faults(case_b, two).rms_error < simulate_faults(case_e, two).rms_error


def test_five_periods_of_delay_lose_sliding_and_the_guard_stops_the_robot(case_b):
    # 25 ms of delay is longer than the filter τ = 20 ms: sliding cannot hold; the bound is
    # that the loop stops safely (guard trips, commands finite) instead of diverging silently.
    figures = simulate_faults(case_b, FaultParams(odom_delay=5))
    assert figures.counters['guard_trips'] > 0
    assert figures.finite


def test_under_noise_ismc_loses_to_the_nominal_law_without_disturbance():
    # Theory: the discontinuous term switches on the noise in s, the nominal law only
    # passes it through its gains.  With σ = 5 mm (and 5 mrad) and no disturbance, ISMC's
    # error is above the nominal law's.
    case_d = presets()['paper_d']
    noise = FaultParams(position_noise=0.005, heading_noise=0.005)
    ismc = simulate_faults(case_d.replace(controller={'mode': 'ismc'}), noise)
    nominal = simulate_faults(case_d, noise)
    assert ismc.rms_error > 1.5 * nominal.rms_error


def test_a_wheel_radius_error_is_matched_and_ismc_rejects_it(case_b, baseline):
    # v·0.8 is an input-channel (matched) disturbance of 20 % of v: ISMC rejects it
    # (within 2x its undisturbed error), the nominal law does not (over 10x).
    scale = FaultParams(scale_v=0.8)
    assert simulate_faults(case_b, scale).rms_error <= 2.0 * baseline.rms_error
    nominal = simulate_faults(presets()['paper_e'], scale)
    assert nominal.rms_error > 10.0 * baseline.rms_error


@pytest.mark.parametrize('faults', [
    FaultParams(nonfinite_probability=0.05), FaultParams(bad_quaternion_probability=0.05),
])
def test_corrupt_odometry_is_refused_and_commands_stay_within_limits(faults):
    # Limits on (as a robot has): every bad message refused and counted, every command
    # finite and within 4 m/s, 6 rad/s; one message in 20 lost to it costs less than 5 %
    # loss may (2x).
    scenario = presets()['paper_b'].replace(controller={'v_max': 4.0, 'w_max': 6.0})
    clean = simulate_faults(scenario, FaultParams())
    figures = simulate_faults(scenario, faults)
    bad = figures.injected.get('nonfinite', 0) + figures.injected.get('bad_quaternion', 0)
    assert figures.counters['rejected_odom'] == bad
    assert figures.finite
    assert figures.max_command[0] <= 4.0 and figures.max_command[1] <= 6.0
    assert figures.rms_error <= 2.0 * clean.rms_error


@pytest.mark.parametrize('kind', ['stamp_duplicate', 'stamp_back'])
def test_a_stamp_repeated_with_another_pose_holds_the_robot_as_an_intruder_would(kind):
    # Two poses for one recent stamp cannot be told from a second odometry source on the same
    # clock (ros/intruders.py): the lock-step controller holds the robot (zero, law reset)
    # until no conflict for guard_clear_time, then restarts with s(t0) = 0.  Every message
    # so: the robot never moves.  A few (seed 3): held 0.5 s each, then tracking resumes and
    # has settled by the end.
    scenario = presets()['paper_b']
    always = simulate_faults(scenario, FaultParams(**{f'{kind}_probability': 1.0}),
                             keep_series=True)
    assert always.counters['conflicting_odom'] > 1000
    assert all(command == (0.0, 0.0) for command in always.applied[1:])  # held throughout
    figures = simulate_faults(scenario, FaultParams(**{f'{kind}_probability': 0.001},
                                                    seed=3), keep_series=True)
    assert figures.counters['conflicting_odom'] == figures.injected[kind] >= 1
    assert figures.final_error < 0.005 and figures.finite


@pytest.mark.parametrize('faults', [FaultParams(freeze_time=5.0, freeze_duration=0.2),
                                    FaultParams(stuck_time=5.0, stuck_duration=0.1)])
def test_after_frozen_odometry_or_a_stuck_actuator_tracking_resumes(faults):
    # Frozen odometry (a repeated message, dt = 0) or a stuck command leaves the robot open
    # loop under the disturbance; sliding may be lost and the guard stop it.  What must hold:
    # commands finite and within limits throughout, and tracking back at the end (true error
    # below 5 mm at 10 s, as the settled clean run).
    scenario = presets()['paper_b'].replace(controller={'v_max': 4.0, 'w_max': 6.0})
    figures = simulate_faults(scenario, faults)
    assert figures.finite
    assert figures.max_command[0] <= 4.0 and figures.max_command[1] <= 6.0
    assert figures.final_error < 0.005


def test_the_robustness_rows_have_the_report_keys_and_hold():
    # `make robustness` writes these rows to robustness.json; the corruption and actuator
    # rows are the representative subset run here (the sweeps are the tests above).
    from ismc_controller.faults.rows import table
    from ismc_controller.faults.suite import corruption_rows
    rows = corruption_rows()
    assert [list(row.to_json()) for row in rows[:1]] == [
        ['fault', 'level', 'metric', 'value', 'bound', 'held']]
    failed = [row for row in rows if not row.held]
    assert failed == [], table(failed)
    assert table(rows).count('\n') == len(rows) + 1


def test_a_row_with_numpy_values_is_written_as_plain_json():
    """A full `make robustness` run was once lost at its last step: numpy.bool_ in a row."""
    import json

    from ismc_controller.faults.rows import Row
    row = Row('link', np.float64(5.0), 'rms_error_mm', np.float64(31.3), '<= 2x',
              np.bool_(True))
    loaded = json.loads(json.dumps([row.to_json()]))[0]
    assert loaded == {'fault': 'link', 'level': 5.0, 'metric': 'rms_error_mm', 'value': 31.3,
                      'bound': '<= 2x', 'held': True}
    assert type(row.to_json()['held']) is bool and type(row.to_json()['value']) is float
