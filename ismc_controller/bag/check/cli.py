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
The ``ismc_check`` command: check a recorded run offline, against the paper and a spec.

Usage::

    ismc_check BAG [--spec SPEC] [--json OUT] [--plots DIR] [--html REPORT.html]
               [--namespace NS] [--advise]
               [--recover [--repaired OUT.mcap]]

A bag holding several runs (a fleet of ``ismc_run --robots N``) is checked robot by robot,
each against its own spec, and printed as one table (robot × metrics × verdict); the exit
status is the fleet's: 0 only when every robot passes.  ``--namespace`` checks one of them.

Exit status: 0 the run passes, 1 it fails (a bound or an invariant), 2 the bag (or the spec)
cannot be used — missing, not MCAP, truncated, corrupt, not ``ros2``, undecodable, a required
topic missing.  Errors are one line on stderr, never a traceback.

``--advise`` adds the gains the run needed: the smallest switching gain per matched channel
and the largest filter τ that keep sliding with a margin, from the bag's equivalent control,
confirmed by a replay through the batched loop (:mod:`ismc_controller.bag.check.advise`;
under ``advice`` in ``--json``).  A bag with neither ``ismc/disturbance_estimate`` nor the
internals it is computed from gives exit 2, naming the missing topics.

matplotlib is imported only by ``--plots`` (:mod:`ismc_controller.bag.plots`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Optional, Sequence

from ismc_controller.bag.check.fleet import check_fleet, run_namespaces
from ismc_controller.bag.check.report import check_bag, recover_and_check
from ismc_controller.bag.check.spec import SpecError
from ismc_controller.bag.reader import BagError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ismc_check', description='Check a recorded ISMC run (MCAP) against the '
        "paper's claims and a spec of bounds. Needs no ROS.",
        epilog='exit status: 0 the run passes; 1 it fails (a bound or an invariant); 2 the '
        'bag or the spec cannot be used (missing, unfinished, corrupt, not ros2, a required '
        'topic missing); 130 interrupted.')
    parser.add_argument('bag', help='the .mcap file, or a bag directory (metadata.yaml and '
                        'its .mcap, as ros2 bag record and ismc_record make it)')
    parser.add_argument('--spec', help='a spec YAML, or a shipped spec name (default: the '
                        "bag's scenario)")
    parser.add_argument('--json', type=Path, metavar='OUT', help='write the report as JSON')
    parser.add_argument('--plots', type=Path, metavar='DIR',
                        help="write the paper's Figs. 4-7 as PNGs")
    parser.add_argument('--html', type=Path, metavar='REPORT.html',
                        help='write the report as one self-contained HTML page (verdict, '
                        "checks, the paper's Figs. 4-7 as SVG, parameters, topics)")
    parser.add_argument('--namespace', help='the run namespace (default: found in the bag)')
    parser.add_argument('--advise', action='store_true',
                        help='also say which gains the run needed: the smallest switching gain '
                        'M per matched channel and the largest filter tau that keep sliding '
                        'with a margin, confirmed by replaying the estimated disturbance')
    parser.add_argument('--recover', action='store_true',
                        help='recover an unfinished bag first, then check the repaired copy')
    parser.add_argument('--repaired', type=Path, metavar='OUT.mcap',
                        help='where --recover writes the copy (default BAG.recovered.mcap)')
    return parser


def _one_line(text: str) -> str:
    return ' '.join(str(text).split())


def main(argv: Optional[Sequence[str]] = None) -> int:
    """
    Run ``ismc_check``.

    :param argv: the arguments (default ``sys.argv[1:]``).
    :return: 0 pass, 1 fail, 2 the bag or the spec cannot be used.
    """
    args = _parser().parse_args(argv)
    if args.repaired is not None and not args.recover:
        print('ismc_check: --repaired needs --recover', file=sys.stderr)
        return 2
    try:
        if args.recover:
            report = recover_and_check(args.bag, args.repaired, args.spec,
                                       namespace=args.namespace)
            print(report.recovery.summary())
            print()
        elif args.namespace is None and len(run_namespaces(args.bag)) > 1:
            for option, given in (('--plots', args.plots is not None),
                                  ('--advise', args.advise)):
                if given:
                    print(f'ismc_check: {option} takes one run: give --namespace',
                          file=sys.stderr)
                    return 2
            report = check_fleet(args.bag, args.spec)
        else:
            report = check_bag(args.bag, args.spec, namespace=args.namespace)
        print(report.to_text())
        data = report.to_json() if args.json is not None else None
        if args.advise:
            from ismc_controller.bag.check.advise import advise
            advice = advise(report)
            print()
            print(advice.to_text())
            if data is not None:
                data['advice'] = advice.to_json()
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(data, indent=2) + '\n', encoding='utf-8')
            print(f'JSON report written to {args.json}')
        if args.plots is not None:
            try:
                from ismc_controller.bag import plots
            except ImportError as error:
                print(f'ismc_check: --plots needs matplotlib ({error})', file=sys.stderr)
                return 2
            written = plots.write_figures(report, args.plots)
            print(f'plots written to {args.plots}: {", ".join(p.name for p in written)}')
        if args.html is not None:
            try:
                from ismc_controller.bag.check.html import write_report
            except ImportError as error:
                print(f'ismc_check: --html needs matplotlib ({error})', file=sys.stderr)
                return 2
            print(f'HTML report written to {write_report(report, args.html)}')
    except BagError as error:
        hint = ''
        # The reason, not the whole line: a file named truncated_payload.mcap is no cue.
        if not args.recover and ('unfinished' in error.what or 'truncated' in error.what):
            hint = f'; or check what it holds: ismc_check --recover {args.bag}'
        print(f'ismc_check: {_one_line(error)}{hint}', file=sys.stderr)
        return 2
    except SpecError as error:
        print(f'ismc_check: {_one_line(error)}', file=sys.stderr)
        return 2
    except (OSError, ValueError) as error:
        print(f'ismc_check: {args.bag}: {_one_line(f"{type(error).__name__}: {error}")}',
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('ismc_check: interrupted', file=sys.stderr)
        return 130
    except Exception as error:  # noqa: B902 - a corrupt file must never give a traceback
        print(f'ismc_check: {args.bag}: unexpected {type(error).__name__} while checking: '
              f'{_one_line(error)}', file=sys.stderr)
        return 2
    return 0 if report.passed else 1
