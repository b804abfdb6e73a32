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
Relays between controller and plant: the in-process fault relay and the link relay process.

A run "through a relay" has the controller talk to the relay and the relay to the plant
(:data:`RELAY_REMAPS`); both ends then use stamped commands (:func:`with_relay`).
"""

from __future__ import annotations

import sys
from typing import List

from ismc_controller.launch.processes import namespace_arguments
from ismc_controller.system import contract
from ismc_controller.system.scenarios import Scenario


LINK_RELAY_MODULE = 'ismc_controller.ros.link_relay'


#: The file a link relay of a process run writes its counters to, in the run's work dir.
LINK_RELAY_REPORT = 'link_relay_report.json'


def link_relay_command(link, namespace: str = '', report_file=None) -> List[str]:
    """
    Return the command line of a link relay process (:mod:`ismc_controller.ros.link_relay`).

    :param link: the :class:`~ismc_controller.core.link.LinkParams`.
    :param namespace: the robot's namespace.
    :param report_file: where the relay writes its counters on shutdown (None: nowhere).
    """
    from ismc_controller.core.parameters import to_ros_mapping
    command = [sys.executable, '-m', LINK_RELAY_MODULE, '--ros-args']
    for name, value in to_ros_mapping(link).items():
        text = f'{value:.9f}' if isinstance(value, float) else str(value)  # 1e-05: a string
        command += ['-p', f'{name}:={text}']
    if report_file is not None:
        command += ['-p', f'report_file:={report_file}']
    return command + namespace_arguments(namespace)


#: The controller's remaps behind a relay: it talks to the relay, the relay to the plant.
RELAY_REMAPS = ('-r', f'{contract.ODOM}:={contract.FAULTY_ODOM}',
                '-r', f'{contract.CMD_VEL}:={contract.CONTROLLER_CMD_VEL}',
                '-r', f'{contract.APPLIED_CMD}:={contract.FAULTY_APPLIED_CMD}')


def with_relay(scenario: Scenario) -> Scenario:
    """Return the scenario as a run through the fault relay needs it (stamped commands)."""
    return scenario.replace(controller_node={'use_stamped_cmd_vel': True},
                            plant_node={'use_stamped_cmd_vel': True})


def relay_node(scenario: Scenario, faults, **kwargs):
    """
    Return a :class:`~ismc_controller.ros.fault_relay.FaultRelay` for a scenario's run.

    :param faults: the relay's :class:`~ismc_controller.core.faults.FaultParams`.
    :param kwargs: passed to the node (``context=``, ``namespace=``).
    """
    from rclpy.parameter import Parameter

    from ismc_controller.core.parameters import to_ros_mapping
    from ismc_controller.ros.fault_relay import FaultRelay
    overrides = [Parameter(name, value=value) for name, value in to_ros_mapping(faults).items()]
    overrides += [Parameter('odom_rate', value=float(scenario.plant.odom_rate)),
                  Parameter('plant_stamped', value=scenario.plant_node.use_stamped_cmd_vel)]
    return FaultRelay(parameter_overrides=overrides, **kwargs)
