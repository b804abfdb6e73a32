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
The shoot-out's runs: tune every law on the tuning set, then run every law on the test set.

One **task** is one closed-loop run (:func:`ismc_controller.system.law_simulation.simulate_law`)
of one law with one parameter set on one case; :func:`run_task` turns it into one table row
(the case's columns, the law, ``variant``, the parameters as JSON, and every figure of
:data:`~ismc_controller.shootout.metrics.METRICS`).  The tasks go through a ``mapper``
(``mapper(function, tasks) -> results in order``): the built-in :func:`serial_map`, or the
Dask client of the sweep engine (:func:`ismc_controller.sweep.engine.start_engine`, wired by
``ismc_controller.tools.shootout``), so the same tasks run in this process, on a
LocalCluster or on a cluster.

1. **Tuning**: every grid point of :func:`~ismc_controller.shootout.tuning.grids` on every
   tuning case; per law the point of the lowest score (:func:`~ismc_controller.shootout.
   tuning.score`) is its tuned set.
2. **Test**: every law on every test case twice, ``variant`` ``default`` (its own defaults,
   for ISMC and Kanayama the scenario's controller table) and ``tuned``.  Where the tuned
   table equals the default one in a case the tuned row is the default row relabelled
   (``tuned_is_default``: the same run; its timing columns are the default run's).

Seeds: the case's seed is the law's (MPPI) and the noise's; a task's result depends on the
task alone, so two runs of the shoot-out give the same table except the timing columns
(:data:`~ismc_controller.shootout.metrics.TIMING_COLUMNS`) whatever the mapper.

Outputs (:func:`write_outputs`): ``results.parquet`` (one row per run), ``summary.json``
(per law × condition × rate × variant the mean of each figure over the scenarios and seeds,
and the success rate; the tuned gains and their scores; the commit) and ``plots/``.

ROS-free: numpy, pyarrow (the table), matplotlib (the plots, imported when plotting).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.core.peer_laws import LAWS
from ismc_controller.shootout import tuning
from ismc_controller.shootout.conditions import Case, test_cases, transient, tuning_cases
from ismc_controller.shootout.metrics import METRICS, run_metrics, TIMING_COLUMNS
from ismc_controller.system.law_simulation import law_params, simulate_law

#: MPPI's batch in the quick pass (Nav2's 1000 elsewhere); flagged in the table.
QUICK_MPPI_BATCH = 200
RESULTS = 'results.parquet'
SUMMARY = 'summary.json'
#: The table's leading columns (then :data:`METRICS`, ``wall_s``, ``cpu_s``).
CASE_COLUMNS = ('law', 'variant', 'condition', 'scenario', 'odom_rate', 'seed', 'duration',
                'params', 'mppi_batch', 'reduced_batch', 'tuned_is_default')
#: The figures the summary and the page headline (the plots too).
HEADLINE = ('success', 'cross_track_rms', 'cross_track_max', 'heading_rms',
            'along_track_rms', 'goal_error', 'time_to_goal', 'tv_w', 'jerk_w_rms',
            'chatter_v', 'chatter_w', 'step_us_mean', 'step_us_p99')

Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], List[Any]]


@dataclasses.dataclass(frozen=True)
class RunTask:
    """One run: a law, its parameter overrides, a case (picklable, for Dask)."""

    law: str
    variant: str                                # default, tuned, or grid (tuning)
    case: Case
    params: Tuple[Tuple[str, Any], ...] = ()    # overrides, sorted by name
    mppi_batch: Optional[int] = None            # a reduced batch (quick pass), or None

    def overrides(self) -> Dict[str, Any]:
        """Return the parameter overrides, with the reduced batch for MPPI."""
        values = dict(self.params)
        if self.law == 'mppi' and self.mppi_batch is not None:
            values['batch_size'] = int(self.mppi_batch)
        return values


def serial_map(function: Callable[[Any], Any], items: Sequence[Any]) -> List[Any]:
    """Map in this process, in order (the mapper of tests and ``--scheduler synchronous``)."""
    return [function(item) for item in items]


def run_task(task: RunTask) -> Dict[str, Any]:
    """
    Run one task and return its table row.

    :param task: the task.
    :return: the case's columns, the law's, every metric, ``wall_s`` and ``cpu_s`` (the
        run's wall-clock and process CPU time [s]).
    """
    start, cpu = time.perf_counter(), time.process_time()
    scenario, faults = task.case.build()
    run = simulate_law(scenario, task.law, task.overrides(), seed=task.case.seed,
                       faults=faults)
    figures = run_metrics(run, transient(task.case, scenario.plant.duration))
    batch = run.params.batch_size if task.law == 'mppi' else 0
    row: Dict[str, Any] = {
        'law': task.law, 'variant': task.variant, 'condition': task.case.condition,
        'scenario': task.case.scenario, 'odom_rate': float(task.case.odom_rate),
        'seed': int(task.case.seed), 'duration': float(scenario.plant.duration),
        'params': json.dumps(dict(task.params), sort_keys=True),
        'mppi_batch': int(batch),
        'reduced_batch': bool(task.law == 'mppi' and task.mppi_batch is not None),
        'tuned_is_default': False}
    row.update(figures)
    row['wall_s'] = time.perf_counter() - start
    row['cpu_s'] = time.process_time() - cpu
    return row


def _sorted_params(point: Mapping[str, Any]) -> Tuple[Tuple[str, Any], ...]:
    return tuple(sorted(point.items()))


def tune(laws: Sequence[str], cases: Sequence[Case], mapper: Mapper,
         mppi_batch: Optional[int] = None,
         grid: Optional[Mapping[str, List[Dict[str, Any]]]] = None) -> Dict[str, Any]:
    """
    Tune every law on the tuning cases (module docstring, step 1).

    :param laws: the laws.
    :param cases: the tuning cases.
    :param mapper: where the runs go.
    :param mppi_batch: MPPI's reduced batch, or None.
    :param grid: law → grid points (default :func:`~ismc_controller.shootout.tuning.grids`).
    :return: law → {'grid', 'scores', 'chosen', 'chosen_index', 'default_score'}.
    """
    grid = dict(grid) if grid is not None else tuning.grids()
    tasks = [RunTask(law, 'grid', case, _sorted_params(point), mppi_batch)
             for law in laws for point in grid[law] for case in cases]
    rows = mapper(run_task, tasks)
    out: Dict[str, Any] = {}
    index = 0
    for law in laws:
        scores = []
        for _ in grid[law]:
            scores.append(tuning.score(rows[index:index + len(cases)]))
            index += len(cases)
        best = tuning.choose(grid[law], scores)
        out[law] = {'grid': [dict(point) for point in grid[law]],
                    'scores': [_finite(value) for value in scores],
                    'chosen_index': best, 'chosen': dict(grid[law][best]),
                    'score': _finite(scores[best])}
    return out


def _finite(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def test_rows(laws: Sequence[str], cases: Sequence[Case], tuned: Mapping[str, Any],
              mapper: Mapper, mppi_batch: Optional[int] = None) -> List[Dict[str, Any]]:
    """
    Run every law on every test case with its defaults and its tuned set (step 2).

    :param laws: the laws.
    :param cases: the test cases.
    :param tuned: :func:`tune`'s result (``chosen`` is read).
    :param mapper: where the runs go.
    :param mppi_batch: MPPI's reduced batch, or None.
    :return: the rows, case by case, law by law, default before tuned.
    """
    tasks, copies = [], []
    for case in cases:
        for law in laws:
            tasks.append(RunTask(law, 'default', case, (), mppi_batch))
            chosen = tuned[law]['chosen']
            scenario = case.build()[0]
            same = law_params(law, scenario) == law_params(law, scenario, chosen)
            copies.append(same)
            if not same:
                tasks.append(RunTask(law, 'tuned', case, _sorted_params(chosen), mppi_batch))
    results = iter(mapper(run_task, tasks))
    rows = []
    for same in copies:
        default = next(results)
        rows.append(default)
        if same:
            tuned_row = dict(default, variant='tuned', tuned_is_default=True)
        else:
            tuned_row = next(results)
        rows.append(tuned_row)
    return rows


def condition_key(row: Mapping[str, Any]) -> str:
    """Return the summary's key of a row's condition and rate: ``matched_sine@200Hz``."""
    return f'{row["condition"]}@{float(row["odom_rate"]):g}Hz'


def aggregate(rows: Sequence[Mapping[str, Any]]) -> Dict[str, Any]:
    """
    Return law → condition@rate → variant → metric → mean over the runs (and ``runs``).

    :param rows: the table's rows.
    :return: the nested means (NaN figures skipped; None when no run has one).
    """
    groups: Dict[Tuple[str, str, str], List[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row['law'], condition_key(row), row['variant']), []).append(row)
    out: Dict[str, Any] = {}
    for (law, key, variant), members in sorted(groups.items()):
        figures: Dict[str, Any] = {'runs': len(members)}
        for metric in METRICS:
            values = [float(member[metric]) for member in members
                      if not math.isnan(float(member[metric]))]
            figures[metric] = (sum(values) / len(values)) if values else None
            if figures[metric] is not None and not math.isfinite(figures[metric]):
                figures[metric] = None
        out.setdefault(law, {}).setdefault(key, {})[variant] = figures
    return out


def run_shootout(out: Path, *, quick: bool, mapper: Mapper = serial_map,
                 laws: Sequence[str] = tuple(LAWS), cases: Optional[Sequence[Case]] = None,
                 tuning_set: Optional[Sequence[Case]] = None,
                 grid: Optional[Mapping[str, List[Dict[str, Any]]]] = None,
                 mppi_batch: Optional[int] = None, commit: str = 'unknown',
                 engine: Optional[Mapping[str, Any]] = None,
                 log: Callable[[str], None] = lambda text: None) -> Dict[str, Any]:
    """
    Tune, run and write the shoot-out (module docstring).

    :param out: the output directory (created).
    :param quick: the quick pass (shorter cases, MPPI's batch :data:`QUICK_MPPI_BATCH`
        unless ``mppi_batch`` says otherwise).
    :param mapper: where the runs go.
    :param laws: the laws (default all five).
    :param cases: the test cases (default :func:`~ismc_controller.shootout.conditions.
        test_cases`).
    :param tuning_set: the tuning cases (default :func:`~ismc_controller.shootout.
        conditions.tuning_cases`).
    :param grid: the tuning grids (default :func:`~ismc_controller.shootout.tuning.grids`).
    :param mppi_batch: MPPI's batch; None: Nav2's (full) or the quick one.
    :param commit: the commit the table is stamped with.
    :param engine: what ran it (kind, workers), for the summary.
    :param log: progress lines (default: none).
    :return: the summary.
    """
    started = time.perf_counter()
    if mppi_batch is None and quick:
        mppi_batch = QUICK_MPPI_BATCH
    cases = list(cases) if cases is not None else test_cases(quick)
    tuning_set = list(tuning_set) if tuning_set is not None else tuning_cases(quick)
    log(f'tuning: {len(laws)} laws on {len(tuning_set)} tuning cases')
    tuned = tune(laws, tuning_set, mapper, mppi_batch, grid)
    tuning_wall = time.perf_counter() - started
    log(f'tuned in {tuning_wall:.1f} s: ' + '; '.join(
        f'{law} {tuned[law]["chosen"]}' for law in laws))
    log(f'test set: {len(cases)} cases x {len(laws)} laws x (default, tuned)')
    rows = test_rows(laws, cases, tuned, mapper, mppi_batch)
    log(f'test set done in {time.perf_counter() - started - tuning_wall:.1f} s')
    summary = {
        'commit': commit, 'quick': bool(quick), 'laws': list(laws),
        'mppi_batch': mppi_batch if mppi_batch is not None else 'nav2 default',
        'runs': len(rows), 'tuning_runs': sum(len(tuned[law]['grid']) for law in laws)
        * len(tuning_set),
        'tuning_cases': [dataclasses.asdict(case) for case in tuning_set],
        'tuning_score': 'mean(cross_track_rms) + 0.1*mean(heading_rms) + 1.0*(1 - success)',
        'tuned': tuned, 'aggregates': aggregate(rows),
        'wall_s': {'tuning': tuning_wall, 'total': time.perf_counter() - started},
        'cpu_s_test_runs': sum(row['cpu_s'] for row in rows if not row['tuned_is_default']),
        'engine': dict(engine or {'kind': 'serial'}),
        'timing_columns': list(TIMING_COLUMNS),
    }
    write_outputs(out, rows, summary)
    return summary


def write_outputs(out: Path, rows: Sequence[Mapping[str, Any]],
                  summary: Mapping[str, Any]) -> None:
    """
    Write ``results.parquet`` and ``summary.json`` into ``out``.

    :param out: the directory (created).
    :param rows: one per run.
    :param summary: the summary.
    """
    import pyarrow as pa  # noqa: PLC0415 - the table's writer, only when writing
    import pyarrow.parquet as pq  # noqa: PLC0415
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    columns = list(CASE_COLUMNS) + list(METRICS) + ['wall_s', 'cpu_s']
    kinds = {'law': pa.string(), 'variant': pa.string(), 'condition': pa.string(),
             'scenario': pa.string(), 'params': pa.string(), 'seed': pa.int64(),
             'mppi_batch': pa.int64(), 'reduced_batch': pa.bool_(),
             'tuned_is_default': pa.bool_()}
    schema = pa.schema([pa.field(name, kinds.get(name, pa.float64())) for name in columns])
    table = pa.Table.from_pylist([{key: row[key] for key in columns} for row in rows],
                                 schema=schema)
    pq.write_table(table, out / RESULTS)
    (out / SUMMARY).write_text(json.dumps(summary, indent=2, sort_keys=True, allow_nan=False,
                                          default=_json_default) + '\n', encoding='utf-8')


def _json_default(value: Any) -> Any:
    if hasattr(value, 'item'):
        return value.item()
    raise TypeError(f'not JSON serialisable: {value!r}')
