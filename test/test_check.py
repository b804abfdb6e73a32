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
Tests of ``ismc_check`` (ismc_controller.bag.check) on bags built in the test session.

The bags are written as the nodes and the recorder would write them: the ROS-free simulation
of a preset gives the series, rclpy serializes the messages the plant, the reference publisher
and the controller publish at each step k (stamps and log times k·5 ms), and
:class:`~ismc_controller.bag.writer.BagWriter` stores them with the recorder's topics, types
and QoS and the ``ismc_run`` metadata record of :func:`ismc_controller.launch.runner.run_context`.
Nothing is read from /tmp or from committed bags.
"""

import ast
import json
import math
from pathlib import Path
import struct

from ismc_controller.bag.check import (Bound, check_bag, find_spec, load_spec, main, parse_spec,
                                       recover_and_check, Spec, SpecError)
from ismc_controller.bag.qos import QosProfile
from ismc_controller.bag.reader import BagError
from ismc_controller.bag.writer import BagWriter
from ismc_controller.core.metrics import METRIC_KEYS
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import period_nanoseconds, simulate
from mcap.reader import make_reader
from mcap.writer import Writer
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402,I100
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped  # noqa: E402
from ismc_controller.launch.recording import run_context  # noqa: E402
from ismc_controller.ros.conversions import fill_odometry, ns_to_stamp  # noqa: E402
from ismc_controller.ros.conversions import vector3_stamped  # noqa: E402
from ismc_controller.ros.qos import bag_qos  # noqa: E402
from ismc_controller.ros.recorder_node import KNOWN_TOPICS  # noqa: E402
from nav_msgs.msg import Odometry, Path as PathMsg  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
CHUNK_SIZE = 64 * 1024  # small chunks, so a truncated copy keeps many complete ones


def _twist_stamped(stamp_ns: int, v: float, w: float) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = 'base_link'
    msg.twist.linear.x, msg.twist.angular.z = float(v), float(w)
    return msg


# What write_run_bag made of a preset's simulated run, reused by the bags of the same preset
# (several of this file's are paper_b's, some with faults): the simulation, once per preset;
# each step's serialized messages, (relative topic name, CDR bytes) in publishing order, once
# per preset and step (a step with a fault in it is serialized anew, and not kept).
_SIMULATED: dict = {}
_STEP_MESSAGES: dict = {}


def write_run_bag(path: Path, case: str, *, steps=None, skip_topics=(), drop_steps=(),
                  faults=None, parameters_scenario=None, namespaces=('',)) -> dict:
    """
    Write the bag of a preset's simulated run, message by message as the nodes publish.

    :param path: the ``.mcap`` to write.
    :param case: the preset (``paper_b`` ...).
    :param steps: write only the first ``steps`` steps (None: all).
    :param skip_topics: relative topic names not to record.
    :param drop_steps: steps whose messages are all lost.
    :param faults: {'nan_odom_step': k, 'backwards_disturbance_step': k,
        'plant_missed_steps': n (the plant's /diagnostics report)} to inject.
    :param parameters_scenario: the scenario written to ``ismc_run`` (default: the run's).
    :param namespaces: the run's namespace; several write the same run once per namespace.
    :return: {'scenario', 'result' (the SimulationResult)}.
    """
    scenario = presets()[case]
    if case not in _SIMULATED:
        _SIMULATED[case] = simulate(scenario)
    result = _SIMULATED[case]
    faults = faults or {}
    period = period_nanoseconds(scenario.plant.odom_rate)
    names = {name: [name] if name.startswith('/') else [f'{ns}/{name}' for ns in namespaces]
             for name in KNOWN_TOPICS}
    with BagWriter(path, chunk_size=CHUNK_SIZE) as bag:
        bag.add_metadata('ismc_run', run_context(parameters_scenario or scenario, True))
        for name, (type_name, qos) in KNOWN_TOPICS.items():
            for topic in names[name] if name not in skip_topics else ():
                bag.add_topic(topic, type_name, [bag_qos(qos)])

        def put_raw(name: str, data: bytes, log_time: int) -> None:
            for topic in names[name] if name not in skip_topics else ():
                bag.write(topic, data, log_time, log_time)

        def put(name: str, msg, log_time: int) -> None:
            put_raw(name, serialize_message(msg), log_time)

        path_msg = PathMsg()
        path_msg.header.frame_id = 'odom'
        for k in range(0, result.t.size, 100):
            pose = PoseStamped()
            pose.header.frame_id = 'odom'
            pose.pose.position.x, pose.pose.position.y = result.qr[k, :2]
            path_msg.poses.append(pose)
        put('reference_path', path_msg, 0)
        diagnostics = DiagnosticArray(status=[DiagnosticStatus(
            level=b'\x00', name='ismc_controller: control', message='tracking',
            values=[KeyValue(key='mode', value=scenario.controller.mode)])])
        put('/diagnostics', diagnostics, 0)
        odom, reference = Odometry(), Odometry()
        count = result.t.size if steps is None else steps
        for k in range(count):
            if k in drop_steps:
                continue
            stamp = k * period
            faulty = k in (faults.get('nan_odom_step'), faults.get('backwards_disturbance_step'))
            step = _STEP_MESSAGES.get((case, k)) if not faulty else None
            if step is None:
                step = []
                held = result.u[k - 1] if k else (0.0, 0.0)
                step.append(('/clock', Clock(clock=ns_to_stamp(stamp))))
                fill_odometry(odom, stamp, 'odom', 'base_link', *result.q[k],
                              held[0] + result.p[k, 0], held[1] + result.p[k, 2], result.p[k, 1])
                odom.pose.covariance[0] = math.nan if faults.get('nan_odom_step') == k else 0.0
                step.append(('odom', serialize_message(odom)))
                disturbance_stamp = stamp - 2 * period \
                    if faults.get('backwards_disturbance_step') == k else stamp
                step.append(('sim_plant/disturbance', vector3_stamped(
                    disturbance_stamp, 'base_link', *result.p[k])))
                fill_odometry(reference, stamp, 'odom', 'reference', *result.qr[k],
                              *result.ur[k])
                step.append(('reference', serialize_message(reference)))
                step.append(('ismc/sliding_surface',
                             vector3_stamped(stamp, 'base_link', *result.s[k])))
                step.append(('ismc/tracking_error',
                             vector3_stamped(stamp, 'base_link', *result.qe[k])))
                step.append(('ismc/nominal_cmd', _twist_stamped(stamp, *result.uc[k])))
                step.append(('ismc/switching_cmd', _twist_stamped(stamp, *result.udisc[k])))
                command = Twist()
                command.linear.x, command.angular.z = float(result.u[k, 0]), float(result.u[k, 1])
                step.append(('cmd_vel', command))
                step = [(name, msg if isinstance(msg, bytes) else serialize_message(msg))
                        for name, msg in step]
                if not faulty:
                    _STEP_MESSAGES[case, k] = step
            for name, data in step:
                put_raw(name, data, stamp)
        put('cmd_vel', Twist(), (count - 1) * period)  # the controller's zero at shutdown
        if 'plant_missed_steps' in faults:
            put('/diagnostics', DiagnosticArray(status=[DiagnosticStatus(
                level=b'\x01', name='sim_plant: plant', message='missed steps',
                values=[KeyValue(key='missed_steps',
                                 value=str(faults['plant_missed_steps']))])]),
                (count - 1) * period)
    return {'scenario': scenario, 'result': result}


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Write the bags of the paper's cases (a)-(c) and of a faulty run."""
    directory = tmp_path_factory.mktemp('check')
    made = {}
    for case in ('paper_a', 'paper_b', 'paper_c'):
        path = directory / f'{case}.mcap'
        made[case] = dict(write_run_bag(path, case), path=path)
    limited = presets()['paper_b'].replace(controller={'v_max': 5.0, 'w_max': 3.0})
    faulty = directory / 'faulty.mcap'
    made['faulty'] = dict(write_run_bag(
        faulty, 'paper_b', drop_steps={500, 501, 502},
        faults={'nan_odom_step': 700, 'backwards_disturbance_step': 900},
        parameters_scenario=limited), path=faulty)
    made['directory'] = directory
    return made


def assert_one_line_error(capsys: pytest.CaptureFixture, *needles: str) -> str:
    """Assert that stderr holds exactly one line, no traceback, mentioning each needle."""
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert 'Traceback' not in err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------------- metrics, verdicts
def test_metrics_from_the_bag_equal_the_simulation(bags):
    report = check_bag(bags['paper_b']['path'])
    expected = bags['paper_b']['result'].metrics()
    for key in METRIC_KEYS:
        if expected[key] is None:
            assert report.metrics[key] is None, key
        else:
            assert report.metrics[key] == pytest.approx(expected[key], rel=1e-9, abs=1e-9), key
    assert report.metrics['samples'] == 2001
    assert report.figures['missed_steps'] == 0
    assert report.figures['odom_missing_steps'] == 0


@pytest.mark.parametrize('case, result, reason', [
    ('paper_a', 'fail', 'settling_time'),
    ('paper_b', 'pass', None),
    ('paper_c', 'pass', None),
])
def test_each_paper_case_gets_the_papers_verdict_from_its_shipped_spec(
        bags, case, result, reason):
    report = check_bag(bags[case]['path'])
    assert report.scenario == case
    assert Path(report.spec.path) == REPO_ROOT / 'config' / 'specs' / f'{case}.yaml'
    assert report.verdict['result'] == result, report.verdict['reasons']
    assert report.verdict.get('expected') == result  # the spec records the paper's verdict
    if reason is None:
        assert report.verdict['reasons'] == []
    else:
        assert any(r.startswith(reason) for r in report.verdict['reasons'])


def test_case_c_lies_in_the_yardstick_band_of_the_nominal_loop_with_p2_only(bags):
    report = check_bag(bags['paper_c']['path'])
    yardstick = simulate(presets()['nominal_unmatched']).metrics()['rms_position_error']
    band = [c for c in report.checks if c.name == 'rms_position_error' and 'in [' in c.bound]
    assert band and band[0].ok
    assert report.metrics['rms_position_error'] == pytest.approx(yardstick, rel=0.1)


def test_the_surface_bound_is_skipped_for_the_nominal_law_and_kept_for_ismc(bags):
    nominal = {c.name: c for c in check_bag(bags['paper_a']['path']).checks}
    ismc = {c.name: c for c in check_bag(bags['paper_b']['path']).checks}
    assert nominal['surface_bound'].ok is None
    assert ismc['surface_bound'].ok is True
    assert nominal['surface_starts_at_zero'].ok is True
    assert ismc['surface_starts_at_zero'].ok is True


def test_a_faulty_run_fails_each_invariant_it_breaks(bags):
    report = check_bag(bags['faulty']['path'])
    checks = {c.name: c for c in report.checks}
    assert report.figures['missed_steps'] == 3
    assert report.figures['odom_stamp_gaps'] == 1
    assert report.figures['odom_missing_steps'] == 3
    assert checks['no_missed_steps'].ok is False
    assert report.non_finite['/odom'] == 1
    assert checks['finite_values'].ok is False
    assert report.stamps['/sim_plant/disturbance']['backwards'] == 1
    assert checks['monotonic_stamps'].ok is False
    assert checks['command_limits'].ok is False  # the parameters say v_max 5 m/s
    assert report.verdict['result'] == 'fail'
    assert len(report.verdict['reasons']) == 4


# -------------------------------------------------------------------------------- the CLI
def test_exit_status_is_0_on_pass_and_1_on_fail(bags, capsys):
    assert main([str(bags['paper_b']['path'])]) == 0
    out = capsys.readouterr().out
    assert 'verdict: PASS' in out and 'rms_position_error' in out
    assert main([str(bags['paper_a']['path'])]) == 1
    assert 'verdict: FAIL' in capsys.readouterr().out


def test_the_json_report_has_the_promised_keys(bags, tmp_path):
    out = tmp_path / 'report.json'
    assert main([str(bags['paper_b']['path']), '--json', str(out)]) == 0
    data = json.loads(out.read_text(encoding='utf-8'))
    for key in ('rms_position_error', 'max_position_error', 'final_position_error',
                'max_abs_s1', 'max_abs_s2', 'max_abs_v', 'max_abs_w',
                'control_total_variation', 'message_counts', 'verdict', 'scenario',
                'missed_steps', 'rates'):
        assert key in data, key
    assert data['verdict'] == {'result': 'pass', 'reasons': [], 'expected': 'pass'}
    assert data['message_counts']['/odom'] == 2001
    assert data['message_counts']['/cmd_vel'] == 2002
    assert data['rates']['/odom'] == pytest.approx(200.0)
    assert data == check_bag(bags['paper_b']['path']).to_json() | {'bag': data['bag']}


def test_a_spec_is_found_by_name_and_a_mismatch_is_noted(bags, capsys):
    assert main([str(bags['paper_b']['path']), '--spec', 'paper_a']) == 0
    assert "the spec was written for 'paper_a'" in capsys.readouterr().out


def test_a_missing_file_gives_one_line_and_exit_2(tmp_path, capsys):
    assert main([str(tmp_path / 'absent.mcap')]) == 2
    assert_one_line_error(capsys, 'absent.mcap', 'cannot open')


def test_a_truncated_copy_gives_one_line_and_exit_2(bags, tmp_path, capsys):
    data = bags['paper_b']['path'].read_bytes()
    truncated = tmp_path / 'truncated.mcap'
    truncated.write_bytes(data[:len(data) * 6 // 10])
    assert main([str(truncated)]) == 2
    assert_one_line_error(capsys, 'truncated.mcap', 'truncated', '--recover')


def test_a_corrupted_byte_in_a_chunk_gives_one_line_and_exit_2(bags, tmp_path, capsys):
    source = bags['paper_b']['path']
    with open(source, 'rb') as handle:
        chunk = make_reader(handle).get_summary().chunk_indexes[3]
    data = bytearray(source.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    corrupted = tmp_path / 'corrupted.mcap'
    corrupted.write_bytes(bytes(data))
    assert main([str(corrupted)]) == 2
    assert_one_line_error(capsys, 'corrupted.mcap')


def test_a_file_that_is_not_mcap_gives_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / 'notes.mcap'
    path.write_text('not a bag\n', encoding='utf-8')
    assert main([str(path)]) == 2
    assert_one_line_error(capsys, 'notes.mcap', 'not an MCAP file')


def test_a_file_with_another_profile_gives_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / 'other.mcap'
    with open(path, 'wb') as handle:
        writer = Writer(handle)
        writer.start(profile='protobuf', library='test')
        writer.finish()
    assert main([str(path)]) == 2
    assert_one_line_error(capsys, 'other.mcap', 'profile')


def test_an_undecodable_message_gives_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / 'garbled.mcap'
    with BagWriter(path) as bag:
        for name in ('odom', 'reference', 'cmd_vel', 'ismc/sliding_surface',
                     'ismc/tracking_error'):
            bag.add_topic(f'/{name}', KNOWN_TOPICS[name][0], [QosProfile()])
        bag.write('/ismc/tracking_error', b'\x00\x01\x00\x00' + struct.pack('<i', 7), 0, 0)
    assert main([str(path)]) == 2
    assert_one_line_error(capsys, 'garbled.mcap', '/ismc/tracking_error', 'decode')


def test_a_missing_required_topic_is_named_with_exit_2(tmp_path, capsys):
    path = tmp_path / 'no_surface.mcap'
    write_run_bag(path, 'paper_b', steps=20, skip_topics=('ismc/sliding_surface',))
    assert main([str(path)]) == 2
    assert_one_line_error(capsys, 'no_surface.mcap', '/ismc/sliding_surface')


def test_a_required_topic_of_another_type_is_named_with_exit_2(tmp_path, capsys):
    path = tmp_path / 'wrong_type.mcap'
    with BagWriter(path) as bag:
        for name in ('odom', 'reference', 'cmd_vel', 'ismc/tracking_error'):
            bag.add_topic(f'/{name}', KNOWN_TOPICS[name][0], [QosProfile()])
        bag.add_topic('/ismc/sliding_surface', 'geometry_msgs/msg/Twist', [QosProfile()])
    assert main([str(path)]) == 2
    assert_one_line_error(capsys, '/ismc/sliding_surface', 'geometry_msgs/msg/Twist',
                          'Vector3Stamped')


def test_shipped_specs_are_found_under_ament_prefix_path(tmp_path, monkeypatch):
    specs = tmp_path / 'share' / 'ismc_controller' / 'specs'
    specs.mkdir(parents=True)
    (specs / 'installed_case.yaml').write_text('scenario: installed_case\n', encoding='utf-8')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert find_spec('installed_case') == specs / 'installed_case.yaml'
    assert load_spec('installed_case').scenario == 'installed_case'
    assert find_spec('paper_b') == REPO_ROOT / 'config' / 'specs' / 'paper_b.yaml'  # source first


def test_the_namespace_of_the_run_is_found_or_several_are_checked_as_a_fleet(tmp_path,
                                                                             capsys):
    single = tmp_path / 'robot1.mcap'
    write_run_bag(single, 'paper_b', steps=20, namespaces=('/robot1',))
    report = check_bag(single)
    assert report.namespace == '/robot1'
    assert report.metrics_error  # 0.1 s of run: no sample in the [3, 10] s window
    assert report.message_counts['/robot1/odom'] == 20
    assert report.message_counts['/clock'] == 20
    double = tmp_path / 'two_robots.mcap'
    write_run_bag(double, 'paper_b', steps=20, namespaces=('/robot1', '/robot2'))
    with pytest.raises(BagError, match='several runs'):
        check_bag(double)  # one report needs one run
    assert main([str(double)]) == 1  # the fleet table; 0.1 s runs fail the spec's metrics
    assert 'a fleet of 2 robots' in capsys.readouterr().out
    assert check_bag(double, namespace='robot2').namespace == '/robot2'


def test_an_unexpected_library_error_is_one_line_and_exit_2(bags, monkeypatch, capsys):
    def explode(*args, **kwargs):
        raise struct.error('unpack requires a buffer of 8 bytes')

    monkeypatch.setattr('ismc_controller.bag.check.extract.read', explode)
    assert main([str(bags['paper_b']['path'])]) == 2
    assert_one_line_error(capsys, 'paper_b.mcap', 'unexpected error', 'buffer of 8 bytes')


def test_a_bad_spec_gives_one_line_and_exit_2(bags, tmp_path, capsys):
    spec = tmp_path / 'bad.yaml'
    spec.write_text('metrics:\n  rms_error: {max: 0.1}\n', encoding='utf-8')
    assert main([str(bags['paper_b']['path']), '--spec', str(spec)]) == 2
    assert_one_line_error(capsys, 'bad.yaml', 'rms_error', 'unknown metric')


def test_recover_of_a_truncated_copy_keeps_the_complete_chunks_and_checks_them(
        bags, tmp_path, capsys):
    source = bags['paper_b']['path']
    data = source.read_bytes()
    cut = len(data) * 6 // 10
    with open(source, 'rb') as handle:
        indexes = make_reader(handle).get_summary().chunk_indexes
    complete = sum(1 for c in indexes if c.chunk_start_offset + c.chunk_length <= cut)
    truncated = tmp_path / 'killed.mcap'
    truncated.write_bytes(data[:cut])
    repaired = tmp_path / 'repaired.mcap'
    status = main([str(truncated), '--recover', '--repaired', str(repaired)])
    out = capsys.readouterr().out
    assert 'recovered' in out and 'verdict:' in out
    report = recover_and_check(truncated, tmp_path / 'again.mcap')
    assert report.recovery.chunks_recovered >= complete > 5
    assert status == (0 if report.passed else 1)
    assert report.figures['missed_steps'] > 0  # the run is incomplete, and says so
    assert 0 < report.metrics['samples'] < 2001
    assert repaired.is_file()


def test_plots_writes_the_four_figures(bags, tmp_path):
    directory = tmp_path / 'plots'
    assert main([str(bags['paper_b']['path']), '--plots', str(directory)]) == 0
    pngs = sorted(directory.glob('*.png'))
    assert [p.name for p in pngs] == ['fig4_paths.png', 'fig5_states.png',
                                      'fig6_sliding_surface.png', 'fig7_inputs.png']
    for png in pngs:
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000


# ------------------------------------------------------------------------------ the spec
@pytest.mark.parametrize('bound, value, holds', [
    (Bound('m', maximum=0.005), 0.004, True),
    (Bound('m', maximum=0.005), 0.005, True),
    (Bound('m', maximum=0.005), 0.0051, False),
    (Bound('m', maximum=2.0), None, False),          # never settles fails a max
    (Bound('m', minimum=0.0328, maximum=0.0401), 0.0364, True),
    (Bound('m', minimum=0.0328, maximum=0.0401), 0.0327, False),
    (Bound('m', is_null=True), None, True),
    (Bound('m', is_null=True), 1.5, False),
    (Bound('m', is_null=False), None, False),
    (Bound('m', is_null=False), 1.5, True),
    (Bound('m', maximum=1.0), math.nan, False),
])
def test_a_bound_holds_as_documented(bound, value, holds):
    assert bound.holds(value) is holds


@pytest.mark.parametrize('data, message', [
    ({'metrics': {'settling_time': {'is_null': 'no'}}}, 'is_null'),
    ({'metrics': {'settling_time': {'below': 1.0}}}, 'below'),
    ({'metrics': {'settling_time': {'min': 2.0, 'max': 1.0}}}, 'min'),
    ({'metrics': {'settling_time': {'is_null': True, 'max': 1.0}}}, 'contradicts'),
    ({'invariants': {'surface_bound': -1.0}}, 'surface_bound'),
    ({'invariants': {'sliding': True}}, 'unknown invariant'),
    ({'expected_verdict': 'maybe'}, 'expected_verdict'),
    ({'window': [10.0, 3.0]}, 'window'),
    ({'bounds': {}}, 'unknown key'),
])
def test_a_bad_spec_is_refused_with_the_key_named(data, message):
    with pytest.raises(SpecError, match=message):
        parse_spec(data, 'spec.yaml')


@pytest.mark.parametrize('case, verdict', [
    ('paper_a', 'fail'), ('paper_b', 'pass'), ('paper_c', 'pass')])
def test_the_shipped_specs_load_and_record_the_papers_verdict(case, verdict):
    spec = load_spec(REPO_ROOT / 'config' / 'specs' / f'{case}.yaml')
    assert spec.scenario == case and spec.expected_verdict == verdict
    assert isinstance(spec, Spec) and spec.bounds


def test_check_imports_plots_and_matplotlib_only_when_plotting():
    modules = sorted((REPO_ROOT / 'ismc_controller' / 'bag' / 'check').glob('*.py'))
    assert modules
    for module in modules:
        tree = ast.parse(module.read_text('utf-8'))
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, 'module', '') or '']
                assert not any('plots' in n or 'matplotlib' in n for n in names), names


def test_series_of_the_report_match_the_simulation(bags):
    report = check_bag(bags['paper_b']['path'])
    result = bags['paper_b']['result']
    np.testing.assert_allclose(report.series.t, result.t, atol=1e-12)
    np.testing.assert_allclose(report.series.odom[:, :2], result.q[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.unwrap(report.series.odom[:, 2]), result.q[:, 2], atol=1e-9)
    np.testing.assert_allclose(report.series.u, result.u, atol=0)


def test_missed_steps_the_plant_reports_fail_the_run_even_with_every_sample(tmp_path):
    """A step answered late still has its sample; the plant's own count decides."""
    path = tmp_path / 'late.mcap'
    write_run_bag(path, 'paper_b', faults={'plant_missed_steps': 2})
    report = check_bag(path)
    checks = {c.name: c for c in report.checks}
    assert report.figures['missed_steps'] == 0  # every sample is there
    assert report.figures['plant_reported_missed_steps'] == 2
    assert checks['no_missed_steps'].ok is False
    assert report.verdict['result'] == 'fail'


def test_a_real_time_runs_not_started_references_are_left_out_of_the_series():
    # The reference publisher's "ready, not started" (qr(0) at rest, stamped 0) before a
    # real-time run's trajectory: left out, since every other stamp is a wall-clock time.
    from ismc_controller.bag.check.extract import drop_references_not_started, Recording
    start = 1_797_000_000 * 10 ** 9
    pose = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    real_time = Recording(reference=[(0, pose), (0, pose), (start, pose), (start + 5, pose)])
    assert drop_references_not_started(real_time) == 2
    assert [stamp for stamp, _ in real_time.reference] == [start, start + 5]
    assert any('stamped 0' in note for note in real_time.notes)
    # Lock-step: stamp 0 is the run's first instant, and stays.
    lockstep = Recording(reference=[(0, pose), (5_000_000, pose)])
    assert drop_references_not_started(lockstep) == 0 and len(lockstep.reference) == 2
