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

"""The one table and JSON helpers: what every report of the package prints and writes."""

import json
import math

from ismc_controller.system.tables import json_safe, markdown_table, text_table
import numpy as np
import pytest


def test_text_table_aligns_each_column_to_its_widest_cell_and_strips_trailing_spaces():
    text = text_table(('case', 'RMS'), [('paper_a', 0.5), ('b', 12.25)])
    assert text.splitlines() == ['case     RMS', '-------  -----', 'paper_a  0.5',
                                 'b        12.25']
    assert not any(line.endswith(' ') for line in text.splitlines())


def test_text_table_of_no_rows_is_the_header_and_its_rule():
    assert text_table(('a', 'bb'), []) == 'a  bb\n-  --'


def test_markdown_table_has_one_rule_cell_per_column():
    text = markdown_table(('x', 'y', 'z'), [(1, 'two', '**no**')])
    assert text == '| x | y | z |\n|---|---|---|\n| 1 | two | **no** |'


@pytest.mark.parametrize('value, expected', [
    (np.float64(1.5), 1.5), (np.bool_(True), True), (np.int32(3), 3),
    (math.inf, 'inf'), (-math.inf, '-inf'), (np.float64('nan'), 'nan'),
    ((1, np.float32(0.5)), [1, 0.5]), ({1: np.int64(2)}, {'1': 2}), (None, None),
])
def test_json_safe_leaves_only_what_strict_json_holds(value, expected):
    safe = json_safe(value)
    assert safe == expected
    json.dumps(safe, allow_nan=False)   # raises on what strict JSON refuses


def test_json_safe_turns_nested_numpy_reports_into_strict_json():
    report = {'rows': [{'value': np.float64(math.inf), 'held': np.bool_(False)}]}
    text = json.dumps(json_safe(report), allow_nan=False)
    assert json.loads(text) == {'rows': [{'value': 'inf', 'held': False}]}


def test_a_report_written_atomically_is_whole_and_leaves_no_temporary_file(tmp_path):
    from ismc_controller.system.tables import write_json_atomically
    path = tmp_path / 'report.json'
    write_json_atomically(path, {'odom': {'sent': np.int64(3), 'lost': 0}})
    write_json_atomically(path, {'odom': {'sent': 4, 'lost': 1}})   # replaces, never appends
    assert json.loads(path.read_text()) == {'odom': {'sent': 4, 'lost': 1}}
    assert [p.name for p in tmp_path.iterdir()] == ['report.json']


def test_a_report_that_cannot_be_serialised_leaves_the_old_file_and_no_temporary(tmp_path):
    from ismc_controller.system.tables import write_json_atomically
    path = tmp_path / 'report.json'
    write_json_atomically(path, {'steps': 1})
    with pytest.raises(TypeError):
        write_json_atomically(path, {'steps': object()})
    assert json.loads(path.read_text()) == {'steps': 1}
    assert [p.name for p in tmp_path.iterdir()] == ['report.json']
