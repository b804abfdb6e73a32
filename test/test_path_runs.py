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
Runs on a user's path (``kind: path``; system.references, system.scenarios, ``ismc_run --path``).

Tiers: unit (the table, the file's resolution, the scenario placed on the path), the ROS-free
simulation, the batched one (path rows against the scalar loop), the nodes over DDS in
lock-step in one process, and ``ismc_run`` as a user starts it.  The yardstick is the paper's
circle (45) given as the timed file ``config/paths/paper_circle_timed.csv`` (one pose every 50
ms for one turn): its reference must reproduce the analytic one, and case (c) run on it must
track as case (c) on the analytic circle from the same start.
"""

import json
import math
import os
from pathlib import Path
import subprocess
import sys

from ismc_controller.core.parameters import from_mapping, ParameterError, specs
from ismc_controller.core.path_input import PathError
from ismc_controller.core.path_profile import PathTimingParams
from ismc_controller.core.trajectories import Trajectory, TrajectoryParams
from ismc_controller.system.batch import (columns_from_scenarios, complete_columns,
                                          place_on_paths, PLACEMENT_COLUMNS, simulate_batch,
                                          validate_columns)
from ismc_controller.system.references import build_trajectory, resolve_path_file
from ismc_controller.system.scenarios import GOAL_TAIL, load_scenario, on_path, place_on_path
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
CIRCLE_FILE = 'config/paths/paper_circle_timed.csv'
PAPER_CIRCLE = TrajectoryParams(kind='circle', radius=2.0, angular_frequency=1.0)
# The timed circle against (45), stated tolerances: over the whole turn (the ends' clamped
# slopes come from the cubic through the first / last four poses: O(h³)) ...
WHOLE_TURN = {'position': 1e-6, 'theta': 5e-5, 'v': 1e-5, 'w': 5e-3}     # m, rad, m/s, rad/s
# ... and from the third pose in, where the spline's interior bounds (E) of core.path_curve
# hold: 5/384·h⁴·Rω⁴ = 1.6e-7 m, 1/24·h³·Rω⁴ = 1.0e-5 m/s.
INTERIOR = {'position': 1.6e-7, 'theta': 5e-6, 'v': 1e-6, 'w': 1e-3}
RMS_AGREEMENT = 0.05        # the path run's RMS within 5 % of the analytic run's


def path_table(path_file, **limits):
    return TrajectoryParams(kind='path', path_file=path_file,
                            **{f'path_{name}': value for name, value in limits.items()})


def deviations(got, exact):
    return {'position': np.max(np.hypot(*(got[:, :2] - exact[:, :2]).T)),
            'theta': np.max(np.abs(got[:, 2] - exact[:, 2])),
            'v': np.max(np.abs(got[:, 3] - exact[:, 3])),
            'w': np.max(np.abs(got[:, 4] - exact[:, 4]))}


@pytest.mark.parametrize('span, bounds', [((0.0, 6.3), WHOLE_TURN),
                                          ((0.15, 6.15), INTERIOR)],
                         ids=['whole_turn', 'interior'])
def test_the_timed_circle_file_reproduces_the_analytic_reference(span, bounds):
    reference = build_trajectory(path_table(CIRCLE_FILE))
    analytic = Trajectory(PAPER_CIRCLE)
    times = np.linspace(*span, 4001)
    got = np.array([reference.sample(float(t)) for t in times])
    exact = np.array([analytic.sample(float(t)) for t in times])
    found = deviations(got, exact)
    for key, bound in bounds.items():
        assert found[key] <= bound, f'{key}: {found[key]:.3g} > {bound:g}'
    assert reference.path.timed and reference.path.duration == pytest.approx(6.3)


@pytest.mark.parametrize('params', [PAPER_CIRCLE,
                                    TrajectoryParams(kind='figure_eight', amplitude=1.5,
                                                     angular_frequency=-0.5),
                                    TrajectoryParams(kind='line', speed=-0.7, heading=0.3)],
                         ids=lambda p: p.kind)
def test_the_analytic_kinds_are_built_as_before(params):
    built = build_trajectory(params)
    plain = Trajectory(params)
    assert built.path is None
    for t in np.linspace(-1.0, 20.0, 211):
        assert built.sample(float(t)) == plain.sample(float(t))    # bit for bit


def test_the_path_limits_are_the_path_timing_table():
    table = path_table('paths/slalom.csv', v_max=0.3, corner_radius=0.4)
    assert table.path_timing() == PathTimingParams(v_max=0.3, corner_radius=0.4)
    mine = {s.ros_name: s for s in specs(TrajectoryParams)}
    for source in specs(PathTimingParams):
        copy = mine[f'path.{source.ros_name}']
        assert (copy.default, copy.description, copy.unit, copy.minimum, copy.maximum) == \
            (source.default, source.description, source.unit, source.minimum, source.maximum)
    slow = build_trajectory(table)
    assert np.max(slow.path.arrays.v) == pytest.approx(0.3)


def test_a_path_needs_its_file_and_its_limits_must_resolve_a_corner():
    with pytest.raises(ParameterError, match='path_file'):
        from_mapping(TrajectoryParams, {'kind': 'path'})
    with pytest.raises(ParameterError, match='path.corner_radius'):
        from_mapping(TrajectoryParams, {'kind': 'path', 'path_file': 'paths/slalom.csv',
                                        'path_corner_radius': 0.05,
                                        'path_resample_step': 0.05})
    with pytest.raises(ValueError, match='build_trajectory'):
        Trajectory(path_table('paths/slalom.csv'))


def test_a_relative_path_file_is_found_in_the_config_directories(tmp_path, monkeypatch):
    expected = REPO_ROOT / 'config' / 'paths' / 'warehouse.yaml'
    monkeypatch.chdir(tmp_path)                          # not from the repository root
    assert resolve_path_file('paths/warehouse.yaml') == expected
    assert resolve_path_file('config/paths/warehouse.yaml') == expected
    # an installed share/ under AMENT_PREFIX_PATH holds files the source tree does not
    share = tmp_path / 'prefix' / 'share' / 'ismc_controller' / 'config' / 'paths'
    share.mkdir(parents=True)
    (share / 'mine.csv').write_text('x,y\n0,0\n1,0\n', encoding='utf-8')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'prefix'))
    assert resolve_path_file('paths/mine.csv') == share / 'mine.csv'
    # then the working directory
    (tmp_path / 'route.csv').write_text('x,y\n0,0\n2,0\n', encoding='utf-8')
    assert resolve_path_file('route.csv') == tmp_path / 'route.csv'
    with pytest.raises(PathError, match='no such path file') as info:
        resolve_path_file('paths/nowhere.csv')
    assert str(share / 'nowhere.csv') in str(info.value)


@pytest.mark.parametrize('name, heading', [('warehouse.yaml', 0.0),
                                           ('slalom.csv', math.atan2(0.156434, 0.2))])
def test_the_plant_starts_at_the_first_pose_heading_along_the_path(name, heading):
    scenario = on_path(f'config/paths/{name}')
    reference = build_trajectory(scenario.trajectory)
    start = reference.sample(0.0)
    plant = scenario.plant
    assert (plant.initial_x, plant.initial_y, plant.initial_theta) == start[:3]
    assert (plant.initial_x, plant.initial_y) == (0.0, 0.0)
    assert plant.initial_theta == pytest.approx(heading, abs=1e-12)
    # to the goal and GOAL_TAIL on, with the goal checker on
    assert plant.duration == reference.path.duration + GOAL_TAIL
    assert scenario.path_following.enabled
    # undisturbed ISMC at 200 Hz without a scenario, named after the file
    assert scenario.name == f'path_{Path(name).stem}'
    assert scenario.controller.mode == 'ismc' and scenario.disturbance.mode == 'none'
    assert scenario.plant.odom_rate == 200.0


def test_a_scenario_on_a_path_keeps_its_disturbance_rates_and_gains():
    base = load_scenario('paper_c')
    scenario = on_path(CIRCLE_FILE, base)
    assert scenario.name == 'paper_c_path_paper_circle_timed'
    assert (scenario.controller, scenario.disturbance, scenario.plant.odom_rate) == \
        (base.controller, base.disturbance, base.plant.odom_rate)
    assert scenario.trajectory.kind == 'path'


def test_ismc_run_places_a_parameters_file_of_kind_path_on_its_path(tmp_path):
    import argparse
    from ismc_controller.system.scenarios import dump_scenario
    from ismc_controller.tools.run import scenario_of
    off = on_path('paths/slalom.csv').replace(plant={'initial_x': 5.0, 'duration': 1.0})
    dump_scenario(off, tmp_path / 'mine.yaml')
    args = argparse.Namespace(scenario=str(tmp_path / 'mine.yaml'), path=None,
                              control_rate=None, duration=None)
    scenario, changed = scenario_of(args)
    assert changed == []
    assert scenario.plant.initial_x == 0.0
    assert scenario.plant.duration == on_path('paths/slalom.csv').plant.duration


# --------------------------------------------------------------------------- the batch
def smooth_base():
    """Case (b) with a boundary layer: a smooth loop, so batch and scalar agree to 1e-9."""
    return load_scenario('paper_b').replace(controller={'phi': 0.05})


def test_a_batch_runs_path_rows_as_the_scalar_loop_runs_their_scenarios(tmp_path):
    """
    Path rows of a batch equal the scalar runs of their scenarios.

    Two files, one of them under two speed limits, and an analytic row in one timing group;
    a short route of the user's, placed and run to its end, in a group of its own.

    Tolerance: each path row's reference is the scalar loop's own sample (the trajectory
    built once by build_trajectory, sampled by its scalar sample(t)): equal to the bit.  The
    law and the plant are the numpy forms of the scalar arithmetic, a few ulp apart in
    sin/cos/atan2, and the loop is smooth (φ > 0), so the metrics agree to 1e-9 relative, as
    test_batch holds the analytic rows to.  The batch has no goal checker (system/batch.py):
    the scalar runs it is held to run without one.
    """
    base = smooth_base().replace(path_following={'enabled': False})
    short = {'duration': 0.6}
    slalom = on_path('paths/slalom.csv', base).replace(plant=short)
    route = tmp_path / 'route.csv'
    route.write_text('x,y\n0,0\n0.3,0.15\n', encoding='utf-8')
    scenarios = [slalom,
                 slalom.replace(trajectory={'path_v_max': 0.3}),
                 on_path('paths/warehouse.yaml', base).replace(plant=short),
                 base.replace(plant=short),
                 on_path(str(route), base.replace(trajectory={'path_a_max': 2.0}))]
    scenarios = [s.replace(path_following={'enabled': False}) for s in scenarios]
    assert scenarios[4].plant.duration < 1.0 + GOAL_TAIL
    result = simulate_batch(columns_from_scenarios(scenarios), record=True)
    assert not result.failed.any()
    for row, scenario in enumerate(scenarios):
        scalar = simulate(scenario)
        for key, value in scalar.metrics().items():
            got = result.metrics[key][row]
            if value is None:
                assert np.isnan(got), (row, key)
            else:
                assert got == pytest.approx(value, rel=1e-9, abs=1e-12), (row, key)
        [(group, column)] = [(g, list(g['rows']).index(row)) for g in result.series
                             if row in g['rows']]
        np.testing.assert_array_equal(group['qr'][:, column, :], scalar.qr)
        np.testing.assert_array_equal(group['ur'][:, column, :], scalar.ur)


def test_place_on_paths_places_a_row_as_place_on_path_places_its_scenario():
    base = smooth_base()
    on_slalom = base.replace(trajectory={'kind': 'path', 'path_file': 'paths/slalom.csv'})
    columns = complete_columns(columns_from_scenarios([on_slalom, base]))
    placed = place_on_paths(columns)
    expected = columns_from_scenarios([place_on_path(on_slalom), base])
    for column in PLACEMENT_COLUMNS:
        np.testing.assert_array_equal(placed[column], expected[column].astype(float))
    kept = place_on_paths(columns, keep=['plant.duration'])
    assert kept['plant.duration'].tolist() == [base.plant.duration] * 2
    assert kept['plant.initial_x'][0] == 0.0 and kept['plant.initial_x'][1] == 2.0


def test_a_batch_refuses_a_path_it_cannot_build_naming_the_file_and_the_row():
    nowhere = smooth_base().replace(trajectory={'kind': 'path',
                                                'path_file': 'paths/nowhere.csv'})
    with pytest.raises(ParameterError) as error:
        simulate_batch(columns_from_scenarios([smooth_base(), nowhere]))
    text = str(error.value)
    assert 'row 1: trajectory.path_file: paths/nowhere.csv: no such path file' in text
    with pytest.raises(ParameterError, match='row 1: trajectory.path_file: paths/nowhere'):
        place_on_paths(complete_columns(columns_from_scenarios([smooth_base(), nowhere])))
    problems = validate_columns(complete_columns(
        {'trajectory.kind': np.array(['circle', 'path'], dtype=object)}))
    assert problems == ['row 1: trajectory: path_file: a path trajectory needs its file '
                        '(CSV or YAML)']


def circle_scenarios():
    """
    Case (c) on the timed circle file, and on (45) from the same start for as long.

    Both to the end of the path only: after it the path's reference rests at its goal (the
    controller holds zero there, and case (c)'s disturbance moves the robot) while (45) goes
    on round the circle.
    """
    path = on_path(CIRCLE_FILE, load_scenario('paper_c'))
    path = path.replace(plant={'duration': path.plant.duration - GOAL_TAIL},
                        path_following={'enabled': False})   # no goal in the window
    analytic = load_scenario('paper_c').replace(
        plant={'initial_x': 0.0, 'initial_y': 0.0, 'initial_theta': 0.0,
               'duration': path.plant.duration})
    return path, analytic


def test_the_simulation_follows_the_path_of_the_reference_builder():
    path, _ = circle_scenarios()
    result = simulate(path)
    reference = build_trajectory(path.trajectory)
    expected = np.array([reference.sample(float(t)) for t in result.t])
    np.testing.assert_array_equal(result.qr, expected[:, :3])
    np.testing.assert_array_equal(result.ur, expected[:, 3:])


def test_case_c_on_the_timed_circle_simulates_as_on_the_analytic_circle():
    path, analytic = circle_scenarios()
    on_file, on_curve = simulate(path).metrics(), simulate(analytic).metrics()
    assert on_file['rms_position_error'] == pytest.approx(on_curve['rms_position_error'],
                                                          rel=RMS_AGREEMENT)


# ------------------------------------------------------------------ nodes over DDS (lock-step)
@pytest.mark.ros
def test_a_lockstep_run_on_the_timed_circle_is_within_5_percent_of_the_analytic_run():
    pytest.importorskip('rclpy')
    from ismc_controller.launch.runner import run_in_process
    path, analytic = circle_scenarios()
    on_file, on_curve = run_in_process(path), run_in_process(analytic)
    for outcome in (on_file, on_curve):
        assert not outcome.failures, outcome.failures
        assert outcome.metrics['missed_steps'] == 0
    rms_file = on_file.metrics['rms_position_error']
    rms_curve = on_curve.metrics['rms_position_error']
    assert abs(rms_file / rms_curve - 1.0) <= RMS_AGREEMENT, (rms_file, rms_curve)
    # the reference node timed the same path as the simulation: the run is the simulation's
    simulated = simulate(path)
    odom = on_file.monitor_data['odom']
    poses = np.array([row[1:3] for row in odom])
    assert poses.shape[0] == simulated.t.size
    np.testing.assert_allclose(poses, simulated.q[:, :2], rtol=0, atol=1e-9)
    assert rms_file == pytest.approx(simulated.metrics()['rms_position_error'], abs=1e-9)


# ------------------------------------------------------------------ ismc_run as a user starts it
def ismc_run(*args, cwd=REPO_ROOT, timeout=600):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run([sys.executable, '-m', 'ismc_controller.tools.run', *args],
                          env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.ros
@pytest.mark.extended
def test_ismc_run_on_a_short_route_of_the_users_exits_0_and_its_bag_passes(tmp_path):
    # make test-extended's, with the warehouse route (58 s of path, 32 s of wall): make
    # test's representative of a path run is test_planner_loop.py's lock-step run (a plan
    # from a planner that is not ours, through ismc_run and its check).
    pytest.importorskip('rclpy')
    route = tmp_path / 'short_route.csv'
    route.write_text('# an L: 1.5 m east, then 1 m north\nx,y\n0,0\n1.5,0\n1.5,1.0\n',
                     encoding='utf-8')
    out = tmp_path / 'short'
    done = ismc_run('--path', str(route), '--out', str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'verdict: PASS' in done.stdout and 'Traceback' not in done.stderr
    report = json.loads((out / 'metrics.json').read_text())
    assert report['scenario'] == 'path_short_route' and report['failures'] == []
    scenario = load_scenario(str(out / 'scenario.yaml'))
    assert scenario.trajectory.kind == 'path'
    assert (scenario.plant.initial_x, scenario.plant.initial_y,
            scenario.plant.initial_theta) == (0.0, 0.0, 0.0)
    assert report['metrics']['samples'] == round(scenario.plant.duration * 200.0) + 1
    assert report['metrics']['rms_position_error'] < 0.01


@pytest.mark.ros
@pytest.mark.extended
@pytest.mark.timeout(900)
def test_ismc_run_on_the_warehouse_path_exits_0_and_its_bag_passes_ismc_check(tmp_path):
    pytest.importorskip('rclpy')
    out = tmp_path / 'warehouse'
    done = ismc_run('--path', 'config/paths/warehouse.yaml', '--out', str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'verdict: PASS' in done.stdout and 'Traceback' not in done.stderr
    report = json.loads((out / 'metrics.json').read_text())
    assert report['scenario'] == 'path_warehouse' and report['failures'] == []
    bag = out / 'path_warehouse.mcap'
    checked = subprocess.run([sys.executable, '-m', 'ismc_controller.bag.check', str(bag),
                              '--json', str(tmp_path / 'check.json')], cwd=REPO_ROOT,
                             capture_output=True, text=True, timeout=300)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    verdict = json.loads((tmp_path / 'check.json').read_text())
    # judged by the shipped path spec (not by the invariants only) and passed
    assert Path(verdict['spec']['path']).name == 'path_warehouse.yaml'
    assert verdict['verdict']['result'] == 'pass'
    # the plant started on the path's first pose and the run lasted the path
    scenario = load_scenario(str(out / 'scenario.yaml'))
    assert scenario.trajectory.kind == 'path'
    assert (scenario.plant.initial_x, scenario.plant.initial_y) == (0.0, 0.0)
    assert report['metrics']['samples'] == round(scenario.plant.duration * 200.0) + 1


@pytest.mark.parametrize('text, line, what', [
    ('# a route\nx,t\n0,0\n1,1\n', 2, "missing column 'y'"),
    ('# a route\n# two comments\nx,y\n0,0\n1,0\nnan,2\n3,3\n', 6, 'x[2] = nan is not finite'),
    ('x,y\n0,0\n1,inf\n', 3, 'is not finite'),
    ('x,y\n0,0\n1\n', 3, '1 values for the 2 columns'),
], ids=['missing_column', 'nan', 'infinite', 'short_line'])
def test_ismc_run_refuses_a_bad_path_file_naming_its_file_and_line(tmp_path, text, line, what):
    bad = tmp_path / 'bad_route.csv'
    bad.write_text(text, encoding='utf-8')
    done = ismc_run('--path', str(bad), '--out', str(tmp_path / 'out'), '--no-record',
                    timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f'{bad} line {line}: ' in done.stderr and what in done.stderr, done.stderr
    assert 'Traceback' not in done.stderr + done.stdout
    assert not (tmp_path / 'out' / 'logs').exists()       # refused before any node started


def test_ismc_run_refuses_a_path_file_that_is_nowhere(tmp_path):
    done = ismc_run('--path', 'paths/no_such_route.csv', '--out', str(tmp_path / 'out'),
                    cwd=tmp_path, timeout=120)
    assert done.returncode == 2
    assert 'no_such_route.csv: no such path file' in done.stderr
    assert 'Traceback' not in done.stderr
