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
The controller's command timing (core/command_timing.py), ROS-free.

Expected values are worked out here from the equations of the module docstring, (C1)–(C5)
and (P2), with :func:`~ismc_controller.core.latency.body_propagate` as the only borrowed
piece (it has its own test against a numerical integration, test_latency.py).
"""

import math

from ismc_controller.core.command_timing import (IntegralCorrector, LatencyPredictor,
                                                 law_interval, MAX_LATCH_PERIODS)
from ismc_controller.core.latency import body_propagate
import pytest

MS = 1_000_000  # [ns]
POSE = (1.0, -0.5, 0.3)
TWIST = (2.1, 0.05, 0.9)
SENT = [(1.0, 0.1), (1.1, 0.2), (1.2, 0.3), (1.3, 0.4), (1.4, 0.5)]


def predictor_with(period_ns=5 * MS, sent=SENT):
    """Return a predictor that has seen two stamps ``period_ns`` apart and ``sent``."""
    predictor = LatencyPredictor()
    predictor.observe_stamp(0)
    predictor.observe_stamp(period_ns)
    for command in sent:
        predictor.record_sent(command)
    return predictor


# ------------------------------------------------------------------------- (C1) tick period
def test_tick_period_is_unknown_until_two_stamps_and_then_the_first_interval():
    predictor = LatencyPredictor()
    assert predictor.observe_stamp(1_000 * MS) is None
    assert predictor.period is None
    assert predictor.observe_stamp(1_005 * MS) == pytest.approx(0.005, abs=1e-15)


def test_tick_period_follows_the_intervals_with_a_running_mean():
    predictor = predictor_with(sent=[])
    assert predictor.observe_stamp(12 * MS) == pytest.approx(0.005 + 0.05 * (0.007 - 0.005))
    for k in range(1, 400):   # a robot that now ticks at 10 ms: T̂ converges to it
        predictor.observe_stamp(12 * MS + k * 10 * MS)
    assert predictor.period == pytest.approx(0.010, rel=1e-6)


@pytest.mark.parametrize('interval_ns', [0, -3 * MS, 201 * MS], ids=['repeated', 'backwards',
                                                                     'gap'])
def test_tick_period_ignores_what_is_no_period(interval_ns):
    predictor = predictor_with(sent=[])
    assert predictor.observe_stamp(5 * MS + interval_ns) == pytest.approx(0.005, abs=1e-15)


# ------------------------------------------------------------------------ (C2) compute time
def test_compute_time_is_a_running_mean_from_zero():
    predictor = LatencyPredictor()
    assert predictor.compute_time == 0.0
    predictor.record_compute_time(0.001)
    assert predictor.compute_time == pytest.approx(0.0001)
    for _ in range(300):
        predictor.record_compute_time(0.002)
    assert predictor.compute_time == pytest.approx(0.002, rel=1e-9)


# ---------------------------------------------------------------- (C3), (C4) the prediction
def hand_prediction(pose, twist, in_force, pending, period):
    """Return the pose at t_k + n·T: the twist over one period, then pending + p̂."""
    p1, p2, p3 = twist[0] - in_force[0], twist[1], twist[2] - in_force[1]
    moved = body_propagate(pose, twist, period)
    for v, w in pending:
        moved = body_propagate(moved, (v + p1, p2, w + p3), period)
    return moved


@pytest.mark.parametrize('age, periods', [(0.0, 1), (0.0049, 1), (0.006, 2), (0.0121, 3)])
def test_the_law_runs_for_the_tick_the_command_takes_effect_at(age, periods):
    predictor = predictor_with()
    stamp = 2_000 * MS
    prediction = predictor.predict(stamp, POSE, TWIST, age, transport=0.0)
    assert prediction.periods == periods
    assert prediction.lead == pytest.approx(periods * 0.005, abs=1e-15)
    assert prediction.law_time == stamp + periods * 5 * MS
    # in force: the n-th newest command sent; pending: the n − 1 newest
    in_force, pending = SENT[-periods], SENT[len(SENT) - periods + 1:]
    assert prediction.pose == pytest.approx(
        hand_prediction(POSE, TWIST, in_force, pending, 0.005), abs=1e-12)


def test_the_latency_counts_the_compute_time_and_the_command_transport():
    predictor = predictor_with()
    assert predictor.predict(0, POSE, TWIST, 0.004, transport=0.0).periods == 1
    assert predictor.predict(0, POSE, TWIST, 0.004, transport=0.0011).periods == 2
    for _ in range(300):
        predictor.record_compute_time(0.0011)
    assert predictor.predict(0, POSE, TWIST, 0.004, transport=0.0).periods == 2


def test_a_negative_age_counts_as_none():
    predictor = predictor_with()
    assert predictor.predict(0, POSE, TWIST, -0.5, transport=0.0).periods == 1


def test_the_delay_is_held_at_the_longest_one_modelled():
    predictor = predictor_with(sent=SENT * 2)
    prediction = predictor.predict(0, POSE, TWIST, 10.0, transport=0.0)
    assert prediction.periods == MAX_LATCH_PERIODS
    kept = (SENT * 2)[-MAX_LATCH_PERIODS:]
    assert predictor.sent == tuple(kept)
    assert prediction.pose == pytest.approx(
        hand_prediction(POSE, TWIST, kept[0], kept[1:], 0.005), abs=1e-12)


def test_before_enough_commands_were_sent_none_is_in_force():
    predictor = predictor_with(sent=SENT[:1])
    prediction = predictor.predict(0, POSE, TWIST, 0.0121, transport=0.0)   # n = 3
    assert prediction.pose == pytest.approx(
        hand_prediction(POSE, TWIST, (0.0, 0.0), SENT[:1], 0.005), abs=1e-12)


@pytest.mark.parametrize('twist, use_measured', [
    ((math.nan, 0.0, 1.0), True), ((2.0, math.inf, 1.0), True), ((0.0, 0.0, 0.0), True),
    (TWIST, False)], ids=['nan', 'inf', 'empty', 'commands_only'])
def test_without_a_usable_twist_the_command_in_force_stands_for_it(twist, use_measured):
    predictor = predictor_with()
    prediction = predictor.predict(0, POSE, twist, 0.006, 0.0, use_measured_twist=use_measured)
    in_force = SENT[-2]
    assert prediction.pose == pytest.approx(hand_prediction(
        POSE, (in_force[0], 0.0, in_force[1]), in_force, SENT[-1:], 0.005), abs=1e-12)


def test_no_prediction_before_the_tick_period_is_known():
    predictor = LatencyPredictor()
    predictor.observe_stamp(0)
    with pytest.raises(ValueError, match='tick period'):
        predictor.predict(0, POSE, TWIST, 0.0, transport=0.0)


def test_the_predictor_refuses_to_model_no_delay():
    with pytest.raises(ValueError):
        LatencyPredictor(max_periods=0)


# ------------------------------------------------------------------ (C5) the law's interval
@pytest.mark.parametrize('previous, law_time, expected', [
    (None, 7 * MS, 0.0), (5 * MS, 10 * MS, 0.005), (10 * MS, 10 * MS, 0.0),
    (15 * MS, 10 * MS, 0.0)], ids=['t0', 'forwards', 'same', 'backwards'])
def test_the_law_integrates_between_its_instants_never_backwards(previous, law_time,
                                                                 expected):
    assert law_interval(previous, law_time) == expected


# ------------------------------------------------------------ (P2) the integral correction
ERROR = (0.3, -0.2, 0.1)                    # qe: b = −xe sin θe + ye cos θe
B = -0.3 * math.sin(0.1) - 0.2 * math.cos(0.1)


def corrector_with_steps(law_times, commands):
    corrector = IntegralCorrector()
    for k, (law_time, command) in enumerate(zip(law_times, commands)):
        corrector.record_step(law_time, command, ERROR, 0.0 if k == 0 else 0.005)
    return corrector


def test_no_correction_when_the_robot_applied_what_the_law_assumed():
    corrector = corrector_with_steps([10 * MS, 15 * MS], [(1.0, 0.5), (1.2, 0.4)])
    corrector.record_applied(10 * MS, (1.0, 0.5))
    corrector.record_applied(15 * MS, (1.2, 0.4))
    assert corrector.due(20 * MS) == []
    assert corrector.outstanding == 0


def test_a_command_a_tick_late_is_corrected_by_hg_times_what_was_held_instead():
    # The law assumed (1.2, 0.4) over [15, 20) ms; the robot held (1.0, 0.5) until 20 ms.
    corrector = corrector_with_steps([10 * MS, 15 * MS], [(1.0, 0.5), (1.2, 0.4)])
    corrector.record_applied(10 * MS, (1.0, 0.5))
    corrector.record_applied(20 * MS, (1.2, 0.4))
    dv, dw = (1.0 - 1.2) * 0.005, (0.5 - 0.4) * 0.005
    # Hg = [[0, 1], [1, b]]
    [delta] = corrector.due(20 * MS)
    assert delta == pytest.approx((dw, dv + B * dw), abs=1e-15)


def test_an_interval_waits_until_a_report_reaches_its_start():
    corrector = corrector_with_steps([10 * MS, 15 * MS], [(1.0, 0.5), (1.2, 0.4)])
    corrector.record_applied(10 * MS, (0.0, 0.0))     # the first command came late
    assert corrector.due(15 * MS) != []                # [10, 15) ms is covered, corrected
    assert corrector.outstanding == 1                  # [15, ...) is not yet
    corrector.record_applied(15 * MS, (1.2, 0.4))
    assert corrector.due(20 * MS) == []
    assert corrector.outstanding == 0


def test_no_report_no_correction():
    corrector = corrector_with_steps([10 * MS], [(1.0, 0.5)])
    assert corrector.due(15 * MS) == []
    assert corrector.outstanding == 1


def test_a_step_that_repeats_the_last_opens_no_interval_but_the_first_one_does():
    corrector = IntegralCorrector()
    corrector.record_step(10 * MS, (1.0, 0.5), ERROR, 0.0)   # t0
    corrector.record_step(10 * MS, (1.0, 0.5), ERROR, 0.0)   # dt = 0: repeats
    assert corrector.outstanding == 1
    corrector.record_step(15 * MS, (1.0, 0.5), ERROR, 0.005)
    assert corrector.outstanding == 2


def test_a_new_t0_forgets_the_intervals_but_not_the_reports():
    corrector = corrector_with_steps([10 * MS, 15 * MS], [(1.0, 0.5), (1.2, 0.4)])
    corrector.record_applied(10 * MS, (0.0, 0.0))
    corrector.restart()
    assert corrector.outstanding == 0
    corrector.record_step(20 * MS, (1.0, 0.5), ERROR, 0.0)
    assert corrector.due(25 * MS) == []    # the report (10 ms) has not reached 20 ms
    assert corrector.outstanding == 1
    corrector.record_applied(20 * MS, (0.0, 0.0))
    [delta] = corrector.due(25 * MS)       # (0, 0) held where (1.0, 0.5) was assumed
    assert delta == pytest.approx((-0.5 * 0.005, -1.0 * 0.005 - B * 0.5 * 0.005), abs=1e-15)


def test_a_report_before_the_last_means_the_robot_restarted():
    corrector = corrector_with_steps([3 * MS], [(1.2, 0.4)])
    corrector.record_applied(30 * MS, (0.0, 0.0))
    corrector.record_applied(5 * MS, (1.0, 0.5))   # restarted: the 30 ms report is gone
    [delta] = corrector.due(15 * MS)                # (1.0, 0.5) held over [5, 15) ms
    dv, dw = (1.0 - 1.2) * 0.010, (0.5 - 0.4) * 0.010
    assert delta == pytest.approx((dw, dv + B * dw), abs=1e-15)


@pytest.mark.parametrize('command', [(math.nan, 0.0), (0.0, math.inf)])
def test_a_report_that_is_not_finite_is_ignored(command):
    corrector = corrector_with_steps([10 * MS], [(1.0, 0.5)])
    assert corrector.record_applied(10 * MS, command) is False
    assert corrector.due(15 * MS) == []
    assert corrector.outstanding == 1


def test_the_corrector_refuses_to_keep_nothing():
    with pytest.raises(ValueError):
        IntegralCorrector(history=0)
