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
Fleets: namespaces, the fleet file, lock-step per robot, the fleet bag and its check.

Unit tier (no ROS) for the names and the file; a fleet bag built from simulated solo runs
for ``ismc_check``'s table; node and process tiers for the runs themselves: each robot of a
fleet equals its solo run (the ROS-free simulation, ≤ 1e-9) whatever the number of robots.
"""

import json
from pathlib import Path

from ismc_controller.bag.check import main as check_main, Spec
from ismc_controller.bag.check.fleet import check_fleet, run_namespaces
from ismc_controller.bag.writer import BagWriter
from ismc_controller.core.parameters import ParameterError
from ismc_controller.system import contract
from ismc_controller.system.fleet import load_fleet, parse_fleet, Robot, robot_names
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
from ismc_controller.tools import run
import numpy as np
import pytest
import yaml


# --------------------------------------------------------------------------------- names
@pytest.mark.parametrize('given, qualified', [
    ('robot1', '/robot1'), ('/robot1', '/robot1'), ('/robot1/', '/robot1'),
    ('site_a/robot_2', '/site_a/robot_2'), ('', ''), ('/', '')])
def test_a_namespace_is_qualified(given, qualified):
    assert contract.qualify_namespace(given) == qualified


@pytest.mark.parametrize('bad, part', [('robot-1', 'robot-1'), ('1robot', '1robot'),
                                       ('a//b', "''"), ('robot 1', 'robot 1')])
def test_a_bad_namespace_is_refused_naming_the_part(bad, part):
    with pytest.raises(ValueError, match='is not a ROS namespace') as error:
        contract.qualify_namespace(bad)
    assert part in str(error.value)


def test_each_robot_has_its_own_clock_topic_and_remap():
    assert contract.clock_topic('') == '/clock'
    assert contract.clock_topic('robot_3') == '/robot_3/clock'
    assert contract.clock_remap('robot_3') == ('-r', '/clock:=/robot_3/clock')
    assert contract.clock_remap('') == ()
    assert contract.run_record_name('/robot_3') == 'ismc_run/robot_3'
    assert contract.run_record_name('') == 'ismc_run'


def test_robot_names_default_given_and_refused():
    assert robot_names(3) == ['/robot_0', '/robot_1', '/robot_2']
    assert robot_names(2, ['a', '/b']) == ['/a', '/b']
    for count, names, message in ((0, None, 'between 1'), (2, ['a'], '1 namespaces given'),
                                  (2, ['a', '/a'], 'given twice'),
                                  (2, ['a', 'a/b'], 'lies inside'), (1, ['/'], 'the root')):
        with pytest.raises(ValueError, match=message):
            robot_names(count, names)


# ---------------------------------------------------------------------------- fleet file
def test_a_fleet_file_gives_each_robot_its_scenario_and_overrides(tmp_path):
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump({
        'scenario': 'paper_c', 'overrides': {'plant': {'duration': 2.0}},
        'robots': [{'name': 'robot_0'}, {'name': 'scout', 'scenario': 'paper_b'},
                   {'overrides': {'plant': {'initial_x': 1.5}, 'disturbance': {'seed': 7},
                                  'controller': {'kx': 8.0}}}]}))
    robots = load_fleet(str(path))
    assert [r.namespace for r in robots] == ['/robot_0', '/scout', '/robot_2']
    assert [r.scenario.plant.duration for r in robots] == [2.0, 2.0, 2.0]
    assert robots[1].scenario.controller == presets()['paper_b'].controller
    third = robots[2].scenario
    assert (third.plant.initial_x, third.disturbance.seed, third.controller.kx) == (1.5, 7, 8.0)
    # changed scenarios are no longer the case their spec was written for
    assert [r.scenario.name for r in robots] == ['paper_c+robot_0', 'paper_b+scout',
                                                 'paper_c+robot_2']
    unchanged = parse_fleet({'robots': [{'scenario': 'paper_b'}]})
    assert unchanged[0].scenario == presets()['paper_b']


def test_the_shipped_fleet_file_is_a_small_monte_carlo():
    robots = load_fleet(str(Path(__file__).resolve().parents[1] / 'config' / 'fleets' /
                            'monte_carlo.yaml'))
    assert len(robots) == 4
    assert len({r.scenario.disturbance.seed for r in robots}) == 4
    assert all(r.scenario.disturbance.p1_noise_amplitude == 0.5 for r in robots)


@pytest.mark.parametrize('data, message', [
    ({}, 'non-empty list "robots"'),
    ({'robots': []}, 'non-empty list "robots"'),
    ({'robots': [{}]}, 'no scenario'),
    ({'scenario': 'paper_b', 'robots': [{'gains': 1}]}, 'unknown key(s) gains'),
    ({'scenario': 'paper_b', 'robot': []}, 'non-empty list'),
    ({'scenario': 'paper_b', 'robots': [{}], 'extra': 1}, 'unknown key(s) extra'),
    ({'scenario': 'paper_b', 'robots': [{'overrides': {'gearbox': {}}}]}, 'unknown table'),
    ({'scenario': 'paper_b', 'robots': [{'overrides': {'controller': {'kx': -1.0}}}]},
     'kx'),
    ({'scenario': 'paper_b', 'robots': [{'overrides': {'plant': 3}}]}, 'must be a mapping'),
    ({'scenario': 'nowhere', 'robots': [{}]}, 'neither a preset'),
    ({'scenario': 'paper_b', 'robots': [{'name': 'a'}, {'name': '/a'}]}, 'given twice'),
    ({'scenario': 'paper_b', 'robots': [{'name': 'bad-name'}]}, 'not a ROS namespace'),
])
def test_a_bad_fleet_is_refused_with_the_reason(data, message):
    with pytest.raises(ParameterError) as error:
        parse_fleet(data)
    assert message in str(error.value)


def test_every_problem_of_a_fleet_file_is_listed(tmp_path):
    with pytest.raises(ParameterError) as error:
        parse_fleet({'scenario': 'paper_b', 'robots': [{'name': 'x-1'}, {'colour': 'red'}]})
    assert len(error.value.problems) == 2
    assert 'robots[0]' in error.value.problems[0] and 'robots[1]' in error.value.problems[1]
    with pytest.raises(ParameterError, match='does not exist'):
        load_fleet(str(tmp_path / 'missing.yaml'))
    (tmp_path / 'broken.yaml').write_text('robots: [')
    with pytest.raises(ParameterError, match='not valid YAML'):
        load_fleet(str(tmp_path / 'broken.yaml'))


@pytest.mark.parametrize('argv, message', [
    (['paper_b', '--namespace', 'robot-1'], 'not a ROS namespace'),
    (['paper_b', '--robots', '0'], 'between 1'),
    (['paper_b', '--robots', '2', '--namespace', 'only_one'], '1 namespaces given for 2'),
    (['--robots', '2'], 'a scenario is needed'),
    (['--fleet', 'no_such_fleet.yaml'], 'does not exist'),
])
def test_ismc_run_refuses_a_bad_fleet_in_one_line_before_starting(argv, message, capsys,
                                                                  tmp_path):
    assert run.main(argv + ['--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('ismc_run: ') and message in err and '\n' not in err
    assert not (tmp_path / 'out' / 'logs').exists()  # nothing was started


def test_bag_per_robot_without_a_fleet_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as code:
        run.main(['paper_b', '--bag-per-robot'])
    assert code.value.code == 2
    assert '--bag-per-robot needs --robots N' in capsys.readouterr().err


# ------------------------------------------------------------------------ the fleet check
rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402,I100
from geometry_msgs.msg import Twist  # noqa: E402
from ismc_controller.launch.fleet import concurrent_rate, run_fleet  # noqa: E402
from ismc_controller.launch.recording import run_context  # noqa: E402
from ismc_controller.launch.runner import run_in_process  # noqa: E402
from ismc_controller.ros.conversions import ns_to_stamp, vector3_stamped  # noqa: E402
from ismc_controller.ros.qos import bag_qos  # noqa: E402
from ismc_controller.ros.recorder_node import KNOWN_TOPICS  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402


def write_fleet_bag(path: Path, cases, missed=None, duration=None):
    """
    Write a fleet bag as the fleet recorder does: each robot's simulated run under its name.

    :param cases: {namespace: preset}.
    :param missed: {namespace: n}: that robot's plant reports n missed steps on /diagnostics.
    :param duration: every run this long [s] (None: the presets' 10 s).
    """
    from ismc_controller.ros.conversions import fill_odometry
    missed = missed or {}
    scenarios = {ns: presets()[case] if duration is None
                 else presets()[case].replace(plant={'duration': duration})
                 for ns, case in cases.items()}
    with BagWriter(path) as bag:
        bag.add_metadata(contract.FLEET_RECORD, {'namespaces': ','.join(cases)})
        for ns, case in cases.items():
            bag.add_metadata(contract.run_record_name(ns), run_context(scenarios[ns], True))
            for name, (type_name, qos) in KNOWN_TOPICS.items():
                if name == contract.DIAGNOSTICS:
                    continue
                topic = contract.clock_topic(ns) if name == contract.CLOCK else f'{ns}/{name}'
                bag.add_topic(topic, type_name, [bag_qos(qos)])
        type_name, qos = KNOWN_TOPICS[contract.DIAGNOSTICS]
        bag.add_topic(contract.DIAGNOSTICS, type_name, [bag_qos(qos)])
        period = 5_000_000
        rows = []
        for ns, case in cases.items():
            result = simulate(scenarios[ns])
            count = result.t.size
            for k in range(count):
                rows.append((k * period, ns, k, result))
            for node, values in ((f'{ns}/ismc_controller', {'mode': 'ismc'}),
                                 (f'{ns}/sim_plant', {'missed_steps': missed.get(ns, 0)})):
                status = DiagnosticStatus(level=b'\x00', name=node, hardware_id=node,
                                          values=[KeyValue(key=k, value=str(v))
                                                  for k, v in values.items()])
                rows.append(((count - 1) * period, ns, -1, DiagnosticArray(status=[status])))
        odom, reference = Odometry(), Odometry()
        for stamp, ns, k, item in sorted(rows, key=lambda r: (r[0], r[1], r[2])):
            if k < 0:
                bag.write(contract.DIAGNOSTICS, serialize_message(item), stamp, stamp)
                continue
            r = item

            def put(name, msg):
                topic = contract.clock_topic(ns) if name == contract.CLOCK else f'{ns}/{name}'
                bag.write(topic, serialize_message(msg), stamp, stamp)
            put(contract.CLOCK, Clock(clock=ns_to_stamp(stamp)))
            held = r.u[k - 1] if k else (0.0, 0.0)
            fill_odometry(odom, stamp, 'odom', 'base_link', *r.q[k], held[0] + r.p[k, 0],
                          held[1] + r.p[k, 2], r.p[k, 1])
            put(contract.ODOM, odom)
            fill_odometry(reference, stamp, 'odom', 'reference', *r.qr[k], *r.ur[k])
            put(contract.REFERENCE, reference)
            put(contract.SLIDING_SURFACE, vector3_stamped(stamp, 'base_link', *r.s[k]))
            put(contract.TRACKING_ERROR, vector3_stamped(stamp, 'base_link', *r.qe[k]))
            command = Twist()
            command.linear.x, command.angular.z = float(r.u[k, 0]), float(r.u[k, 1])
            put(contract.CMD_VEL, command)
    return path


@pytest.fixture(scope='module')
def fleet_bags(tmp_path_factory):
    directory = tmp_path_factory.mktemp('fleet')
    cases = {'/robot_0': 'paper_b', '/robot_1': 'paper_c'}
    spec = directory / 'short.yaml'
    spec.write_text('window: [0.0, 1.0]\n')  # the invariants over the short runs
    return {'good': write_fleet_bag(directory / 'good.mcap', cases),
            'missed': write_fleet_bag(directory / 'missed.mcap', cases, duration=1.0,
                                      missed={'/robot_1': 3}),
            'short_spec': spec}


def test_ismc_check_of_a_fleet_bag_prints_one_table_and_passes_when_all_pass(
        fleet_bags, capsys, tmp_path):
    assert run_namespaces(fleet_bags['good']) == ['/robot_0', '/robot_1']
    out = tmp_path / 'fleet.json'
    assert check_main([str(fleet_bags['good']), '--json', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'a fleet of 2 robots' in text
    rows = {line.split()[0]: line for line in text.splitlines() if line.startswith('/robot_')}
    assert set(rows) == {'/robot_0', '/robot_1'}
    # each robot against its own spec, with its own metrics
    assert 'paper_b.yaml' in rows['/robot_0'] and 'paper_c.yaml' in rows['/robot_1']
    for ns, case in (('/robot_0', 'paper_b'), ('/robot_1', 'paper_c')):
        expected = simulate(presets()[case]).metrics()['rms_position_error']
        assert f'{expected:.6g}' in rows[ns] and rows[ns].rstrip().endswith('PASS')
    assert 'verdict: PASS (2 of 2 robots pass)' in text
    report = json.loads(out.read_text())
    assert report['verdict'] == {'result': 'pass', 'failed': []}
    assert report['robots']['/robot_1']['scenario'] == 'paper_c'


def test_one_failing_robot_fails_the_fleet_and_only_itself(fleet_bags, capsys):
    """The shared /diagnostics is split by node: robot_1's missed steps are not robot_0's."""
    report = check_fleet(fleet_bags['missed'], fleet_bags['short_spec'])
    by_robot = {r.namespace: r for r in report.reports}
    assert by_robot['/robot_0'].passed
    assert not by_robot['/robot_1'].passed
    assert by_robot['/robot_1'].figures['plant_reported_missed_steps'] == 3
    assert by_robot['/robot_0'].figures['plant_reported_missed_steps'] == 0
    spec = ['--spec', str(fleet_bags['short_spec'])]
    assert check_main([str(fleet_bags['missed']), *spec]) == 1
    text = capsys.readouterr().out
    assert 'failing: /robot_1' in text and '/robot_1: ' in text
    # one robot of it, as before
    assert check_main([str(fleet_bags['missed']), '--namespace', 'robot_0', *spec]) == 0


def test_plots_of_a_fleet_bag_need_one_robot(fleet_bags, capsys, tmp_path):
    assert check_main([str(fleet_bags['missed']), '--plots', str(tmp_path)]) == 2
    assert '--plots takes one run' in capsys.readouterr().err


def test_the_concurrent_rate_counts_only_while_every_robot_runs():
    ms = 1_000_000
    # robot a: 0..100 ms every 10 ms; robot b starts at 50 ms
    a = [i * 10 * ms for i in range(11)]
    b = [50 * ms + i * 10 * ms for i in range(11)]
    assert concurrent_rate([a, b]) == pytest.approx((6 + 6) / 0.05)
    assert concurrent_rate([a, [200 * ms, 210 * ms]]) is None
    assert concurrent_rate([a, []]) is None


# ------------------------------------------------------------------------------- the runs
def _series(outcome):
    commands = np.array(outcome.monitor_data[contract.CMD_VEL])
    errors = np.array([v for _, v in outcome.monitor_data[contract.TRACKING_ERROR]])
    return commands, errors


def _assert_equals_its_solo_run(robot, outcome):
    expected = simulate(robot.scenario)
    commands, errors = _series(outcome)
    assert not outcome.failures, (robot.namespace, outcome.failures)
    assert outcome.metrics['missed_steps'] == 0
    assert commands.shape == expected.u.shape, robot.namespace
    np.testing.assert_allclose(commands, expected.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(errors, expected.qe, rtol=0, atol=1e-9)


@pytest.mark.ros
def test_four_robots_in_one_process_each_equal_their_solo_run():
    short = {'plant': {'duration': 0.5}}
    b, c = (presets()[n].replace(**short) for n in ('paper_b', 'paper_c'))
    robots = [Robot('/robot_0', b), Robot('/robot_1', c),
              Robot('/robot_2', c.replace(disturbance={'seed': 5},
                                          plant={'initial_x': 1.0})),
              Robot('/robot_3', b.replace(controller={'kx': 7.0}))]
    outcome = run_fleet(robots, in_process=True, timeout=120)
    assert not outcome.failures
    for robot, run_outcome in outcome.robots:
        _assert_equals_its_solo_run(robot, run_outcome)
    # the robots' runs differ, so no robot's answers reached another
    assert not np.array_equal(_series(outcome.robots[0][1])[0],
                              _series(outcome.robots[3][1])[0])


@pytest.mark.ros
def test_the_shipped_parameter_files_apply_in_a_namespace():
    """``--params-file config/paper_e.yaml -r __ns:=/robot1`` sets the case, not the defaults."""
    from rclpy.node import Node
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        config = Path(__file__).resolve().parents[1] / 'config' / 'paper_e.yaml'
        for namespace in ('', '/robot1', '/site/robot2'):
            args = ['--ros-args', '--params-file', str(config)]
            args += ['-r', f'__ns:={namespace}'] if namespace else []
            node = Node('ismc_controller', context=context, cli_args=args,
                        automatically_declare_parameters_from_overrides=True)
            try:
                assert node.get_parameter('mode').value == 'nominal', namespace  # not ismc
            finally:
                node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.ros
def test_a_namespace_without_a_slash_runs_in_process(tmp_path):
    outcome = run_in_process(presets()['paper_b'].replace(plant={'duration': 0.2}),
                             namespace='robot1', timeout=60)
    _assert_equals_its_solo_run(Robot('/robot1', outcome.scenario), outcome)


def _two_robots(duration: float):
    """Return /robot1 on case (b) and /robot2 on case (c), each ``duration`` [s] long."""
    short = {'plant': {'duration': duration}}
    return [Robot('/robot1', presets()['paper_b'].replace(**short)),
            Robot('/robot2', presets()['paper_c'].replace(**short))]


def test_a_fleet_recorder_does_not_wait_for_plants_started_after_it_is_ready(tmp_path):
    # A fleet starts its plants once the recorders are ready: a recorder that waited for the
    # plants' topics waited the launcher's MATCH_TIMEOUT (20 s) in every fleet run that
    # recorded.  In lock-step the plant waits for the recorder's odom reader itself.
    from ismc_controller.launch.fleet import fleet_recorder_command
    from ismc_controller.launch.recording import recorder_command, ready_parameters

    def ready_topics(command):
        value = next(a for a in command if a.startswith('ready_topics:='))
        return set(value.split(':=', 1)[1].split(','))

    robots = _two_robots(1.0)
    plant = {name for name, topic in contract.TOPICS.items() if topic.publisher == 'sim_plant'}
    for lockstep in (True, False):
        solo = set(ready_parameters(tmp_path, lockstep, False)['ready_topics'].split(','))
        assert solo & plant     # a solo run's plant starts with its peers: it is waited for
        for command in (fleet_recorder_command(tmp_path / 'f.mcap', robots, lockstep,
                                               tmp_path / 'ready'),
                        recorder_command(tmp_path / 'r.mcap', robots[0].scenario, lockstep,
                                         '/robot1', ready_file=tmp_path / 'ready',
                                         plant_later=True)):
            topics = ready_topics(command)
            assert topics == solo - plant and contract.CMD_VEL in topics


@pytest.mark.ros
# make test records the fleet in its nodes (the default); the fleet recorder is make
# test-extended's (11 s; its wait for the plants is test_a_fleet_recorder_does_not_wait_...).
@pytest.mark.parametrize('in_nodes', [pytest.param(False, marks=pytest.mark.extended), True],
                         ids=['recorder', 'in_nodes'])
def test_a_fleet_of_processes_records_one_bag_that_ismc_check_splits(tmp_path, in_nodes):
    robots = _two_robots(1.0)
    bag = tmp_path / 'fleet.mcap'
    outcome = run_fleet(robots, work_dir=tmp_path / 'logs', record=bag, timeout=300,
                        record_in_nodes=in_nodes)
    assert not outcome.failures, outcome.failures
    assert any((tmp_path / 'logs').glob('fleet_*.log')) != in_nodes   # a recorder or none
    for robot, run_outcome in outcome.robots:
        _assert_equals_its_solo_run(robot, run_outcome)
    assert run_namespaces(bag) == ['/robot1', '/robot2']
    report = check_fleet(bag, Spec(window=(0.0, 1.0)))  # 1 s runs: the invariants
    assert report.passed, report.to_text()
    for robot, check in zip(robots, report.reports):
        assert check.scenario == robot.scenario.name
        assert check.metrics['samples'] == 201
        assert check.message_counts[f'{robot.namespace}/clock'] == 201
        expected = simulate(robot.scenario).metrics(window=(0.0, 1.0))
        assert check.metrics['rms_position_error'] == pytest.approx(
            expected['rms_position_error'], abs=1e-9)


@pytest.mark.ros
@pytest.mark.parametrize('in_nodes', [pytest.param(False, marks=pytest.mark.extended), True],
                         ids=['recorder', 'in_nodes'])
def test_a_fleet_records_one_bag_per_robot(tmp_path, in_nodes):
    # --bag-per-robot: a recorder per robot, in its namespace and on its clock; or, with
    # --record-in-nodes, each robot's own bags merged into its bag, which holds what that
    # recorder would: every step, checked like a solo run's.
    from ismc_controller.bag.check.report import check_bag
    from ismc_controller.bag.reader import open_bag
    robots = _two_robots(0.5)
    outcome = run_fleet(robots, work_dir=tmp_path / 'logs', record=tmp_path / 'bags',
                        bag_per_robot=True, record_in_nodes=in_nodes, timeout=300)
    assert not outcome.failures, outcome.failures
    recorder_logs = list((tmp_path / 'logs').rglob('extra_*.log'))   # each robot's recorder
    assert len(recorder_logs) == (0 if in_nodes else 2), recorder_logs
    for robot, run_outcome in outcome.robots:
        _assert_equals_its_solo_run(robot, run_outcome)
        bag = tmp_path / 'bags' / robot.name / f'{robot.name}.mcap'
        own_bags = list((tmp_path / 'logs' / robot.name / 'own_bags').glob('*.mcap'))
        assert len(own_bags) == (3 if in_nodes else 0), own_bags
        with open_bag(bag) as contents:
            assert contract.RUN_RECORD in contents.metadata_names()
        report = check_bag(bag, Spec(window=(0.0, 0.5)))
        assert report.passed, report.to_text()
        assert report.scenario == robot.scenario.name
        assert report.metrics['samples'] == 101
        assert report.message_counts[f'{robot.namespace}/clock'] == 101
        assert report.message_counts[f'{robot.namespace}/cmd_vel'] >= 101
