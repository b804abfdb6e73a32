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

The command line of :mod:`ismc_controller.launch.runner` (the ``ros2 launch`` of this package,
which is not available here): it loads the scenario, runs it as three processes (or
``--in-process``), records it to MCAP unless ``--no-record``, prints the metrics and writes
them as JSON.  ``--robots N`` (or ``--fleet FILE``) runs a fleet instead: N robots, each in
its own namespace and on its own clock, together (:mod:`ismc_controller.launch.fleet`),
recorded into one bag or ``--bag-per-robot``, with one verdict table; the exit code is the
fleet's.  ``--path FILE`` runs the scenario (or, without one, an undisturbed ISMC loop at
200 Hz) on a path file: ``kind: path``, the plant at the path's first pose heading along it,
the run as long as the timed path (:func:`ismc_controller.system.scenarios.on_path`); the
run is named ``path_<stem>`` (``<scenario>_path_<stem>``), recorded and checked like any
other, against the shipped spec of that name if there is one.  A path file that cannot be
read or timed is refused with its name and line, exit 2.  Every child process gets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the caller set it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import signal
import sys
from typing import List, Optional

from ismc_controller.core.sliding_health import time_constant_problems
from ismc_controller.core.timing import period_nanoseconds, seconds
from ismc_controller.launch import scheduling
from ismc_controller.launch.outcome import plant_report, RunOutcome, Timeline
from ismc_controller.launch.recording import in_process_recorder
from ismc_controller.launch.runner import run_in_process, run_processes
from ismc_controller.system import contract
from ismc_controller.system.contract import qualify_namespace
from ismc_controller.system.scenarios import (apply_settings, dump_scenario, load_scenario,
                                              on_path, place_on_path)
from ismc_controller.system.tables import text_table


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
    rate = outcome.wall.get('rate_reached')
    if rate is not None:
        requested = outcome.scenario.plant.odom_rate
        within = outcome.wall['periods_within_10_percent']
        lines.append(f'  control rate reached {rate:.1f} Hz of {requested:g} Hz; '
                     f'{100 * within:.1f} % of the periods within 10 %'
                     + ('' if within >= 0.99 else ' — the rate was NOT held'))
        if 'latency_p50' in outcome.wall:
            lines.append('  odometry → command latency at the run monitor p50 '
                         f'{outcome.wall["latency_p50"] * 1e3:.2f} ms, p99 '
                         f'{outcome.wall["latency_p99"] * 1e3:.2f} ms, max '
                         f'{outcome.wall["latency_max"] * 1e3:.2f} ms')
        # The plant's own figures (its process, its scheduling: what the robot saw).
        plant = plant_report(outcome.work_dir) if outcome.work_dir else {}
        if 'latency_p50' in plant:
            lines.append(f'  at the plant: {100 * plant["periods_within_10_percent"]:.1f} % '
                         'of the odometry periods within 10 %; odometry → command p50 '
                         f'{plant["latency_p50"] * 1e3:.2f} ms, p99 '
                         f'{plant["latency_p99"] * 1e3:.2f} ms, max '
                         f'{plant["latency_max"] * 1e3:.2f} ms')
    speed = outcome.wall.get('speed_vs_real_time')
    if speed and rate is None:
        lines.append(f'  ran {speed:.1f}× faster than real time '
                     f'({outcome.wall["steps_per_second"]:.0f} steps/s)')
    for failure in outcome.failures:
        lines.append(f'  FAILURE: {failure}')
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    """Return ``ismc_run``'s argument parser."""
    parser = argparse.ArgumentParser(
        prog='ismc_run', description=__doc__.strip().split('\n')[0],
        epilog='exit status: 0 the run passes (ismc_check on its bag, or its live metrics); '
        '1 it fails its spec or a node failed; 2 a bad scenario or option, or the viewer '
        'could not start; 130 interrupted (Ctrl-C, SIGTERM).')
    parser.add_argument('scenario', nargs='?',
                        help='a preset (paper_a … paper_e) or a parameters file (with --fleet: '
                        'the scenario of robots whose entry names none)')
    parser.add_argument('--path', metavar='FILE',
                        help='run on a path file: CSV with a header x,y (optionally t and '
                        'theta) or YAML waypoints; a relative name is taken from the working '
                        "directory, else from the package's config/ (paths/warehouse.yaml). "
                        'Inside SCENARIO (its disturbance, rates, gains) or an undisturbed '
                        'ISMC loop at 200 Hz; the plant starts at its first pose heading along '
                        "it; an untimed path is timed under the base's default limits (v 0.5 "
                        'm/s, a 0.5 m/s^2, lateral 0.5 m/s^2, w 1 rad/s, wheels 6 rad/s: the '
                        "reference_publisher's path.* parameters)")
    parser.add_argument('--control-rate', type=float, help='control (odometry) rate [Hz]')
    parser.add_argument('--duration', type=float, help='run length [s]')
    parser.add_argument('--set', action='append', default=[], metavar='TABLE.KEY=VALUE',
                        dest='settings',
                        help='set a parameter of any table of the scenario, e.g. '
                        'controller.law=mppi, mppi.batch_size=500, disturbance.p1.bias=0.2 '
                        '(repeatable; as ismc_sweep --set)')
    parser.add_argument('--out', type=pathlib.Path, help='output dir (default runs/<name>)')
    parser.add_argument('--in-process', action='store_true', help='one process, one executor')
    parser.add_argument('--real-time', action='store_true', help='wall-clock plant')
    parser.add_argument('--namespace', default='',
                        help='namespace of all nodes (robot1 is taken as /robot1); with '
                        '--robots N: N comma-separated namespaces')
    parser.add_argument('--robots', type=int, metavar='N',
                        help='run N robots together, in /robot_0 … /robot_N-1 (or --namespace)')
    parser.add_argument('--fleet', metavar='FILE',
                        help='a fleet file: per robot its namespace, scenario and overrides')
    parser.add_argument('--bag-per-robot', action='store_true',
                        help='a fleet: one bag per robot (default: one bag for the fleet)')
    parser.add_argument('--no-record', action='store_true', help='do not record an MCAP bag')
    parser.add_argument('--record-in-nodes', action='store_true',
                        help='record without a recorder: each node writes what it publishes '
                        "to its own bag (logs/own_bags/), merged into the run's bag after "
                        "the run; no recorder's readers on the loop (the default of a "
                        'recorded run of node processes)')
    parser.add_argument('--record-with-recorder', action='store_true',
                        help='record with an ismc_record process instead of in the nodes '
                        "(it records whoever publishes on the run's topics; the loop "
                        'carries its readers: a 1 kHz lock-step run 0.6-0.86x as fast)')
    parser.add_argument('--reference-rate', type=float, metavar='HZ',
                        help='real time: publish the reference at HZ (default: the control '
                        'rate); the controller moves each reference to the odometry stamp')
    parser.add_argument('--rt-priority', default='auto', metavar='P',
                        help='real time: run the nodes under SCHED_FIFO, the plant and the '
                        'controller at priority P, the reference at P-1, the monitor and '
                        'recorder at P-2 (auto: %d if permitted, else normal and said so; '
                        'off: normal)' % scheduling.DEFAULT_PRIORITY)
    parser.add_argument('--foxglove', nargs='?', type=int, const=8765, metavar='PORT',
                        help='serve the run live to Foxglove (ismc_foxglove) on PORT '
                        '(default 8765; 0: any free port); the run is never slowed by it')
    parser.add_argument('--host', default='127.0.0.1', help='--foxglove: address to listen '
                        'on (default 127.0.0.1, this machine only; 0.0.0.0 opens it)')
    return parser


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: Optional[List[str]] = None) -> int:
    """``ismc_run SCENARIO [--control-rate HZ] [--out DIR] [--in-process] [--real-time]``."""
    timeline = Timeline.since_process_start()
    parser = build_parser()
    args = parser.parse_args(argv)
    # SIGTERM (a supervisor, `timeout`) stops the run like Ctrl-C: children are stopped too.
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    if args.record_in_nodes and (args.no_record or args.in_process):
        parser.error('--record-in-nodes records node processes: not with --no-record or '
                     '--in-process')
    if args.record_in_nodes and args.record_with_recorder:
        parser.error('--record-in-nodes or --record-with-recorder, not both')
    if args.robots is not None or args.fleet:
        if args.path:
            parser.error('--path runs one robot: not with --robots or --fleet')
        return fleet_main(args, timeline)
    if not args.scenario and not args.path:
        parser.error('a scenario is needed (or --path FILE, or --fleet FILE)')
    if args.bag_per_robot:
        parser.error('--bag-per-robot needs --robots N or --fleet FILE')
    try:
        args.namespace = qualify_namespace(args.namespace)
        scenario, changed = scenario_of(args)
        rt_priority, scheduling_line = scheduling.resolve(args.rt_priority, args.real_time)
    except ValueError as exc:
        print(f'ismc_run: {exc}', file=sys.stderr)
        return 2
    contract.localhost_discovery_by_default()  # this process and its children
    out = args.out or pathlib.Path('runs') / scenario.name
    out.mkdir(parents=True, exist_ok=True)
    dump_scenario(scenario, out / 'scenario.yaml')
    try:
        outcome = _run_solo(args, scenario, out, rt_priority, timeline)
    except RuntimeError as exc:
        print(f'ismc_run: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('ismc_run: interrupted', file=sys.stderr)
        return 130
    return _report_solo(outcome, scenario, out, changed, not args.real_time, scheduling_line,
                        timeline)


def scenario_of(args) -> tuple:
    """
    Return the scenario ``ismc_run``'s arguments ask for, and what its flags changed in it.

    :param args: the parsed arguments (``scenario``, ``--path``, ``--control-rate``,
        ``--duration``, ``--set``).
    :return: (scenario, the changed flags as ``'--flag value'`` strings: with any, the run is
        no longer the scenario as its spec describes it and is checked by invariants only).
    :raises ValueError: a scenario that does not load, a path file that cannot be read or
        timed (:class:`~ismc_controller.core.path_input.PathError`), or a value out of range.
    """
    base = load_scenario(args.scenario) if args.scenario else None
    if getattr(args, 'path', None):
        scenario = on_path(path_argument(args.path), base)
    elif base.trajectory.kind == 'path':
        scenario = place_on_path(base)   # a parameters file of kind path: start on it
    else:
        scenario = base
    specified = scenario.plant
    plant = _scenario_changes(args)
    if plant:
        scenario = scenario.replace(plant=plant)
    changed = [f'{flag} {value:g}' for flag, value, default in
               (('--control-rate', args.control_rate, specified.odom_rate),
                ('--duration', args.duration, specified.duration))
               if value and value != default]
    settings = getattr(args, 'settings', None) or []
    if settings:
        scenario = apply_settings(scenario, settings)
        changed += [f'--set {item}' for item in settings]
    problems = time_constant_problems(scenario.sliding_health,
                                      seconds(period_nanoseconds(scenario.plant.odom_rate)))
    if problems:      # refused before any node starts (the node would turn the health off)
        raise ValueError('health.' + '; '.join(problems))
    return scenario, changed


def path_argument(name: str) -> str:
    """
    Return ``--path``'s file as the scenario names it: absolute if it is in the working directory.

    The node processes resolve a relative name in the package's config directories
    (:func:`~ismc_controller.system.references.resolve_path_file`); a file the user names on
    the command line is first the one beside them.

    :param name: the argument.
    :return: the absolute file name, or ``name`` to be looked up in config/.
    """
    given = pathlib.Path(name).expanduser()
    return str(given.resolve()) if given.is_file() else name


def _run_solo(args, scenario, out: pathlib.Path, rt_priority: int,
              timeline: Timeline) -> RunOutcome:
    """Run one robot as ``args`` say (viewer, recording, in one process or as processes)."""
    lockstep = not args.real_time
    viewer = None
    try:
        if args.foxglove is not None:
            from ismc_controller.launch.viewer import start_viewer
            viewer = start_viewer(args.foxglove, args.host, scenario, lockstep, args.namespace,
                                  out / 'logs')
            print(f'Foxglove: {viewer.url} (Open connection → Foxglove WebSocket; layout '
                  'docs/foxglove_layout.json)', flush=True)
        record = None if args.no_record else out / f'{scenario.name}.mcap'
        if args.in_process:
            extra = [] if record is None else [in_process_recorder(record, scenario, lockstep)]
            # Lock-step: the monitor keeps only what the metrics need (each subscriber costs
            # the loop; a recorder, if any, keeps the rest).
            outcome = run_in_process(scenario, lockstep=lockstep, namespace=args.namespace,
                                     extra_nodes=extra, reference_rate=args.reference_rate,
                                     rt_priority=rt_priority, metrics_only=lockstep,
                                     timeline=timeline)
            if record is not None:
                outcome.bag = str(record)
        else:
            outcome = run_processes(scenario, lockstep=lockstep, namespace=args.namespace,
                                    work_dir=out / 'logs', record=record,
                                    reference_rate=args.reference_rate,
                                    rt_priority=rt_priority, timeline=timeline,
                                    record_in_nodes=records_in_nodes(args))
    finally:
        if viewer is not None and viewer.stop() not in (0, None):
            print(f'ismc_run: ismc_foxglove failed (log: {viewer.log})', file=sys.stderr)
    return outcome


def _report_solo(outcome: RunOutcome, scenario, out: pathlib.Path, changed: List[str],
                 lockstep: bool, scheduling_line: str, timeline: Timeline) -> int:
    """Check the run, write ``metrics.json``, print the summary; return the exit status."""
    interrupted = 'interrupted' in outcome.failures
    passed, lines = (False, []) if interrupted else verdict(
        outcome, use_spec=not changed,
        why_not=f'the run is not {scenario.name} as specified ({", ".join(changed)}): '
        'invariants only')
    timeline.mark('checked')
    (out / 'metrics.json').write_text(json.dumps(outcome.to_json(), indent=2) + '\n',
                                      encoding='utf-8')
    print(format_metrics(outcome))
    if not lockstep:
        print(f'  {scheduling_line}')
    print(f'  {timeline.summary()}')
    print(f'  metrics written to {out / "metrics.json"}')
    if outcome.bag is not None:
        print(f'  recorded to {outcome.bag} (check it: ismc_check {outcome.bag})')
    if interrupted:
        return 130
    for line in lines:
        print(line)
    return 1 if outcome.failures or not passed else 0


def verdict(outcome: RunOutcome, use_spec: bool = True, why_not: str = '',
            namespace: Optional[str] = None):
    """
    Return (passed, lines): ``ismc_check``'s verdict on the recorded bag, or on the live metrics.

    Without a bag the spec's metric bounds are applied to the monitor's metrics (the
    invariants need the bag).  A scenario without a shipped spec passes unless it failed.
    A run that is not the scenario its spec was written for (another rate or duration:
    ``use_spec`` false) is checked against the invariants only, and says so.  A spec that
    expects the run to fail (case (a): the paper's nominal law does not settle) passes when
    it fails as expected.  ``namespace``: the robot's run in a fleet bag.
    """
    from ismc_controller.bag.check import check_bag
    from ismc_controller.bag.check.spec import find_spec, load_spec, Spec, SpecError
    from ismc_controller.bag.reader import BagError
    skipped = [f'  ({why_not})'] if not use_spec else []
    if outcome.bag is not None:
        try:
            from ismc_controller.core.metrics import window_for
            invariants_only = Spec(window=window_for(outcome.scenario.plant.duration))
            report = check_bag(outcome.bag, None if use_spec else invariants_only,
                               namespace=namespace)
        except (BagError, SpecError) as exc:
            return False, [f'  verdict: FAIL (the bag cannot be checked: {exc})']
        result = report.verdict.get('result', 'fail')
        expected = report.verdict.get('expected')
        note = ' — as the spec expects' if expected == result == 'fail' else ''
        lines = [f'  verdict: {result.upper()}{note} (ismc_check on {outcome.bag})']
        lines += [f'    {reason}' for reason in report.verdict.get('reasons', [])][:10]
        return result == (expected or 'pass'), lines + skipped
    path = find_spec(outcome.scenario.name) if use_spec else None
    if path is None:
        return True, ['  verdict: PASS, not bounded (no spec applies; record the run for the '
                      'invariants)'] + skipped
    spec = load_spec(path)
    failed = [f'    {b.metric} = {outcome.metrics.get(b.metric)!r}: {b.describe()} ({b.why})'
              for b in spec.bounds if b.metric in outcome.metrics
              and not b.holds(outcome.metrics.get(b.metric))]
    result = 'fail' if failed else 'pass'
    note = ' — as the spec expects' if spec.expected_verdict == result == 'fail' else ''
    return result == (spec.expected_verdict or 'pass'), [
        f'  verdict: {result.upper()}{note} (live metrics against {path.name}; record the run '
        'for the invariants)'] + failed


def _scenario_changes(args) -> dict:
    plant = {}
    if args.control_rate:
        plant['odom_rate'] = args.control_rate
    if args.duration:
        plant['duration'] = args.duration
    return plant


def records_in_nodes(args) -> bool:
    """
    Tell whether a run records in its nodes (``--record-in-nodes``).

    A recorded run of node processes, solo or fleet, does unless ``--record-with-recorder``.
    A recorder is one more reliable reader on every writer of the loop, and it held the loop
    back: a 1 kHz lock-step run at 0.61-0.86x of its unrecorded rate, recorded in its nodes
    at 0.99-1.00x (``make bench``, ``recorder`` rows); a real-time 4-robot fleet with 0 of 4
    robots passing in 3 of 4 rounds with the recorder, in its nodes close to unrecorded
    (README, "Real-time fleets").
    In one process the recorder is a node of that process (``--in-process``).
    """
    if args.no_record or args.in_process:
        return False
    return args.record_in_nodes or not args.record_with_recorder


def fleet_main(args, timeline: Optional[Timeline] = None) -> int:
    """``ismc_run SCENARIO --robots N`` / ``ismc_run --fleet FILE``: run a fleet, one table."""
    from ismc_controller.launch.fleet import run_fleet
    timeline = timeline if timeline is not None else Timeline()
    try:
        robots, name = fleet_of_args(args)
        rt_priority, scheduling_line = scheduling.resolve(args.rt_priority, args.real_time)
    except ValueError as exc:
        print(f'ismc_run: {exc}', file=sys.stderr)
        return 2
    contract.localhost_discovery_by_default()
    out = args.out or pathlib.Path('runs') / name
    out.mkdir(parents=True, exist_ok=True)
    for robot in robots:
        (out / robot.name).mkdir(parents=True, exist_ok=True)
        dump_scenario(robot.scenario, out / robot.name / 'scenario.yaml')
    lockstep = not args.real_time
    record = None
    if not args.no_record:
        record = out if args.bag_per_robot else out / 'fleet.mcap'
    try:
        outcome = run_fleet(robots, lockstep=lockstep, work_dir=out / 'logs', record=record,
                            bag_per_robot=args.bag_per_robot, in_process=args.in_process,
                            reference_rate=args.reference_rate, rt_priority=rt_priority,
                            timeline=timeline, record_in_nodes=records_in_nodes(args))
    except KeyboardInterrupt:
        print('ismc_run: interrupted', file=sys.stderr)
        return 130
    except ValueError as exc:
        print(f'ismc_run: {exc}', file=sys.stderr)
        return 2
    (out / 'metrics.json').write_text(json.dumps(outcome.to_json(), indent=2) + '\n',
                                      encoding='utf-8')
    changed = ', '.join(f'{flag} {value:g}' for flag, value in
                        (('--control-rate', args.control_rate), ('--duration', args.duration))
                        if value)
    rows, failed, details = _fleet_rows(outcome, lockstep, changed)
    timing = 'lock-step, each robot on its own clock' if lockstep else 'real time'
    print(f'fleet of {len(robots)} robots ({timing})')
    pace_header = ('missed',) if lockstep else ('rate [Hz]', 'periods ±10 % [%]')
    print(text_table(('robot', 'scenario', 'RMS err [m]', 'max|s1|', 'max|s2|',
                      *pace_header, 'verdict'), rows))
    for line in details:
        print(line)
    for failure in outcome.failures:
        print(f'  FAILURE: {failure}')
    rate = outcome.wall.get('steps_per_second')
    if rate:
        print(f'  {outcome.wall["samples"]} steps in {outcome.wall["run_seconds"]:.1f} s wall: '
              f'{rate:.0f} steps/s for the fleet')
    if not lockstep:
        print(f'  {scheduling_line}' + (' (in one process: normal)' if args.in_process
                                        and rt_priority else ''))
    print(f'  metrics written to {out / "metrics.json"}')
    if record is not None:
        where = outcome.bag or f'{out}/<robot>/<robot>.mcap'
        print(f'  recorded to {where} (check it: ismc_check {outcome.bag or where})')
    timeline.mark('checked')
    print(f'  {timeline.summary()}')
    ok = not failed and not outcome.failures
    print(f'  fleet verdict: {"PASS" if ok else "FAIL"} ({len(robots) - len(failed)} of '
          f'{len(robots)} robots pass)')
    if any('interrupted' in f for f in outcome.failures):
        return 130
    return 0 if ok else 1


def fleet_of_args(args) -> tuple:
    """
    Return the robots ``ismc_run --robots N`` / ``--fleet FILE`` asks for, and the run's name.

    :param args: the parsed arguments.
    :return: (robots, name): ``--fleet``: the file's robots, named after the file; else N
        robots of the scenario (in ``--namespace``'s namespaces, if given), ``<name>_fleet``.
        ``--control-rate``/``--duration`` apply to every robot.
    :raises ValueError: a bad fleet file or scenario, or ``--robots`` against the file.
    """
    from ismc_controller.system.fleet import fleet_of, load_fleet
    if args.fleet:
        robots = load_fleet(args.fleet, args.scenario)
        if args.robots is not None and args.robots != len(robots):
            raise ValueError(f'--robots {args.robots}, but the fleet file lists '
                             f'{len(robots)} robots')
        name = pathlib.Path(args.fleet).stem
    else:
        if not args.scenario:
            raise ValueError('a scenario is needed with --robots N')
        names = [n for n in args.namespace.split(',') if n.strip()] or None
        base = load_scenario(args.scenario)
        robots = fleet_of(base, args.robots, names)
        name = f'{base.name}_fleet'
    plant = _scenario_changes(args)
    if plant:
        robots = [dataclasses.replace(r, scenario=r.scenario.replace(plant=plant))
                  for r in robots]
    return robots, name


def _fleet_rows(outcome, lockstep: bool, changed: str) -> tuple:
    """Return the fleet table's rows, the failed robots and the lines that say why."""
    rows, failed, details = [], [], []
    for robot, run in outcome.robots:
        if outcome.bag is not None:
            run.bag = outcome.bag
        passed, lines = verdict(run, use_spec=not changed,
                                why_not=f'changed by {changed}: invariants only',
                                namespace=robot.namespace if outcome.bag else None)
        if run.failures or not passed:
            failed.append(robot.namespace)
            details += [f'  {robot.namespace}: {line.strip()}' for line in lines[1:]]
            details += [f'  {robot.namespace}: FAILURE: {f}' for f in run.failures]
        m = run.metrics
        if lockstep:
            pace = (str(m.get('missed_steps', '-')),)
        else:  # what a real-time robot needs of the machine: its rate, held or not
            rate, within = run.wall.get('rate_reached'), run.wall.get('periods_within_10_percent')
            pace = (f'{rate:.0f}' if rate else '-', f'{100 * within:.1f}' if within else '-')
            if within is not None and within < 0.99:
                details.append(f'  {robot.namespace}: control rate reached {rate:.1f} Hz of '
                               f'{run.scenario.plant.odom_rate:g} Hz; {100 * within:.1f} % of '
                               'the periods within 10 % — the rate was NOT held')
        rows.append((robot.namespace, run.scenario.name,
                     *(_figure(m.get(k)) for k in ('rms_position_error', 'max_abs_s1',
                                                   'max_abs_s2')),
                     *pace,
                     # A run that failed (no samples, a node gone) fails, whatever bounds held.
                     'FAIL ✗' if run.failures else
                     lines[0].split('(')[0].replace('verdict:', '').strip()
                     + ('' if passed else ' ✗')))
    return rows, failed, details


def _figure(value) -> str:
    return f'{value:.4f}' if isinstance(value, float) else str(value)


def cli() -> None:
    """
    Run ``ismc_run``: :func:`main`, then end the process without the teardown.

    Once ``main()`` has returned, every node is stopped and this process's participant is
    gone; :func:`~ismc_controller.ros.node_main.exit_process` skips the ~0.2 s the
    interpreter's exit adds after that.
    """
    from ismc_controller.ros.node_main import exit_process
    exit_process(main())


if __name__ == '__main__':
    cli()
