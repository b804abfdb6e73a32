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

"""The fault relay over DDS (lock-step, in one process): the faulty loop, exactly, and recorded."""

import math

from ismc_controller.core.faults import FaultParams
from ismc_controller.system.fault_simulation import simulate_faults
from ismc_controller.system.scenarios import presets
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from ismc_controller.launch.relays import with_relay  # noqa: E402,I100
from ismc_controller.launch.runner import run_in_process  # noqa: E402

LIMITS = {'v_max': 4.0, 'w_max': 6.0}


def _run(scenario, faults, **kwargs):
    outcome = run_in_process(scenario, faults=faults, timeout=300.0, **kwargs)
    assert outcome.failures == []
    expected = simulate_faults(with_relay(scenario), faults, keep_series=True)
    applied = np.array([row[-2:] for row in outcome.monitor_data['cmd_vel']])
    assert applied.shape == (len(expected.applied), 2)
    return outcome, expected, applied


def test_a_run_through_the_relay_is_the_faulty_simulation():
    # Loss, delay and noise over DDS give, step for step, the commands of the ROS-free loop:
    # the figures of `make robustness` are what the nodes do.
    scenario = presets()['paper_b'].replace(plant={'duration': 2.0})
    faults = FaultParams(odom_drop_probability=0.05, cmd_delay=1, position_noise=0.001,
                         seed=7)
    outcome, expected, applied = _run(scenario, faults)
    np.testing.assert_allclose(applied, np.array(expected.applied), rtol=0, atol=1e-9)
    relay = outcome.monitor_data['relay']
    assert relay['injected'] == expected.injected
    assert relay['injected']['odom_drop'] > 0
    assert outcome.plant_counters['missed_steps'] == 0  # loss never costs the plant a timeout


def test_corrupt_odometry_through_the_relay_is_refused_counted_and_safe():
    # NaN/Inf, bad quaternions, stamps backwards and duplicated: the controller refuses and
    # counts each bad message, never commands a non-finite value or one beyond its limits,
    # and the run is still the ROS-free loop's.
    scenario = presets()['paper_b'].replace(plant={'duration': 2.0}, controller=LIMITS)
    faults = FaultParams(nonfinite_probability=0.05, bad_quaternion_probability=0.05,
                         stamp_back_probability=0.05, stamp_duplicate_probability=0.05)
    outcome, expected, applied = _run(scenario, faults)
    injected = outcome.monitor_data['relay']['injected']
    assert outcome.controller_counters['rejected_odom'] == \
        injected['nonfinite'] + injected['bad_quaternion']
    assert all(math.isfinite(value) for value in applied.ravel())
    assert np.abs(applied[:, 0]).max() <= LIMITS['v_max']
    assert np.abs(applied[:, 1]).max() <= LIMITS['w_max']
    np.testing.assert_allclose(applied, np.array(expected.applied), rtol=0, atol=1e-9)


def test_what_the_relay_injected_is_in_the_bag(tmp_path):
    from rclpy.parameter import Parameter

    from ismc_controller.bag.reader import read_topics
    from ismc_controller.launch.recording import recorder_parameters
    from ismc_controller.ros.recorder_node import DEFAULT_TOPICS, Recorder
    from ismc_controller.system import contract
    scenario = with_relay(presets()['paper_b'].replace(plant={'duration': 1.0}))
    output = tmp_path / 'faults.mcap'
    faults = FaultParams(odom_drop_probability=0.1)

    def recorder(context, namespace):
        values = recorder_parameters(output, scenario, True)
        values['topics'] = DEFAULT_TOPICS + [contract.INJECTED_FAULTS]
        return Recorder(context=context, namespace=namespace, parameter_overrides=[
            Parameter(name, value=value) for name, value in values.items()])

    outcome = run_in_process(scenario, faults=faults, timeout=300.0, extra_nodes=[recorder])
    assert outcome.failures == []
    topic = '/' + contract.INJECTED_FAULTS
    messages = read_topics(output, [topic])[topic]
    recorded = [status.name for _, message in messages for status in message.status]
    assert recorded.count('odom_drop') == outcome.monitor_data['relay']['injected']['odom_drop']
    assert recorded.count('odom_drop') > 0
