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
``ismc_sweep``: run a parameter sweep (:mod:`ismc_controller.sweep.engine`), or replay a row.

``ismc_sweep SPEC --out DIR [--scheduler ADDR] [--workers N] [--set AXIS=...]``;
``ismc_sweep --replay DIR INDEX`` runs one row of a finished sweep over DDS with ``ismc_run``
and compares its metrics with the batch's.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional, Sequence

from ismc_controller.core.metrics import METRIC_KEYS
from ismc_controller.sweep.engine import (DEFAULT_MEMORY_BUDGET_MB, RESULTS, row_scenario,
                                          run_sweep, SUMMARY)
from ismc_controller.sweep.spec import column_name, load_sweep_spec, SweepSpec, SweepSpecError
from ismc_controller.system.scenarios import dump_scenario
import numpy as np


def replay(out: Path, index: int, run_out: Optional[Path] = None,
           extra: Sequence[str] = ()) -> int:
    """``ismc_sweep --replay DIR INDEX``: run the row over DDS and compare the metrics."""
    from ismc_controller.tools import run as run_tool
    scenario, row = row_scenario(out, index)
    run_out = Path(run_out or Path(out) / 'replay' / f'row-{index}')
    run_out.mkdir(parents=True, exist_ok=True)
    path = run_out / 'scenario.yaml'
    dump_scenario(scenario, path)
    if scenario.trajectory.kind == 'path':
        # ismc_run places a path scenario on its path; the row's duration may be the spec's
        extra = ['--duration', repr(scenario.plant.duration), *extra]
    status = run_tool.main([str(path), '--out', str(run_out), *extra])
    metrics_file = run_out / 'metrics.json'
    if not metrics_file.is_file():
        return status or 1
    measured = json.loads(metrics_file.read_text(encoding='utf-8')).get('metrics', {})
    print(f'row {index} of {out} against its DDS run:')
    for key in METRIC_KEYS:
        mine, theirs = row.get(key), measured.get(key)
        if isinstance(mine, float) and isinstance(theirs, (int, float)):
            scale = max(abs(mine), 1e-12)
            print(f'  {key:28s} row {mine:.9g}  run {theirs:.9g}  rel. diff '
                  f'{abs(theirs - mine) / scale:.2e}')
    return status


def apply_overrides(spec: SweepSpec, sets: Sequence[str], grid_points: Optional[int],
                    samples: Optional[int]) -> SweepSpec:
    """Return the spec with ``--set``, ``--grid-points`` and ``--samples`` applied."""
    import yaml
    from ismc_controller.sweep.spec import Axis, coerce_value
    fixed: Dict[str, Any] = {}
    for item in sets:
        name, separator, text = item.partition('=')
        if not separator:
            raise SweepSpecError(f'--set {item!r}: expected COLUMN=VALUE')
        column = column_name(name.strip(), '--set')
        fixed[column] = coerce_value(column, yaml.safe_load(text), '--set')
    parts = []
    for part in spec.parts:
        axes = []
        for axis in part.axes:
            if axis.column in fixed:
                continue
            if grid_points and axis.kind == 'linspace':
                values = np.linspace(axis.values[0], axis.values[-1], grid_points).tolist()
                axis = Axis(axis.column, axis.kind, tuple(values))
            axes.append(axis)
        parts.append(dataclasses.replace(part, fixed={**part.fixed, **fixed}, axes=tuple(axes),
                                         samples=samples or part.samples))
    note = f'\n# command-line overrides: set {fixed}, grid points {grid_points}, samples ' \
        f'{samples}\n' if (fixed or grid_points or samples) else ''
    return dataclasses.replace(spec, parts=tuple(parts), text=spec.text + note)


def main(argv: Optional[List[str]] = None) -> int:
    """``ismc_sweep SPEC --out DIR [--scheduler ADDR] [--workers N] ...``."""
    parser = argparse.ArgumentParser(
        prog='ismc_sweep', description=__doc__.strip().split('\n')[0],
        epilog='exit status: 0 the sweep finished (its table and summary written; rows that '
        'fail their spec are results, not errors); 2 a bad spec, option or replay row; '
        '130 interrupted (the same command resumes).')
    parser.add_argument('spec', nargs='?', help='a sweep spec file, or a shipped one by name '
                        '(matched_boundary, rate_and_filter, monte_carlo_paper, '
                        'path_speed)')
    parser.add_argument('--out', type=Path, help='output directory (default runs/sweeps/<name>)')
    parser.add_argument('--scheduler', help='tcp://HOST:PORT of a Dask scheduler, or '
                        '"synchronous" (no Dask); default: a LocalCluster on this machine')
    parser.add_argument('--workers', type=int, help='LocalCluster workers (default: the cores)')
    parser.add_argument('--chunk-size', type=int, help='scenarios per task')
    parser.add_argument('--memory-budget', type=float, default=DEFAULT_MEMORY_BUDGET_MB,
                        metavar='MIB', help='memory one chunk may hold (default %(default)s)')
    parser.add_argument('--set', action='append', default=[], metavar='COLUMN=VALUE',
                        help='fix a parameter for every scenario (repeatable)')
    parser.add_argument('--grid-points', type=int, help='resample every linspace axis')
    parser.add_argument('--samples', type=int, help='Monte Carlo samples per grid point')
    parser.add_argument('--no-plots', action='store_true', help='write no plots')
    parser.add_argument('--no-progress', action='store_true',
                        help='no progress bar (it is shown on a terminal only)')
    parser.add_argument('--replay', nargs=2, metavar=('DIR', 'INDEX'),
                        help='run row INDEX of the sweep in DIR over DDS (ismc_run) and '
                        'compare its metrics with the row')
    args, rest = parser.parse_known_args(argv)
    if args.replay:
        try:
            return replay(Path(args.replay[0]), int(args.replay[1]), args.out, rest)
        except (SweepSpecError, ValueError, OSError) as error:
            print(f'ismc_sweep: {error}', file=sys.stderr)
            return 2
    if rest:
        parser.error(f'unrecognized arguments: {" ".join(rest)}')
    if not args.spec:
        parser.error('give a sweep spec (or --replay DIR INDEX)')
    for flag, value in (('--workers', args.workers), ('--chunk-size', args.chunk_size),
                        ('--grid-points', args.grid_points), ('--samples', args.samples)):
        if value is not None and value < 1:
            parser.error(f'{flag} must be >= 1, got {value}')
    try:
        spec = apply_overrides(load_sweep_spec(args.spec), args.set, args.grid_points,
                               args.samples)
        out = args.out or Path('runs') / 'sweeps' / spec.name
        print(f'ismc_sweep: {spec.name}: {spec.size} scenarios -> {out}', file=sys.stderr)
        summary = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers,
                            chunk_size=args.chunk_size, memory_budget_mb=args.memory_budget,
                            plots=not args.no_plots, progress=not args.no_progress)
    except (SweepSpecError, ValueError, RuntimeError, OSError) as error:
        print(f'ismc_sweep: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('ismc_sweep: interrupted; run the same command again to resume', file=sys.stderr)
        return 130
    engine = summary['engine']
    print(f'{spec.name}: {summary["scenarios"]} scenarios, pass fraction '
          f'{summary["pass_fraction"]:.3f}; {engine["chunks_run"]} chunks run '
          f'({engine["chunks_resumed"]} already done) on {engine["kind"]} '
          f'({engine["workers"]} workers) in {engine["wall_time_s"]:.1f} s')
    for item in summary.get('heatmaps', []):
        if 'boundary' in item:
            pairs = ', '.join(f'{x:g}: {"-" if y is None else f"{y:g}"}'
                              for x, y in item['boundary'])
            print(f'  boundary ({item["part"] or "all"}: smallest {item["y"]} that passes, per '
                  f'{item["x"]}): {pairs}')
    print(f'  table: {out / RESULTS}; summary: {out / SUMMARY}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
