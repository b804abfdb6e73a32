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
Tests of ``ismc_check --advise`` (ismc_controller.bag.check.advise).

On the committed ``bags/paper_b.mcap`` (case (b), made before the estimate was recorded: the
estimate comes from its internals): the advice against the ``matched_boundary`` sweep's edge
(docs/sweeps.md: sliding holds down to M ≈ 0.9–1.0 × the amplitude) and against the
analytic need of a sinusoid, a simulated run with the advised gains, the replay with the
bag's own gains against the bag's max|s|, the largest τ against the ``rate_and_filter``
sweep's cliff; a copy without the internals (exit 2, naming them); and a small lock-step run
over rclpy whose bag has both the recorded estimate and the internals (the two agree).
"""

import json
import math
from pathlib import Path

from ismc_controller.bag.check import advise as advise_module
from ismc_controller.bag.check import check_bag, main
from ismc_controller.bag.check.advise import advise, period_means, read_disturbance
from ismc_controller.bag.reader import open_bag
from ismc_controller.bag.writer import BagWriter
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PAPER_B = REPO_ROOT / 'bags' / 'paper_b.mcap'
#: The replay with the bag's gains reproduces its max|s1|, max|s2| within this share: in
#: sliding max|s| is the relay's ripple, chaotic in the last bits (docs/sweeps.md: a
#: last-bit change moves the pure relay's path); measured 1 % and 5 % on paper_b.
REPLAY_TOLERANCE = 0.2


@pytest.fixture(scope='module')
def case_b():
    report = check_bag(PAPER_B)
    return report, advise(report)


def test_case_b_advice_lies_at_or_above_the_matched_boundary_edge(case_b):
    report, advice = case_b
    assert advice.source == 'internals'     # the committed bags predate the estimate
    disturbance = report.parameters.disturbance
    amplitudes = (disturbance.p1_sine_amplitude, disturbance.p3_sine_amplitude)
    frequencies = (disturbance.p1_sine_frequency, disturbance.p3_sine_frequency)
    tau = report.parameters.controller.tau
    for i, (amplitude, omega) in enumerate(zip(amplitudes, frequencies)):
        # the sweep's edge is M ≈ 0.9–1.0 × A per channel alone: the need alone and the
        # advised gain lie at or above its upper end
        assert advice.need_alone[i] >= 1.0 * amplitude
        assert advice.advised[i] >= advice.need_alone[i]
        # and the need alone is (1 + m)·A·√(1 + ω²τ²) of a sinusoid, from the estimate
        expected = (1.0 + advice.margin) * amplitude * math.sqrt(1.0 + (omega * tau) ** 2)
        assert advice.need_alone[i] == pytest.approx(expected, rel=0.03)
    # the channels' peaks coincide (20 and 8 rad/s): both at once need up to √2 more
    assert 1.2 <= advice.coupling <= math.sqrt(2.0) + 1e-9
    # the bag's M1 = M2 = 3 kept sliding with a margin above 25 %: the gains scaled to the
    # margin are below them
    assert advice.bag_reach < 1.0 / (1.0 + advice.margin)
    assert all(s < m for s, m in zip(advice.scaled, advice.bag_gains))


def test_a_simulated_run_with_the_advised_gains_keeps_sliding(case_b):
    report, advice = case_b
    bound = report.spec.invariants['surface_bound']
    gains = advice.advised
    scenario = report.parameters.replace(controller={'m1': gains[0], 'm2': gains[1]})
    result = simulate(scenario)   # the true disturbance (46), not the estimate
    assert np.max(np.abs(result.s)) <= bound
    # the replay of the estimate agrees: every advised row slides
    assert all(row['sliding'] for row in advice.replay)


def test_the_replay_with_the_bags_gains_reproduces_its_max_s(case_b):
    report, advice = case_b
    own = advice.replay[0]
    assert own['case'] == "the bag's" and (own['m1'], own['m2']) == advice.bag_gains
    for key in ('max_abs_s1', 'max_abs_s2'):
        assert own[key] == pytest.approx(report.metrics[key], rel=REPLAY_TOLERANCE)


def test_the_largest_filter_lies_at_the_rate_and_filter_cliff(case_b):
    _, advice = case_b
    # docs/sweeps.md, rate_and_filter at 200 Hz: tau = 0.05 s slides, 0.06 s does not
    assert 0.045 <= advice.tau_edge <= 0.06
    assert advice.bag_tau <= advice.tau_largest < advice.tau_edge
    row = next(r for r in advice.replay if r['case'] == "the bag's, largest τ")
    assert row['tau'] == pytest.approx(advice.tau_largest) and row['sliding']


def test_the_filter_inversion_gives_the_period_means_back():
    # (V1) undoes (H4) exactly: filter known means, invert, compare
    t = np.linspace(0.0, 1.0, 201)
    means = np.column_stack([np.sin(7.0 * t), np.cos(3.0 * t)])
    means[0] = 0.0
    estimate = np.zeros_like(means)
    tau_h = 0.02
    for k in range(1, t.size):
        alpha = -math.expm1(-(t[k] - t[k - 1]) / tau_h)
        estimate[k] = estimate[k - 1] + alpha * (means[k] - estimate[k - 1])
    _, inverted = period_means(t, estimate, tau_h)
    np.testing.assert_allclose(inverted, means, atol=1e-12)


def test_advise_on_the_command_line_prints_and_writes_the_advice(
        case_b, tmp_path, capsys, monkeypatch):
    _, advice = case_b
    monkeypatch.setattr(advise_module, 'advise', lambda report: advice)  # computed once
    out = tmp_path / 'report.json'
    assert main([str(PAPER_B), '--advise', '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'advice (--advise)' in printed and 'confirmed by replay' in printed
    data = json.loads(out.read_text())
    assert data['advice']['channels']['p1']['advised_gain'] == pytest.approx(advice.advised[0])
    assert data['advice']['replay'][0]['case'] == "the bag's"


def _copy_without(source: Path, target: Path, dropped) -> None:
    """Copy a bag with the package's writer, leaving some topics out."""
    with open_bag(source) as bag:
        topics = bag.topics()
        raw = bag.raw_by_topic()
        records = {name: bag.metadata(name) for name in bag.metadata_names()
                   if name != 'rosbag2'}
    with BagWriter(target) as out:
        for name, record in records.items():
            out.add_metadata(name, record)
        for topic, info in topics.items():
            if topic not in dropped:
                out.add_topic(topic, info.type_name, list(info.qos_profiles))
        for topic, (payloads, times) in raw.items():
            if topic not in dropped:
                for data, log_time in zip(payloads, times):
                    out.write(topic, data, log_time, log_time)


def test_a_bag_without_the_internals_gives_exit_2_naming_them(tmp_path, capsys):
    bag = tmp_path / 'no_internals.mcap'
    _copy_without(PAPER_B, bag, {'/ismc/switching_cmd', '/ismc/nominal_cmd'})
    assert main([str(bag), '--advise']) == 2
    captured = capsys.readouterr()
    assert 'verdict: PASS' in captured.out      # the check itself does not need them
    error = captured.err.strip()
    assert len(error.splitlines()) == 1
    assert 'missing: /ismc/disturbance_estimate, /ismc/switching_cmd' in error, error


def test_a_truncated_bag_gives_the_checkers_exit_2(tmp_path, capsys):
    bag = tmp_path / 'truncated.mcap'
    bag.write_bytes(PAPER_B.read_bytes()[:200_000])
    assert main([str(bag), '--advise']) == 2
    assert '--recover' in capsys.readouterr().err     # the checker's own hint


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory):
    """Record a 0.5-s lock-step run of case (b) over rclpy: estimate and internals both."""
    pytest.importorskip('rclpy')
    from ismc_controller.launch.recording import in_process_recorder
    from ismc_controller.launch.runner import run_in_process
    scenario = presets()['paper_b'].replace(plant={'duration': 0.5})
    bag = tmp_path_factory.mktemp('advise') / 'paper_b_short.mcap'
    outcome = run_in_process(scenario, timeout=120.0,
                             extra_nodes=[in_process_recorder(bag, scenario, True)])
    assert not outcome.failures, outcome.failures
    return bag


def test_the_recorded_estimate_and_the_internals_give_the_same_advice(lockstep_bag):
    report = check_bag(lockstep_bag)
    health = report.parameters.sliding_health
    recorded = read_disturbance(lockstep_bag, '', health, source='recorded')
    computed = read_disturbance(lockstep_bag, '', health, source='internals')
    np.testing.assert_array_equal(recorded.t, computed.t)
    np.testing.assert_allclose(recorded.estimate, computed.estimate, atol=1e-9)
    from_recorded = advise(report, source='recorded', replay=False)
    from_internals = advise(report, source='internals', replay=False)
    assert from_recorded.source == 'recorded' and from_internals.source == 'internals'
    np.testing.assert_allclose(from_recorded.advised, from_internals.advised, rtol=1e-6)
    assert from_recorded.tau_largest == pytest.approx(from_internals.tau_largest, abs=1e-5)


def test_a_sampled_disturbance_is_linear_between_its_samples_and_held_outside():
    from sim_plant.batch import SampledDisturbance
    times = np.array([0.0, 0.1, 0.3])
    values = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, -1.0], [3.0, 2.0, 1.0]])
    p = SampledDisturbance(times, values, 4)
    for t, expected in ((-1.0, values[0]), (0.05, (0.5, 1.0, -0.5)), (0.2, (2.0, 2.0, 0.0)),
                        (0.3, values[2]), (7.0, values[2])):
        result = p(t)
        assert [r.shape for r in result] == [(4,)] * 3
        np.testing.assert_allclose([r[0] for r in result], expected, atol=1e-15)
    with pytest.raises(ValueError, match='increase'):
        SampledDisturbance(np.array([0.0, 0.0]), np.zeros((2, 3)), 1)
    with pytest.raises(ValueError, match='finite'):
        SampledDisturbance(np.array([0.0]), np.array([[np.nan, 0.0, 0.0]]), 1)
