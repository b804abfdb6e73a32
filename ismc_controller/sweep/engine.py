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
``ismc_sweep SPEC.yaml --out DIR``: thousands to millions of closed-loop runs, on Dask.

The spec (:mod:`ismc_controller.sweep.spec`) names the axes; the sweep cuts its
scenarios into **chunks** of contiguous indices, and each chunk is one task: the batched
closed loop (:func:`ismc_controller.system.batch.simulate_batch`) over the chunk's
scenarios, then the verdict of every row against the spec's ``check`` (the rules of
``ismc_check``, :func:`ismc_controller.bag.check.rules.evaluate`, on the row's metrics).
A row of ``trajectory.kind: path`` is first placed on its path
(:func:`~ismc_controller.system.batch.place_on_paths`: its first pose, its duration) unless
the spec sets or ranges those columns itself, as ``ismc_run`` places a path scenario.

The engine is `Dask <https://docs.dask.org>`_ (``dask.distributed``):

* no flag: a ``LocalCluster`` of one single-threaded worker process per core, started and
  stopped by the sweep (nothing to start by hand); ``--workers N`` sizes it;
* ``--scheduler tcp://HOST:PORT``: an existing Dask cluster (``dask scheduler`` /
  ``dask worker``, or dask's SSH, Kubernetes and HPC deployments); chunks are shipped to the
  workers, results come back to this process, so the workers need the package installed
  but no shared file system;
* ``--scheduler synchronous``: in this process, no Dask (debugging, tests).

Output in DIR: ``chunks/`` (one Parquet file per finished chunk, written atomically: an
interrupted sweep run again with the same spec and DIR redoes only the missing chunks),
``results.parquet`` (one row per scenario, in index order: ``index``, ``part``, ``sample``,
every simulated parameter, every metric of :data:`~ismc_controller.core.metrics.METRIC_KEYS`,
``failed``, ``verdict``, ``failed_checks``), ``summary.json``, ``plots/`` and
``sweep.yaml`` / ``base_scenario.yaml`` (what was run).  Same spec and seed → the same table,
whatever the workers or chunk size: the scenarios depend on their index alone and the batch
computes each row from that row only (tested).

Memory: a worker holds one chunk; its size is the smaller of ``--chunk-size`` and
``--memory-budget`` / :data:`BYTES_PER_SCENARIO`.  This process holds the results of the
chunks in flight only, and merges the chunk files into ``results.parquet`` one at a time.

``ismc_sweep --replay DIR INDEX`` runs row INDEX as a full DDS lock-step run (``ismc_run`` on
the row's parameters, surface guard off as in the simulation) and compares its metrics with
the row's.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.bag.check import rules
from ismc_controller.core.metrics import DEFAULT_WINDOW, METRIC_KEYS
from ismc_controller.sweep.spec import column_name, scenario_columns, SweepSpec, SweepSpecError
from ismc_controller.system.batch import (complete_columns, parameter_columns, place_on_paths,
                                          scenario_from_row, simulate_batch)
from ismc_controller.system.scenarios import dump_scenario, load_scenario
import numpy as np

#: What one scenario of a chunk costs in memory at most (state, temporaries, its row) [bytes].
BYTES_PER_SCENARIO = 8 * 1024
DEFAULT_MEMORY_BUDGET_MB = 512
#: Chunk size bounds of the default (enough tasks to keep the workers busy, big batches).
MIN_CHUNK, MAX_CHUNK = 500, 10_000
#: How long a Dask scheduler named by ``--scheduler`` may take to answer [s].
SCHEDULER_TIMEOUT = 10.0
RESULTS = 'results.parquet'
SUMMARY = 'summary.json'
MANIFEST = 'manifest.json'
IDENTITY_COLUMNS = ('index', 'part', 'sample')
OUTCOME_COLUMNS = ('failed', 'verdict', 'failed_checks')


# --------------------------------------------------------------------------- one chunk
def _window(spec: SweepSpec) -> Optional[Tuple[float, float]]:
    window = tuple(spec.check.window)
    return None if window == tuple(DEFAULT_WINDOW) else window


def row_verdicts(spec: SweepSpec, table: Mapping[str, np.ndarray],
                 metrics: Mapping[str, np.ndarray], failed: np.ndarray
                 ) -> Tuple[List[str], List[str]]:
    """
    Check every row against the sweep's ``check`` spec with ``ismc_check``'s rules.

    A simulated row has no bag: the bag-level invariants (stamps, missed steps, guard) are
    skipped as for a bag without them; s(t0) = 0 holds by construction; NaN/Inf is the
    ``failed`` flag; the command limits are checked on max |v|, |w|.

    :param spec: the sweep.
    :param table: the complete parameter table of the rows.
    :param metrics: their metrics.
    :param failed: rows that stopped being finite.
    :return: the verdicts (``pass``/``fail``) and the names of the failed checks.
    """
    verdicts, reasons = [], []
    limits = type('Limits', (), {})
    for row in range(len(failed)):
        values = {key: (None if key != 'samples' and math.isnan(metrics[key][row])
                        else (int(metrics[key][row]) if key == 'samples'
                              else float(metrics[key][row])))
                  for key in METRIC_KEYS}
        controller = limits()
        controller.v_max = float(table['controller.v_max'][row])
        controller.w_max = float(table['controller.w_max'][row])
        evidence = rules.Evidence(
            run_mode='simulation', controller_mode=str(table['controller.mode'][row]),
            controller=controller, metrics=values,
            metrics_error='the run stopped being finite' if failed[row] else None,
            figures={'max_abs_command_v': values['max_abs_v'],
                     'max_abs_command_w': values['max_abs_w'],
                     'non_finite_values': int(failed[row])},
            surface_at_start=(0.0, 0.0))
        checks = rules.evaluate(spec.check, evidence)
        bad = [c.name for c in checks if c.ok is False]
        verdicts.append('fail' if bad else 'pass')
        reasons.append(','.join(dict.fromkeys(bad)))
    return verdicts, reasons


def run_chunk(spec: SweepSpec, start: int, stop: int) -> Dict[str, np.ndarray]:
    """
    Simulate and check the scenarios [start, stop) of a sweep (one task).

    :param spec: the sweep.
    :param start: the first index.
    :param stop: one past the last.
    :return: the rows as columns (see the module docstring for the names).
    """
    given = scenario_columns(spec, start, stop)
    identity = {key: given.pop(key) for key in IDENTITY_COLUMNS}
    table = complete_columns(given, n=stop - start, base=spec.base)
    # a path row starts on its path and lasts as long, unless the spec says otherwise
    table = place_on_paths(table, keep=given)
    result = simulate_batch(table, window=_window(spec))
    verdicts, reasons = row_verdicts(spec, table, result.metrics, result.failed)
    out: Dict[str, np.ndarray] = dict(identity)
    out.update(table)
    out.update(result.metrics)
    out['failed'] = result.failed
    out['verdict'] = np.array(verdicts, dtype=object)
    out['failed_checks'] = np.array(reasons, dtype=object)
    return out


def arrow_schema():
    """Return the pyarrow schema of a results table (the same for every chunk)."""
    import pyarrow as pa
    fields = [pa.field('index', pa.int64()), pa.field('part', pa.string()),
              pa.field('sample', pa.int64())]
    kinds = {float: pa.float64(), int: pa.int64(), str: pa.string(), bool: pa.bool_()}
    fields += [pa.field(c, kinds[s.value_type]) for c, s in parameter_columns().items()]
    fields += [pa.field(k, pa.int64() if k == 'samples' else pa.float64())
               for k in METRIC_KEYS]
    fields += [pa.field('failed', pa.bool_()), pa.field('verdict', pa.string()),
               pa.field('failed_checks', pa.string())]
    return pa.schema(fields)


def to_arrow(columns: Mapping[str, np.ndarray]):
    """Return a chunk's columns as a pyarrow table of :func:`arrow_schema` (NaN as null)."""
    import pyarrow as pa
    schema = arrow_schema()
    arrays = []
    for field in schema:
        values = columns[field.name]
        if pa.types.is_string(field.type):
            arrays.append(pa.array([str(v) for v in values.tolist()], type=field.type))
        elif pa.types.is_floating(field.type):
            values = np.asarray(values, dtype=float)  # NaN (never settles, ...) -> null
            arrays.append(pa.array(values, type=field.type, mask=np.isnan(values)))
        else:
            arrays.append(pa.array(np.asarray(values), type=field.type))
    return pa.Table.from_arrays(arrays, schema=schema)


# --------------------------------------------------------------------------- the plan
def chunk_size_for(total: int, workers: int, chunk_size: Optional[int],
                   memory_budget_mb: float) -> int:
    """
    Return the chunk size: the one asked for, or one that gives every worker ~2 chunks.

    :param total: the number of scenarios.
    :param workers: the number of workers.
    :param chunk_size: the size asked for, or None.
    :param memory_budget_mb: what one chunk may hold [MiB].
    :return: the size, never above the budget's.
    :raises ValueError: if the budget does not hold one scenario.
    """
    by_budget = int(memory_budget_mb * 1024 * 1024 // BYTES_PER_SCENARIO)
    if by_budget < 1:
        raise ValueError(f'a memory budget of {memory_budget_mb} MiB does not hold one scenario '
                         f'({BYTES_PER_SCENARIO} bytes)')
    if chunk_size is None:
        chunk_size = min(MAX_CHUNK, max(MIN_CHUNK, math.ceil(total / (2 * max(1, workers)))))
    return max(1, min(chunk_size, by_budget))


def chunk_ranges(total: int, size: int) -> List[Tuple[int, int]]:
    """Return the [start, stop) ranges of the chunks."""
    return [(start, min(start + size, total)) for start in range(0, total, size)]


def chunk_path(out: Path, start: int, stop: int) -> Path:
    """Return the file of a finished chunk."""
    return out / 'chunks' / f'chunk-{start:012d}-{stop:012d}.parquet'


def _write_chunk(out: Path, start: int, stop: int, columns: Mapping[str, np.ndarray]) -> None:
    import pyarrow.parquet as pq
    path = chunk_path(out, start, stop)
    temporary = path.with_suffix('.tmp')
    pq.write_table(to_arrow(columns), temporary)
    os.replace(temporary, path)  # atomic: a chunk file is whole or absent


class Progress:
    """A progress line: scenarios done, scenarios/s of this session, the time left."""

    def __init__(self, total: int, done: int, stream=None, enabled: bool = True) -> None:
        """Start counting (``done``: finished before this session)."""
        self.total, self.done, self.start_done = total, done, done
        self.started = time.monotonic()
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.last_print = 0.0
        self.printed = -1
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()

    def rate(self) -> float:
        """Return scenarios/s of this session."""
        elapsed = time.monotonic() - self.started
        return (self.done - self.start_done) / elapsed if elapsed > 0 else 0.0

    def update(self, count: int, final: bool = False) -> None:
        """Count ``count`` more scenarios and redraw (at most twice a second off a tty)."""
        self.done += count
        if not self.enabled:
            return
        now = time.monotonic()
        if final and self.printed == self.done:
            if self.tty:
                self.stream.write('\n')
            return
        if not final and not self.tty and now - self.last_print < 2.0 \
                and self.done < self.total:
            return
        self.last_print = now
        self.printed = self.done
        rate = self.rate()
        left = (self.total - self.done) / rate if rate > 0 else float('inf')
        width = 30
        filled = int(width * self.done / self.total) if self.total else width
        eta = f'{left:5.0f} s left' if math.isfinite(left) else '    ? s left'
        line = (f'[{"#" * filled}{"." * (width - filled)}] {self.done}/{self.total} scenarios  '
                f'{rate:8.1f} scenarios/s  {eta}')
        self.stream.write(('\r' + line) if self.tty else line + '\n')
        if self.tty and (final or self.done >= self.total):
            self.stream.write('\n')
        self.stream.flush()


# --------------------------------------------------------------------------- the engine
@dataclasses.dataclass
class Engine:
    """Where the chunks run: ``synchronous``, a LocalCluster, or a scheduler address."""

    kind: str
    workers: int
    address: Optional[str] = None
    client: Any = None
    cluster: Any = None

    def close(self) -> None:
        """Stop what this sweep started (a LocalCluster), disconnect from a scheduler."""
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def start_engine(scheduler: Optional[str], workers: Optional[int]) -> Engine:
    """
    Connect to (or start) the engine.

    :param scheduler: None (a LocalCluster), ``synchronous``, or ``tcp://HOST:PORT``.
    :param workers: LocalCluster size (default: the cores).
    :return: the engine.
    :raises RuntimeError: if the scheduler cannot be reached.
    """
    if scheduler == 'synchronous':
        return Engine('synchronous', 1)
    import logging
    from dask.distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout=f'{SCHEDULER_TIMEOUT:g}s')
        except (OSError, TimeoutError) as error:
            raise RuntimeError(f'cannot reach the Dask scheduler at {scheduler}: {error}') \
                from None
        count = len(client.scheduler_info().get('workers', {}))
        return Engine('cluster', max(1, count), address=scheduler, client=client)
    count = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True,
                           host='127.0.0.1', dashboard_address=None,
                           silence_logs=logging.ERROR)
    return Engine('local', count, address=cluster.scheduler_address, client=Client(cluster),
                  cluster=cluster)


def _results_synchronous(spec: SweepSpec, todo: Sequence[Tuple[int, int]]
                         ) -> Iterator[Tuple[Tuple[int, int], Dict[str, np.ndarray]]]:
    for start, stop in todo:
        yield (start, stop), run_chunk(spec, start, stop)


def _results_dask(engine: Engine, spec: SweepSpec, todo: Sequence[Tuple[int, int]]
                  ) -> Iterator[Tuple[Tuple[int, int], Dict[str, np.ndarray]]]:
    from dask.distributed import as_completed
    client = engine.client
    [shared] = client.scatter([spec], broadcast=True)
    pending = list(todo)
    in_flight = 2 * engine.workers  # bounded: results of only this many chunks are held
    futures = {}

    def submit():
        start, stop = pending.pop(0)
        key = f'ismc-chunk-{spec.digest[:12]}-{start}-{stop}-{time.time_ns()}'
        future = client.submit(run_chunk, shared, start, stop, pure=False, key=key)
        futures[future.key] = (start, stop)
        return future

    queue = as_completed([submit() for _ in range(min(in_flight, len(pending)))])
    for future in queue:
        span = futures.pop(future.key)
        result = future.result()
        future.release()
        if pending:
            queue.add(submit())
        yield span, result


def _manifest(out: Path, spec: SweepSpec, size: int, chunk_given: bool) -> int:
    """Check or write the manifest; return the chunk size to use (a resume keeps its own)."""
    path = out / MANIFEST
    mine = {'spec': spec.name, 'spec_sha256': spec.digest, 'scenarios': spec.size,
            'chunk_size': size}
    if path.is_file():
        theirs = json.loads(path.read_text(encoding='utf-8'))
        if theirs.get('spec_sha256') != spec.digest or theirs.get('scenarios') != spec.size:
            raise SweepSpecError(f'{out} holds another sweep ({theirs.get("spec")}, '
                                 f'{theirs.get("scenarios")} scenarios): use a new --out, or '
                                 'remove the directory')
        if chunk_given and theirs['chunk_size'] != size:
            raise SweepSpecError(f'{out} was started with --chunk-size '
                                 f'{theirs["chunk_size"]}: resume with that size (or none)')
        return int(theirs['chunk_size'])
    path.write_text(json.dumps(mine, indent=2) + '\n', encoding='utf-8')
    return size


def run_sweep(spec: SweepSpec, out: Path, *, scheduler: Optional[str] = None,
              workers: Optional[int] = None, chunk_size: Optional[int] = None,
              memory_budget_mb: float = DEFAULT_MEMORY_BUDGET_MB, plots: bool = True,
              progress: bool = True, stream=None) -> Dict[str, Any]:
    """
    Run (or resume) a sweep into ``out``.

    :param spec: the sweep.
    :param out: the output directory.
    :param scheduler: None (LocalCluster), ``synchronous``, or a Dask scheduler address.
    :param workers: LocalCluster size.
    :param chunk_size: scenarios per chunk (default: see :func:`chunk_size_for`).
    :param memory_budget_mb: what one chunk may hold [MiB].
    :param plots: write the plots.
    :param progress: show the progress line.
    :param stream: where the progress goes (default stderr).
    :return: the summary (also written to ``summary.json``).
    """
    out = Path(out)
    (out / 'chunks').mkdir(parents=True, exist_ok=True)
    (out / 'sweep.yaml').write_text(spec.text, encoding='utf-8')
    dump_scenario(spec.base, out / 'base_scenario.yaml')
    engine = start_engine(scheduler, workers)
    try:
        size = chunk_size_for(spec.size, engine.workers, chunk_size, memory_budget_mb)
        size = _manifest(out, spec, size, chunk_size is not None)
        ranges = chunk_ranges(spec.size, size)
        todo = [r for r in ranges if not chunk_path(out, *r).is_file()]
        done_before = spec.size - sum(stop - start for start, stop in todo)
        bar = Progress(spec.size, done_before, stream=stream, enabled=progress)
        started = time.monotonic()
        results = (_results_synchronous(spec, todo) if engine.kind == 'synchronous'
                   else _results_dask(engine, spec, todo))
        for (start, stop), columns in results:
            _write_chunk(out, start, stop, columns)
            bar.update(stop - start)
        bar.update(0, final=True)
        elapsed = time.monotonic() - started
    finally:
        engine.close()
    merge_chunks(out, ranges)
    summary = summarize(spec, out, {
        'kind': engine.kind, 'workers': engine.workers,
        'scheduler': engine.address if engine.kind == 'cluster' else None,
        'chunk_size': size, 'chunks': len(ranges), 'chunks_run': len(todo),
        'chunks_resumed': len(ranges) - len(todo), 'wall_time_s': round(elapsed, 3),
        'scenarios_per_s': round((spec.size - done_before) / elapsed, 1) if elapsed > 0
        and todo else None})
    if plots:
        summary['plots'] = write_plots(spec, out, summary)
    (out / SUMMARY).write_text(json.dumps(summary, indent=2) + '\n', encoding='utf-8')
    return summary


def merge_chunks(out: Path, ranges: Sequence[Tuple[int, int]]) -> Path:
    """Write ``results.parquet`` from the chunk files, in index order, one chunk at a time."""
    import pyarrow.parquet as pq
    path = out / RESULTS
    temporary = path.with_suffix('.tmp')
    with pq.ParquetWriter(temporary, arrow_schema()) as writer:
        for start, stop in ranges:
            writer.write_table(pq.read_table(chunk_path(out, start, stop)))
    os.replace(temporary, path)
    return path


# --------------------------------------------------------------------------- the summary
def _statistics(values: np.ndarray) -> Dict[str, Any]:
    finite = values[np.isfinite(values)]
    stats: Dict[str, Any] = {'count': int(finite.size), 'null': int(values.size - finite.size)}
    if finite.size:
        quantiles = np.quantile(finite, [0.05, 0.5, 0.95])
        stats.update({'mean': float(finite.mean()), 'min': float(finite.min()),
                      'p05': float(quantiles[0]), 'p50': float(quantiles[1]),
                      'p95': float(quantiles[2]), 'max': float(finite.max())})
    return stats


def heatmap_grid(table, part: Optional[str], x: str, y: str, metric: str
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Reduce a results table to a grid over two axes.

    :param table: the results (pyarrow table).
    :param part: only this part's rows, or all.
    :param x: the x column.
    :param y: the y column.
    :param metric: a metric, or ``pass``.
    :return: x values, y values, the metric's mean per cell (NaN-aware) and the pass fraction
        per cell, the last two (len(y), len(x)).
    """
    parts = table.column('part').to_numpy(zero_copy_only=False)
    rows = np.ones(len(parts), dtype=bool) if part is None else parts == part
    xs = table.column(x).to_numpy()[rows]
    ys = table.column(y).to_numpy()[rows]
    passed = table.column('verdict').to_numpy(zero_copy_only=False)[rows] == 'pass'
    values = passed.astype(float) if metric == 'pass' else \
        table.column(metric).to_numpy(zero_copy_only=False).astype(float)[rows]
    x_values, x_index = np.unique(xs, return_inverse=True)
    y_values, y_index = np.unique(ys, return_inverse=True)
    shape = (y_values.size, x_values.size)
    total, count, passes, rows_in = (np.zeros(shape) for _ in range(4))
    finite = np.isfinite(values)
    np.add.at(total, (y_index[finite], x_index[finite]), values[finite])
    np.add.at(count, (y_index[finite], x_index[finite]), 1.0)
    np.add.at(passes, (y_index, x_index), passed.astype(float))
    np.add.at(rows_in, (y_index, x_index), 1.0)
    with np.errstate(invalid='ignore', divide='ignore'):
        return x_values, y_values, total / count, passes / rows_in


def boundary_of(x_values: np.ndarray, y_values: np.ndarray,
                pass_fraction: np.ndarray) -> List[Optional[float]]:
    """
    Return, for each x, the smallest y from which every larger y passes (pass fraction ≥ ½).

    :param x_values: the x grid.
    :param y_values: the y grid (increasing).
    :param pass_fraction: (len(y), len(x)).
    :return: per x, the boundary y, or None when the largest y fails too.
    """
    out: List[Optional[float]] = []
    for column in range(x_values.size):
        holds = pass_fraction[:, column] >= 0.5
        if not holds[-1]:
            out.append(None)
            continue
        first = y_values.size - 1
        while first > 0 and holds[first - 1]:
            first -= 1
        out.append(float(y_values[first]))
    return out


def summarize(spec: SweepSpec, out: Path, engine: Mapping[str, Any]) -> Dict[str, Any]:
    """Compute ``summary.json`` from ``results.parquet``."""
    import pyarrow.parquet as pq
    table = pq.read_table(out / RESULTS)
    verdicts = table.column('verdict').to_numpy(zero_copy_only=False)
    parts = table.column('part').to_numpy(zero_copy_only=False)
    summary: Dict[str, Any] = {
        'spec': spec.name, 'description': spec.description, 'seed': spec.seed,
        'scenarios': table.num_rows, 'axes': spec.axis_columns,
        'check': spec.check.path or 'inline', 'engine': dict(engine),
        'pass_fraction': float(np.mean(verdicts == 'pass')) if table.num_rows else None,
        'failed_to_finish': int(np.sum(table.column('failed').to_numpy(zero_copy_only=False))),
        'parts': {},
        'metrics': {},
    }
    for part in spec.parts:
        rows = parts == part.name
        summary['parts'][part.name] = {
            'scenarios': int(rows.sum()),
            'pass_fraction': float(np.mean(verdicts[rows] == 'pass')) if rows.any() else None}
    for key in METRIC_KEYS:
        if key != 'samples':
            summary['metrics'][key] = _statistics(
                table.column(key).to_numpy(zero_copy_only=False).astype(float))
    summary['heatmaps'] = []
    for entry in spec.plots.get('heatmaps', []) or []:
        x, y = column_name(str(entry['x'])), column_name(str(entry['y']))
        xv, yv, _, fraction = heatmap_grid(table, entry.get('part'), x, y, entry['metric'])
        item = {'part': entry.get('part'), 'x': x, 'y': y, 'metric': entry['metric']}
        if entry.get('boundary'):
            item['boundary'] = [[float(a), b] for a, b in zip(xv, boundary_of(xv, yv, fraction))]
        summary['heatmaps'].append(item)
    return summary


# --------------------------------------------------------------------------- the plots
def write_plots(spec: SweepSpec, out: Path, summary: Mapping[str, Any]) -> List[str]:
    """
    Write the metric distributions and the heat maps of the spec's ``plots``.

    :return: the files written (relative to ``out``).
    """
    import pyarrow.parquet as pq
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    table = pq.read_table(out / RESULTS)
    directory = out / 'plots'
    directory.mkdir(exist_ok=True)
    written = []
    parts = table.column('part').to_numpy(zero_copy_only=False)
    for metric in spec.plots.get('distributions', []) or []:
        figure = Figure(figsize=(6.5, 3.8), dpi=120, layout='constrained')
        FigureCanvasAgg(figure)
        axes = figure.subplots()
        values = table.column(metric).to_numpy(zero_copy_only=False).astype(float)
        for part in spec.parts:
            chosen = values[(parts == part.name) & np.isfinite(values)]
            if chosen.size:
                axes.hist(chosen, bins=min(60, max(10, int(math.sqrt(chosen.size)))),
                          alpha=0.6, label=part.name)
        axes.set_xlabel(metric)
        axes.set_ylabel('scenarios')
        axes.set_title(f'{spec.name}: {metric} ({table.num_rows} scenarios)')
        if len(spec.parts) > 1:
            axes.legend()
        name = f'distribution_{metric}.png'
        figure.savefig(directory / name, format='png')
        written.append(f'plots/{name}')
    for index, entry in enumerate(spec.plots.get('heatmaps', []) or []):
        x, y = column_name(str(entry['x'])), column_name(str(entry['y']))
        xv, yv, mean, fraction = heatmap_grid(table, entry.get('part'), x, y, entry['metric'])
        figure = Figure(figsize=(6.5, 5.0), dpi=120, layout='constrained')
        FigureCanvasAgg(figure)
        axes = figure.subplots()
        image = axes.pcolormesh(xv, yv, mean, shading='nearest', cmap='viridis')
        figure.colorbar(image, ax=axes, label=entry['metric'])
        if xv.size > 1 and yv.size > 1 and np.nanmin(fraction) < 0.5 < np.nanmax(fraction):
            axes.contour(xv, yv, fraction, levels=[0.5], colors='white', linewidths=1.5)
        boundary = summary['heatmaps'][index].get('boundary')
        if boundary:
            bx = [b[0] for b in boundary if b[1] is not None]
            by = [b[1] for b in boundary if b[1] is not None]
            axes.plot(bx, by, 'w.', label='found: smallest passing y')
        for line in entry.get('lines', []) or []:
            slope, intercept = float(line.get('slope', 1.0)), float(line.get('intercept', 0.0))
            axes.plot(xv, intercept + slope * xv, linestyle='--', linewidth=1.2,
                      label=str(line.get('label', f'y = {slope:g} x')))
        axes.set_xlim(xv.min(), xv.max())
        axes.set_ylim(yv.min(), yv.max())
        axes.set_xlabel(x)
        axes.set_ylabel(y)
        part = entry.get('part')
        axes.set_title(f'{spec.name}{" / " + part if part else ""}: {entry["metric"]} '
                       '(white: verdict boundary)')
        if boundary or entry.get('lines'):
            axes.legend(loc='upper left', fontsize=8)
        name = entry.get('file') or \
            f'heatmap_{entry["metric"]}_{x.split(".")[-1]}_{y.split(".")[-1]}' \
            f'{"_" + part if part else ""}.png'
        figure.savefig(directory / name, format='png')
        written.append(f'plots/{name}')
    return written


# --------------------------------------------------------------------------- replay
def row_scenario(out: Path, index: int):
    """
    Return the scenario of row ``index`` of a finished sweep, for a DDS run.

    The controller node's sliding-loss guard is switched off: the batch simulates the law
    without it, and a row that loses sliding would otherwise be stopped by it.

    :param out: the sweep directory.
    :param index: the row's index.
    :return: (scenario, row as a dict).
    :raises SweepSpecError: if there is no such row.
    """
    import pyarrow.compute as pc
    import pyarrow.parquet as pq
    table = pq.read_table(Path(out) / RESULTS)
    rows = table.filter(pc.equal(table.column('index'), index)).to_pylist()
    if not rows:
        raise SweepSpecError(f'{out}: no row with index {index} (0 … {table.num_rows - 1})')
    row = rows[0]
    base = load_scenario(str(Path(out) / 'base_scenario.yaml'))
    scenario = scenario_from_row(row, base=base, name=f'sweep_row_{index}',
                                 description=f'row {index} of the sweep in {out}')
    scenario = scenario.replace(controller_node={'surface_guard': 0.0})
    return scenario, row
