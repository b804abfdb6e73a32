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
Node tier: whole runs of the three nodes over DDS, in one process and in three.

The lock-step promise: a run is a pure function of its parameters — bit-identical between
repeated runs and equal (≤ 1e-9) to the ROS-free simulation of the same scenario.
"""

from ismc_controller.launch.runner import run_in_process, run_processes
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest
from timing_retry import retry_once

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip('rclpy')


def series(outcome):
    """(odometry poses x, y and stamps; commands) of a run, as arrays."""
    odom = outcome.monitor_data['odom']
    stamps = np.array([row[0] for row in odom])
    poses = np.array([row[1:3] for row in odom])
    commands = np.array(outcome.monitor_data['cmd_vel'][:len(odom)])
    return stamps, poses, commands


@pytest.fixture(scope='module')
def paper_b():
    return presets()['paper_b']


@pytest.fixture(scope='module')
def lockstep_runs(paper_b):
    return [run_in_process(paper_b), run_in_process(paper_b)]


def test_the_controller_publishes_the_disturbance_estimate_of_the_core(
        paper_b, lockstep_runs):
    # The sliding health's estimate on ismc/disturbance_estimate (ros/health_tap.py) is the
    # core's (core/sliding_health.py) stepped over the ROS-free loop's outputs, each step.
    from ismc_controller.core.control_law import ControlOutput, TrackingError
    from ismc_controller.core.sliding_health import SlidingHealth
    from ismc_controller.core.timing import period_nanoseconds, seconds
    from ismc_controller.system import contract
    reference = simulate(paper_b)
    health = SlidingHealth(paper_b.sliding_health)
    period = seconds(period_nanoseconds(paper_b.plant.odom_rate))
    gain = (paper_b.controller.m1, paper_b.controller.m2)
    expected = np.array([health.step(
        ControlOutput(*reference.u[k], tuple(reference.uc[k]), tuple(reference.udisc[k]),
                      tuple(reference.s[k]), TrackingError(*reference.qe[k]),
                      bool(reference.saturated[k])), gain, period if k else 0.0).estimate
        for k in range(reference.t.size)])
    published = lockstep_runs[0].monitor_data[contract.DISTURBANCE_ESTIMATE]
    assert [stamp for stamp, _ in published] == [round(t * 1e9) for t in reference.t]
    vectors = np.array([vector for _, vector in published])
    np.testing.assert_array_equal(vectors[:, 1], 0.0)            # p2: not observable
    np.testing.assert_allclose(vectors[:, [0, 2]], expected, rtol=0, atol=1e-9)
    assert np.abs(expected).max() > 0.1                          # paper (b) has p1, p3


def test_lockstep_run_equals_the_ros_free_simulation(paper_b, lockstep_runs):
    reference = simulate(paper_b)
    stamps, poses, commands = series(lockstep_runs[0])
    assert not lockstep_runs[0].failures
    assert lockstep_runs[0].metrics['missed_steps'] == 0
    assert stamps.size == reference.t.size
    np.testing.assert_allclose(stamps * 1e-9, reference.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(poses, reference.q[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(commands, reference.u, rtol=0, atol=1e-9)
    expected = reference.metrics()
    for key in ('rms_position_error', 'max_abs_s1', 'max_abs_s2', 'control_total_variation'):
        assert lockstep_runs[0].metrics[key] == pytest.approx(expected[key], abs=1e-9)


def test_repeated_lockstep_runs_are_bit_identical(lockstep_runs):
    first, second = (series(run) for run in lockstep_runs)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    assert lockstep_runs[0].monitor_data['ismc/sliding_surface'] == \
        lockstep_runs[1].monitor_data['ismc/sliding_surface']


@pytest.mark.slow
def test_three_processes_give_the_in_process_result(paper_b, lockstep_runs, tmp_path):
    short = paper_b.replace(plant={'duration': 3.0})
    reference = simulate(short)
    outcome = run_processes(short, work_dir=tmp_path, timeout=300)
    assert not outcome.failures, outcome.failures
    stamps, poses, commands = series(outcome)
    assert outcome.metrics['missed_steps'] == 0
    np.testing.assert_allclose(poses, reference.q[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(commands, reference.u, rtol=0, atol=1e-9)
    # and the first 3 s of the in-process 10 s run are the same run
    _, in_process_poses, _ = series(lockstep_runs[0])
    np.testing.assert_allclose(poses, in_process_poses[:poses.shape[0]], rtol=0, atol=1e-9)


def test_stamped_cmd_vel_lockstep_is_also_exact(paper_b):
    short = paper_b.replace(plant={'duration': 1.0},
                            controller_node={'use_stamped_cmd_vel': True},
                            plant_node={'use_stamped_cmd_vel': True})
    outcome = run_in_process(short)
    reference = simulate(short)
    _, poses, commands = series(outcome)
    np.testing.assert_allclose(poses, reference.q[:, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(commands, reference.u, rtol=0, atol=1e-9)


@pytest.mark.parametrize('name', ['diff_drive_slip', 'diff_drive_small_base'])
def test_diff_drive_lockstep_is_bit_identical_to_the_simulation(name):
    """The wheel layer in the plant node: odom (encoders), ground_truth and cmd_vel exact."""
    short = presets()[name].replace(plant={'duration': 1.0})
    outcome = run_in_process(short)
    reference = simulate(short)
    assert not outcome.failures, outcome.failures
    _, poses, commands = series(outcome)
    truth = np.array([row[1:3] for row in outcome.monitor_data['ground_truth']])
    np.testing.assert_array_equal(poses, reference.q_measured[:, :2])
    np.testing.assert_array_equal(truth, reference.q[:, :2])
    np.testing.assert_array_equal(commands, reference.u)
    assert np.abs(reference.q_measured - reference.q).max() > 0.0  # odom is not the truth


@pytest.mark.slow
@pytest.mark.extended     # make test keeps test_realtime.py's (processes, 200 Hz): the same bound
def test_real_time_mode_tracks_within_twice_the_lockstep_error(paper_b, lockstep_runs, tmp_path):
    short = paper_b.replace(plant={'duration': 5.0, 'odom_rate': 100.0})
    lockstep = run_in_process(short)
    # With the scheduling ismc_run uses (SCHED_FIFO where permitted; launch/scheduling.py).
    from ismc_controller.launch.scheduling import resolve
    priority = resolve('auto', True)[0]

    def attempt(_directory):
        real_time = run_in_process(short, lockstep=False, rt_priority=priority)
        assert not real_time.failures, real_time.failures
        assert real_time.metrics['samples'] >= 0.8 * 5.0 * 100.0
        assert real_time.metrics['rms_position_error'] <= \
            2.0 * lockstep.metrics['rms_position_error'], (real_time.metrics, real_time.wall)
        # s stays small (typically 0.02 here), but a stall of the loaded machine in the
        # middle of a real-time run shows in s: only a loose sanity bound, the RMS bound is
        # the promise.
        assert real_time.metrics['max_abs_s1'] <= 0.5, real_time.metrics

    # One more run if a stall of the machine broke the first (timing_retry.py).
    retry_once(attempt, tmp_path, 'real time, in one process, at 100 Hz')


def test_two_robots_in_namespaces_do_not_cross_talk():
    """Two lock-step robots side by side, each with its own clock (/clock remapped)."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ismc_controller.ros.controller_node import IsmcControllerNode
    from ismc_controller.ros.monitor_node import RunMonitor
    from ismc_controller.ros.reference_node import ReferencePublisher
    from sim_plant.ros.plant_node import SimPlantNode

    scenarios = {'/robot1': presets()['paper_b'].replace(plant={'duration': 1.0}),
                 '/robot2': presets()['paper_d'].replace(
                     plant={'duration': 1.0, 'initial_x': -1.0, 'initial_y': 0.3})}
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes, plants, monitors = [], {}, {}
    try:
        executor = SingleThreadedExecutor(context=context)
        for namespace, scenario in scenarios.items():
            # Each robot's sim time is its own: /clock is remapped into the namespace.
            args = ['--ros-args', '-r', f'/clock:={namespace}/clock']
            common = {'context': context, 'namespace': namespace, 'cli_args': args}

            def params(node, scenario=scenario):
                return [Parameter(k, value=v) for k, v in scenario.node_parameters(node).items()
                        ] + [Parameter('use_sim_time', value=True)]
            monitors[namespace] = RunMonitor(**common)
            nodes.append(monitors[namespace])
            nodes.append(ReferencePublisher(parameter_overrides=params('reference_publisher'),
                                            **common))
            nodes.append(IsmcControllerNode(parameter_overrides=params('ismc_controller'),
                                            **common))
            plant_params = params('sim_plant') + [Parameter('min_odom_subscribers', value=2)]
            plants[namespace] = SimPlantNode(parameter_overrides=plant_params, **common)
            nodes.append(plants[namespace])
        for node in nodes:
            executor.add_node(node)
        import time
        deadline = time.monotonic() + 120.0
        while not all(p.finished for p in plants.values()) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert all(p.finished for p in plants.values())
        for namespace, scenario in scenarios.items():
            expected = simulate(scenario)
            np.testing.assert_allclose(plants[namespace].state, expected.q[-1], atol=1e-9)
            assert plants[namespace].counters['missed_steps'] == 0
            stamps = [row[0] for row in monitors[namespace].data['odom']]
            assert len(stamps) == len(set(stamps)) == expected.t.size
    finally:
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
