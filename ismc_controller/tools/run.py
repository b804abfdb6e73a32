"""
``ismc_run``: start the reference publisher, the controller and the plant, run, report.

The ``ros2 launch`` of this package (not available here).  By default the three nodes run as
**separate processes** talking over DDS; ``--in-process`` spins them in one executor instead.
A monitor node in this process collects the published series; when the plant has finished
the run, the others are stopped (SIGINT, then SIGKILL after a grace period), the metrics are
printed and written as JSON to ``--out`` (wall-clock figures under the key ``wall``, so every
other key is comparable between runs).  The exit code is non-zero if a node failed.

Every child process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the caller set it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.system.scenarios import dump_scenario, load_scenario, Scenario

NODES = {'reference_publisher': 'ismc_controller.ros.reference_node',
         'ismc_controller': 'ismc_controller.ros.controller_node',
         'sim_plant': 'sim_plant.ros.plant_node'}
MATCH_TIMEOUT = 20.0     # [s] wall: DDS discovery of a late joiner takes seconds here
STOP_GRACE = 10.0        # [s] wall: SIGINT → SIGKILL


@dataclasses.dataclass
class RunOutcome:
    """What a run produced."""

    scenario: Scenario
    metrics: dict
    wall: dict
    monitor_data: dict
    failures: List[str]

    def to_json(self) -> dict:
        """Return the JSON report: the scenario, metrics, failures, and wall figures apart."""
        return {'scenario': self.scenario.name, 'metrics': self.metrics,
                'failures': self.failures, 'wall': self.wall}


def ros_environment(domain_id: Optional[int] = None) -> Dict[str, str]:
    """Return os.environ with LOCALHOST discovery (unless set) and the given domain."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    return env


def expected_samples(scenario: Scenario) -> int:
    """N + 1 samples of a lock-step run."""
    return step_count(scenario.plant.duration, period_nanoseconds(scenario.plant.odom_rate)) + 1


def prepare(scenario: Scenario, lockstep: bool, extra_odom_subscribers: int) -> Scenario:
    """Set the run-mode parameters of all three nodes consistently."""
    return scenario.replace(
        plant_node={'lockstep': lockstep,
                    'min_odom_subscribers': 1 + extra_odom_subscribers},
        controller_node={'lockstep': lockstep},
        reference_node={'lockstep': lockstep})


def _summarise(scenario: Scenario, monitor, lockstep: bool, wall_run: float,
               failures: List[str]) -> RunOutcome:
    from ismc_controller.core.run_series import series_metrics
    data = monitor.data
    metrics = {}
    try:
        commands = data['cmd_vel'] if lockstep else data['cmd_vel'][monitor.early_commands:]
        metrics = series_metrics(data['ismc/tracking_error'], data['ismc/sliding_surface'],
                                 commands)
    except ValueError as exc:
        failures.append(f'no metrics: {exc}')
    samples = len({stamp for stamp, _ in data['ismc/tracking_error']})
    if lockstep:
        expected = expected_samples(scenario)
        metrics['expected_samples'] = expected
        metrics['missed_steps'] = expected - samples
    simulated = seconds(period_nanoseconds(scenario.plant.odom_rate)) * max(samples - 1, 0)
    wall = {'run_seconds': wall_run,
            'speed_vs_real_time': simulated / wall_run if wall_run > 0 else None,
            'steps_per_second': samples / wall_run if wall_run > 0 else None}
    return RunOutcome(scenario, metrics, wall, data, failures)


def run_in_process(scenario: Scenario, *, lockstep: bool = True, namespace: str = '',
                   timeout: float = 600.0, domain_id: Optional[int] = None,
                   executor_kind: str = 'events', extra_nodes=()) -> RunOutcome:
    """
    Run the three nodes and a monitor in one executor with a private context.

    :param scenario: the run's parameters.
    :param lockstep: lock-step (deterministic) or real time.
    :param namespace: a namespace for all nodes (e.g. ``/robot1``).
    :param timeout: wall-clock limit [s].
    :param domain_id: ROS domain of the private context (None: ROS_DOMAIN_ID).
    :param executor_kind: ``events`` (rclpy.experimental.EventsExecutor) or ``single``.
    :param extra_nodes: callables (context, namespace) → Node added to the executor.
    :return: the outcome.
    """
    import rclpy
    from rclpy.parameter import Parameter

    from ismc_controller.ros.controller_node import IsmcControllerNode
    from ismc_controller.ros.monitor_node import RunMonitor
    from ismc_controller.ros.reference_node import ReferencePublisher
    from sim_plant.ros.plant_node import SimPlantNode

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    extra = list(extra_nodes)
    scenario = prepare(scenario, lockstep, 1 + len(extra))
    context = rclpy.Context()
    init_kwargs = {'domain_id': domain_id} if domain_id is not None else {}
    from rclpy.signals import SignalHandlerOptions
    # Ctrl-C must reach this function as KeyboardInterrupt, with the context still valid.
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO, **init_kwargs)
    nodes = []
    failures: List[str] = []
    try:
        def overrides(node_name):
            params = [Parameter(k, value=v)
                      for k, v in scenario.node_parameters(node_name).items()]
            return params + [Parameter('use_sim_time', value=lockstep)]

        common = {'context': context, 'namespace': namespace}
        monitor = RunMonitor(stamped_cmd_vel=scenario.controller_node.use_stamped_cmd_vel,
                             **common)
        nodes.append(monitor)
        nodes.extend(factory(context, namespace) for factory in extra)
        nodes.append(ReferencePublisher(parameter_overrides=overrides('reference_publisher'),
                                        **common))
        nodes.append(IsmcControllerNode(parameter_overrides=overrides('ismc_controller'),
                                        **common))
        executor = _executor(executor_kind, context)
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + MATCH_TIMEOUT
        while not monitor.matched() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        plant = SimPlantNode(parameter_overrides=overrides('sim_plant'), **common)
        nodes.append(plant)
        executor.add_node(plant)
        deadline = time.monotonic() + timeout
        while not plant.finished and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if not plant.finished:
            failures.append(f'the run did not finish within {timeout:g} s')
        # Let the last messages arrive (bounded; no fixed sleep).
        expected = expected_samples(scenario) if lockstep else None
        settle = time.monotonic() + 5.0
        while expected is not None and time.monotonic() < settle and \
                not _complete(monitor, expected):
            executor.spin_once(timeout_sec=0.05)
        outcome = _summarise(scenario, monitor, lockstep, plant.wall_time or 0.0, failures)
        outcome.wall['plant_counters'] = dict(plant.counters)
        outcome.monitor_data['arrivals'] = {k: list(v) for k, v in monitor.arrivals.items()}
        outcome.monitor_data['plant_final_state'] = plant.state
        return outcome
    finally:
        for node in nodes:
            try:
                shutdown = getattr(node, 'on_shutdown', None)
                if shutdown is not None:
                    shutdown()
            finally:
                node.destroy_node()
        context.try_shutdown()


def _complete(monitor, expected: int) -> bool:
    data = monitor.data
    return min(len(data['cmd_vel']), len(data['ismc/tracking_error']),
               len(data['ismc/sliding_surface'])) >= expected


def _executor(kind: str, context):
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def node_command(module: str, params_file: pathlib.Path, lockstep: bool,
                 namespace: str = '') -> List[str]:
    """Return the command line of one node process."""
    command = [sys.executable, '-m', module, '--ros-args', '--params-file', str(params_file),
               '-p', f'use_sim_time:={"true" if lockstep else "false"}']
    if namespace:
        command += ['-r', f'__ns:={namespace}']
    return command


def write_params_file(scenario: Scenario, path: pathlib.Path) -> pathlib.Path:
    """Write the scenario as a parameters file whose keys match any namespace."""
    import yaml
    data = {f'/**/{node}': entry for node, entry in scenario.to_ros_parameters().items()}
    path.write_text(f'# {scenario.description or scenario.name}\n'
                    + yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return path


def run_context(scenario: Scenario, lockstep: bool) -> Dict[str, str]:
    """Return the run's context for the bag's ``ismc_run`` metadata record (all strings)."""
    from ismc_controller import __version__
    commit = ''
    try:
        commit = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True, text=True,
                                cwd=pathlib.Path(__file__).resolve().parent,
                                timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return {'scenario': scenario.name, 'description': scenario.description,
            'mode': 'lockstep' if lockstep else 'real_time',
            'control_rate': repr(scenario.plant.odom_rate),
            'parameters': dump_scenario(scenario),
            'disturbance': json.dumps(dataclasses.asdict(scenario.disturbance)),
            'package_version': __version__, 'git_commit': commit or 'unknown'}


def recorder_command(output: pathlib.Path, scenario: Scenario, lockstep: bool,
                     namespace: str = '', compression: str = 'zstd') -> List[str]:
    """Return the command line of an ``ismc_record`` process for this run."""
    import yaml
    context = json.dumps(run_context(scenario, lockstep))
    command = [sys.executable, '-m', 'ismc_controller.ros.recorder_node', '--ros-args',
               '-p', f'output:={output}', '-p', f'compression:={compression}',
               '-p', f'use_sim_time:={"true" if lockstep else "false"}',
               '-p', 'stamped_cmd_vel:='
               + ('true' if scenario.controller_node.use_stamped_cmd_vel else 'false'),
               '-p', 'metadata_json:=' + yaml.safe_dump(context, default_style="'").strip()]
    if namespace:
        command += ['-r', f'__ns:={namespace}']
    return command


def in_process_recorder(output: pathlib.Path, scenario: Scenario, lockstep: bool):
    """Return a factory (context, namespace) → recorder node, for :func:`run_in_process`."""
    def factory(context, namespace):
        from rclpy.parameter import Parameter

        from ismc_controller.ros.recorder_node import Recorder
        stamped = scenario.controller_node.use_stamped_cmd_vel
        return Recorder(context=context, namespace=namespace, parameter_overrides=[
            Parameter('output', value=str(output)), Parameter('compression', value='zstd'),
            Parameter('use_sim_time', value=lockstep),
            Parameter('stamped_cmd_vel', value=stamped),
            Parameter('metadata_json', value=json.dumps(run_context(scenario, lockstep)))])
    return factory


def run_processes(scenario: Scenario, *, lockstep: bool = True, namespace: str = '',
                  timeout: float = 900.0, work_dir: Optional[pathlib.Path] = None,
                  extra_processes=(), record: Optional[pathlib.Path] = None,
                  log=print) -> RunOutcome:
    """
    Run the three nodes as separate processes; a monitor in this process collects.

    :param scenario: the run's parameters.
    :param lockstep: lock-step or real time.
    :param namespace: a namespace for all nodes.
    :param timeout: wall-clock limit [s].
    :param work_dir: where the parameters file and node logs go (a temp dir if None).
    :param extra_processes: further commands (lists) started with the nodes; each counts as
        one more ``odom`` subscriber the plant waits for, and is stopped after the nodes.
    :param record: record the run to this ``.mcap`` file (an ``ismc_record`` process).
    :param log: where progress lines go.
    :return: the outcome.
    """
    import rclpy

    from ismc_controller.ros.monitor_node import RunMonitor

    env = ros_environment()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    extra = [list(c) for c in extra_processes]
    if record is not None:
        extra.append(recorder_command(pathlib.Path(record), scenario, lockstep, namespace))
    scenario = prepare(scenario, lockstep, 1 + len(extra))
    work_dir = pathlib.Path(work_dir or tempfile.mkdtemp(prefix='ismc_run_'))
    work_dir.mkdir(parents=True, exist_ok=True)
    params_file = write_params_file(scenario, work_dir / 'parameters.yaml')
    failures: List[str] = []
    processes: Dict[str, subprocess.Popen] = {}
    logs = {}
    context = rclpy.Context()
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    # With a recorder, the monitor keeps only what the metrics need: every extra subscriber
    # costs a lock-step run on two cores (the bag has the rest).
    monitor = RunMonitor(stamped_cmd_vel=scenario.controller_node.use_stamped_cmd_vel,
                         context=context, namespace=namespace,
                         topics=RunMonitor.METRIC_TOPICS if record else RunMonitor.TOPICS)
    executor = _executor('events', context)
    executor.add_node(monitor)

    def start(name, command):
        logs[name] = open(work_dir / f'{name.replace("/", "_")}.log', 'w', encoding='utf-8')
        processes[name] = subprocess.Popen(command, env=env, stdout=logs[name],
                                           stderr=subprocess.STDOUT, start_new_session=True)

    interrupted = False
    wall_run = 0.0
    try:
        for index, command in enumerate(extra):
            start(f'extra_{index}', command)
        for name in ('reference_publisher', 'ismc_controller'):
            start(name, node_command(NODES[name], params_file, lockstep, namespace))
        deadline = time.monotonic() + MATCH_TIMEOUT
        while not monitor.matched() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            _check_alive(processes, failures)
            if failures:
                break
        if not failures:
            start('sim_plant', node_command(NODES['sim_plant'], params_file, lockstep,
                                            namespace))
            started = time.monotonic()
            first = None
            deadline = started + timeout
            while processes['sim_plant'].poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
                if first is None and monitor.data['ismc/tracking_error']:
                    first = time.monotonic()
                dead = [n for n, p in processes.items() if n != 'sim_plant'
                        and p.poll() is not None]
                if dead:
                    failures.append(f'{", ".join(dead)} exited during the run')
                    break
            wall_run = time.monotonic() - (first or started)
            if processes['sim_plant'].poll() is None:
                failures.append(f'the run did not finish within {timeout:g} s')
            elif processes['sim_plant'].returncode != 0:
                failures.append(f'sim_plant exited with {processes["sim_plant"].returncode}')
            settle = time.monotonic() + 5.0
            expected = expected_samples(scenario) if lockstep else 0
            while time.monotonic() < settle and not _complete(monitor, expected):
                executor.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        interrupted = True
        failures.append('interrupted')
    finally:
        nodes_first = {n: p for n, p in processes.items() if not n.startswith('extra_')}
        codes = stop_processes(nodes_first)
        codes.update(stop_processes({n: p for n, p in processes.items()
                                     if n.startswith('extra_')}))
        for name, code in codes.items():
            if code not in (0, None) and name != 'sim_plant' and not interrupted:
                failures.append(f'{name} exited with {code} (log: {work_dir}/{name}.log)')
        for handle in logs.values():
            handle.close()
        outcome = _summarise(scenario, monitor, lockstep, wall_run, failures)
        monitor.destroy_node()
        context.try_shutdown()
    outcome.wall['work_dir'] = str(work_dir)
    return outcome


def _check_alive(processes, failures) -> None:
    for name, process in processes.items():
        if process.poll() is not None:
            failures.append(f'{name} exited early with {process.returncode}')


def stop_processes(processes: Dict[str, subprocess.Popen]) -> Dict[str, Optional[int]]:
    """SIGINT every running process, wait, SIGKILL what is left; return the exit codes."""
    for process in processes.values():
        if process.poll() is None:
            try:
                os.killpg(process.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + STOP_GRACE
    codes = {}
    for name, process in processes.items():
        try:
            codes[name] = process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            codes[name] = process.wait()
    return codes


def format_metrics(outcome: RunOutcome) -> str:
    """Return a readable summary of one run."""
    m = outcome.metrics
    lines = [f'scenario {outcome.scenario.name}: {outcome.scenario.description}']
    for key in ('rms_position_error', 'max_position_error', 'final_position_error',
                'settling_time', 'max_abs_s1', 'max_abs_s2', 'max_abs_v_after_0_5s',
                'max_abs_w_after_0_5s', 'control_total_variation', 'samples', 'missed_steps'):
        if key in m:
            value = m[key]
            lines.append(f'  {key:28s} {value:.6g}' if isinstance(value, float)
                         else f'  {key:28s} {value}')
    speed = outcome.wall.get('speed_vs_real_time')
    if speed:
        lines.append(f'  ran {speed:.1f}× faster than real time '
                     f'({outcome.wall["steps_per_second"]:.0f} steps/s)')
    for failure in outcome.failures:
        lines.append(f'  FAILURE: {failure}')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """``ismc_run SCENARIO [--control-rate HZ] [--out DIR] [--in-process] [--real-time]``."""
    parser = argparse.ArgumentParser(prog='ismc_run', description=__doc__.strip().split('\n')[0])
    parser.add_argument('scenario', help='a preset (paper_a … paper_e) or a parameters file')
    parser.add_argument('--control-rate', type=float, help='control (odometry) rate [Hz]')
    parser.add_argument('--duration', type=float, help='run length [s]')
    parser.add_argument('--out', type=pathlib.Path, help='output dir (default runs/<name>)')
    parser.add_argument('--in-process', action='store_true', help='one process, one executor')
    parser.add_argument('--real-time', action='store_true', help='wall-clock plant')
    parser.add_argument('--namespace', default='', help='namespace of all nodes')
    parser.add_argument('--no-record', action='store_true', help='do not record an MCAP bag')
    args = parser.parse_args(argv)

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    # SIGTERM (a supervisor, `timeout`) stops the run like Ctrl-C: children are stopped too.
    signal.signal(signal.SIGTERM, interrupt)
    signal.signal(signal.SIGINT, interrupt)
    try:
        scenario = load_scenario(args.scenario)
        plant = {}
        if args.control_rate:
            plant['odom_rate'] = args.control_rate
        if args.duration:
            plant['duration'] = args.duration
        if plant:
            scenario = scenario.replace(plant=plant)
    except ValueError as exc:
        print(f'ismc_run: {exc}', file=sys.stderr)
        return 2
    out = args.out or pathlib.Path('runs') / scenario.name
    out.mkdir(parents=True, exist_ok=True)
    dump_scenario(scenario, out / 'scenario.yaml')
    lockstep = not args.real_time
    try:
        record = None if args.no_record else out / f'{scenario.name}.mcap'
        if args.in_process:
            extra = [] if record is None else [in_process_recorder(record, scenario, lockstep)]
            outcome = run_in_process(scenario, lockstep=lockstep, namespace=args.namespace,
                                     extra_nodes=extra)
            if record is not None:
                outcome.wall['bag'] = str(record)
        else:
            outcome = run_processes(scenario, lockstep=lockstep, namespace=args.namespace,
                                    work_dir=out / 'logs', record=record)
            if record is not None:
                outcome.wall['bag'] = str(record)
    except KeyboardInterrupt:
        print('ismc_run: interrupted', file=sys.stderr)
        return 130
    (out / 'metrics.json').write_text(json.dumps(outcome.to_json(), indent=2) + '\n',
                                      encoding='utf-8')
    print(format_metrics(outcome))
    print(f'  metrics written to {out / "metrics.json"}')
    if 'bag' in outcome.wall:
        print(f'  recorded to {outcome.wall["bag"]} (check it: ismc_check {outcome.wall["bag"]})')
    return 1 if outcome.failures else 0


if __name__ == '__main__':
    raise SystemExit(main())
