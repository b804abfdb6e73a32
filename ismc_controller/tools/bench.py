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
``make bench``: the package's speed figures against baselines measured in the same run.

``python -m ismc_controller.tools.bench [--quick] [--only FIGURE ...]``: the figures of
:mod:`ismc_controller.bench.suite`, printed as a table and written to ``bench.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import tempfile
import time
from typing import List, Optional

from ismc_controller.bench import laws, suite  # noqa: F401 - laws registers its figure
from ismc_controller.bench.suite import Bench, machine, Row, row, table
from ismc_controller.launch.scheduling import cpu_counters, steal_percent
from ismc_controller.system import contract


def main(argv: Optional[List[str]] = None) -> int:
    """Run the figures, print the table, write ``bench.json``; exit 0 either way."""
    parser = argparse.ArgumentParser(prog='ismc_bench', description=__doc__.strip().split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='a one-minute pass')
    parser.add_argument('--only', nargs='+', choices=list(suite.FIGURES), metavar='FIGURE',
                        help=f'run only these figures ({", ".join(suite.FIGURES)})')
    parser.add_argument('--json', default='bench.json', help='where to write the rows')
    parser.add_argument('--repeat', type=int, default=None,
                        help='repeats of the lock-step figures (default 3, 1 with --quick)')
    parser.add_argument('--memory-duration', type=float, default=0.0,
                        help='simulated seconds of the memory run (default 60, 10 quick)')
    parser.add_argument('--checker-minutes', type=float, default=0.0,
                        help='length of the 1 kHz bag of the checker figures [min] (default 2, '
                        '1 with --quick; the issue asks for 10)')
    args = parser.parse_args(argv)
    contract.localhost_discovery_by_default()
    repeat = args.repeat or (1 if args.quick else 3)
    info = machine()
    counters = cpu_counters()
    rows: List[Row] = []
    with tempfile.TemporaryDirectory(prefix='ismc_bench_') as directory:
        bench = Bench(args.quick, repeat, pathlib.Path(directory), args.memory_duration,
                      args.checker_minutes)
        for name, function in suite.FIGURES.items():
            if args.only and name not in args.only:
                continue
            print(f'{name} ...', flush=True)
            start = time.monotonic()
            try:
                new = function(bench)
            except Exception as exc:  # noqa: BLE001 - a broken figure is reported, not fatal
                print(f'  {name} failed: {type(exc).__name__}: {exc}', file=sys.stderr)
                new = [row(name, None, '', 'failed', None, ('value', '>=', 0.0))]
            rows.extend(new)
            print(f'  ({time.monotonic() - start:.0f} s)', flush=True)
    info['cpu_steal_percent'] = steal_percent(counters, cpu_counters())  # the hypervisor's
    steal = info['cpu_steal_percent']
    print(f'machine: {info["cores"]} cores, {info["cpu_model"]}, Python {info["python"]}, '
          f'rclpy {info["rclpy"]}, Fast DDS {info["fast_dds"]}, load average at start '
          f'{info["load_average_at_start"]}, CPU steal over the run '
          + ('unknown' if steal is None else f'{steal:.1f} %'))
    print(table(rows))
    missed = [r for r in rows if r.met is False]
    print(f'{len(rows) - len(missed)} of {len(rows)} rows meet their target or have none; '
          f'not met: {", ".join(sorted({r.figure for r in missed})) or "none"}')
    pathlib.Path(args.json).write_text(json.dumps(
        [dict(dataclasses.asdict(r), machine=info) for r in rows], indent=2) + '\n',
        encoding='utf-8')
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
