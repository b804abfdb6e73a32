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
Both follow one sequence (:func:`_run_sequence`): a monitor node in this process, then any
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
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence

from ismc_controller.core.progress import Progress
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.system import contract
from ismc_controller.system.scenarios import Scenario
from ismc_controller.tools import scheduling

NODES = {'reference_publisher': 'ismc_controller.ros.reference_node',
         'ismc_controller': 'ismc_controller.ros.controller_node',
         'sim_plant': 'sim_plant.ros.plant_node'}
RECORDER_MODULE = 'ismc_controller.ros.recorder_node'
LINK_RELAY_MODULE = 'ismc_controller.ros.link_relay'
MATCH_TIMEOUT = 20.0     # [s] wall: DDS discovery of a late joiner takes seconds here
SETTLE_TIMEOUT = 5.0     # [s] wall: the last messages after the plant finished
DRAIN_IDLE = 0.3         # [s] wall: real time, the monitor is drained after this long idle
# [s] wall: the run loop spins this long between its checks (ros/node_main.py: spin_for —
# one spin_once per callback cost ~80 µs each); also the resolution of the run's start time.
RUN_CHUNK = 0.02
#: [s] wall: SIGINT → SIGKILL.  A node process may legitimately use both bounded waits of
#: its shutdown (a recorder's drain, then the acknowledgements), and then write its bag and
#: tear DDS down: the grace is their sum and 5 s for the rest.  It was 10 s, the two waits
#: alone; on busy hours fleet stops SIGKILLed a robot's recorder after it had written its bag
#: (a fresh-clone CI run) and a reference publisher (the bench's 16 robots), where their time
#: went not recorded.
STOP_GRACE = contract.SHUTDOWN_DRAIN_LIMIT + contract.SHUTDOWN_ACK_TIMEOUT + 5.0
DISCOVERY_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


@dataclasses.dataclass
class RunOutcome:
    """
    What a run produced.

    :ivar scenario: the scenario as run (run-mode parameters set).
    :ivar metrics: the run's metrics (comparable between runs).
    :ivar wall: wall-clock figures only (run seconds, speed, steps/s).
    :ivar monitor_data: the series the monitor kept, topic → list (and ``arrivals``).
    :ivar failures: what went wrong, one line each.
    :ivar plant_counters: the plant's counters (in-process runs).
    :ivar controller_counters: the controller's counters (in-process runs).
    :ivar work_dir: where logs and the parameters file went (process runs).
    :ivar bag: the recorded bag, if any.
    """

    scenario: Scenario
    metrics: dict
    wall: dict
    monitor_data: dict
    failures: List[str]
    plant_counters: dict = dataclasses.field(default_factory=dict)
    controller_counters: dict = dataclasses.field(default_factory=dict)
    work_dir: Optional[str] = None
    bag: Optional[str] = None
    timeline: Optional['Timeline'] = None

    def to_json(self) -> dict:
        """Return the JSON report: the scenario, metrics, failures, and wall figures apart."""
        report = {'scenario': self.scenario.name, 'metrics': self.metrics,
                  'failures': self.failures, 'wall': self.wall}
        if self.bag is not None:
            report['bag'] = self.bag
        if self.timeline is not None:
            report['timeline'] = self.timeline.marks()
        return report


class Timeline:
    """
    When each phase of a run ended, on the monotonic clock: where a run's wall time goes.

    ``ismc_run`` starts it at its own process's start (:meth:`since_process_start`: the
    interpreter's start-up and imports count), :func:`_run_sequence` marks the run's phases,
    and ``ismc_run`` the check.  :meth:`marks` gives each mark's seconds since the origin (in
    ``metrics.json`` as ``timeline``), :meth:`phases` the seconds between consecutive marks.
    """

    #: The marks, in the order a run passes them: mark → (short name of the phase that ends
    #: there, what it holds).
    PHASES = {'peers_started': ('start-up', "imports, this process's participant, the peers "
                                'spawned'),
              'matched': ('peers', 'the peers up and discovered'),
              'plant_started': ('plant start', "the plant node created, or its process's "
                                'start gate opened'),
              'first_sample': ('first step', "the plant's peers found, its first step"),
              'plant_finished': ('stepping', 'the run'),
              # Ctrl-C/SIGTERM: the phase it cut short ends here (else the run's whole time
              # up to it read as the next marked phase, "node stop").
              'interrupted': ('until interrupted', 'the phase a Ctrl-C or SIGTERM ended'),
              'settled': ('last samples', "the monitor's last samples"),
              'nodes_stopped': ('node stop', 'the nodes stopped, their last command '
                                'acknowledged'),
              'stopped': ('recorder stop', 'the recorder and extras stopped, the bag written'),
              'summarised': ('metrics', "metrics; this process's participant closed"),
              'merged': ('bag merge', "the nodes' own bags merged into the run's bag"),
              'checked': ('check', 'the bag checked, the report written')}

    def __init__(self, origin: Optional[float] = None):
        """Start at ``origin`` (a ``time.monotonic()`` value; None: now)."""
        self.origin = time.monotonic() if origin is None else origin
        self._marks: Dict[str, float] = {}
        self._counters: Dict[str, Optional[tuple]] = {}

    @classmethod
    def since_process_start(cls) -> 'Timeline':
        """Start at this process's start (``/proc/self/stat``; now where that is unknown)."""
        try:
            fields = pathlib.Path('/proc/self/stat').read_text().rsplit(')', 1)[1].split()
            started = int(fields[19]) / os.sysconf('SC_CLK_TCK')  # since boot [s]
            age = time.clock_gettime(time.CLOCK_BOOTTIME) - started
            return cls(time.monotonic() - max(0.0, age))
        except (OSError, ValueError, IndexError, AttributeError):
            return cls()

    def mark(self, name: str) -> None:
        """Mark that the phase ending with ``name`` ended now (the first mark of a name holds)."""
        if name not in self._marks:
            self._marks[name] = time.monotonic()
            self._counters[name] = scheduling.cpu_counters()

    def steal_percent(self, start: str, end: str) -> Optional[float]:
        """
        Return the hypervisor's share of the CPU between two marks [%] (None: not both made).

        Over ``first_sample`` → ``plant_finished`` it is the share taken from a real-time
        run's stepping alone, not from its start-up or its stop (``wall['steal_percent']``).
        """
        return scheduling.steal_percent(self._counters.get(start), self._counters.get(end))

    def marks(self) -> Dict[str, float]:
        """Return each mark's seconds since the origin, in the order they were made."""
        return {name: at - self.origin for name, at in self._marks.items()}

    def phases(self) -> Dict[str, float]:
        """Return the seconds of each phase that was marked (from the previous mark)."""
        out, last = {}, 0.0
        for name, at in self.marks().items():   # in the order made: in time order
            out[name] = at - last
            last = at
        return out

    def summary(self) -> str:
        """Return one line: the total and each phase's seconds, by its short name."""
        marks = self.marks()
        total = max(marks.values(), default=0.0)
        parts = [f'{self.PHASES.get(name, (name,))[0]} {seconds:.2f}'
                 for name, seconds in self.phases().items()]
        return f'wall time {total:.2f} s: ' + ', '.join(parts)


#: The Fast DDS profile of the processes started here (a 100-ms heartbeat: the file says why).
FASTDDS_PROFILES = pathlib.Path(__file__).resolve().parents[1] / 'ros' / 'fastdds_profiles.xml'
#: The same with LOCALHOST discovery, and first announcements to 120 participants of this host
#: instead of rmw_fastrtps's 32, so that a fleet of more than ~10 robots discovers itself.
FASTDDS_LOCALHOST_PROFILES = FASTDDS_PROFILES.with_name('fastdds_localhost.xml')
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
#: The highest domain whose 120 participants' discovery ports stay below 65536 (7410 + 250 d
#: + 2 × 119); Fast DDS exits on a higher port, so above it the 32-participant default stays.
LOCALHOST_PROFILE_MAX_DOMAIN = 231


def ros_environment(domain_id: Optional[int] = None) -> Dict[str, str]:
    """
    Return a copy of os.environ for the processes of a run.

    LOCALHOST discovery unless set, the domain if given, and the package's Fast DDS profile
    when the RMW is Fast DDS and the caller chose no profiles file of their own:
    :data:`FASTDDS_LOCALHOST_PROFILES` with LOCALHOST discovery on a domain up to
    :data:`LOCALHOST_PROFILE_MAX_DOMAIN`, else :data:`FASTDDS_PROFILES`.
    """
    env = dict(os.environ)
    env.setdefault(DISCOVERY_VARIABLE, 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    fast_dds = env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp').startswith('rmw_fastrtps')
    if fast_dds and not any(env.get(name) for name in PROFILE_VARIABLES):
        profile = FASTDDS_PROFILES
        try:
            domain = int(env.get('ROS_DOMAIN_ID') or 0)
        except ValueError:
            domain = LOCALHOST_PROFILE_MAX_DOMAIN + 1  # rcl will say what is wrong with it
        if env[DISCOVERY_VARIABLE] == 'LOCALHOST' and domain <= LOCALHOST_PROFILE_MAX_DOMAIN:
            profile = FASTDDS_LOCALHOST_PROFILES
        if profile.is_file():
            env[PROFILE_VARIABLES[0]] = str(profile)
    return env


def _require_discovery_range() -> None:
    if not os.environ.get(DISCOVERY_VARIABLE):
        raise RuntimeError(f'{DISCOVERY_VARIABLE} is not set: DDS would discover beyond this '
                           'machine; set it (LOCALHOST on one machine; `ismc_run` and `make` '
                           'do)')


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


def recorder_parameters(output: pathlib.Path, scenario: Scenario, lockstep: bool,
                        compression: str = 'zstd',
                        ready_file: Optional[pathlib.Path] = None) -> Dict[str, object]:
    """
    Return the recorder's parameters for this run (one place, both run paths).

    :param ready_file: the recorder creates it once it has matched a writer on every topic
        the run publishes from its first step (:func:`contract.start_topics`).
    """
    parameters = {'output': str(output), 'compression': compression, 'use_sim_time': lockstep,
                  'stamped_cmd_vel': scenario.controller_node.use_stamped_cmd_vel,
                  'metadata_json': json.dumps(run_context(scenario, lockstep))}
    return {**parameters, **ready_parameters(ready_file, lockstep, scenario.wheels.enabled)}


def ready_parameters(ready_file: Optional[pathlib.Path], lockstep: bool,
                     wheels: bool) -> Dict[str, str]:
    """Return a recorder's ``ready_file``/``ready_topics`` (none without a ready file)."""
    if ready_file is None:
        return {}
    return {'ready_file': str(ready_file),
            'ready_topics': ','.join(contract.start_topics(lockstep, wheels))}


def recorder_command(output: pathlib.Path, scenario: Scenario, lockstep: bool,
                     namespace: str = '', compression: str = 'zstd',
                     ready_file: Optional[pathlib.Path] = None) -> List[str]:
    """Return the command line of an ``ismc_record`` process for this run."""
    import yaml
    command = [sys.executable, '-m', RECORDER_MODULE, '--ros-args']
    for name, value in recorder_parameters(output, scenario, lockstep, compression,
                                           ready_file).items():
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


def _clock_cli_args(namespace: str) -> Optional[List[str]]:
    """``cli_args`` of an in-process node of the robot in ``namespace`` (its clock remap)."""
    remap = contract.clock_remap(namespace)
    return ['--ros-args', *remap] if remap else None


def in_process_recorder(output: pathlib.Path, scenario: Scenario, lockstep: bool):
    """Return a factory (context, namespace) → recorder node, for :func:`run_in_process`."""
    def factory(context, namespace):
        from rclpy.parameter import Parameter

        from ismc_controller.ros.recorder_node import Recorder
        overrides = [Parameter(name, value=value) for name, value
                     in recorder_parameters(output, scenario, lockstep).items()]
        return Recorder(context=context, namespace=namespace,
                        cli_args=_clock_cli_args(namespace), parameter_overrides=overrides)
    return factory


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


# ------------------------------------------------------------------------------ the sequence
class _Launcher:
    """How the participants of a run are started, watched and stopped (one per layout)."""

    #: Set by :func:`_run_sequence`: where ``stop`` marks ``nodes_stopped``.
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


def _run_sequence(scenario: Scenario, monitor, executor, launcher: _Launcher,
                  lockstep: bool, timeout: float, timeline: Optional[Timeline] = None) -> tuple:
    """
    Run the one sequence both layouts share.

    :param timeline: where the phases are marked (None: not kept).
    :return: (wall seconds of the run from the first sample, failures).
    """
    from ismc_controller.ros.node_main import SpinBound, spin_for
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


def _summarise(scenario: Scenario, monitor, lockstep: bool, wall_run: float,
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


def _executor(kind: str, context):
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def _monitor(scenario: Scenario, context, namespace: str, metrics_only: bool,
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
    return RunMonitor(stamped_cmd_vel=scenario.controller_node.use_stamped_cmd_vel,
                      context=context, namespace=namespace, topics=topics,
                      best_effort=not lockstep)


def _odom_subscribers(monitor, extra: int) -> int:
    """Count the controller, the monitor if it reads ``odom``, and every extra participant."""
    return 1 + (1 if contract.ODOM in monitor.topics else 0) + extra


def _cmd_subscribers(monitor, extra: int, link=None) -> int:
    """Count the plant, the monitor if it reads ``cmd_vel``, and every extra participant."""
    if link is not None:
        return 1
    return 1 + (1 if contract.CMD_VEL in monitor.topics else 0) + extra


def adopt_profile() -> Optional[str]:
    """
    Give this process the Fast DDS profile its run's processes get (:func:`ros_environment`).

    The run's own participant (its monitor, the in-process nodes) is one of the run's
    participants: with Fast DDS's default of 5 first announcements 100 ms apart, a node
    process that became ready after them found this one only at its periodic announcement,
    3 s later — ``ismc_run`` waited 3 s for its monitor to match the peers and ~3 s more for
    the plant (a 10-s lock-step run: 9.9–10.8 s of wall time; 4.8–5.6 s with the profile here
    too, measured in the same hour).  Fast DDS reads the variable when the process creates its
    first participant, so call this before that; a profile the caller chose is left alone.

    :return: the profiles file now in force through the environment, or None.
    """
    if not any(os.environ.get(name) for name in PROFILE_VARIABLES):
        chosen = ros_environment().get(PROFILE_VARIABLES[0])
        if chosen:
            os.environ[PROFILE_VARIABLES[0]] = chosen
    return next((os.environ[name] for name in PROFILE_VARIABLES if os.environ.get(name)), None)


def plant_report(work_dir) -> dict:
    """
    Return the figures of the plant's last ``run finished`` line in a run's logs.

    Steps and wall time; in real time what the plant measures in its own process (its
    periods, odometry → command at the robot): :func:`sim_plant.ros.plant_node.run_report`;
    {} without a log or such a line.
    """
    log = pathlib.Path(work_dir or '.') / 'sim_plant.log'
    try:
        lines = log.read_text(encoding='utf-8', errors='replace').splitlines()
    except OSError:
        return {}
    finished = [line for line in lines if 'run finished' in line]
    if not finished:
        return {}
    from sim_plant.ros.plant_node import run_report
    return run_report(finished[-1])


def _private_context(domain_id: Optional[int] = None):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    adopt_profile()
    context = rclpy.Context()
    init_kwargs = {'domain_id': domain_id} if domain_id is not None else {}
    # Ctrl-C must reach the caller as KeyboardInterrupt, with the context still valid.
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO, **init_kwargs)
    return context


# ------------------------------------------------------------------------- one process
class _InProcess(_Launcher):
    def __init__(self, scenario, lockstep, context, namespace, executor, nodes, extra,
                 faults=None):
        self._scenario, self._lockstep, self._faults = scenario, lockstep, faults
        self.relay = None
        self._common = {'context': context, 'namespace': namespace,
                        'cli_args': _clock_cli_args(namespace)}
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
            from ismc_controller.tools.robustness import relay_node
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
        :mod:`ismc_controller.tools.scheduling`).
    :param metrics_only: the monitor keeps only what the metrics need (``ismc_run``: every
        subscriber costs the loop, and the publishers skip what nobody reads); default: all.
    :param faults: a :class:`~ismc_controller.core.faults.FaultParams`: insert the fault relay
        between plant and controller (lock-step; :mod:`ismc_controller.tools.robustness`).
    :param timeline: where the run's phases are marked (the outcome's ``timeline``; None: a
        new one from now).
    :return: the outcome.
    :raises RuntimeError: when ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset.
    """
    _require_discovery_range()
    namespace = contract.qualify_namespace(namespace)
    timeline = timeline if timeline is not None else Timeline()
    if faults is not None:
        from ismc_controller.tools.robustness import with_relay
        scenario = with_relay(scenario)
    with scheduling.this_thread(0 if lockstep else
                                scheduling.priority_for('sim_plant', rt_priority)):
        outcome = _run_in_process(scenario, lockstep, namespace, timeout, domain_id,
                                  executor_kind, list(extra_nodes), reference_rate,
                                  metrics_only, faults, timeline)
    timeline.mark('summarised')
    _attach_timeline(outcome, timeline)
    return outcome


def _run_in_process(scenario, lockstep, namespace, timeout, domain_id, executor_kind, extra,
                    reference_rate, metrics_only=False, faults=None,
                    timeline=None) -> RunOutcome:
    context = _private_context(domain_id)
    nodes: list = []
    try:
        monitor = _monitor(scenario, context, namespace, metrics_only=metrics_only,
                           lockstep=lockstep)
        executor = _executor(executor_kind, context)
        executor.add_node(monitor)
        nodes.append(monitor)
        scenario = prepare(scenario, lockstep, _odom_subscribers(monitor, len(extra)),
                           reference_rate)
        launcher = _InProcess(scenario, lockstep, context, namespace, executor, nodes, extra,
                              faults)
        wall_run, failures = _run_sequence(scenario, monitor, executor, launcher, lockstep,
                                           timeout, timeline)
        plant = launcher.plant
        wall_run = (plant.wall_time or 0.0) if plant is not None else wall_run
        outcome = _summarise(scenario, monitor, lockstep, wall_run, failures)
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
def link_relay_command(link, namespace: str = '') -> List[str]:
    """Return the command line of a link relay process (:mod:`ismc_controller.ros.link_relay`)."""
    from ismc_controller.core.parameters import to_ros_mapping
    command = [sys.executable, '-m', LINK_RELAY_MODULE, '--ros-args']
    for name, value in to_ros_mapping(link).items():
        text = f'{value:.9f}' if isinstance(value, float) else str(value)  # 1e-05: a string
        command += ['-p', f'{name}:={text}']
    return command + namespace_arguments(namespace)


#: The controller's remaps behind a relay: it talks to the relay, the relay to the plant.
RELAY_REMAPS = ('-r', f'{contract.ODOM}:={contract.FAULTY_ODOM}',
                '-r', f'{contract.CMD_VEL}:={contract.CONTROLLER_CMD_VEL}',
                '-r', f'{contract.APPLIED_CMD}:={contract.FAULTY_APPLIED_CMD}')


class _Processes(_Launcher):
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
        self._params_file = write_params_file(scenario, work_dir / 'parameters.yaml')
        self.processes: Dict[str, subprocess.Popen] = {}
        self._logs: Dict[str, object] = {}

    def _start(self, name, command):
        self._logs[name] = open(self._work_dir / f'{name.replace("/", "_")}.log', 'w',
                                encoding='utf-8')
        env, preexec = scheduling.node_start(self._env, self._priorities.get(name, 0))
        self.processes[name] = subprocess.Popen(
            command, env=env, stdout=self._logs[name], stderr=subprocess.STDOUT,
            start_new_session=True, preexec_fn=preexec)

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
            self._start('link_relay', link_relay_command(self._link, self._namespace))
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
        and this process's monitor (0: normal; :mod:`ismc_controller.tools.scheduling`);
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
    _require_discovery_range()
    timeline = timeline if timeline is not None else Timeline()
    namespace = contract.qualify_namespace(namespace)
    base = 0 if lockstep else rt_priority
    priorities = {name: scheduling.priority_for(name, base) for name in NODES}
    if link is not None:
        from ismc_controller.tools.robustness import with_relay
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
    with scheduling.this_thread(scheduling.priority_for('monitor', base)):
        outcome = _run_processes(scenario, lockstep, namespace, timeout, work_dir, extra,
                                 record, reference_rate, priorities, node_prefixes, link,
                                 timeline, ready_files)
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


def _run_processes(scenario, lockstep, namespace, timeout, work_dir, extra, record,
                   reference_rate, priorities, node_prefixes=None, link=None,
                   timeline=None, ready_files=()) -> RunOutcome:
    context = _private_context()
    try:
        # With a recorder, the monitor keeps only what the metrics need: every extra
        # subscriber costs a lock-step run on two cores (the bag has the rest).
        monitor = _monitor(scenario, context, namespace, metrics_only=record is not None,
                           lockstep=lockstep)
        executor = _executor('events', context)
        executor.add_node(monitor)
        # The controller's first command waits for the plant, the monitor and the extras
        # (through a link relay: the relay alone reads the controller's commands).
        scenario = prepare(scenario, lockstep, _odom_subscribers(monitor, len(extra)),
                           reference_rate, _cmd_subscribers(monitor, len(extra), link))
        launcher = _Processes(scenario, lockstep, namespace, work_dir, extra,
                              ros_environment(), priorities, node_prefixes, link, ready_files)
        wall_run, failures = _run_sequence(scenario, monitor, executor, launcher, lockstep,
                                           timeout, timeline)
        outcome = _summarise(scenario, monitor, lockstep, wall_run, failures)
        monitor.destroy_node()
    finally:
        context.try_shutdown()
    return outcome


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
