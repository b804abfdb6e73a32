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
Fleets on one DDS graph: N robots, each the three nodes in its own namespace, run together.

:func:`run_fleet` is :func:`ismc_controller.launch.runner.run_processes` (or
``run_in_process``) for several robots at once, on the one run sequence
(:func:`launch.run_sequence`): one monitor per robot in this process, every robot's reference
publisher and controller, a bounded wait until every monitor sees its robot, then every
plant; the run ends when the last plant has finished.

* **Namespaces**: each robot's nodes run with ``-r __ns:=/robot_k`` (qualified: rcl refuses
  ``robot1``), so its topics are ``/robot_k/odom`` … .
* **Time**: each robot's plant owns the clock topic ``/robot_k/clock`` and every node of the
  robot is remapped onto it (``-r /clock:=/robot_k/clock``, which also moves rclpy's time
  source).  The robots share nothing, so each one's lock-step run is its solo run exactly;
  see :mod:`ismc_controller.system.fleet` for why not one fleet clock.
* **Recording**: one bag for the fleet (one ``ismc_record`` that records every robot's
  topics under their namespaces, one run record per robot, logged on the wall clock), or one
  bag per robot (``bag_per_robot``: each recorder in its robot's namespace and clock, the bag
  as a solo run's).
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import subprocess
import sys
import tempfile
from typing import Dict, List, Optional, Sequence

from ismc_controller.launch import runner as launch, scheduling
from ismc_controller.launch.environment import (private_context, require_discovery_range,
                                                ros_environment)
from ismc_controller.launch.outcome import RunOutcome, Timeline
from ismc_controller.launch.processes import NODES, spawn_node, stop_processes
from ismc_controller.launch.recording import (in_process_recorder, merge_own_bags,
                                              ready_parameters, recorder_command, RECORDER_MODULE,
                                              run_context, with_own_bags)
from ismc_controller.system import contract
from ismc_controller.system.fleet import Robot


#: [s] wall per robot the plants of a fleet wait for their peers at most (30 s solo).
FLEET_START_TIMEOUT_PER_ROBOT = 6.0
#: [s] wall per robot a lock-step plant of a fleet waits for a step's command (1 s solo).
#: With Twist a command later than that is taken for the next step's (one period of delay
#: from then on): measured with 16 robots on two cores, starved controllers answered 1-4
#: steps in a run later than 1 s.  16 robots: 4 s.
FLEET_STEP_TIMEOUT_PER_ROBOT = 0.25


@dataclasses.dataclass
class FleetOutcome:
    """
    What a fleet run produced.

    :ivar robots: (robot, its outcome) in fleet order.
    :ivar wall: the fleet's wall-clock figures (run seconds, steps/s of all robots together).
    :ivar failures: what went wrong for the fleet as a whole (each robot's own are in its
        outcome).
    :ivar bag: the fleet's bag (one bag for all), if any.
    """

    robots: List[tuple]
    wall: dict
    failures: List[str]
    bag: Optional[str] = None

    def to_json(self) -> dict:
        """Return the JSON report: the fleet's figures and each robot's report."""
        report = {'robots': {robot.namespace: outcome.to_json()
                             for robot, outcome in self.robots},
                  'failures': self.failures, 'wall': self.wall}
        if self.bag is not None:
            report['bag'] = self.bag
        return report


class _FleetMonitors:
    """The robots' monitors, seen by the run sequence as one."""

    def __init__(self, monitors, expected: Sequence[int]) -> None:
        self.monitors, self._expected = list(monitors), list(expected)

    def matched(self) -> bool:
        return all(m.matched() for m in self.monitors)

    def started(self) -> bool:
        return any(m.data[contract.TRACKING_ERROR] for m in self.monitors)

    def complete(self) -> bool:
        return all(min(len(m.data[t]) for t in contract.METRIC_TOPICS) >= n
                   for m, n in zip(self.monitors, self._expected))


class _Fleet(launch.Launcher):
    """Every robot's launcher, and the fleet's own processes (the fleet recorder)."""

    def __init__(self, robots: Sequence[Robot], launchers, fleet_commands, work_dir, env,
                 lockstep=True, ready_files=()):
        self._names = [r.namespace for r in robots]
        self._ready_files = [pathlib.Path(f) for f in ready_files]  # the fleet recorder's
        self._lockstep = lockstep
        self.launchers = list(launchers)
        self._commands, self._work_dir, self._env = fleet_commands, work_dir, env
        self._processes: Dict[str, subprocess.Popen] = {}
        self._logs = []

    def start_peers(self):
        # The one fleet recorder reads N loops: on the normal scheduler under load it fell
        # behind the publishers' history (measured: 2 of 2001 commands of one of 4 robots
        # lost), so in lock-step it runs at SCHED_FIFO (the observer priority) where that is
        # permitted.  Not in real time: there an observer's backlog under SCHED_FIFO
        # triggered RT throttling and stalled the plant (52-80 ms, measured on main).
        priority = scheduling.priority_for('recorder', scheduling.DEFAULT_PRIORITY) \
            if self._lockstep else 0
        if priority and scheduling.permitted(priority) is not None:
            priority = 0
        for index, command in enumerate(self._commands):
            log = open(self._work_dir / f'fleet_{index}.log', 'w', encoding='utf-8')
            self._logs.append(log)
            self._processes[f'fleet_{index}'] = spawn_node(command, log, self._env, priority)
        for launcher in self.launchers:
            launcher.start_peers()

    def peers_ready(self):
        return all(ready.exists() for ready in self._ready_files) \
            and all(launcher.peers_ready() for launcher in self.launchers)

    def peer_failures(self):
        failures = [f'{name} exited early with {p.returncode}'
                    for name, p in self._processes.items() if p.poll() is not None]
        for name, launcher in zip(self._names, self.launchers):
            failures += [f'{name}: {f}' for f in launcher.peer_failures()]
        return failures

    def start_plant(self):
        for launcher in self.launchers:
            launcher.start_plant()

    def plant_running(self):
        return any(launcher.plant_running() for launcher in self.launchers)

    def plant_failures(self):
        return [f'{name}: {f}' for name, launcher in zip(self._names, self.launchers)
                for f in launcher.plant_failures()]

    def stop(self, interrupted):
        failures = []
        if all(isinstance(launcher, launch.ProcessLauncher) for launcher in self.launchers):
            # All robots at once: one after the other, N grace periods would add up.
            from concurrent.futures import ThreadPoolExecutor
            with ThreadPoolExecutor(max_workers=len(self.launchers)) as pool:
                results = list(pool.map(lambda lr: lr.stop(interrupted), self.launchers))
        else:
            results = [launcher.stop(interrupted) for launcher in self.launchers]
        for name, result in zip(self._names, results):
            failures += [f'{name}: {f}' for f in result]
        if self.timeline is not None:
            self.timeline.mark('nodes_stopped')
        codes = stop_processes(self._processes)
        for log in self._logs:
            log.close()
        if not interrupted:
            failures += [f'{name} exited with {code} (log: {self._work_dir}/{name}.log)'
                         for name, code in codes.items() if code not in (0, None)]
        return failures


def fleet_recorder_command(output: pathlib.Path, robots: Sequence[Robot],
                           lockstep: bool, ready_file: Optional[pathlib.Path] = None) -> List[str]:
    """
    Return the command of the one recorder of a fleet bag.

    It records every robot's topics under its namespace, logs on the wall clock (the robots'
    clocks are independent) and stores one run record per robot.  ``ready_file``: created
    once it has matched a writer on every robot's start topics (:func:`contract.start_topics`).
    """
    import yaml
    records = {r.namespace: run_context(r.scenario, lockstep) for r in robots}
    stamped = {r.scenario.controller_node.use_stamped_cmd_vel for r in robots}
    if len(stamped) > 1:
        raise ValueError('one fleet bag needs one cmd_vel type: all robots Twist or all '
                         'TwistStamped (or use --bag-per-robot)')
    parameters = {'output': str(output), 'compression': 'zstd', 'use_sim_time': 'false',
                  'stamped_cmd_vel': 'true' if stamped.pop() else 'false',
                  'namespaces': ','.join(r.namespace for r in robots),
                  'metadata_json': yaml.safe_dump(json.dumps(records),
                                                  default_style="'").strip()}
    wheels = all(r.scenario.wheels.enabled for r in robots)  # only if every robot has them
    # The plants start once it is ready (early_plant off): their topics are not waited for.
    parameters.update(ready_parameters(ready_file, lockstep, wheels, plant_later=True))
    command = [sys.executable, '-m', RECORDER_MODULE, '--ros-args']
    for name, text in parameters.items():
        command += ['-p', f'{name}:={text}']
    return command


def _fleet_records(robots: Sequence[Robot], lockstep: bool) -> List[tuple]:
    """Return the metadata records of a fleet bag: ``ismc_fleet``, one run record per robot."""
    records = [(contract.FLEET_RECORD, {'namespaces': ','.join(r.namespace for r in robots)})]
    return records + [(contract.run_record_name(r.namespace),
                       run_context(r.scenario, lockstep)) for r in robots]


def _merge_fleet(robots, own_dirs, record, bags, outcomes, lockstep, fleet_records):
    """Merge the nodes' own bags: into the fleet's bag, or each robot's; return the notes."""
    if fleet_records is not None:
        report = merge_own_bags([own_dirs[r.namespace] for r in robots],
                                pathlib.Path(record), fleet_records,
                                [r.namespace for r in robots])
        return [f'own bag {line}' for line in report.notes()]
    for robot, (_, outcome) in zip(robots, outcomes):
        report = merge_own_bags(
            [own_dirs[robot.namespace]], bags[robot.namespace],
            [(contract.RUN_RECORD, run_context(robot.scenario, lockstep))],
            [robot.namespace])
        outcome.failures += [f'own bag {line}' for line in report.notes()]
    return []


def active_rate(arrivals: Sequence[Sequence[int]]) -> Optional[float]:
    """
    Return the fleet's steps/s from its first command to its last (all robots' commands).

    :param arrivals: per robot, the arrival times [ns] of its commands at the monitor.
    """
    times = [t for a in arrivals for t in a]
    if len(times) < 2 or max(times) <= min(times):
        return None
    return len(times) / ((max(times) - min(times)) * 1e-9)


def concurrent_rate(arrivals: Sequence[Sequence[int]]) -> Optional[float]:
    """
    Return the fleet's steps/s while every robot was running, from its commands' arrivals.

    The plants start one after the other (a process each), so the whole run's rate counts
    the ramp; the window from the last robot's first command to the first robot's last one
    has all of them running.  None when there is no such window.

    :param arrivals: per robot, the arrival times [ns] of its commands at the monitor.
    """
    if not arrivals or not all(len(a) > 1 for a in arrivals):
        return None
    start, end = max(a[0] for a in arrivals), min(a[-1] for a in arrivals)
    if end <= start:
        return None
    inside = sum(sum(1 for t in a if start <= t <= end) for a in arrivals)
    return inside / ((end - start) * 1e-9)


def run_fleet(robots: Sequence[Robot], *, lockstep: bool = True, timeout: float = 1800.0,
              work_dir: Optional[pathlib.Path] = None, record: Optional[pathlib.Path] = None,
              bag_per_robot: bool = False, in_process: bool = False,
              reference_rate: Optional[float] = None,
              domain_id: Optional[int] = None, rt_priority: int = 0,
              timeline: Optional[Timeline] = None,
              record_in_nodes: bool = False) -> FleetOutcome:
    """
    Run a fleet: every robot's three nodes, in its namespace, together.

    :param robots: the fleet (:func:`ismc_controller.system.fleet.fleet_of`, ``load_fleet``).
    :param lockstep: lock-step (each robot on its own clock) or real time.
    :param timeout: wall-clock limit of the whole run [s].
    :param work_dir: where each robot's parameters file and logs go (``<dir>/<robot>/``).
    :param record: one bag: the fleet's ``.mcap`` file; with ``bag_per_robot`` a directory
        that gets ``<robot>/<robot>.mcap`` per robot.
    :param bag_per_robot: one bag per robot instead of one for the fleet.
    :param in_process: every node in this process, in one executor (else 3 processes per
        robot).
    :param reference_rate: real time: the reference's rate [Hz] (None: the control rate).
    :param timeline: where the run's phases are marked (:class:`Timeline`).
    :param record_in_nodes: with ``record``, as processes: no recorder; every node writes
        what it publishes to its own bag (``<work_dir>/<robot>/own_bags/``), merged after the
        run into the fleet's bag (or each robot's): the loops carry no recorder's readers.
    :param domain_id: in-process only: the ROS domain (None: ROS_DOMAIN_ID).
    :param rt_priority: real time, as processes: every robot's nodes (and its recorder with
        ``bag_per_robot``) at the SCHED_FIFO priorities of a solo run on this base, the
        monitors at theirs (0: normal; :func:`ismc_controller.launch.scheduling.resolve`).
    :return: the outcome; each robot's :class:`RunOutcome` is what a solo run returns.
    :raises RuntimeError: when ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset.
    :raises ValueError: on an empty fleet or one bag for mixed cmd_vel types.
    """
    require_discovery_range()
    robots = list(robots)
    if not robots:
        raise ValueError('a fleet needs at least one robot')
    work_dir = pathlib.Path(work_dir or tempfile.mkdtemp(prefix='ismc_fleet_'))
    work_dir.mkdir(parents=True, exist_ok=True)
    if record_in_nodes and (record is None or in_process):
        raise ValueError('record_in_nodes: a recorded fleet of node processes only')
    if record is not None and not bag_per_robot and not record_in_nodes and in_process:
        raise ValueError('one fleet bag is recorded by a recorder process; in one process '
                         'use bag_per_robot')
    plan = _FleetRecording.plan(robots, work_dir, record, bag_per_robot, record_in_nodes,
                                lockstep)
    bags, own_dirs = plan.bags, plan.own_dirs
    base = 0 if lockstep or in_process else rt_priority
    priorities = {name: scheduling.priority_for(name, base) for name in NODES}
    if bags and not record_in_nodes:
        priorities['extra_0'] = scheduling.priority_for('recorder', base)
    context = private_context(domain_id if in_process else None)
    env = ros_environment()
    try:
        executor = launch.make_executor('events', context)
        monitors, launchers, scenarios = [], [], []
        for robot in robots:
            # What the metrics need only: N monitors share this process (the bag, if any,
            # has the rest); with all topics they fell behind a 4-robot run and lost samples.
            monitor = launch.make_monitor(robot.scenario, context, robot.namespace,
                                          metrics_only=True, lockstep=lockstep)
            executor.add_node(monitor)
            monitors.append(monitor)
            scenario = _robot_scenario(robot, monitor, len(robots), plan.recorders, lockstep,
                                       reference_rate, in_process)
            scenarios.append(scenario)
            robot_dir = work_dir / robot.name
            robot_dir.mkdir(parents=True, exist_ok=True)
            bag = None if record_in_nodes else bags.get(robot.namespace)
            if record_in_nodes:
                scenario = with_own_bags(scenario, own_dirs[robot.namespace])
            if in_process:
                extra = [] if bag is None else [in_process_recorder(bag, scenario,
                                                                    lockstep)]
                launchers.append(launch.InProcessLauncher(
                    scenario, lockstep, context, robot.namespace, executor, [], extra))
            else:
                ready = [] if bag is None else [robot_dir / 'recorder_ready']
                extra = [] if bag is None else [recorder_command(
                    bag, scenario, lockstep, robot.namespace, ready_file=ready[0],
                    plant_later=True)]
                launchers.append(launch.ProcessLauncher(scenario, lockstep, robot.namespace,
                                                        robot_dir, extra, env, priorities,
                                                        ready_files=ready, early_plant=False))
        combined = _FleetMonitors(monitors, [launch.expected_samples(s) for s in scenarios])
        fleet = _Fleet(robots, launchers, plan.commands, work_dir, env, lockstep, plan.ready)
        with scheduling.this_thread(scheduling.priority_for('monitor', base)):
            wall_run, failures = launch.run_sequence(scenarios[0], combined, executor, fleet,
                                                     lockstep, timeout, timeline)
        prefixes = tuple(f'{r.namespace}: ' for r in robots)
        shared = [f for f in failures if not f.startswith(prefixes)]
        outcomes = [(robot, _robot_outcome(robot, scenario, monitor, launcher, lockstep,
                                           wall_run, shared, failures, work_dir, bags,
                                           in_process))
                    for robot, scenario, monitor, launcher
                    in zip(robots, scenarios, monitors, launchers)]
        for monitor in monitors:
            monitor.destroy_node()
    finally:
        context.try_shutdown()
    if record_in_nodes:
        shared += _merge_fleet(robots, own_dirs, record, bags, outcomes, lockstep,
                               plan.records)
        if timeline is not None:
            timeline.mark('merged')
    return FleetOutcome(outcomes, fleet_wall(outcomes, wall_run), shared,
                        str(record) if record is not None and not bag_per_robot else None)


@dataclasses.dataclass
class _FleetRecording:
    """How a fleet run is recorded: per-robot bags, the fleet's recorder, or the nodes' bags."""

    bags: Dict[str, pathlib.Path]           # namespace -> its own bag (bag_per_robot)
    own_dirs: Dict[str, pathlib.Path]       # namespace -> the nodes' own bags (in the nodes)
    commands: List[List[str]]               # the fleet recorder's command, if one records
    ready: List[pathlib.Path]               # the file it creates once it has matched
    records: Optional[List[tuple]]          # the fleet bag's records, merged from own bags
    recorders: int                          # recorders each robot's plant waits for

    @classmethod
    def plan(cls, robots, work_dir, record, bag_per_robot, record_in_nodes, lockstep):
        """Return the recording of a fleet run (nothing recorded when ``record`` is None)."""
        own_dirs = {r.namespace: work_dir / r.name / 'own_bags' for r in robots} \
            if record_in_nodes else {}
        plan = cls({}, own_dirs, [], [], None,
                   1 if record is not None and not record_in_nodes else 0)
        if record is not None and bag_per_robot:
            plan.bags = {r.namespace: pathlib.Path(record) / r.name / f'{r.name}.mcap'
                         for r in robots}
        elif record is not None and record_in_nodes:
            plan.records = _fleet_records(robots, lockstep)
        elif record is not None:
            plan.ready.append(work_dir / 'recorder_ready')
            plan.ready[-1].unlink(missing_ok=True)
            plan.commands.append(fleet_recorder_command(pathlib.Path(record), robots,
                                                        lockstep, plan.ready[-1]))
        return plan


def _robot_scenario(robot: Robot, monitor, fleet_size: int, recorders: int, lockstep: bool,
                    reference_rate: Optional[float], in_process: bool):
    """Return a robot's scenario as its run in a fleet of ``fleet_size`` needs it."""
    scenario = launch.prepare(robot.scenario, lockstep,
                              launch.odom_subscriber_count(monitor, recorders, lockstep),
                              reference_rate,
                              None if in_process
                              else launch.cmd_subscriber_count(monitor, recorders))
    # Discovery among 3N + 2 participants on two cores takes longer than a solo
    # run's (measured: beyond 30 s at 16 robots): the plants wait accordingly.
    wait = max(scenario.plant_node.start_timeout, FLEET_START_TIMEOUT_PER_ROBOT * fleet_size)
    step_wait = max(scenario.plant_node.lockstep_timeout,
                    FLEET_STEP_TIMEOUT_PER_ROBOT * fleet_size)
    return scenario.replace(plant_node={'start_timeout': min(wait, 600.0),
                                        'lockstep_timeout': min(step_wait, 60.0)})


def _robot_outcome(robot, scenario, monitor, launcher, lockstep, wall_run, shared, failures,
                   work_dir, bags, in_process) -> RunOutcome:
    """Return one robot's outcome: its own failures (prefixed by its namespace) and shared."""
    own = [f[len(robot.namespace) + 2:] for f in failures
           if f.startswith(f'{robot.namespace}: ')]
    outcome = launch.summarise(scenario, monitor, lockstep, wall_run, shared + own)
    if in_process and launcher.plant is not None:
        outcome.plant_counters = dict(launcher.plant.counters)
        outcome.controller_counters = dict(launcher.controller.counters)
    outcome.work_dir = str(work_dir / robot.name)
    if robot.namespace in bags:
        outcome.bag = str(bags[robot.namespace])
    return outcome


def fleet_wall(outcomes, wall_run: float) -> dict:
    """
    Return a fleet run's wall-clock figures.

    :param outcomes: (robot, :class:`RunOutcome`) pairs.
    :param wall_run: the run's wall time [s].
    :return: run seconds, robots, distinct samples, steps/s overall, while active
        (:func:`active_rate`) and while all robots ran (:func:`concurrent_rate`).
    """
    samples = sum(len({s for s, _ in o.monitor_data[contract.TRACKING_ERROR]})
                  for _, o in outcomes)
    arrivals = [o.monitor_data['arrivals'].get(contract.CMD_VEL) or [] for _, o in outcomes]
    return {'run_seconds': wall_run, 'robots': len(outcomes), 'samples': samples,
            'steps_per_second': samples / wall_run if wall_run > 0 else None,
            'active_steps_per_second': active_rate(arrivals),
            'concurrent_steps_per_second': concurrent_rate(arrivals)}
