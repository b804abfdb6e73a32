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

The command line of :mod:`ismc_controller.tools.launch` (the ``ros2 launch`` of this package,
which is not available here): it loads the scenario, runs it as three processes (or
``--in-process``), records it to MCAP unless ``--no-record``, prints the metrics and writes
them as JSON.  Every child process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the
caller set it.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import sys
from typing import List, Optional

from ismc_controller.system.scenarios import dump_scenario, load_scenario
from ismc_controller.tools.launch import (DISCOVERY_VARIABLE, in_process_recorder,
                                          run_in_process, run_processes, RunOutcome)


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
    os.environ.setdefault(DISCOVERY_VARIABLE, 'LOCALHOST')  # this process and its children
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
                outcome.bag = str(record)
        else:
            outcome = run_processes(scenario, lockstep=lockstep, namespace=args.namespace,
                                    work_dir=out / 'logs', record=record)
    except KeyboardInterrupt:
        print('ismc_run: interrupted', file=sys.stderr)
        return 130
    (out / 'metrics.json').write_text(json.dumps(outcome.to_json(), indent=2) + '\n',
                                      encoding='utf-8')
    print(format_metrics(outcome))
    print(f'  metrics written to {out / "metrics.json"}')
    if outcome.bag is not None:
        print(f'  recorded to {outcome.bag} (check it: ismc_check {outcome.bag})')
    return 1 if outcome.failures else 0


if __name__ == '__main__':
    raise SystemExit(main())
