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
``ismc_demo`` (``make demo``): the paper's scenario over DDS, recorded, checked, plotted.

First it prints the ROS-free simulation of cases (a)–(e) and of the differential-drive presets
and of a path run (the reference).  Then, for the paper's cases (a)–(c), ``diff_drive_slip``
(case (c) as wheel slip under encoder odometry) and ``path_slalom`` (the shipped slalom
``config/paths/slalom.csv`` timed under the base's limits, undisturbed, tracked to its goal:
``ismc_run --path paths/slalom.csv``), it starts the three nodes as separate processes (lock-step,
200 Hz), records each run to MCAP (in its nodes, as ``ismc_run`` does), checks the bag offline
against the case's spec (``ismc_check``), and writes the plots of Figs. 4–7 and the HTML
report of each case (``report.html``, as ``ismc_check --html`` writes it) with an index page
over them (``runs/demo/index.html``); it ends with the metrics and verdict table and how much
faster than real time each run went; for the wheel cases also the RMS error of the true pose
(``ground_truth``) over the same window and the odometry drift at the end.  Output goes to
``runs/demo/`` (git-ignored).

``--cases`` picks the cases run over DDS, ``--no-ros`` prints the ROS-free table only.  The
exit code is 1 if a run failed or a verdict differs from the one the paper predicts.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from typing import List, Optional

from ismc_controller.system.scenarios import on_path, presets
from ismc_controller.system.simulation import simulate
from ismc_controller.system.tables import text_table

#: Path runs beside the presets (``ismc_run --path FILE``'s scenarios): name → path file.
PATH_CASES = {'path_slalom': 'paths/slalom.csv'}
SIMULATED_CASES = ('paper_a', 'paper_b', 'paper_c', 'paper_d', 'paper_e', 'nominal_unmatched',
                   'diff_drive_b', 'diff_drive_slip', 'path_slalom')
DEFAULT_CASES = ('paper_a', 'paper_b', 'paper_c', 'diff_drive_slip', 'path_slalom')
WHEEL_COLUMNS = ['true RMS [m]', 'drift [m]']
COLUMNS = (('rms_position_error', 'RMS err [m]', '{:.4f}'),
           ('max_position_error', 'max err [m]', '{:.4f}'),
           ('settling_time', 'settles [s]', '{:.2f}'),
           ('max_abs_s1', 'max|s1|', '{:.4f}'),
           ('max_abs_s2', 'max|s2|', '{:.4f}'),
           ('control_total_variation', 'TV(u)', '{:.0f}'))


def format_table(rows: List[tuple], extra: Optional[List[str]] = None) -> str:
    """Format (case, description, metrics[, extra columns…]) rows as a text table."""
    header = ['case'] + [title for _, title, _ in COLUMNS] + (extra or [])
    body = []
    for case, _, metrics, *more in rows:
        cells = [case]
        for key, _, fmt in COLUMNS:
            value = metrics.get(key)
            cells.append('never' if value is None and key == 'settling_time'
                         else ('-' if value is None else fmt.format(value)))
        body.append(cells + [str(m) for m in more])
    return text_table(header, body)


def _figure(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.4f}'


def simulated_row(name: str, scenario) -> tuple:
    """Return the table row of the ROS-free simulation of a scenario."""
    import numpy as np
    result = simulate(scenario)
    metrics = result.metrics()
    if not scenario.wheels.enabled:
        return (name, scenario.description, metrics, '-', '-')
    window = (result.t >= 3.0) & (result.t <= 10.0)
    true_rms = float(np.sqrt(np.mean(result.true_position_error[window] ** 2)))
    return (name, scenario.description, metrics, _figure(true_rms),
            _figure(float(result.odometry_drift[-1])))


def main(argv: Optional[List[str]] = None) -> int:
    """Run the demo; exit 1 if a run failed or a verdict differs from the paper's."""
    parser = argparse.ArgumentParser(
        prog='ismc_demo', description=__doc__.strip().split('\n')[0],
        epilog='exit status: 0 every run as the paper predicts; 1 a run failed or a verdict '
        "differs from the paper's; 2 an unknown case.")
    parser.add_argument('--cases', nargs='+', default=list(DEFAULT_CASES), metavar='CASE',
                        help='the cases run over DDS (default: ' + ' '.join(DEFAULT_CASES)
                        + '; a preset or ' + ', '.join(PATH_CASES) + ')')
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('runs/demo'),
                        help='where bags, checks, plots and reports go (default runs/demo)')
    parser.add_argument('--no-ros', action='store_true', help='ROS-free simulation only')
    args = parser.parse_args(argv)
    scenarios = presets()
    scenarios.update({name: on_path(path) for name, path in PATH_CASES.items()})
    unknown = [c for c in args.cases if c not in scenarios]
    if unknown:
        print(f'ismc_demo: unknown case(s) {unknown}; known: {list(scenarios)}',
              file=sys.stderr)
        return 2
    print('ROS-free simulation (the reference for the runs over DDS):')
    print(format_table([simulated_row(c, scenarios[c]) for c in SIMULATED_CASES],
                       WHEEL_COLUMNS))
    if args.no_ros:
        return 0

    from ismc_controller.bag import plots
    from ismc_controller.bag.check import check_bag
    from ismc_controller.bag.check.html import write_index, write_report
    from ismc_controller.launch.runner import run_processes
    from ismc_controller.tools.run import format_metrics
    failed = False
    rows = []
    pages = []
    args.out.mkdir(parents=True, exist_ok=True)
    for number, case in enumerate(args.cases, 1):
        print(f'\n=== {case} ({number}/{len(args.cases)}): {scenarios[case].description}',
              flush=True)
        directory = args.out / case
        bag = directory / f'{case}.mcap'
        # Recorded as ismc_run records by default: in the nodes (no recorder on the loop).
        outcome = run_processes(scenarios[case], work_dir=directory / 'logs', record=bag,
                                record_in_nodes=True)
        (directory / 'metrics.json').write_text(
            json.dumps(outcome.to_json(), indent=2) + '\n', encoding='utf-8')
        print(format_metrics(outcome), flush=True)
        report = check_bag(bag)
        (directory / 'check.json').write_text(json.dumps(report.to_json(), indent=2) + '\n',
                                              encoding='utf-8')
        figures = plots.write_figures(report, directory / 'plots')
        page = write_report(report, directory / 'report.html')
        pages.append((case, report, f'{case}/report.html'))
        result = report.verdict.get('result', '?')
        expected = report.verdict.get('expected')
        as_paper = expected is None or expected == result
        verdict = result + (' (as the paper)' if expected == result == 'fail' else '')
        if not as_paper:
            verdict += f' (paper: {expected})'
        print(f'  ismc_check: {verdict}; plots in {figures[0].parent}, report {page}',
              flush=True)
        failed = failed or bool(outcome.failures) or not as_paper
        speed = outcome.wall.get('speed_vs_real_time')
        rows.append((case, scenarios[case].description, report.metrics,
                     _figure(report.figures.get('rms_true_position_error')),
                     _figure(report.figures.get('odom_drift_end')), verdict,
                     f'{speed:.1f}x' if speed else '-'))
    print('\nThree processes over DDS, lock-step, 200 Hz, recorded and checked offline:')
    print(format_table(rows, WHEEL_COLUMNS + ['verdict', 'speed']))
    index = write_index(pages, args.out / 'index.html')
    print(f'bags, checks, plots and reports in {args.out}/<case>/; open {index}')
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
