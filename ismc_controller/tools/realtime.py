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
``make realtime``: the real-time loop at several control rates, as a table of figures.

Case (b), three processes over DDS, ``--repeat`` runs per rate: RMS[3, 10] against the
lock-step RMS of the ROS-free simulation at the same rate with the same command limits (the
baseline, computed in the same run: the loop's ideal), max|s1|, max|s2|, the largest command,
the control rate reached, the share of periods within 10 % of nominal, the odometry → command
latency (p50, p99), all three at the run's monitor (normal scheduler, best effort: its wake-ups
and lost samples are in them), the plant's own periods within 10 % and latency (p50, p99, max;
measured in the plant's process, what the robot saw), the share of the loop's samples the
monitor kept (the monitor's figures are of that share), and whether the run diverged (RMS above
0.5 m). ``--stress`` runs one extra process that burns a core for the whole run.
Nothing here asserts: a slower machine gives other figures, not a failure; the table and
``realtime.json`` are the report.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import pathlib
import statistics
import tempfile
import time
from typing import List, Optional

from ismc_controller.launch import scheduling
from ismc_controller.system import contract
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
from ismc_controller.system.tables import markdown_table


def _burn(stop_at: float) -> None:
    x = 0
    while time.monotonic() < stop_at:
        x = (x * 1103515245 + 12345) & 0x7FFFFFFF


def run_rate(rate: float, repeat: int, duration: float, stress: bool,
             reference_rate: Optional[float] = None, rt_priority: int = 0) -> List[dict]:
    """Run case (b) in real time at one rate ``repeat`` times; return one row per run."""
    from ismc_controller.launch.outcome import plant_report
    from ismc_controller.launch.runner import run_processes, with_real_time_limits
    scenario = presets()['paper_b'].replace(plant={'odom_rate': rate, 'duration': duration})
    # The baseline: the scenario as the real-time run commands it (the real-time limits).
    lockstep_rms = simulate(with_real_time_limits(scenario)).metrics()['rms_position_error']
    rows = []
    for index in range(repeat):
        burner = None
        if stress:
            burner = multiprocessing.Process(target=_burn,
                                             args=(time.monotonic() + duration + 30.0,))
            burner.start()
        try:
            with tempfile.TemporaryDirectory() as work:
                outcome = run_processes(scenario, lockstep=False, work_dir=pathlib.Path(work),
                                        reference_rate=reference_rate,
                                        rt_priority=rt_priority)
                plant = plant_report(work)   # measured in the plant's own process
        finally:
            if burner is not None:
                burner.terminate()
                burner.join()
        m, w = outcome.metrics, outcome.wall
        commands = outcome.monitor_data.get('cmd_vel', [])
        # The monitor runs on the normal scheduler: under load it keeps only part of the
        # loop's samples, and its figures are then those of the part it kept.
        kept = len({stamp for stamp, _ in outcome.monitor_data.get('ismc/tracking_error', [])})
        rms = m.get('rms_position_error')
        rows.append({
            'rate': rate, 'run': index + 1, 'stress': stress,
            'scheduling': f'SCHED_FIFO {rt_priority}' if rt_priority else 'normal',
            'load_average': os.getloadavg()[0],
            'rms_position_error': rms, 'lockstep_rms': lockstep_rms,
            'ratio_to_lockstep': rms / lockstep_rms if rms is not None else None,
            'max_abs_s1': m.get('max_abs_s1'), 'max_abs_s2': m.get('max_abs_s2'),
            'max_abs_v': max((abs(v) for v, _ in commands), default=None),
            'max_abs_w': max((abs(w_) for _, w_ in commands), default=None),
            'rate_reached': w.get('rate_reached'),
            'periods_within_10_percent': w.get('periods_within_10_percent'),
            'latency_p50': w.get('latency_p50'), 'latency_p99': w.get('latency_p99'),
            'plant_periods_within_10_percent': plant.get('periods_within_10_percent'),
            'plant_latency_p50': plant.get('latency_p50'),
            'plant_latency_p99': plant.get('latency_p99'),
            'plant_latency_max': plant.get('latency_max'),
            'monitor_kept': kept / (duration * rate + 1),
            'diverged': rms is None or rms > 0.5, 'failures': outcome.failures})
    return rows


def format_table(rows: List[dict]) -> str:
    """Return the rows as a Markdown table."""
    def f(value, scale=1.0, digits=1):
        return '-' if value is None else f'{value * scale:.{digits}f}'
    header = ('rate', 'run', 'RMS [mm]', 'lock-step [mm]', 'ratio', 'max\\|s1\\|', 'max\\|s2\\|',
              'max\\|v\\|', 'rate reached [Hz]', 'periods ±10 %', 'latency p50 / p99 [ms]',
              'plant: periods ±10 %', 'plant: latency p50 / p99 / max [ms]', 'monitor kept',
              'load')
    return markdown_table(header, [(
        f'{r["rate"]:g} Hz', r['run'], f(r['rms_position_error'], 1e3), f(r['lockstep_rms'], 1e3),
        f(r['ratio_to_lockstep'], 1, 2), f(r['max_abs_s1'], 1, 3), f(r['max_abs_s2'], 1, 3),
        f(r['max_abs_v'], 1, 2), f(r['rate_reached']),
        f'{f(r["periods_within_10_percent"], 100)} %',
        f'{f(r["latency_p50"], 1e3, 2)} / {f(r["latency_p99"], 1e3, 2)}',
        f'{f(r.get("plant_periods_within_10_percent"), 100)} %',
        f'{f(r.get("plant_latency_p50"), 1e3, 2)} / {f(r.get("plant_latency_p99"), 1e3, 2)}'
        f' / {f(r.get("plant_latency_max"), 1e3, 2)}',
        f'{f(r.get("monitor_kept"), 100, 0)} %', f(r.get('load_average'), 1, 1)) for r in rows])


def main(argv: Optional[List[str]] = None) -> int:
    """Run the rates, print the table, write ``realtime.json``."""
    parser = argparse.ArgumentParser(prog='ismc_realtime', description=__doc__.strip().split(
        '\n')[0])
    parser.add_argument('--rates', type=float, nargs='+', default=[100, 200, 500, 1000],
                        help='control rates [Hz]')
    parser.add_argument('--repeat', type=int, default=3, help='runs per rate')
    parser.add_argument('--duration', type=float, default=10.0, help='run length [s]')
    parser.add_argument('--stress', action='store_true', help='burn one core meanwhile')
    parser.add_argument('--reference-rate', type=float, help='reference rate [Hz]')
    parser.add_argument('--rt-priority', default='auto', metavar='P',
                        help='SCHED_FIFO base priority of the nodes, as ismc_run (auto, off, '
                        '1-98)')
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('realtime.json'))
    args = parser.parse_args(argv)
    contract.localhost_discovery_by_default()
    try:
        rt_priority, scheduling_line = scheduling.resolve(args.rt_priority, True)
    except ValueError as exc:
        parser.error(str(exc))
    print(scheduling_line, flush=True)
    rows = []
    for rate in args.rates:
        rows += run_rate(rate, args.repeat, args.duration, args.stress, args.reference_rate,
                         rt_priority)
        print(format_table(rows[-args.repeat:]).split('\n', 2)[-1], flush=True)
    machine = {'cores': os.cpu_count(), 'load_average': os.getloadavg(),
               'scheduling': scheduling_line}
    args.out.write_text(json.dumps({'machine': machine, 'rows': rows}, indent=2) + '\n',
                        encoding='utf-8')
    print()
    print(format_table(rows))
    diverged = sum(1 for r in rows if r['diverged'])
    ratios = [r['ratio_to_lockstep'] for r in rows if r['ratio_to_lockstep'] is not None]
    print(f'\n{len(rows)} runs, {diverged} diverged; RMS / lock-step RMS: median '
          f'{statistics.median(ratios):.2f}, max {max(ratios):.2f}' if ratios else '')
    print(f'written to {args.out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
