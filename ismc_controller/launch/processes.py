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

"""Node processes: the command line of one node, its parameters file, and stopping a group."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Dict, IO, List, Optional, Sequence

from ismc_controller.launch import scheduling
from ismc_controller.launch.environment import ros_environment
from ismc_controller.system import contract
from ismc_controller.system.scenarios import Scenario


NODES = {'reference_publisher': 'ismc_controller.ros.reference_node',
         'ismc_controller': 'ismc_controller.ros.controller_node',
         'sim_plant': 'sim_plant.ros.plant_node'}


#: [s] wall: SIGINT → SIGKILL.  A node process may legitimately use both bounded waits of
#: its shutdown (a recorder's drain, then the acknowledgements), and then write its bag and
#: tear DDS down: the grace is their sum and 5 s for the rest (the two waits alone were too
#: short on a loaded machine: docs/history).
STOP_GRACE = contract.SHUTDOWN_DRAIN_LIMIT + contract.SHUTDOWN_ACK_TIMEOUT + 5.0


def namespace_arguments(namespace: str) -> List[str]:
    """
    Return the ROS arguments that put a node into a robot's namespace and onto its clock.

    ``-r __ns:=/robot_0 -r /clock:=/robot_0/clock``: the namespace qualified (rcl refuses a
    relative one), and the robot's own clock topic for every node of it, rclpy's time source
    included (:func:`contract.clock_remap`); '' gives nothing (the root, ``/clock``).
    """
    namespace = contract.qualify_namespace(namespace)
    if not namespace:
        return []
    return ['-r', f'__ns:={namespace}', *contract.clock_remap(namespace)]


def clock_cli_args(namespace: str) -> Optional[List[str]]:
    """``cli_args`` of an in-process node of the robot in ``namespace`` (its clock remap)."""
    remap = contract.clock_remap(namespace)
    return ['--ros-args', *remap] if remap else None


def node_command(module: str, params_file: pathlib.Path, lockstep: bool,
                 namespace: str = '') -> List[str]:
    """Return the command line of one node process."""
    command = [sys.executable, '-m', module, '--ros-args', '--params-file', str(params_file),
               '-p', f'use_sim_time:={"true" if lockstep else "false"}']
    return command + namespace_arguments(namespace)


def write_params_file(scenario: Scenario, path: pathlib.Path) -> pathlib.Path:
    """Write the scenario as a parameters file whose keys match any namespace."""
    import yaml
    data = {f'/**/{node}': entry for node, entry in scenario.to_ros_parameters().items()}
    path.write_text(f'# {scenario.description or scenario.name}\n'
                    + yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return path


def stop_processes(processes: Dict[str, subprocess.Popen],
                   grace: Optional[float] = None) -> Dict[str, Optional[int]]:
    """
    SIGINT every running process, wait, SIGKILL what is left; return the exit codes.

    :param grace: how long all of them may take together [s] (None: :data:`STOP_GRACE`).
    """
    for process in processes.values():
        if process.poll() is None:
            try:
                os.killpg(process.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + (STOP_GRACE if grace is None else grace)
    codes = {}
    for name, process in processes.items():
        try:
            codes[name] = process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            codes[name] = process.wait()
    return codes


def spawn_node(command: Sequence[str], log: IO[str], env: Optional[Dict[str, str]] = None,
               priority: int = 0) -> subprocess.Popen:
    """
    Start one node process in its own session, its output into ``log``.

    The one way the package starts a node process: its own process group (so that
    :func:`stop_processes` and a fault's SIGKILL reach the whole group and nothing else), at a
    scheduling priority (:func:`ismc_controller.launch.scheduling.node_start`: 0 is normal).

    :param command: the command line (:func:`node_command`, a recorder's, a relay's).
    :param log: an open text file for its stdout and stderr.
    :param env: the environment (None:
        :func:`~ismc_controller.launch.environment.ros_environment`).
    :param priority: the ``SCHED_FIFO`` priority, or 0 for none.
    :return: the process.
    """
    env, preexec = scheduling.node_start(ros_environment() if env is None else env, priority)
    return subprocess.Popen(list(command), env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=preexec)
