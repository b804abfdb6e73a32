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
``ismc_check`` on a fleet bag: each robot's run against its spec, one table, the fleet's verdict.

A bag holds a fleet when it has several runs: several namespaces with ``…/ismc/tracking_error``
(one ``ismc_record`` recording a fleet of ``ismc_run --robots N``, see
:mod:`ismc_controller.system.fleet`).  :func:`check_fleet` checks each namespace with
:func:`~ismc_controller.bag.check.report.check_bag` (its own record ``ismc_run<ns>``, hence its
own scenario and spec; or the one ``--spec`` for all) and :class:`FleetReport` prints one
table, robot × metrics × verdict.  The fleet passes when every robot passes: ``ismc_check``
exits 0 only then.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Optional, Union

from ismc_controller.bag.check.report import check_bag, CheckReport
from ismc_controller.bag.check.rules import format_value
from ismc_controller.bag.check.spec import load_spec, PathLike, Spec
from ismc_controller.bag.reader import open_bag
from ismc_controller.system import contract
from ismc_controller.system.tables import json_safe, text_table

#: The table's metric columns: (heading, metric key).
COLUMNS = (('RMS err [m]', 'rms_position_error'), ('max err [m]', 'max_position_error'),
           ('settles [s]', 'settling_time'), ('max|s1|', 'max_abs_s1'),
           ('max|s2|', 'max_abs_s2'), ('samples', 'samples'))


def run_namespaces(path: PathLike) -> List[str]:
    """Return the namespaces of the runs a bag holds ('' for a run at the root), sorted."""
    suffix = '/' + contract.ANCHOR_TOPIC
    with open_bag(path) as bag:
        topics = list(bag.topics())
    return sorted({t[:-len(suffix)] for t in topics if t.endswith(suffix)})


@dataclasses.dataclass
class FleetReport:
    """
    The check of every robot of a fleet bag.

    :ivar path: the bag.
    :ivar reports: one :class:`CheckReport` per robot, in namespace order.
    """

    path: str
    reports: List[CheckReport]

    @property
    def passed(self) -> bool:
        """:return: True when every robot passes."""
        return all(report.passed for report in self.reports)

    def to_json(self) -> Dict[str, Any]:
        """Return the fleet verdict and each robot's report (keyed by namespace)."""
        failed = [r.namespace for r in self.reports if not r.passed]
        robots = {r.namespace: r.to_json() for r in self.reports}
        return json_safe({'bag': self.path, 'robots': robots,
                          'verdict': {'result': 'fail' if failed else 'pass',
                                      'failed': failed}})

    def to_text(self) -> str:
        """Return the table robot × metrics × verdict, the reasons, and the fleet's verdict."""
        rows = []
        for report in self.reports:
            missed = report.figures.get('missed_steps')
            result = report.verdict.get('result', '?')
            expected = report.verdict.get('expected')
            verdict = result.upper() + (' (as expected)' if expected == result == 'fail'
                                        else '')
            rows.append((report.namespace or '/', report.scenario or '?',
                         report.spec.path and report.spec.path.rsplit('/', 1)[-1] or
                         'invariants',
                         *(format_value(report.metrics.get(key)) for _, key in COLUMNS),
                         format_value(missed), verdict))
        header = ('robot', 'scenario', 'spec', *(h for h, _ in COLUMNS), 'missed', 'verdict')
        lines = [f'ismc_check {self.path}: a fleet of {len(self.reports)} robots', '']
        lines += text_table(header, rows).splitlines()
        for report in self.reports:
            for reason in report.verdict.get('reasons', []):
                lines.append(f'  {report.namespace}: {reason}')
            for note in report.notes:
                lines.append(f'  {report.namespace}: note: {note}')
        failed = [r.namespace for r in self.reports if not r.passed]
        lines += ['', f'verdict: {"FAIL" if failed else "PASS"} ('
                  f'{len(self.reports) - len(failed)} of {len(self.reports)} robots pass'
                  + (f'; failing: {", ".join(failed)}' if failed else '') + ')']
        return '\n'.join(lines)


def check_fleet(path: PathLike, spec: Union[None, PathLike, Spec] = None,
                namespaces: Optional[List[str]] = None) -> FleetReport:
    """
    Check every run of a fleet bag.

    :param path: the bag.
    :param spec: one spec for all robots; None: each robot's shipped spec (or invariants).
    :param namespaces: the robots to check (default: every run in the bag).
    :raises BagError: if the bag cannot be read or a robot's run lacks a required topic.
    :raises SpecError: if the spec cannot be used.
    """
    if isinstance(spec, (str, bytes)) or hasattr(spec, '__fspath__'):
        spec = load_spec(spec)  # once, and before any bag is read
    namespaces = run_namespaces(path) if namespaces is None else namespaces
    return FleetReport(str(path), [check_bag(path, spec, namespace=ns) for ns in namespaces])
