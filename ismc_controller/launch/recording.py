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

"""Recording a run: the recorder's parameters and command, the nodes' own bags and their merge."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
from typing import Dict, List, Optional, Sequence

from ismc_controller.launch.processes import clock_cli_args, namespace_arguments, NODES
from ismc_controller.system import contract
from ismc_controller.system.scenarios import Scenario


RECORDER_MODULE = 'ismc_controller.ros.recorder_node'


def recorder_parameters(output: pathlib.Path, scenario: Scenario, lockstep: bool,
                        compression: str = 'zstd',
                        ready_file: Optional[pathlib.Path] = None,
                        plant_later: bool = False) -> Dict[str, object]:
    """
    Return the recorder's parameters for this run (one place, both run paths).

    :param ready_file: the recorder creates it once it has matched a writer on every topic
        the run publishes from its first step (:func:`contract.start_topics`).
    :param plant_later: the plant is started only once the recorder is ready (a fleet's):
        see :func:`ready_parameters`.
    """
    parameters = {'output': str(output), 'compression': compression, 'use_sim_time': lockstep,
                  'stamped_cmd_vel': scenario.controller_node.use_stamped_cmd_vel,
                  'metadata_json': json.dumps(run_context(scenario, lockstep))}
    return {**parameters, **ready_parameters(ready_file, lockstep, scenario.wheels.enabled,
                                             plant_later)}


def ready_parameters(ready_file: Optional[pathlib.Path], lockstep: bool,
                     wheels: bool, plant_later: bool = False) -> Dict[str, str]:
    """
    Return a recorder's ``ready_file``/``ready_topics`` (none without a ready file).

    :param plant_later: the plant's process is started only once the recorder is ready (a
        fleet: ``early_plant`` off), so its topics are not waited for — they cannot match
        before it exists: the recorder waited the launcher's whole ``MATCH_TIMEOUT`` (20 s)
        in every fleet run that recorded, then the plant started anyway.  Nothing is lost by
        it in lock-step: the plant waits for the recorder's ``odom`` reader before its first
        step (``min_odom_subscribers`` counts recorders), and its other readers are matched
        with that one (the recorder creates them in reverse order; see ``ismc_record``).  In
        real time the plant does not wait: what it publishes before the recorder matches it
        (the robot at rest: the controller's first command waits for the recorder's
        ``cmd_vel`` reader) may be missing at the bag's start, as it was after the 20 s.
    """
    if ready_file is None:
        return {}
    topics = contract.start_topics(lockstep, wheels)
    if plant_later:
        topics = tuple(t for t in topics if contract.TOPICS[t].publisher != 'sim_plant')
    return {'ready_file': str(ready_file), 'ready_topics': ','.join(topics)}


def recorder_command(output: pathlib.Path, scenario: Scenario, lockstep: bool,
                     namespace: str = '', compression: str = 'zstd',
                     ready_file: Optional[pathlib.Path] = None,
                     plant_later: bool = False) -> List[str]:
    """Return the command line of an ``ismc_record`` process for this run."""
    import yaml
    command = [sys.executable, '-m', RECORDER_MODULE, '--ros-args']
    for name, value in recorder_parameters(output, scenario, lockstep, compression,
                                           ready_file, plant_later).items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif name == 'metadata_json':
            text = yaml.safe_dump(value, default_style="'").strip()
        else:
            text = str(value)
        command += ['-p', f'{name}:={text}']
    if namespace:
        command += namespace_arguments(namespace)
    return command


def with_own_bags(scenario: Scenario, directory: pathlib.Path) -> Scenario:
    """
    Return the scenario with each of its nodes writing its own bag into ``directory``.

    ``<directory>/<node>.mcap`` (:mod:`ismc_controller.ros.own_bag`); old ones are removed, so
    a missing file after the run is a node that never wrote.
    """
    directory.mkdir(parents=True, exist_ok=True)
    files = own_bag_files(directory)
    for path in files.values():
        path.unlink(missing_ok=True)
    return scenario.replace(**{f'{role}_node': {'own_bag': str(files[name])}
                               for name, role in (('ismc_controller', 'controller'),
                                                  ('reference_publisher', 'reference'),
                                                  ('sim_plant', 'plant'))})


def own_bag_files(directory: pathlib.Path) -> Dict[str, pathlib.Path]:
    """Return node name → its own bag in ``directory``."""
    return {name: pathlib.Path(directory) / f'{name}.mcap' for name in NODES}


def recorded_order(namespaces: Sequence[str] = ('',)) -> List[str]:
    """Return the full names of the recorder's default topics in its channel order."""
    names: List[str] = []
    for topic in contract.TOPICS:
        for namespace in namespaces:
            namespace = contract.qualify_namespace(namespace)
            if topic == contract.CLOCK:
                name = contract.clock_topic(namespace)
            elif topic.startswith('/'):
                name = topic
            else:
                name = f'{namespace}/{topic}'
            if name not in names:
                names.append(name)
    return names


def merge_own_bags(directories: Sequence[pathlib.Path], output: pathlib.Path,
                   records: Sequence[tuple], namespaces: Sequence[str] = ('',)):
    """
    Merge the nodes' own bags of ``directories`` into the run's bag ``output``.

    :param records: the bag's metadata records, (name, string pairs): what a recorder of
        the run writes (``ismc_run``; a fleet's ``ismc_fleet`` and one per robot).
    :return: the :class:`ismc_controller.bag.merge.MergeReport`.
    """
    from ismc_controller.bag.merge import merge_bags
    sources = [path for directory in directories
               for path in own_bag_files(directory).values()]
    pathlib.Path(output).parent.mkdir(parents=True, exist_ok=True)
    return merge_bags(sources, output, metadata=records,
                      topic_order=recorded_order(namespaces), overwrite=True)


def in_process_recorder(output: pathlib.Path, scenario: Scenario, lockstep: bool):
    """Return a factory (context, namespace) → recorder node, for :func:`run_in_process`."""
    def factory(context, namespace):
        from rclpy.parameter import Parameter

        from ismc_controller.ros.recorder_node import Recorder
        overrides = [Parameter(name, value=value) for name, value
                     in recorder_parameters(output, scenario, lockstep).items()]
        return Recorder(context=context, namespace=namespace,
                        cli_args=clock_cli_args(namespace), parameter_overrides=overrides)
    return factory


def run_context(scenario: Scenario, lockstep: bool) -> Dict[str, str]:
    """Return the run's ``ismc_run`` metadata record (all strings)."""
    from ismc_controller import __version__
    commit = ''
    try:
        commit = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True, text=True,
                                cwd=pathlib.Path(__file__).resolve().parent,
                                timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return contract.RunRecord.for_run(scenario, lockstep, version=__version__,
                                      commit=commit).encode()
