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

"""The real-time tests' retry (``timing_retry.py``): a stall is retried, starvation skipped."""

import pytest
import timing_retry


def _failing(directory):
    raise AssertionError('RMS 8.6 mm')


def _counters(*readings):
    """Make cpu_counters return these (steal, total) readings in turn."""
    values = iter(readings)
    return lambda: next(values)


def test_two_failures_with_the_cpu_there_fail(tmp_path, monkeypatch):
    monkeypatch.setattr(timing_retry, 'cpu_counters',
                        _counters((0, 0), (5, 100), (5, 100), (10, 200)))
    with pytest.raises(pytest.fail.Exception,
                       match='(?s)failed twice.*CPU steal over the run: 5.0 %'):
        timing_retry.retry_once(_failing, tmp_path, 'a run')


def test_two_failures_on_a_starved_machine_are_skipped_not_passed(tmp_path, monkeypatch):
    monkeypatch.setattr(timing_retry, 'cpu_counters',
                        _counters((0, 0), (40, 100), (40, 100), (80, 200)))
    with pytest.raises(pytest.skip.Exception,
                       match='(?s)inconclusive.*over the run: 40.0 %.*over the run: 40.0 %'):
        timing_retry.retry_once(_failing, tmp_path, 'a run')


def test_one_starved_failure_beside_one_with_the_cpu_fails(tmp_path, monkeypatch):
    monkeypatch.setattr(timing_retry, 'cpu_counters',
                        _counters((0, 0), (40, 100), (40, 100), (41, 200)))
    with pytest.raises(pytest.fail.Exception, match='failed twice'):
        timing_retry.retry_once(_failing, tmp_path, 'a run')


def test_a_first_failure_then_a_pass_warns_and_returns(tmp_path):
    runs = []

    def flaky(directory):
        runs.append(directory)
        if len(runs) == 1:
            raise AssertionError('stalled')
        return 'held'
    with pytest.warns(timing_retry.TimingRetryWarning, match='stalled'):
        assert timing_retry.retry_once(flaky, tmp_path, 'a run') == 'held'
    assert runs == [tmp_path, tmp_path / 'again']


@pytest.mark.parametrize('whole, window, outcome, message', [
    # Over each attempt 20 %, below the threshold; over each one's stepping 30 %: skipped.
    (20, 30.0, pytest.skip.Exception, '(?s)inconclusive.*over the stepping: 30.0 %'),
    # The attempts starved (40 %), but their stepping had the CPU (5 %): a failure.
    (40, 5.0, pytest.fail.Exception, '(?s)failed twice.*CPU steal over the stepping: 5.0 %'),
])
def test_the_window_an_attempt_reports_is_judged_not_its_whole_time(
        tmp_path, monkeypatch, whole, window, outcome, message):
    monkeypatch.setattr(timing_retry, 'cpu_counters',
                        _counters((0, 0), (whole, 100), (whole, 100), (2 * whole, 200)))

    def failing(directory):
        timing_retry.report_window_steal(window)
        raise AssertionError('RMS 10.4 mm')
    with pytest.raises(outcome, match=message):
        timing_retry.retry_once(failing, tmp_path, 'a run')


def test_a_window_of_an_earlier_attempt_is_not_taken_for_the_next(tmp_path, monkeypatch):
    monkeypatch.setattr(timing_retry, 'cpu_counters',
                        _counters((0, 0), (40, 100), (40, 100), (41, 200)))
    reports = iter([30.0])

    def first_reports(directory):
        percent = next(reports, None)
        if percent is not None:
            timing_retry.report_window_steal(percent)
        raise AssertionError('RMS 10.4 mm')
    # The second attempt reports nothing: its whole-attempt 1 % stands, not the first's 30 %.
    with pytest.raises(pytest.fail.Exception, match='(?s)failed twice.*over the run: 1.0 %'):
        timing_retry.retry_once(first_reports, tmp_path, 'a run')


@pytest.mark.parametrize('floor, outcome', [(12.0, pytest.skip.Exception),
                                            (1.0, pytest.fail.Exception)])
def test_a_floor_beside_the_run_that_missed_its_periods_makes_it_inconclusive(
        tmp_path, monkeypatch, floor, outcome):
    # 5 % steal in both: starved only if the bare loop beside each run missed > 5 %.
    monkeypatch.setattr(timing_retry, 'cpu_counters',
                        _counters((0, 0), (5, 100), (5, 100), (10, 200)))

    def failing(directory):
        timing_retry.report_window_steal(5.0)
        timing_retry.report_window_floor(floor)
        raise AssertionError('max|s| 0.079')
    with pytest.raises(outcome, match=f'(?s)a bare loop beside it: {floor:.1f} % of its'):
        timing_retry.retry_once(failing, tmp_path, 'a run')
