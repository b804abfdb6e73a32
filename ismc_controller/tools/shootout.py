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
The shoot-out of issue 27 (:mod:`ismc_controller.shootout`) on the command line: ``make shootout``.

``python -m ismc_controller.tools.shootout [--quick] [--out DIR] [--scheduler ADDR]
[--workers N] [--docs]``; ``--render`` writes the page and the plots from DIR's summary
without running anything.

Tunes every law on the tuning set, runs every law on the test set, writes
``DIR/results.parquet``, ``DIR/summary.json`` and ``DIR/plots/`` (DIR default
``runs/shootout``); ``--docs`` also writes ``docs/shootout.md`` from the summary.  The runs go
to the sweep engine's Dask (:func:`ismc_controller.sweep.engine.start_engine`): a LocalCluster
of ``--workers`` processes by default, ``--scheduler tcp://HOST:PORT`` an existing cluster,
``--scheduler synchronous`` this process.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import subprocess
import sys
import time
from typing import Any, Callable, List, Optional, Sequence

from ismc_controller.shootout import plots, report, runner
from ismc_controller.sweep.engine import start_engine

DOCS_PAGE = Path('docs') / 'shootout.md'


def commit_id() -> str:
    """Return the short commit of the working directory ('-dirty' if changed; 'unknown')."""
    try:
        done = subprocess.run(['git', 'describe', '--always', '--dirty'], capture_output=True,
                              text=True, check=False, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return done.stdout.strip() or 'unknown'


def dask_mapper(client: Any) -> Callable[[Callable[[Any], Any], Sequence[Any]], List[Any]]:
    """
    Return a mapper that runs the tasks on a Dask client, results in task order.

    :param client: a ``dask.distributed.Client``.
    :return: ``mapper(function, tasks) -> list``.
    """
    def mapper(function: Callable[[Any], Any], items: Sequence[Any]) -> List[Any]:
        if not items:
            return []
        futures = client.map(function, list(items), pure=False,
                             key=[f'shootout-{time.time_ns()}-{k}' for k in range(len(items))])
        results = client.gather(futures)
        for future in futures:
            future.release()
        return list(results)
    return mapper


def main(argv: Optional[Sequence[str]] = None) -> int:
    """
    Run the shoot-out.

    :param argv: the arguments (default ``sys.argv[1:]``).
    :return: 0 done, 2 a bad option or an unreachable scheduler, 130 interrupted.
    """
    parser = argparse.ArgumentParser(
        prog='python -m ismc_controller.tools.shootout',
        description='Every tracking law on the same seeded conditions (issue 27).')
    parser.add_argument('--quick', action='store_true',
                        help='the quick pass (minutes): short runs, fewer conditions, MPPI '
                        f'batch {runner.QUICK_MPPI_BATCH}')
    parser.add_argument('--out', type=Path, default=Path('runs') / 'shootout',
                        help='output directory (default %(default)s)')
    parser.add_argument('--scheduler', help='tcp://HOST:PORT of a Dask scheduler, or '
                        '"synchronous" (no Dask); default: a LocalCluster on this machine')
    parser.add_argument('--workers', type=int, help='LocalCluster workers (default: the cores)')
    parser.add_argument('--docs', action='store_true', help=f'write {DOCS_PAGE} too')
    parser.add_argument('--render', action='store_true',
                        help=f'run nothing: write {DOCS_PAGE} and the plots from DIR/'
                        f'{runner.SUMMARY}')
    args = parser.parse_args(argv)
    if args.render:
        try:
            summary = json.loads((args.out / runner.SUMMARY).read_text(encoding='utf-8'))
        except (OSError, ValueError) as error:
            print(f'shootout: {error}', file=sys.stderr)
            return 2
        plots.write_plots(summary, args.out / 'plots')
        DOCS_PAGE.write_text(report.render(summary), encoding='utf-8')
        print(f'shootout: {DOCS_PAGE} and {args.out / "plots"} from {args.out / runner.SUMMARY}')
        return 0
    if args.workers is not None and args.workers < 1:
        parser.error(f'--workers must be >= 1, got {args.workers}')
    started = time.perf_counter()
    try:
        engine = start_engine(args.scheduler, args.workers)
    except RuntimeError as error:
        print(f'shootout: {error}', file=sys.stderr)
        return 2
    try:
        mapper = runner.serial_map if engine.client is None else dask_mapper(engine.client)
        print(f'shootout: {"quick pass" if args.quick else "full set"} on {engine.kind} '
              f'({engine.workers} workers) -> {args.out}', file=sys.stderr)
        summary = runner.run_shootout(args.out, quick=args.quick, mapper=mapper,
                                      commit=commit_id(),
                                      engine={'kind': engine.kind, 'workers': engine.workers},
                                      log=lambda text: print(f'shootout: {text}',
                                                             file=sys.stderr, flush=True))
    except KeyboardInterrupt:
        print('shootout: interrupted', file=sys.stderr)
        return 130
    finally:
        engine.close()
    written = plots.write_plots(summary, args.out / 'plots')
    if args.docs:
        DOCS_PAGE.write_text(report.render(summary), encoding='utf-8')
    wall = time.perf_counter() - started
    print(f'shootout: {summary["runs"]} runs (+{summary["tuning_runs"]} tuning) in {wall:.1f} s; '
          f'table {args.out / runner.RESULTS}, summary {args.out / runner.SUMMARY}, '
          f'{len(written)} plots' + (f', page {DOCS_PAGE}' if args.docs else ''))
    for line in report.render(summary).split('## Cross-track RMS')[0].splitlines():
        if line.startswith(('- ', '  - ')):
            print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
