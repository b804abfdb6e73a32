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
Time ``check_bag`` on a committed bag at an older commit and in this tree, in one run.

Not a test (pytest does not collect it): a quick comparison for a change to the checker's
reading, instead of ``make bench``.  The old package is ``git archive``-d into a temporary
directory; each side runs in its own interpreter (so neither imports the other's modules),
the two alternate, and each run times ``check_bag`` ``--repeats`` times after one warm-up.
The times are the process's CPU time (``time.process_time``): on two cores shared with
others the wall-clock time of the same run varies by a third, the CPU time much less.

Usage::

    .venv/bin/python test/compare_checker_timing.py [--base c8e93b7] [--bag bags/X.mcap]
"""

import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile

REPO = pathlib.Path(__file__).resolve().parent.parent
PROBE = """
import sys, time
from ismc_controller.bag.check import check_bag
from ismc_controller.bag.reader import open_bag
import ismc_controller
assert ismc_controller.__file__.startswith(sys.argv[3]), ismc_controller.__file__
path, repeats = sys.argv[1], int(sys.argv[2])
if sys.argv[4:] == ['unchecked']:  # this tree with the reader's checks switched off
    from ismc_controller.bag.reader import BagContents
    raw_by_topic = BagContents.raw_by_topic
    BagContents.raw_by_topic = lambda self, check=False: raw_by_topic(self)
with open_bag(path) as bag:
    count = bag.message_count
check_bag(path)  # warm-up: imports, caches
times = []
for _ in range(repeats):
    start = time.process_time()
    check_bag(path)
    times.append(time.process_time() - start)
print(count, *times)
"""


def run(root: pathlib.Path, bag: pathlib.Path, repeats: int, *flags: str) -> tuple:
    """Time ``check_bag`` with the package found under ``root``; return (messages, times)."""
    environment = dict(os.environ, PYTHONPATH=str(root))
    done = subprocess.run([sys.executable, '-c', PROBE, str(bag), str(repeats), str(root),
                           *flags],
                          cwd=root, env=environment, capture_output=True, text=True,
                          check=True)
    count, *times = done.stdout.split()
    return int(count), [float(t) for t in times]


def main() -> int:
    """Print the median time of each side and their ratio."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--base', default='c8e93b7', help='the older commit')
    parser.add_argument('--bag', type=pathlib.Path, default=REPO / 'bags' / 'diff_drive_slip.mcap')
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--rounds', type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        old_root = pathlib.Path(work)
        archive = subprocess.run(['git', 'archive', args.base, 'ismc_controller', 'sim_plant'],
                                 cwd=REPO, capture_output=True, check=True).stdout
        subprocess.run(['tar', '-x', '-C', str(old_root)], input=archive, check=True)
        old, new, unchecked = [], [], []
        for _ in range(args.rounds):  # alternate, so a busy moment hits all
            count, times = run(old_root, args.bag.resolve(), args.repeats)
            old += times
            count, times = run(REPO, args.bag.resolve(), args.repeats)
            new += times
            count, times = run(REPO, args.bag.resolve(), args.repeats, 'unchecked')
            unchecked += times
    old_median, new_median = statistics.median(old), statistics.median(new)
    unchecked_median = statistics.median(unchecked)
    print(f'bag {args.bag.name}: {count} messages, {len(old)} timings a side')
    print(f'  {args.base}: median {old_median * 1e3:.1f} ms CPU '
          f'({count / old_median:,.0f} messages/s)')
    print(f'  this tree: median {new_median * 1e3:.1f} ms CPU '
          f'({count / new_median:,.0f} messages/s)')
    print(f'  this tree, reader checks off: median {unchecked_median * 1e3:.1f} ms CPU')
    print(f'  speed now / before: {old_median / new_median:.3f}')
    print(f'  speed with the checks / without (this tree): {unchecked_median / new_median:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
