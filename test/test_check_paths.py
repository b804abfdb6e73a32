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
``ismc_check`` on path runs (ismc_controller.bag.check.path_rules).

Two tiers: the geometry, the goal and the limits on synthetic arrays of a known answer (a
robot 0.1 m left of a straight path is at +0.1 m; one that stops short fails the goal), and
one short lock-step path run recorded in-process (an L of 0.75 m, 3.4 s at 100 Hz) checked
end to end, then damaged (its path left out, its end cut off) to show the rules fail.
"""

import math
from pathlib import Path

from ismc_controller.bag.check import check_bag, parse_spec, Spec, SPEC_METRICS
from ismc_controller.bag.check.path_rules import (chord_error_bound, goal_figures,
                                                  limit_figures, mean_velocity, PathEvidence,
                                                  polyline, project, reference_within_profile)
from ismc_controller.bag.check.spec import DEFAULT_INVARIANTS, PATH_FIGURES
from ismc_controller.bag.reader import open_bag
from ismc_controller.bag.writer import BagWriter
from ismc_controller.core.path_profile import PathTimingParams
from ismc_controller.core.path_tracking import GoalChecker
from ismc_controller.system.scenarios import GOAL_TAIL
import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
ROUTE = '# an L: 0.5 m east, then 0.25 m north\nx,y\n0,0\n0.5,0\n0.5,0.25\n'


def straight(length=2.0, step=0.05):
    x = np.arange(0.0, length + step / 2, step)
    return polyline(x, np.zeros_like(x), np.zeros_like(x))


# ------------------------------------------------------------------ geometry, synthetic
@pytest.mark.parametrize('offset', [0.1, -0.1])
def test_a_robot_beside_a_straight_path_has_its_offset_as_cross_track_left_positive(offset):
    points, headings, arc = straight()
    x = np.linspace(0.1, 1.9, 7)
    found = project(points, headings, arc, x, np.full(7, offset), np.full(7, 0.2), x)
    np.testing.assert_allclose(found.cross_track, offset, atol=1e-12)
    np.testing.assert_allclose(found.heading_error, 0.2, atol=1e-12)
    np.testing.assert_allclose(found.s, x, atol=1e-12)


def test_past_the_ends_the_error_is_from_the_tangent_line_not_the_end_point():
    points, headings, arc = straight()
    found = project(points, headings, arc, np.array([-0.3, 2.4]), np.array([0.05, -0.05]),
                    np.zeros(2), np.array([0.0, 2.0]))
    np.testing.assert_allclose(found.cross_track, [0.05, -0.05], atol=1e-12)
    np.testing.assert_allclose(found.s, [-0.3, 2.4], atol=1e-12)


def test_a_self_crossing_path_is_matched_on_the_branch_the_reference_is_on():
    # east through the origin, round a 1 m square, then north through the origin again
    corners = [(-1.0, 0.0), (1.0, 0.0), (1.0, -1.0), (0.0, -1.0), (0.0, 1.0)]
    xs, ys = [], []
    for (x0, y0), (x1, y1) in zip(corners, corners[1:]):
        n = int(round(math.hypot(x1 - x0, y1 - y0) / 0.01))
        xs += list(np.linspace(x0, x1, n, endpoint=False))
        ys += list(np.linspace(y0, y1, n, endpoint=False))
    xs.append(corners[-1][0])
    ys.append(corners[-1][1])
    tangent = np.arctan2(np.gradient(ys), np.gradient(xs))
    points, headings, arc = polyline(xs, ys, tangent)
    # the robot just right of the origin, heading north: on the second branch (s = 5 m)
    robot = (np.array([0.01]), np.array([0.0]), np.array([math.pi / 2]))
    second = project(points, headings, arc, *robot, np.array([5.0]))
    assert second.cross_track[0] == pytest.approx(-0.01, abs=1e-9)
    assert second.heading_error[0] == pytest.approx(0.0, abs=1e-9)
    # hinted on the first branch (s = 1 m), the same pose is a quarter turn off it
    first = project(points, headings, arc, *robot, np.array([1.0]))
    assert first.cross_track[0] == pytest.approx(0.0, abs=1e-9)
    assert first.heading_error[0] == pytest.approx(math.pi / 2, abs=1e-9)


def test_the_chord_error_bound_covers_the_true_curve():
    radius, step = 2.0, 0.1
    angles = np.arange(0.0, math.pi, step / radius)
    points, headings, arc = polyline(radius * np.cos(angles), radius * np.sin(angles),
                                     angles + math.pi / 2)
    bound = chord_error_bound(points, headings)
    assert bound == pytest.approx(step ** 2 / (8 * radius), rel=1e-3)      # κ·h²/8
    fine = np.linspace(angles[1], angles[-2], 2001)
    found = project(points, headings, arc, radius * np.cos(fine), radius * np.sin(fine),
                    fine + math.pi / 2, radius * fine)
    assert np.max(np.abs(found.cross_track)) <= bound * (1 + 1e-6)
    assert np.max(np.abs(found.cross_track)) >= 0.99 * bound   # and it is tight


# ------------------------------------------------------------------ the goal, synthetic
def stopping_at(x_end, t_stop=4.0, end=6.0, speed_after=0.0):
    t = np.arange(0.0, end, 0.01)
    x = np.minimum(t / t_stop, 1.0) * x_end
    v = np.where(t < t_stop, x_end / t_stop, speed_after)
    return t, x, np.zeros_like(t), np.zeros_like(t), v, np.zeros_like(t)


def test_a_robot_at_rest_on_the_goal_reaches_it_when_the_reference_does():
    found = goal_figures(*stopping_at(1.0), goal=(1.0, 0.0, 0.0), arrival=4.5, start=0.0)
    assert found['goal_reached'] is True
    assert found['time_to_goal'] == pytest.approx(4.5)          # from the reference's arrival
    assert found['time_to_goal_ratio'] == pytest.approx(1.0)
    assert found['final_goal_position_error'] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('x_end, speed_after, yaw, why', [
    (0.7, 0.0, 0.0, 'stops 0.3 m short'),
    (1.0, 0.3, 0.0, 'still moving at 0.3 m/s'),
    (1.0, 0.0, 0.3, 'turned 0.3 rad off the goal yaw'),
])
def test_a_robot_that_stops_short_moves_on_or_points_away_does_not_reach_the_goal(
        x_end, speed_after, yaw, why):
    t, x, y, theta, v, w = stopping_at(x_end, speed_after=speed_after)
    found = goal_figures(t, x, y, theta + yaw, v, w, goal=(1.0, 0.0, 0.0), arrival=4.0,
                         start=0.0)
    assert found['goal_reached'] is False, why
    assert found['time_to_goal'] is None and found['time_to_goal_ratio'] is None
    assert found['final_goal_position_error'] == pytest.approx(1.0 - x_end, abs=1e-12)
    assert found['final_yaw_error'] == pytest.approx(yaw, abs=1e-12)


def test_the_stop_test_sees_a_chattering_robot_at_the_goal_as_stopped_a_moving_one_not():
    # At the goal the ISMC's switching term makes the odometry twist chatter (±0.7 m/s, a
    # period of 4 steps at 200 Hz) while the pose stays within millimetres: the mean over
    # 0.1 s is what a filtered estimate would report.
    t = np.arange(0.0, 1.0, 0.005)
    chatter = 0.7 * np.tile([1.0, 0.0, -1.0, 0.0], t.size // 4)
    x = 1.0 + np.cumsum(chatter) * 0.005
    speed, turn = mean_velocity(t, x, np.zeros_like(t), np.zeros_like(t))
    assert np.abs(chatter).max() > 0.25 and np.all(speed[t >= 0.1] < 0.05)
    assert speed[0] == np.inf and np.all(turn[t >= 0.1] == 0.0)
    moving, _ = mean_velocity(t, 0.3 * t, np.zeros_like(t), np.zeros_like(t))
    np.testing.assert_allclose(moving[1:], 0.3, rtol=1e-9)


def test_the_goal_check_is_nav2s_and_its_tolerances_can_be_widened():
    t, x, y, theta, v, w = stopping_at(0.7)
    wide = GoalChecker(xy_goal_tolerance=0.35)
    found = goal_figures(t, x, y, theta, v, w, goal=(1.0, 0.0, 0.0), arrival=4.0, start=1.0,
                         checker=wide)
    assert found['goal_reached'] is True
    assert found['time_to_goal'] == pytest.approx(3.0)
    assert found['time_to_goal_ratio'] == pytest.approx(1.0)      # planned: 4 − 1 s


def test_the_limit_figures_of_a_known_series():
    t = np.arange(0.0, 2.0, 0.01)
    v = np.minimum(0.3 * t, 0.4)               # 0.3 m/s² up to 0.4 m/s
    w = np.full_like(t, -0.5)
    found = limit_figures(t, v, w, PathTimingParams())
    assert found['v'] == pytest.approx(0.4) and found['w'] == pytest.approx(0.5)
    assert found['acceleration'] == pytest.approx(0.3)
    assert found['lateral_acceleration'] == pytest.approx(0.2)
    assert found['wheel_speed'] == pytest.approx((0.4 + 0.5 * 0.25) / 0.1)


def test_a_reference_over_the_profile_fails_unless_the_path_was_timed_by_its_stamps():
    within = {'v': 0.5, 'w': 1.0, 'acceleration': 0.5, 'lateral_acceleration': 0.3,
              'wheel_speed': 6.0}
    evidence = PathEvidence(figures={}, missing=None, limits=PathTimingParams(),
                            profile_timed=None, reference=within, commands=within)
    assert reference_within_profile(evidence, DEFAULT_INVARIANTS).ok is True
    over = PathEvidence(**{**evidence.__dict__, 'reference': {**within, 'v': 0.6}})
    check = reference_within_profile(over, DEFAULT_INVARIANTS)
    assert check.ok is False and check.why == 'over: v 0.6 > 0.5'
    timed = PathEvidence(**{**over.__dict__, 'profile_timed': 'a timed path'})
    assert reference_within_profile(timed, DEFAULT_INVARIANTS).ok is None


def test_the_path_keys_are_spec_keys_and_the_commands_rule_is_off_by_default():
    assert set(PATH_FIGURES) - {'goal_reached'} <= set(SPEC_METRICS)
    assert 'goal_reached' not in SPEC_METRICS
    assert DEFAULT_INVARIANTS['goal_reached'] is True
    assert DEFAULT_INVARIANTS['commands_within_profile'] is False
    spec = parse_spec({'metrics': {'rms_cross_track_error': {'max': 0.001}},
                       'invariants': {'commands_within_profile': True}})
    assert spec.bounds[0].metric == 'rms_cross_track_error'
    assert spec.invariants['commands_within_profile'] is True


def test_a_paper_bag_gets_no_path_figure_and_no_path_check():
    report = check_bag(REPO_ROOT / 'bags' / 'paper_b.mcap')
    assert not set(PATH_FIGURES) & set(report.to_json())
    names = {check.name for check in report.checks}
    assert not names & {'path', 'goal_reached', 'reference_within_profile',
                        'commands_within_profile'}
    assert 'path:' not in report.to_text()


# ------------------------------------------------------------------ one recorded path run
def copy_bag(source: Path, target: Path, *, drop_topics=(), until_ns=None) -> Path:
    """Write the bag again, without some topics or without what was logged after a time."""
    with open_bag(source) as bag:
        info = bag.topics()
        record = bag.metadata('ismc_run')
        raw = bag.raw_by_topic()
    kept = [topic for topic in info if topic not in drop_topics]
    rows = sorted((time, topic, index, data) for topic in kept
                  for index, (data, time) in enumerate(zip(*raw.get(topic, ([], []))))
                  if until_ns is None or time <= until_ns)
    with BagWriter(target) as out:
        out.add_metadata('ismc_run', record)
        for topic in kept:
            out.add_topic(topic, info[topic].type_name, list(info[topic].qos_profiles))
        for time, topic, _, data in rows:
            out.write(topic, data, time, time)
    return target


@pytest.fixture(scope='module')
def path_run(tmp_path_factory):
    """Run a short L in lock-step in-process, recorded by the recorder node; check it."""
    pytest.importorskip('rclpy')
    from ismc_controller.launch.recording import recorder_parameters
    from ismc_controller.launch.runner import run_in_process
    from ismc_controller.ros.recorder_node import Recorder
    from ismc_controller.system.scenarios import on_path
    from rclpy.parameter import Parameter
    directory = tmp_path_factory.mktemp('path_run')
    route = directory / 'short_l.csv'
    route.write_text(ROUTE, encoding='utf-8')
    scenario = on_path(str(route)).replace(plant={'odom_rate': 100.0})
    bag = directory / 'short_l.mcap'

    def recorder(context, namespace):
        values = recorder_parameters(bag, scenario, True)
        return Recorder(context=context, namespace=namespace, parameter_overrides=[
            Parameter(name, value=value) for name, value in values.items()])

    outcome = run_in_process(scenario, timeout=120.0, extra_nodes=[recorder])
    assert outcome.failures == []
    return {'bag': bag, 'scenario': scenario, 'report': check_bag(bag),
            'directory': directory}


@pytest.mark.ros
def test_a_recorded_path_run_reaches_its_goal_on_the_path_within_the_profile(path_run):
    report = path_run['report']
    checks = {check.name: check for check in report.checks}
    assert report.verdict['result'] == 'pass', report.verdict
    assert checks['goal_reached'].ok is True
    assert checks['reference_within_profile'].ok is True
    assert checks['commands_within_profile'].ok is None           # off by default
    figures = report.figures
    assert figures['paths_received'] == 1
    assert 0.65 < figures['path_length'] < 0.75                      # corner rounded
    assert figures['planned_duration'] == pytest.approx(     # the run: the path + its tail
        path_run['scenario'].plant.duration - GOAL_TAIL, abs=0.05)
    assert figures['rms_cross_track_error'] < 1e-3
    assert figures['max_cross_track_error'] < 5e-3
    assert figures['rms_heading_error'] < 0.05       # at 100 Hz the switching term chatters
    assert 1.0 <= figures['time_to_goal_ratio'] < 1.01
    assert figures['final_goal_position_error'] < 0.01
    assert figures['max_abs_reference_v'] <= 0.5 * (1 + 1e-6)
    data = report.to_json()
    assert data['rms_cross_track_error'] == figures['rms_cross_track_error']
    assert 'path: paths_received 1' in report.to_text()


@pytest.mark.ros
def test_the_html_report_shows_the_path_figures(path_run, monkeypatch):
    from ismc_controller.bag import plots
    from ismc_controller.bag.check import html
    for _, _, function in html.FIGURES:        # the paper's figures are test_report_html's
        monkeypatch.setattr(plots, function, lambda *args: None)
    monkeypatch.setattr(plots, 'inline_svg', lambda figure: '<svg></svg>')
    page = html.render(path_run['report'])
    table = page[page.index('<table id="path">'):]
    table = table[:table.index('</table>')]
    for name in ('rms_cross_track_error', 'time_to_goal_ratio', 'max_abs_command_acceleration'):
        assert f'<td>{name}</td>' in table
    assert '[invariant] goal_reached' in page


@pytest.mark.ros
def test_the_commands_fail_the_profile_when_a_spec_switches_the_rule_on(path_run):
    # The ISMC's switching term (M = 3) drives v past the path's 0.5 m/s (module docstring).
    spec = Spec(invariants=dict(DEFAULT_INVARIANTS, commands_within_profile=True))
    report = check_bag(path_run['bag'], spec)
    check = next(c for c in report.checks if c.name == 'commands_within_profile')
    assert check.ok is False and check.why.startswith('over: v ')
    assert report.figures['max_abs_command_v'] > 0.5
    assert report.verdict['result'] == 'fail'


@pytest.mark.ros
def test_a_spec_bound_on_a_path_figure_can_fail(path_run):
    spec = parse_spec({'metrics': {'max_cross_track_error': {'max': 1e-9, 'why': 'tight'}}})
    report = check_bag(path_run['bag'], spec)
    assert any(r.startswith('max_cross_track_error = ') for r in report.verdict['reasons'])


@pytest.mark.ros
def test_a_path_run_whose_bag_ends_short_of_the_goal_fails_goal_reached(path_run):
    duration_ns = int(path_run['scenario'].plant.duration * 1e9)
    cut = copy_bag(path_run['bag'], path_run['directory'] / 'cut.mcap',
                   until_ns=duration_ns // 4)
    report = check_bag(cut)                       # no shipped spec: the invariants
    check = next(c for c in report.checks if c.name == 'goal_reached')
    assert check.ok is False and 'before the reference reaches the goal' in check.why
    assert report.figures['final_goal_position_error'] > 0.25
    assert any(r.startswith('goal_reached = no') for r in report.verdict['reasons'])


@pytest.mark.ros
def test_a_path_run_without_reference_path_says_what_is_missing(path_run):
    bare = copy_bag(path_run['bag'], path_run['directory'] / 'bare.mcap',
                    drop_topics={'/reference_path'})
    report = check_bag(bare)
    check = next(c for c in report.checks if c.name == 'path')
    assert check.ok is False
    assert 'no reference_path message' in check.why
    assert report.verdict['result'] == 'fail'
    assert report.figures['rms_cross_track_error'] is None
