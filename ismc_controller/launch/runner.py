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
``ismc_run``: start the reference publisher, the controller and the plant, run, report.

The ``ros2 launch`` of this package (not available here).  By default the three nodes run as
**separate processes** talking over DDS; ``--in-process`` spins them in one executor instead.
Both follow one sequence (:func:`run_sequence`): a monitor node in this process, then any
extra participants (a recorder) and the reference publisher and controller, a bounded wait
until the monitor sees them, then the plant, which owns the run; when it has finished, the
last messages are awaited (bounded), the others are stopped (SIGINT, then SIGKILL after a
grace period), the metrics are printed and written as JSON to ``--out`` (wall-clock figures
under the key ``wall``, so every other key is comparable between runs).  The exit code is
non-zero if a node failed.

The library functions take the environment as they find it and refuse to start when
``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset (DDS would multicast beyond loopback); the
``ismc_run`` command sets it to ``LOCALHOST`` for itself and its children unless the caller
set it.
"""

from __future__ import annotations

import dataclasses
import pathlib
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from ismc_controller.core.progress import Progress
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.launch import scheduling
from ismc_controller.launch.environment import (private_context, require_discovery_range,
                                                ros_environment)
from ismc_controller.launch.outcome import path_failures, RunOutcome, Timeline
from ismc_controller.launch.processes import (clock_cli_args, node_command, NODES, spawn_node,
                                              stop_processes, write_params_file)
from ismc_controller.launch.recording import (merge_own_bags, recorder_command, run_context,
                                              with_own_bags)
from ismc_controller.launch.relays import link_relay_command, LINK_RELAY_REPORT, RELAY_REMAPS
from ismc_controller.system import contract
from ismc_controller.system.scenarios import Scenario
from sim_plant.report import REPORT_FILE

MATCH_TIMEOUT = 20.0     # [s] wall: DDS discovery of a late joiner takes seconds here
SETTLE_TIMEOUT = 5.0     # [s] wall: the last messages after the plant finished
DRAIN_IDLE = 0.3         # [s] wall: real time, the monitor is drained after this long idle
# [s] wall: the run loop spins this long between its checks (ros/node_main.py: spin_for —
# one spin_once per callback cost ~80 µs each); also the resolution of the run's start time.
RUN_CHUNK = 0.02


def expected_samples(scenario: Scenario) -> int:
    """N + 1 samples of a lock-step run."""
    return step_count(scenario.plant.duration, period_nanoseconds(scenario.plant.odom_rate)) + 1


#: Real time: the command limits applied when a scenario sets none (the paper's presets are
#: unlimited: their first command is 38 m/s).  Twice the paper's vr and 6 rad/s: the circle
#: needs 2 m/s and 1 rad/s; case (b) at 200 Hz tracks at 4.4 mm with them (3.4 unlimited).
REAL_TIME_LIMITS = {'v_max': 4.0, 'w_max': 6.0}


def with_real_time_limits(scenario: Scenario) -> Scenario:
    """
    Return ``scenario`` with :data:`REAL_TIME_LIMITS` where it sets no limit of its own.

    What a real-time run commands (:func:`prepare`), and so the lock-step baseline a
    real-time run is compared with: the ROS-free simulation of this scenario is the loop's
    ideal.  Against the unlimited preset the comparison would charge the saturated start-up
    (case (b) at 200 Hz: 4.44 mm limited, 3.43 mm unlimited, 1.29×) to the real-time loop.
    """
    limits = {name: value for name, value in REAL_TIME_LIMITS.items()
              if getattr(scenario.controller, name) == 0.0}
    return scenario.replace(controller=limits) if limits else scenario


def prepare(scenario: Scenario, lockstep: bool, odom_subscribers: int,
            reference_rate: Optional[float] = None,
            cmd_subscribers: Optional[int] = None) -> Scenario:
    """
    Set the run-mode parameters of all three nodes consistently.

    In real time the reference is published at the control rate (nothing is left at a
    default that contradicts the requested rate) and the command limits of
    :data:`REAL_TIME_LIMITS` apply where the scenario has none: a robot is never commanded the
    paper's unlimited start-up spike.

    :param scenario: the scenario.
    :param lockstep: the run mode.
    :param odom_subscribers: how many ``odom`` subscribers the lock-step plant waits for.
    :param reference_rate: real time: the reference's rate [Hz] instead of the control rate.
    :param cmd_subscribers: how many ``cmd_vel`` subscribers the lock-step controller's first
        command waits for (None: the parameter's default, one).
    """
    reference = {'lockstep': lockstep}
    controller = {'lockstep': lockstep}
    if cmd_subscribers is not None:
        controller['min_cmd_subscribers'] = cmd_subscribers
    if not lockstep:
        reference['publish_rate'] = reference_rate or scenario.plant.odom_rate
        scenario = with_real_time_limits(scenario)
    return scenario.replace(
        # In lock-step /clock is read by the reference publisher's tick subscription (made
        # once it has seen the plant's clock) and by the time sources of the reference
        # publisher and the controller (use_sim_time): the plant waits for all three.
        plant_node={'lockstep': lockstep, 'min_odom_subscribers': odom_subscribers,
                    'min_clock_subscribers': 3 if lockstep else 1},
        controller_node=controller, reference_node=reference)


# ------------------------------------------------------------------------------ the sequence
class Launcher:
    """How the participants of a run are started, watched and stopped (one per layout)."""

    #: Set by :func:`run_sequence`: where ``stop`` marks ``nodes_stopped``.
    timeline: Optional['Timeline'] = None

    def start_peers(self) -> None:
        """Start the extra participants, the reference publisher and the controller."""
        raise NotImplementedError

    def peers_ready(self) -> bool:
        """Tell whether the extras are ready for the run to start (the monitor is matched)."""
        return True

    def peer_failures(self) -> List[str]:
        """Return why a peer is gone, if one is (checked while waiting and running)."""
        return []

    def start_plant(self) -> None:
        """Start the plant: the run begins."""
        raise NotImplementedError

    def plant_running(self) -> bool:
        """Tell whether the plant is still running."""
        raise NotImplementedError

    def plant_failures(self) -> List[str]:
        """Return why the plant's run failed, once it has stopped."""
        return []

    def stop(self, interrupted: bool) -> List[str]:
        """Stop everything; return what failed on the way."""
        return []


def run_sequence(scenario: Scenario, monitor, executor, launcher: Launcher,
                 lockstep: bool, timeout: float, timeline: Optional[Timeline] = None) -> tuple:
    """
    Run the one sequence both layouts share.

    :param timeline: where the phases are marked (None: not kept).
    :return: (wall seconds of the run from the first sample, failures).
    """
    from ismc_controller.ros.node_main import spin_for, SpinBound
    failures: List[str] = []
    interrupted = False
    bound = None
    wall_run = 0.0
    timeline = timeline if timeline is not None else Timeline()
    launcher.timeline = timeline
    try:
        launcher.start_peers()
        timeline.mark('peers_started')
        deadline = time.monotonic() + MATCH_TIMEOUT
        while not (monitor.matched() and launcher.peers_ready()) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            failures += launcher.peer_failures()
            if failures:
                break
        if not failures:
            late = [what for what, ready in (("the run's monitor had not matched its peers",
                                              monitor.matched()),
                                             ('a recorder was not ready',
                                              launcher.peers_ready())) if not ready]
            if late:
                # The plant still waits for its own peers (start_timeout); a sample the
                # monitor or a recorder then misses shows as a missed step.  Said, not hidden.
                print(f'ismc_run: after {MATCH_TIMEOUT:g} s {" and ".join(late)}: starting '
                      'the plant, which waits for its peers itself', file=sys.stderr,
                      flush=True)
            timeline.mark('matched')
            launcher.start_plant()
            timeline.mark('plant_started')
            # The run loop's chunks return on time however busy the executor (a whole
            # fleet in one process never lets its queue run empty).
            bound = SpinBound(executor.get_nodes()[0], RUN_CHUNK)
            started = time.monotonic()
            first = None
            deadline = started + timeout
            progress = Progress(expected_samples(scenario), scenario.name)  # terminal only
            while launcher.plant_running() and time.monotonic() < deadline:
                spin_for(executor, RUN_CHUNK, bound=bound)
                progress.update(_received(monitor) // len(contract.METRIC_TOPICS))
                if first is None and _started(monitor):
                    first = time.monotonic()
                    timeline.mark('first_sample')
                gone = launcher.peer_failures()
                if gone:
                    failures += gone
                    break
            wall_run = time.monotonic() - (first or started)
            timeline.mark('plant_finished')
            progress.close()
            if launcher.plant_running():
                failures.append(f'the run did not finish within {timeout:g} s')
            else:
                failures += launcher.plant_failures()
            # The last messages (bounded; no fixed sleep).  Real time: until the monitor's
            # queues are drained (no new sample for DRAIN_IDLE) — a monitor that lagged
            # behind the loop still holds up to its queue depth of unread samples.  Lock-step:
            # SETTLE_TIMEOUT since the last message that arrived (a loaded monitor of a
            # fleet works through a backlog).
            expected = expected_samples(scenario) if lockstep else 0
            settle = time.monotonic() + SETTLE_TIMEOUT
            count, idle_since = -1, time.monotonic()
            while time.monotonic() < settle:
                if lockstep and _complete(monitor, expected):
                    break
                spin_for(executor, RUN_CHUNK, bound=bound)
                now_count = _received(monitor) if lockstep else _received(monitor, LOOP_TOPICS)
                if now_count != count:
                    count, idle_since = now_count, time.monotonic()
                    if lockstep:
                        settle = min(time.monotonic() + SETTLE_TIMEOUT,
                                     deadline + SETTLE_TIMEOUT)
                elif not lockstep and time.monotonic() - idle_since > DRAIN_IDLE:
                    break
            timeline.mark('settled')
    except KeyboardInterrupt:
        interrupted = True
        timeline.mark('interrupted')
        failures.append('interrupted')
    finally:
        if bound is not None:
            bound.destroy()
        failures += launcher.stop(interrupted)
        timeline.mark('stopped')
    return wall_run, failures


def _attach_timeline(outcome: RunOutcome, timeline: Timeline) -> None:
    """Keep the timeline with the outcome, and the CPU steal over the stepping in its wall."""
    outcome.timeline = timeline
    outcome.wall['steal_percent'] = timeline.steal_percent('first_sample', 'plant_finished')


def _started(monitor) -> bool:
    started = getattr(monitor, 'started', None)  # a fleet's monitors
    return started() if started is not None else bool(monitor.data[contract.TRACKING_ERROR])


def _received(monitor, topics=contract.METRIC_TOPICS) -> int:
    monitors = getattr(monitor, 'monitors', [monitor])
    return sum(len(m.data[topic]) for m in monitors for topic in topics)


#: Real time: the samples whose arrival says the loop still runs.  Not ``cmd_vel``: once the
#: plant is gone the controller's watchdog keeps sending its zero command, which would hold
#: the drain open for its whole SETTLE_TIMEOUT.
LOOP_TOPICS = tuple(topic for topic in contract.METRIC_TOPICS if topic != contract.CMD_VEL)


def _complete(monitor, expected: int) -> bool:
    complete = getattr(monitor, 'complete', None)  # a fleet's monitors: each its own count
    if complete is not None:
        return complete()
    data = monitor.data
    return min(len(data[topic]) for topic in contract.METRIC_TOPICS) >= expected


def summarise(scenario: Scenario, monitor, lockstep: bool, wall_run: float,
              failures: List[str]) -> RunOutcome:
    from ismc_controller.core.run_series import series_metrics
    data = monitor.data
    metrics = {}
    commands = data[contract.CMD_VEL] if lockstep \
        else data[contract.CMD_VEL][monitor.early_commands:]
    missing_commands = 0
    if not lockstep and commands:
        # A monitor that fell behind a fast real-time loop loses some commands (it runs on the
        # normal scheduler): the error and surface figures stay whole; TV(u) and the largest
        # command are over the commands it received (the last repeated adds nothing to either).
        samples_seen = len({stamp for stamp, _ in data[contract.TRACKING_ERROR]})
        missing_commands = max(0, samples_seen - len(commands))
        commands = list(commands) + [commands[-1]] * missing_commands
    try:
        metrics = series_metrics(data[contract.TRACKING_ERROR],
                                 data[contract.SLIDING_SURFACE], commands)
    except ValueError as exc:
        failures.append(f'no metrics: {exc}')
    samples = len({stamp for stamp, _ in data[contract.TRACKING_ERROR]})
    failures += path_failures(scenario, data)
    if missing_commands:
        metrics['commands_missing_at_monitor'] = missing_commands
    if lockstep:
        expected = expected_samples(scenario)
        metrics['expected_samples'] = expected
        metrics['missed_steps'] = expected - samples
    simulated = seconds(period_nanoseconds(scenario.plant.odom_rate)) * max(samples - 1, 0)
    wall = {'run_seconds': wall_run,
            'speed_vs_real_time': simulated / wall_run if wall_run > 0 else None,
            'steps_per_second': samples / wall_run if wall_run > 0 else None}
    if not lockstep:
        wall.update(real_time_figures(scenario, monitor))
    data = dict(data)
    data['arrivals'] = {k: list(v) for k, v in monitor.arrivals.items()}
    return RunOutcome(scenario, metrics, wall, data, failures)


def real_time_figures(scenario: Scenario, monitor) -> dict:
    """Return what a real-time run reached (see :func:`run_series.real_time_figures`)."""
    from ismc_controller.core.run_series import real_time_figures as figures
    # The latency: from the odometry stamp a tracking-error sample carries (published just
    # before its command) to the first command that arrives after that sample.
    errors = monitor.data[contract.TRACKING_ERROR]
    return figures(sorted({stamp for stamp, _ in errors}),
                   period_nanoseconds(scenario.plant.odom_rate),
                   [stamp for stamp, _ in errors],
                   monitor.arrivals.get(contract.TRACKING_ERROR) or [],
                   monitor.arrivals.get(contract.CMD_VEL) or [])


def make_executor(kind: str, context):
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def make_monitor(scenario: Scenario, context, namespace: str, metrics_only: bool,
                 lockstep: bool = True):
    """
    Return the run's monitor.

    It keeps what the metrics need; everything too in an unrecorded lock-step run; in real
    time only that (the latency figures come from the tracking-error stamps and the command
    arrivals): each subscriber costs CPU the loop needs on two cores — at 500 Hz the loop
    alone takes 1.5 of the 2 cores, and a monitor that falls behind its queue depth loses
    samples.
    """
    from ismc_controller.ros.monitor_node import RunMonitor
    topics = RunMonitor.METRIC_TOPICS if metrics_only or not lockstep else RunMonitor.TOPICS
    if scenario.path_following.enabled:   # the run's verdict on the goal (outcome.py)
        topics = tuple(topics) + (contract.PATH_PROGRESS,)
    return RunMonitor(stamped_cmd_vel=scenario.controller_node.use_stamped_cmd_vel,
                      context=context, namespace=namespace, topics=topics,
                      best_effort=not lockstep)


def odom_subscriber_count(monitor, extra: int, lockstep: bool) -> int:
    """
    Count the ``odom`` readers of a run: the plant waits for them before its first step.

    The controller, the monitor if it reads ``odom``, every extra participant, and in real
    time the reference publisher: it reads the plant's first odometry (its t = 0), so the
    trajectory starts with the plant's first tick (reliable, and matched on the plant's
    writer side, so delivered; uncounted, that reader matched 2-3 s after the plant started
    in some fleet runs, and the trajectory started late).
    """
    return 1 + (1 if contract.ODOM in monitor.topics else 0) + extra + (0 if lockstep else 1)


def cmd_subscriber_count(monitor, extra: int, link=None) -> int:
    """Count the plant, the monitor if it reads ``cmd_vel``, and every extra participant."""
    if link is not None:
        return 1
    return 1 + (1 if contract.CMD_VEL in monitor.topics else 0) + extra


# ------------------------------------------------------------------------- one process
class InProcessLauncher(Launcher):
    def __init__(self, scenario, lockstep, context, namespace, executor, nodes, extra,
                 faults=None):
        self._scenario, self._lockstep, self._faults = scenario, lockstep, faults
        self.relay = None
        self._common = {'context': context, 'namespace': namespace,
                        'cli_args': clock_cli_args(namespace)}
        self._executor, self._nodes, self._extra = executor, nodes, extra
        self.plant = None
        self.controller = None

    def _overrides(self, node_name):
        from rclpy.parameter import Parameter
        params = [Parameter(k, value=v)
                  for k, v in self._scenario.node_parameters(node_name).items()]
        return params + [Parameter('use_sim_time', value=self._lockstep)]

    def _add(self, node):
        self._nodes.append(node)
        self._executor.add_node(node)
        return node

    def start_peers(self):
        from ismc_controller.ros.controller_node import IsmcControllerNode
        from ismc_controller.ros.reference_node import ReferencePublisher
        for factory in self._extra:
            self._add(factory(self._common['context'], self._common['namespace']))
        self._add(ReferencePublisher(parameter_overrides=self._overrides('reference_publisher'),
                                     **self._common))
        common = dict(self._common)
        if self._faults is not None:
            from ismc_controller.launch.relays import relay_node
            self.relay = self._add(relay_node(self._scenario, self._faults, **self._common))
            common['cli_args'] = (common['cli_args'] or ['--ros-args']) + [
                '-r', f'{contract.ODOM}:={contract.FAULTY_ODOM}',
                '-r', f'{contract.CMD_VEL}:={contract.CONTROLLER_CMD_VEL}']
        self.controller = self._add(IsmcControllerNode(
            parameter_overrides=self._overrides('ismc_controller'), **common))

    def start_plant(self):
        from sim_plant.ros.plant_node import SimPlantNode
        self.plant = self._add(SimPlantNode(parameter_overrides=self._overrides('sim_plant'),
                                            **self._common))

    def plant_running(self):
        return not self.plant.finished

    def plant_failures(self):
        code = getattr(self.plant, 'exit_code', 0)
        return [f'sim_plant ended with {code} (see its log)'] if code else []

    def stop(self, interrupted):
        failures = []
        for node in self._nodes:
            try:
                shutdown = getattr(node, 'on_shutdown', None)
                if shutdown is not None:
                    shutdown()
            except Exception as exc:  # noqa: BLE001 - every node is destroyed regardless
                failures.append(f'{node.get_name()}: shutdown failed: {exc}')
            finally:
                node.destroy_node()
        return failures


def run_in_process(scenario: Scenario, *, lockstep: bool = True, namespace: str = '',
                   timeout: float = 600.0, domain_id: Optional[int] = None,
                   executor_kind: str = 'events', extra_nodes=(),
                   reference_rate: Optional[float] = None, rt_priority: int = 0,
                   metrics_only: bool = False, faults=None,
                   timeline: Optional[Timeline] = None) -> RunOutcome:
    """
    Run the three nodes and a monitor in one executor with a private context.

    :param scenario: the run's parameters.
    :param lockstep: lock-step (deterministic) or real time.
    :param namespace: a namespace for all nodes (e.g. ``/robot1``).
    :param timeout: wall-clock limit [s].
    :param domain_id: ROS domain of the private context (None: ROS_DOMAIN_ID).
    :param executor_kind: ``events`` (rclpy.experimental.EventsExecutor) or ``single``.
    :param extra_nodes: callables (context, namespace) → Node added to the executor; each
        counts as one more ``odom`` subscriber the plant waits for.
    :param reference_rate: real time: the reference's rate [Hz] (None: the control rate).
    :param rt_priority: real time: run under SCHED_FIFO at this priority (0: normal;
        :mod:`ismc_controller.launch.scheduling`).
    :param metrics_only: the monitor keeps only what the metrics need (``ismc_run``: every
        subscriber costs the loop, and the publishers skip what nobody reads); default: all.
    :param faults: a :class:`~ismc_controller.core.faults.FaultParams`: insert the fault relay
        between plant and controller (lock-step; :mod:`ismc_controller.faults.suite`).
    :param timeline: where the run's phases are marked (the outcome's ``timeline``; None: a
        new one from now).
    :return: the outcome.
    :raises RuntimeError: when ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset.
    """
    require_discovery_range()
    namespace = contract.qualify_namespace(namespace)
    timeline = timeline if timeline is not None else Timeline()
    if faults is not None:
        from ismc_controller.launch.relays import with_relay
        scenario = with_relay(scenario)
    plan = InProcessPlan(lockstep, namespace, timeout, timeline, reference_rate, domain_id,
                         executor_kind, list(extra_nodes), metrics_only, faults)
    with scheduling.this_thread(0 if lockstep else
                                scheduling.priority_for('sim_plant', rt_priority)):
        outcome = _run_in_process(scenario, plan)
    timeline.mark('summarised')
    _attach_timeline(outcome, timeline)
    return outcome


@dataclasses.dataclass(frozen=True)
class InProcessPlan:
    """What :func:`run_in_process` resolved from its arguments, for the run itself."""

    lockstep: bool
    namespace: str              # qualified
    timeout: float              # [s] wall
    timeline: Timeline
    reference_rate: Optional[float]
    domain_id: Optional[int]
    executor_kind: str
    extra: list                 # factories (context, namespace) -> node
    metrics_only: bool
    faults: object              # FaultParams or None


def _run_in_process(scenario: Scenario, plan: InProcessPlan) -> RunOutcome:
    context = private_context(plan.domain_id)
    nodes: list = []
    try:
        monitor = make_monitor(scenario, context, plan.namespace,
                               metrics_only=plan.metrics_only, lockstep=plan.lockstep)
        executor = make_executor(plan.executor_kind, context)
        executor.add_node(monitor)
        nodes.append(monitor)
        scenario = prepare(scenario, plan.lockstep,
                           odom_subscriber_count(monitor, len(plan.extra), plan.lockstep),
                           plan.reference_rate)
        launcher = InProcessLauncher(scenario, plan.lockstep, context, plan.namespace,
                                     executor, nodes, plan.extra, plan.faults)
        wall_run, failures = run_sequence(scenario, monitor, executor, launcher, plan.lockstep,
                                          plan.timeout, plan.timeline)
        plant = launcher.plant
        wall_run = (plant.wall_time or 0.0) if plant is not None else wall_run
        outcome = summarise(scenario, monitor, plan.lockstep, wall_run, failures)
        if launcher.controller is not None:
            outcome.controller_counters = dict(launcher.controller.counters)
        if plant is not None:
            outcome.plant_counters = dict(plant.counters)
            outcome.monitor_data['plant_final_state'] = plant.state
        if launcher.relay is not None:
            outcome.monitor_data['relay'] = {'counters': dict(launcher.relay.counters),
                                             'injected': launcher.relay.injected}
        return outcome
    finally:
        context.try_shutdown()


# --------------------------------------------------------------------------- processes


class ProcessLauncher(Launcher):
    def __init__(self, scenario, lockstep, namespace, work_dir, extra, env, priorities=None,
                 prefixes=None, link=None, ready_files=(), early_plant=True):
        self._scenario, self._lockstep, self._namespace = scenario, lockstep, namespace
        self._link = link
        self._work_dir, self._extra, self._env = work_dir, extra, env
        self._priorities = priorities or {}   # process name → SCHED_FIFO priority (0: normal)
        self._prefixes = dict(prefixes or {})  # process name → command prefix (another host)
        # The plant's process starts with its peers (its start-up and discovery overlap
        # theirs: about a second of every run) and waits for this file, created once the
        # monitor has matched the peers (sim_plant's start_gate).  Not in a fleet
        # (early_plant false): there 3N processes starting at once on two cores made
        # discovery slower than the overlap gains (16 robots: 120-168 s against 124 s).
        self._early = early_plant
        self._gate = work_dir / 'start_gate'
        self._gate.unlink(missing_ok=True)
        self._ready_files = [pathlib.Path(f) for f in ready_files]  # the recorders' (extras)
        for ready in self._ready_files:
            ready.unlink(missing_ok=True)
        if early_plant:
            scenario = scenario.replace(plant_node={'start_gate': str(self._gate)})
        # The plant's figures as data (plant_report reads them); none left from a run before.
        report = work_dir / REPORT_FILE
        report.unlink(missing_ok=True)
        scenario = scenario.replace(plant_node={'report_file': str(report)})
        self._params_file = write_params_file(scenario, work_dir / 'parameters.yaml')
        self.processes: Dict[str, subprocess.Popen] = {}
        self._logs: Dict[str, object] = {}

    def _start(self, name, command):
        self._logs[name] = open(self._work_dir / f'{name.replace("/", "_")}.log', 'w',
                                encoding='utf-8')
        self.processes[name] = spawn_node(command, self._logs[name], self._env,
                                          self._priorities.get(name, 0))

    def _node(self, name):
        command = list(self._prefixes.get(name, ())) + node_command(
            NODES[name], self._params_file, self._lockstep, self._namespace)
        if name == 'ismc_controller' and self._link is not None:
            command += RELAY_REMAPS
        self._start(name, command)

    def start_peers(self):
        for index, command in enumerate(self._extra):
            self._start(f'extra_{index}', command)
        if self._link is not None:
            report = self._work_dir / LINK_RELAY_REPORT
            report.unlink(missing_ok=True)
            self._start('link_relay', link_relay_command(self._link, self._namespace, report))
        for name in ('reference_publisher', 'ismc_controller') \
                + (('sim_plant',) if self._early else ()):
            self._node(name)

    def peers_ready(self):
        return all(ready.exists() for ready in self._ready_files)

    def peer_failures(self):
        return [f'{name} exited early with {process.returncode}'
                for name, process in self.processes.items()
                if process.poll() is not None
                and (name != 'sim_plant' or not self._gate.exists())]

    def start_plant(self):
        if not self._early:
            self._node('sim_plant')
        self._gate.touch()   # early: the plant's run starts; both: its exit is its own now

    def plant_running(self):
        return self.processes['sim_plant'].poll() is None

    def plant_failures(self):
        code = self.processes['sim_plant'].returncode
        return [f'sim_plant exited with {code}'] if code != 0 else []

    def stop(self, interrupted):
        nodes_first = {n: p for n, p in self.processes.items() if not n.startswith('extra_')}
        codes = stop_processes(nodes_first)
        if self.timeline is not None:
            self.timeline.mark('nodes_stopped')
        codes.update(stop_processes({n: p for n, p in self.processes.items()
                                     if n.startswith('extra_')}))
        for handle in self._logs.values():
            handle.close()
        if interrupted:
            return []
        return [f'{name} exited with {code} (log: {self._work_dir}/{name}.log)'
                for name, code in codes.items() if code not in (0, None) and name != 'sim_plant']


def run_processes(scenario: Scenario, *, lockstep: bool = True, namespace: str = '',
                  timeout: float = 900.0, work_dir: Optional[pathlib.Path] = None,
                  extra_processes=(), record: Optional[pathlib.Path] = None,
                  reference_rate: Optional[float] = None, rt_priority: int = 0,
                  node_prefixes: Optional[Dict[str, List[str]]] = None,
                  link=None, timeline: Optional[Timeline] = None,
                  record_in_nodes: bool = False) -> RunOutcome:
    """
    Run the three nodes as separate processes; a monitor in this process collects.

    :param scenario: the run's parameters.
    :param lockstep: lock-step or real time.
    :param namespace: a namespace for all nodes.
    :param timeout: wall-clock limit [s].
    :param work_dir: where the parameters file and node logs go (a temp dir if None).
    :param extra_processes: further commands (lists) started with the nodes; each counts as
        one more ``odom`` subscriber the plant waits for, and is stopped after the nodes.
    :param record: record the run to this ``.mcap`` file (an ``ismc_record`` process); the
        monitor then keeps only what the metrics need (the bag has the rest).
    :param reference_rate: real time: the reference's rate [Hz] (None: the control rate).
    :param rt_priority: real time: the base SCHED_FIFO priority of the nodes, the recorder
        and this process's monitor (0: normal; :mod:`ismc_controller.launch.scheduling`);
        the extra processes keep the normal scheduler.
    :param node_prefixes: node name → a command prefix it is started with (e.g.
        ``['ip', 'netns', 'exec', 'plant_host']``: another host, :mod:`.hosts`).
    :param link: a :class:`~ismc_controller.core.link.LinkParams`: put the link relay (a
        degraded network, real time) between plant and controller, at the loop's priority;
        commands become TwistStamped (the relay's type).  Its log is ``link_relay.log``.
    :param timeline: where the run's phases are marked (the outcome's ``timeline``; None: a
        new one from now).
    :param record_in_nodes: with ``record``: no recorder; each node writes what it publishes
        to its own bag (``<work_dir>/own_bags/``) and they are merged into ``record`` after
        the run (:func:`merge_own_bags`): the loop carries no recorder's readers.
    :return: the outcome.
    :raises RuntimeError: when ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset.
    """
    require_discovery_range()
    timeline = timeline if timeline is not None else Timeline()
    namespace = contract.qualify_namespace(namespace)
    base = 0 if lockstep else rt_priority
    priorities = {name: scheduling.priority_for(name, base) for name in NODES}
    if link is not None:
        from ismc_controller.launch.relays import with_relay
        scenario = with_relay(scenario)
        priorities['link_relay'] = scheduling.priority_for('link_relay', base)
    extra = [list(c) for c in extra_processes]
    work_dir = pathlib.Path(work_dir or tempfile.mkdtemp(prefix='ismc_run_'))
    work_dir.mkdir(parents=True, exist_ok=True)
    ready_files = []
    as_run = scenario
    own_dir = work_dir / 'own_bags' if record is not None and record_in_nodes else None
    if own_dir is not None:
        if link is not None:
            raise ValueError('record_in_nodes: not with a link relay (its lines would not be '
                             'recorded)')
        scenario = with_own_bags(scenario, own_dir)
    elif record is not None:
        priorities[f'extra_{len(extra)}'] = scheduling.priority_for('recorder', base)
        ready_files.append(work_dir / 'recorder_ready')
        extra.append(recorder_command(pathlib.Path(record), scenario, lockstep, namespace,
                                      ready_file=ready_files[-1]))
    plan = ProcessPlan(lockstep, namespace, timeout, timeline, reference_rate, work_dir, extra,
                       record is not None, priorities, node_prefixes, link, ready_files)
    with scheduling.this_thread(scheduling.priority_for('monitor', base)):
        outcome = _run_processes(scenario, plan)
    timeline.mark('summarised')
    if own_dir is not None:
        report = merge_own_bags([own_dir], pathlib.Path(record),
                                [(contract.RUN_RECORD, run_context(as_run, lockstep))],
                                [namespace])
        outcome.failures += [f'own bag {line}' for line in report.notes()]
        timeline.mark('merged')
    _attach_timeline(outcome, timeline)
    outcome.work_dir = str(work_dir)
    if record is not None:
        outcome.bag = str(record)
    return outcome


@dataclasses.dataclass(frozen=True)
class ProcessPlan:
    """What :func:`run_processes` resolved from its arguments, for the run itself."""

    lockstep: bool
    namespace: str              # qualified
    timeout: float              # [s] wall
    timeline: Timeline
    reference_rate: Optional[float]
    work_dir: pathlib.Path
    extra: List[List[str]]      # further commands, the recorder's last if it records
    recorded: bool              # a bag is written (by a recorder or by the nodes)
    priorities: Dict[str, int]  # process name -> SCHED_FIFO priority (0: normal)
    node_prefixes: Optional[Dict[str, List[str]]]
    link: object                # LinkParams or None
    ready_files: List[pathlib.Path]


def _run_processes(scenario: Scenario, plan: ProcessPlan) -> RunOutcome:
    context = private_context()
    try:
        # With a recorder, the monitor keeps only what the metrics need: every extra
        # subscriber costs a lock-step run on two cores (the bag has the rest).
        monitor = make_monitor(scenario, context, plan.namespace, metrics_only=plan.recorded,
                               lockstep=plan.lockstep)
        executor = make_executor('events', context)
        executor.add_node(monitor)
        # The controller's first command waits for the plant, the monitor and the extras
        # (through a link relay: the relay alone reads the controller's commands).
        extras = len(plan.extra)
        scenario = prepare(scenario, plan.lockstep,
                           odom_subscriber_count(monitor, extras, plan.lockstep),
                           plan.reference_rate, cmd_subscriber_count(monitor, extras, plan.link))
        launcher = ProcessLauncher(scenario, plan.lockstep, plan.namespace, plan.work_dir,
                                   plan.extra, ros_environment(), plan.priorities,
                                   plan.node_prefixes, plan.link, plan.ready_files)
        wall_run, failures = run_sequence(scenario, monitor, executor, launcher, plan.lockstep,
                                          plan.timeout, plan.timeline)
        outcome = summarise(scenario, monitor, plan.lockstep, wall_run, failures)
        monitor.destroy_node()
    finally:
        context.try_shutdown()
    return outcome
