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
Unit tier: a user's path from arrays, CSV and YAML (core.path_input, system.path_files).

Each bad input must be refused with a message that says what and where; the good ones must
give back exactly the numbers written.
"""

import math
from pathlib import Path

from ismc_controller.core.path_input import (
    check_points, DUPLICATE_DISTANCE, MAX_POSES, parse_csv, parse_waypoints, PathError)
from ismc_controller.system.path_files import load_path_file
import numpy as np
import pytest


def test_csv_with_stamps_and_headings_is_read_exactly():
    points = parse_csv('t,x,y,theta\n0,0,0,0\n1.5,1,0.5,0.25\n3,2,1,0.5\n')
    assert points.timed
    np.testing.assert_array_equal(points.t, [0.0, 1.5, 3.0])
    np.testing.assert_array_equal(points.x, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(points.theta, [0.0, 0.25, 0.5])


def test_csv_columns_may_come_in_any_order_and_comments_are_skipped():
    points = parse_csv('# a comment\ny, x\n0, 1\n# between\n2, 3\n')
    np.testing.assert_array_equal(points.x, [1.0, 3.0])
    np.testing.assert_array_equal(points.y, [0.0, 2.0])
    assert not points.timed and points.theta is None


def test_equal_stamps_mean_untimed():
    assert not check_points([0.0, 1.0], [0.0, 0.0], [0.0, 0.0]).timed
    assert not check_points([0.0, 1.0], [0.0, 0.0], [5.0, 5.0]).timed


@pytest.mark.parametrize('text, message', [
    ('', 'empty file'),
    ('t,x\n0,1\n', "missing column 'y'"),
    ('x,y,z\n0,1,2\n', "unknown column 'z'"),
    ('x,y,x\n0,1,2\n', 'named twice'),
    ('x,y\n0,1\n2\n', 'line 3: 1 values for the 2 columns'),
    ('x,y\n0,1\n2,abc\n', "line 3: 'abc' in column y is not a number"),
    ('x,y\n', 'the path is empty'),
    ('x,y\n1,2\n', 'a single pose'),
    ('x,y\n0,0\nnan,1\n', r'x\[1\] = nan is not finite'),
    ('x,y\n0,0\n1,inf\n', r'y\[1\] = inf is not finite'),
    ('t,x,y\n0,0,0\n2,1,0\n1,2,0\n', r'stamps must increase strictly.*t\[2\] = 1.0'),
    ('t,x,y\n0,0,0\n1,1,0\n2,1,0\n', 'same place at different times'),
    ('x,y\n1,1\n1,1\n1,1\n', 'all 3 poses are at one point'),
])
def test_bad_csv_is_refused_with_the_reason(text, message):
    with pytest.raises(PathError, match=message):
        parse_csv(text)


def test_repeated_points_are_dropped_from_an_untimed_path():
    points = check_points([0.0, 0.0, 1.0, 1.0 + DUPLICATE_DISTANCE / 2.0, 2.0],
                          [0.0, 0.0, 0.0, 0.0, 0.0], theta=[0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(points.x, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(points.theta, [0.0, 0.2, 0.4])
    assert points.dropped == 2


def test_a_path_over_the_pose_cap_is_refused_before_it_is_converted():
    too_many = range(MAX_POSES + 1)
    with pytest.raises(PathError, match='cap of 1000000'):
        check_points(too_many, too_many)


def test_mismatched_lengths_are_refused():
    with pytest.raises(PathError, match='y has 1 values for 2 poses'):
        check_points([0.0, 1.0], [0.0])


@pytest.mark.parametrize('document, message', [
    ([1, 2], 'a "waypoints" list'),
    ({'waypoints': [], 'speed': 1.0}, "unknown key 'speed'"),
    ({'waypoints': {'x': 1}}, 'must be a list'),
    ({'waypoints': [{'x': 0.0}]}, "waypoint 0: missing 'y'"),
    ({'waypoints': [{'x': 0.0, 'y': 0.0, 'z': 1.0}]}, "unknown key 'z'"),
    ({'waypoints': [{'x': 0.0, 'y': 'one'}]}, "y = 'one' is not a number"),
    ({'waypoints': [{'x': 0.0, 'y': 0.0, 't': 0.0}, {'x': 1.0, 'y': 0.0}]},
     "'t' is given on 1 of 2 waypoints"),
    ({'waypoints': []}, 'the path is empty'),
])
def test_bad_waypoint_documents_are_refused_with_the_reason(document, message):
    with pytest.raises(PathError, match=message):
        parse_waypoints(document)


def test_yaml_file_is_loaded(tmp_path):
    path = tmp_path / 'route.yaml'
    path.write_text('frame_id: odom\nwaypoints:\n  - {x: 0, y: 0}\n  - {x: 2.5, y: 1}\n')
    points = load_path_file(path)
    np.testing.assert_array_equal(points.x, [0.0, 2.5])
    np.testing.assert_array_equal(points.y, [0.0, 1.0])


@pytest.mark.parametrize('name, content, message', [
    ('route.txt', 'x,y\n', 'unknown path file type'),
    ('missing.csv', None, 'cannot read'),
    ('bad.yaml', 'waypoints: [\n', 'not valid YAML'),
    ('short.csv', 'x\n1\n2\n', "missing column 'y'"),
])
def test_bad_files_are_refused_naming_the_file(tmp_path, name, content, message):
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    with pytest.raises(PathError, match=message) as error:
        load_path_file(path)
    assert name in str(error.value)


def test_shipped_examples_load():
    folder = Path(__file__).resolve().parents[1] / 'config' / 'paths'
    slalom = load_path_file(folder / 'slalom.csv')
    np.testing.assert_allclose(slalom.y, np.sin(math.pi * slalom.x / 4.0), atol=1e-6)
    assert load_path_file(folder / 'warehouse.yaml').x.size == 7
    assert load_path_file(folder / 'paper_circle_timed.csv').timed
