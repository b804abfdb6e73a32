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
The ``law`` parameter: every law of the registry in the controller node, chosen at start.

Core tier: :class:`~ismc_controller.core.node_law.NodeLaw` (kanayama is the ISMC table's
nominal mode bit for bit, the law fixed once built), the path rows a node reads from
``reference_path``, ``ismc_run --set``.  Node tier: a lock-step run of pure pursuit over DDS
(the path ahead read from the re-published ``reference_path``) against the ROS-free loop, and
a run-time change of ``law`` refused by the running node.
"""

import dataclasses
import math

from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.law_interface import path_rows, ReferenceWindow, SampledReference
from ismc_controller.core.node_law import LOOK_AHEAD_LAWS, NodeLaw
from ismc_controller.core.parameters import from_mapping, ParameterError
from ismc_controller.core.peer_laws import LAWS
from ismc_controller.core.trajectories import TrajectoryParams
from ismc_controller.system.references import build_trajectory
from ismc_controller.system.scenarios import apply_settings, presets
from ismc_controller.system.simulation import simulate
from ismc_controller.tools import run
import numpy as np
import pytest


def test_the_law_names_are_the_registry_and_an_unknown_one_lists_the_valid():
    field = next(f for f in dataclasses.fields(ControllerParams) if f.name == 'law')
    assert field.metadata['choices'] == tuple(LAWS)
    with pytest.raises(ParameterError, match='mppi'):
        from_mapping(ControllerParams, {'law': 'dwb'})


def test_kanayama_is_the_ismc_table_in_mode_nominal_bit_for_bit():
    base = presets()['paper_b'].replace(plant={'duration': 2.0})
    kanayama = simulate(base.replace(controller={'law': 'kanayama'}))
    nominal = simulate(base.replace(controller={'mode': 'nominal'}))
    ismc = simulate(base)
    np.testing.assert_array_equal(kanayama.u, nominal.u)
    assert np.max(np.abs(kanayama.u - ismc.u)) > 0.1     # and the ISMC law is another law


def test_the_law_is_fixed_once_built_and_its_other_parameters_still_change():
    law = NodeLaw(ControllerParams(law='pure_pursuit'))
    with pytest.raises(ParameterError, match='fixed at start'):
        law.set_params(ControllerParams(law='ismc'))
    assert law.name == 'pure_pursuit' and law.looks_ahead and not law.sliding
    law.set_params(ControllerParams(law='pure_pursuit', kx=2.0))
    assert law.params.kx == 2.0
    ismc = NodeLaw(ControllerParams())
    ismc.set_params(ControllerParams(m1=2.5))
    assert ismc.gain == (2.5, 3.0) and ismc.sliding


def test_a_peer_law_reports_its_command_the_tracking_error_and_no_surface():
    trajectory = build_trajectory(TrajectoryParams())
    law = NodeLaw(ControllerParams(law='regulated_pure_pursuit'))
    reference = trajectory.sample(1.0)
    pose = (reference.x, reference.y - 0.1, reference.theta)
    out = law.step(pose, reference, 0.0, ReferenceWindow(trajectory, 1.0))
    assert out.surface == (0.0, 0.0) and out.switching == (0.0, 0.0)
    # eq. (30): the pose 0.1 m below the reference, in the reference's frame
    assert out.error.x == pytest.approx(-0.1 * math.sin(reference.theta), abs=1e-12)
    assert out.error.y == pytest.approx(-0.1 * math.cos(reference.theta), abs=1e-12)
    # right of the path when the path heads along +x (its left when it heads along −x)
    assert math.copysign(1.0, out.w) == math.copysign(1.0, math.cos(reference.theta))
    assert law.started
    law.reset()
    assert not law.started


def test_mppi_built_by_the_node_is_reproducible_by_its_seed():
    trajectory = build_trajectory(TrajectoryParams())
    small = presets()['paper_b'].mppi.__class__(batch_size=64, time_steps=12, seed=7)

    def commands(table):
        law = NodeLaw(ControllerParams(law='mppi'), {'mppi': table})
        out = []
        for k in range(5):
            t = 0.05 * k
            reference = trajectory.sample(t)
            step = law.step((reference.x, reference.y + 0.05, reference.theta), reference,
                            0.05, ReferenceWindow(trajectory, t))
            out.append((step.v, step.w))
        return out

    assert commands(small) == commands(small)
    assert commands(small) != commands(dataclasses.replace(small, seed=8))


def test_path_rows_give_a_circles_speed_and_turn_rate_from_its_poses():
    trajectory = build_trajectory(TrajectoryParams())
    times = np.arange(0.0, 10.0, 0.05)
    samples = [trajectory.sample(t) for t in times]
    rows = path_rows(times, [s.x for s in samples], [s.y for s in samples],
                     [math.remainder(s.theta, 2 * math.pi) for s in samples])
    v = np.array([s.v for s in samples])
    w = np.array([s.w for s in samples])
    # the chord speed v·(1 − (ωh)²/24) (path_rows' docstring), the turn rate exact
    chord = np.max(np.abs(v)) * (np.max(np.abs(w)) * 0.05) ** 2 / 24
    assert chord > 0 and np.max(np.abs(rows[:, 4] - v)) <= 1.001 * chord
    assert np.max(np.abs(rows[:, 5] - w)) < 1e-9
    assert np.max(np.abs(np.diff(rows[:, 3]))) < 0.1          # heading unwrapped
    preview = SampledReference(rows, goal=False)
    assert preview.end_time is None and ReferenceWindow(preview, 3.0).end_time is None
    assert SampledReference(rows).end_time == pytest.approx(times[-1])
    with pytest.raises(ValueError, match='increasing'):
        path_rows([0.0, 0.0, 1.0], [0, 1, 2], [0, 0, 0], [0, 0, 0])


def test_ismc_run_set_changes_any_table_and_refuses_what_is_wrong_with_exit_2(capsys):
    scenario = apply_settings(presets()['paper_b'], [
        'controller.law=mppi', 'mppi.batch_size=200', 'disturbance.p1.sine_amplitude=0.3',
        'regulated_pure_pursuit.lookahead_time=1.0'])
    assert (scenario.controller.law, scenario.mppi.batch_size) == ('mppi', 200)
    assert scenario.disturbance.p1_sine_amplitude == 0.3
    assert scenario.regulated_pure_pursuit.lookahead_time == 1.0
    for bad, says in (('controller.law=dwb', 'is not one of'), ('ctrl.law=mppi', 'tables:'),
                      ('controller.lw=mppi', 'its parameters:'),
                      ('mppi.batch_size=0', 'below the minimum'), ('law=mppi', 'TABLE.KEY')):
        assert run.main(['paper_b', '--no-record', '--set', bad]) == 2
        assert says in capsys.readouterr().err


@pytest.mark.ros
def test_a_lockstep_pure_pursuit_run_over_dds_is_the_ros_free_loop():
    pytest.importorskip('rclpy')
    from ismc_controller.launch.runner import run_in_process

    # 3 s at 50 Hz, path_duration 4 s: the preview of reference_path is re-published at
    # t = 1, 2, 3 s (every quarter path_duration), so the law reads the path ahead across
    # re-publications (pure pursuit looks 0.75 s behind and ahead at the circle's 2 m/s).
    scenario = presets()['paper_b'].replace(controller={'law': 'pure_pursuit'},
                                            plant={'duration': 3.0, 'odom_rate': 50.0},
                                            reference_node={'path_duration': 4.0})
    expected = simulate(scenario)
    outcome = run_in_process(scenario)
    assert not outcome.failures, outcome.failures
    odom = outcome.monitor_data['odom']
    poses = np.array([row[1:3] for row in odom])
    commands = np.array(outcome.monitor_data['cmd_vel'][:len(odom)])
    assert len(odom) == expected.t.size
    # The node reads the path as reference_path's poses, the ROS-free loop the same grid.
    np.testing.assert_allclose(poses, expected.q[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(commands, expected.u, rtol=0, atol=1e-9)
    assert np.max(np.abs(commands[:, 1])) > 0.1      # it steered
    surface = np.array([row[1:3] for row in outcome.monitor_data['ismc/sliding_surface']])
    assert not np.any(surface)


@pytest.mark.ros
def test_the_running_node_refuses_a_change_of_law_and_keeps_its_own():
    pytest.importorskip('rclpy')
    from ismc_controller.ros.controller_node import IsmcControllerNode
    from rclpy.parameter import Parameter
    import ros_harness

    with ros_harness.ros_session() as session:
        node = session.add(IsmcControllerNode, parameter_overrides=[
            Parameter('law', value='regulated_pure_pursuit')])
        assert node.law.name == 'regulated_pure_pursuit'
        result = node.set_parameters([Parameter('law', value='ismc')])[0]
        assert not result.successful, result
        assert 'read' in result.reason.lower(), result.reason     # rclpy: read-only
        assert node.law.name == 'regulated_pure_pursuit'
        assert node.get_parameter('law').value == 'regulated_pure_pursuit'
        assert node.set_parameters([Parameter('kx', value=2.0)])[0].successful
        assert node.law.params.kx == 2.0
    assert LOOK_AHEAD_LAWS == ('pure_pursuit', 'regulated_pure_pursuit', 'mppi')


@pytest.mark.ros
def test_a_node_started_with_an_unknown_law_or_a_bad_peer_parameter_says_why():
    pytest.importorskip('rclpy')
    from ismc_controller.ros.controller_node import IsmcControllerNode
    from rclpy.parameter import Parameter
    import ros_harness

    from rclpy.exceptions import InvalidParameterValueException

    # the table refuses an unknown name with the valid ones; rclpy refuses a value outside
    # the declared range (the descriptor carries the table's range) with the range
    for name, value, says in (('law', 'dwb', "'regulated_pure_pursuit', 'mppi'"),
                              ('mppi.batch_size', 0, 'Min: 1, Max: 100000')):
        with ros_harness.ros_session() as session:
            with pytest.raises((ParameterError, InvalidParameterValueException)) as refused:
                session.add(IsmcControllerNode,
                            parameter_overrides=[Parameter('law', value='mppi'),
                                                 Parameter(name, value=value)])
            assert says in str(refused.value)
