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
Adaptive against fixed switching gain (system/adaptive_gain.py): the three claims, one seed.

The scalar loop's rows of every condition on seed 0 (the tool runs five); the figures of a
row are checked against the run's own series where they are not plain reductions, and the
claims' judge is shown to say no on rows where a claim fails.
"""

import json

from ismc_controller.core.control_law import ControllerParams, IsmcController
from ismc_controller.system import adaptive_gain
from ismc_controller.system.adaptive_gain import (CONDITIONS, FIXED_GAIN, GainRecorder,
                                                  PULSE_END, run_comparison, scenario_for,
                                                  summarize)
from ismc_controller.system.simulation import simulate
from ismc_controller.tools import adaptive_gain as tool
import numpy as np
import pytest

BOUND = 0.03       # config/specs/paper_b.yaml surface_bound
CEILING = ControllerParams().m1_max
BY_NAME = {c.name: c for c in CONDITIONS}


@pytest.fixture(scope='module')
def rows():
    """Run every condition with both gains on seed 0."""
    return run_comparison(seeds=[0])


def pick(rows, condition, gain):
    return next(r for r in rows if r['condition'] == condition and r['gain'] == gain)


def test_the_adapted_gain_keeps_sliding_beyond_the_fixed_gains_reach(rows):
    fixed = pick(rows, 'beyond_reach', 'fixed')
    adaptive = pick(rows, 'beyond_reach', 'adaptive')
    assert fixed['max_abs_s'] > 10 * BOUND          # M = 3 below ‖(p1, p3)‖: surface lost
    assert adaptive['max_abs_s'] <= BOUND
    assert FIXED_GAIN < adaptive['gain_max'] <= CEILING
    assert summarize(rows, BOUND, CEILING)['claims']['sliding_kept_beyond_reach']


def test_at_small_disturbances_the_adapted_gain_chatters_less_and_varies_less(rows):
    fixed, adaptive = pick(rows, 'small', 'fixed'), pick(rows, 'small', 'adaptive')
    assert adaptive['reversal_rate'] < 0.8 * fixed['reversal_rate']
    assert adaptive['total_variation'] < 0.5 * fixed['total_variation']
    assert adaptive['gain_end'] < FIXED_GAIN and adaptive['max_abs_s'] <= BOUND
    claims = summarize(rows, BOUND, CEILING)['claims']
    assert claims['less_chattering_when_small'] and claims['lower_variation_when_small']


def test_the_gain_does_not_wind_up_while_the_command_is_clipped(rows):
    row = pick(rows, 'saturation', 'adaptive')
    assert row['saturated_share'] > 0.2
    assert row['growth_after_clipped'] <= 0.0        # the freeze of (A1)
    assert row['gain_max_saturated'] <= FIXED_GAIN < CEILING
    assert row['recovered_after'] is not None and row['recovered_after'] < 4.0
    assert row['gain_end'] < FIXED_GAIN and row['max_abs_s_end'] <= BOUND
    assert summarize(rows, BOUND, CEILING)['claims']['no_wind_up_under_saturation']


def test_the_saturation_row_measures_the_runs_own_gain_and_clipping():
    condition = BY_NAME['saturation']
    scenario = scenario_for(condition, True, 0)
    law = GainRecorder(IsmcController(scenario.controller))
    result = simulate(scenario, controller=law)
    gains = np.array(law.gains)
    during = (result.t >= 2.0) & (result.t < PULSE_END)
    assert result.saturated[during].mean() > 0.9       # clipped throughout the pulse
    np.testing.assert_array_equal(gains[during][1:], gains[during][:-1])   # frozen
    assert np.max(np.abs(result.u[:, 0])) <= 4.5 + 1e-12


def test_the_judge_says_no_when_a_claim_fails(rows):
    broken = [dict(r) for r in rows]
    for row in broken:
        if row['condition'] == 'beyond_reach' and row['gain'] == 'adaptive':
            row['max_abs_s'] = 2 * BOUND
        if row['condition'] == 'small' and row['gain'] == 'adaptive':
            row['reversal_rate'] = 1e6
        if row['condition'] == 'saturation' and row['gain'] == 'adaptive':
            row['growth_after_clipped'] = 0.1
    claims = summarize(broken, BOUND, CEILING)['claims']
    assert not claims['sliding_kept_beyond_reach']
    assert not claims['less_chattering_when_small'] and claims['lower_variation_when_small']
    assert not claims['no_wind_up_under_saturation']


def test_the_tool_writes_the_table_the_summary_and_the_page(rows, tmp_path, monkeypatch):
    monkeypatch.setattr(tool, 'run_comparison', lambda seeds, duration=None: rows)
    docs = tmp_path / 'adaptive_gain.md'
    assert tool.main(['--seeds', '1', '--out', str(tmp_path / 'out'), '--docs',
                      str(docs)]) == 0
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text(encoding='utf-8'))
    assert all(summary['claims'].values()) and summary['runs'] == len(rows)
    assert len(json.loads((tmp_path / 'out' / 'rows.json').read_text())) == len(rows)
    page = docs.read_text(encoding='utf-8')
    assert 'Generated at commit `' in page and page.count('**holds**') == 4
    assert page.count('| beyond_reach |') == 2
    assert adaptive_gain.NOISE['amplitude'] == 0.2 and '±0.2' in page
