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
``make robustness``: the fault-injection suite (:mod:`ismc_controller.faults.suite`).

Writes ``robustness.json``, ``robustness.md`` and the plot to ``--out``; exit 1 if a bound
failed.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from typing import Optional, Sequence

from ismc_controller.faults.rows import table
from ismc_controller.faults.suite import build, plot


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the suite; write robustness.json, the table and the plot; 1 if a bound failed."""
    parser = argparse.ArgumentParser(prog='ismc_robustness', description=__doc__.split('\n')[1])
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('runs/robustness'))
    parser.add_argument('--quick', action='store_true', help='no soak, no DDS runs')
    parser.add_argument('--bag', type=pathlib.Path, default=pathlib.Path('bags/paper_b.mcap'),
                        help='the bag the corruption fuzz damages')
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = build(args.quick, args.bag if args.bag.exists() else None,
                 args.out / 'process_faults')
    (args.out / 'robustness.json').write_text(
        json.dumps([row.to_json() for row in rows], indent=1) + '\n', encoding='utf-8')
    text = table(rows)
    (args.out / 'robustness.md').write_text(text + '\n', encoding='utf-8')
    figure = plot(rows, args.out / 'robustness.png')
    print(text)
    failed = [row for row in rows if not row.held]
    print(f'\n{len(rows) - len(failed)} of {len(rows)} rows held; '
          f'{args.out / "robustness.json"}, {figure}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
