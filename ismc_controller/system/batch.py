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
The closed loop of :mod:`~ismc_controller.system.simulation`, vectorized over N scenarios.

A batch is a **parameter table**: one column per simulated parameter, named
``<table>.<field>`` after the :class:`~ismc_controller.system.scenarios.Scenario` tables
(:data:`SIMULATED_TABLES`: ``controller.m1``, ``plant.odom_rate``,
``disturbance.p1_sine_amplitude``, ``trajectory.radius`` …), each an array of shape (N,)
(strings for ``controller.mode``, ``disturbance.mode``, ``trajectory.kind`` and
``trajectory.path_file``).
:func:`simulate_batch` runs them all and returns every metric of
:mod:`ismc_controller.core.metrics` as an (N,) array.

Same discrete-time semantics as :func:`~ismc_controller.system.simulation.simulate`, step for
step: t_k = seconds(k·T) with T = round(10⁹/rate) ns, the measured pose and reference through
the quaternion round trip, the law stepped with dt = T, the plant integrated over [t_k,
t_{k+1}] by RK4 with the command held.  Scenarios of different timing (rate, duration,
integration step) are grouped and each group runs as one batch (t is then one float per step,
shared by the group).  A reference trajectory the same for the whole group is sampled once by
the scalar :class:`~ismc_controller.core.trajectories.Trajectory` itself (bit-identical to the
scalar loop's); otherwise vectorized (:func:`~ismc_controller.core.batch.sample_trajectories`).

Equivalence with the scalar loop (the reference; ``test/test_batch.py``): for N = 1 the series
equal the scalar ones to 1e-9 with the nominal law and with ISMC with φ > 0; with the pure relay
(φ = 0) the path is chaotic in the last bits (see :mod:`ismc_controller.core.batch`) and the
metrics agree (RMS within 5 %).  A scenario whose state or law stops being finite is reported
in ``failed`` with NaN metrics (the scalar loop raises instead).

Paths
-----
A row of ``trajectory.kind: path`` follows the file ``trajectory.path_file`` timed under its
``trajectory.path_*`` limits.  The trajectory of each distinct (file, limits) combination of
the table is built once (:func:`path_references`), by the builder the scalar loop calls
(:func:`~ismc_controller.system.references.build_trajectory`), and sampled once per step by
its own scalar ``sample(t)``; that sample, and its heading through the scalar quaternion
round trip, is written into the rows that follow it.  So a path row sees, bit for bit, the
reference the scalar loop sees (the analytic rows are untouched, sampled as before).  No
vectorised sampler is needed: the rows of a timing group share t, so a path costs one sample
per step (6–17 µs, :mod:`~ismc_controller.core.path_timing`) whatever the number of its rows;
the cost grows with the number of distinct paths in a group, not with N.

``trajectory.path_file`` is a string column but not a coded one: the codes of
:data:`CODED_COLUMNS` are a fixed vocabulary the core computes with (``np.where`` on a mode
code), while file names are an open set the core never sees — the core gets the kind code
``path`` and the caller fills those rows (:func:`~ismc_controller.core.batch.
sample_trajectories`).  The name stays a string in the table (and in a sweep's Parquet file),
so a row replays as its scenario (:func:`scenario_from_row`) without a code book.

A path that cannot be built (file not found, unreadable, not timeable) is refused before the
run, naming the file and the rows (:class:`~ismc_controller.core.parameters.ParameterError`),
as the scalar loop raises on it.

Where a path run starts: :func:`simulate_batch` simulates the table as given, as
:func:`~ismc_controller.system.simulation.simulate` simulates its scenario;
:func:`place_on_paths` is the table's :func:`~ismc_controller.system.scenarios.place_on_path`
(the plant at the path's first pose heading along it, the run as long as the path and its
goal tail), taking
its values from that function itself (one source for where a path run starts), which a
sweep applies to its path rows as ``ismc_run`` does to a parameters file of kind path.  A
path row's duration is then its path's, so rows of different speed limits fall into
different timing groups: a grid of a few limits keeps the groups few; a random limit makes a
group per row (correct, but no faster than the scalar loop).

No goal checker: the batch tracks a path row's reference to the end of the row's duration
(the reference at rest at the goal over the goal tail), as the scalar loop does with
``path_following`` off.  The controller's supervision (:mod:`~ismc_controller.core.
path_supervisor`: the zero command held at the goal, the aborts) is not vectorised; a sweep's
figures are those of tracking, and a row replayed through ``ismc_run`` holds zero at its goal
where the batch does not (its figures then differ over the tail only).

A sampled disturbance (``disturbance_series`` of :func:`simulate_batch`: sample times and
(p1, p2, p3)) replaces the table's profile for every row: the same p(t), linear between the
samples (:class:`~sim_plant.batch.SampledDisturbance`) — a disturbance estimated from a bag,
replayed under other gains (:mod:`ismc_controller.bag.check.advise`).

A row with ``controller.gain_adaptation`` on is refused (:data:`ADAPTATION_REFUSED`): the
batched law keeps M1, M2 fixed, and a batch must not silently run another law than the scalar
loop would.

Memory: O(N) for the state and the metrics; the series only with ``record=True`` (tests).

ROS-free: numpy, the standard library and the core (PyYAML through the path files' reader,
as :mod:`~ismc_controller.system.simulation`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.core import batch as core_batch
from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.metrics import METRIC_KEYS, window_for
from ismc_controller.core.parameters import ParameterError, specs
from ismc_controller.core.parameters import validate as validate_table
from ismc_controller.core.path_input import PathError
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.core.trajectories import ReferenceSample, Trajectory, TrajectoryParams
from ismc_controller.system.references import build_trajectory
from ismc_controller.system.scenarios import place_on_path, Scenario
from ismc_controller.system.simulation import measured_reference
import numpy as np
from sim_plant.batch import (BatchDisturbance, DISTURBANCE_MODES, integrate_batch,
                             SampledDisturbance)
from sim_plant.disturbances import DisturbanceParams
from sim_plant.model import PlantParams, substep_count

#: The scenario tables a batch simulates, and their parameter classes.
SIMULATED_TABLES = {'controller': ControllerParams, 'plant': PlantParams,
                    'disturbance': DisturbanceParams, 'trajectory': TrajectoryParams}
#: String columns and the codes the core uses for them.
CODED_COLUMNS = {'controller.mode': core_batch.CONTROLLER_MODES,
                 'disturbance.mode': DISTURBANCE_MODES,
                 'trajectory.kind': core_batch.TRAJECTORY_KINDS}
TIMING_COLUMNS = ('plant.odom_rate', 'plant.duration', 'plant.integration_step')
#: What a path's trajectory depends on: its file and its timing limits (``path_*``).
PATH_COLUMNS = tuple(f'trajectory.{s.name}' for s in specs(TrajectoryParams)
                     if s.name.startswith('path_'))
#: The plant columns :func:`place_on_paths` sets: where a path run starts, and how long.
PLACEMENT_COLUMNS = ('plant.initial_x', 'plant.initial_y', 'plant.initial_theta',
                     'plant.duration')
#: Why a row with a law other than ISMC's is refused.
LAW_REFUSED = ("the batch runs the ISMC law (law ismc; Kanayama's law is its mode nominal); "
               'the other laws run in system/simulation.py and the shoot-out')
#: Why a row with the adaptive gain is refused: the batched law has fixed M1, M2.
ADAPTATION_REFUSED = ('the adaptive gain is not batched (core/batch.py has fixed M1, M2): '
                      'simulate the row one by one with system.simulation.simulate')


def parameter_columns() -> Dict[str, Any]:
    """
    List every column of a parameter table with its field spec.

    :return: ``<table>.<field>`` → :class:`~ismc_controller.core.parameters.FieldSpec`, in
        table and declaration order.
    """
    return {f'{table}.{s.name}': s for table, cls in SIMULATED_TABLES.items()
            for s in specs(cls)}


def columns_from_scenarios(scenarios: Sequence[Scenario]) -> Dict[str, np.ndarray]:
    """
    Build the parameter table of a list of scenarios.

    :param scenarios: the scenarios.
    :return: column → (N,) array.
    """
    out: Dict[str, list] = {name: [] for name in parameter_columns()}
    for scenario in scenarios:
        for name in out:
            table, field = name.split('.', 1)
            out[name].append(getattr(getattr(scenario, table), field))
    return {name: np.array(values) for name, values in out.items()}


def scenario_from_row(row: Mapping[str, Any], base: Optional[Scenario] = None,
                      name: str = 'custom', description: str = '') -> Scenario:
    """
    Return the scenario of one row of a parameter table (for a scalar or DDS replay).

    :param row: column → value; columns missing keep the base's values, others are ignored.
    :param base: the scenario to start from (default: the defaults).
    :param name: the scenario's name.
    :param description: its description.
    :return: the validated scenario.
    :raises ParameterError: on a bad value.
    """
    base = base if base is not None else Scenario()
    changes: Dict[str, Dict[str, Any]] = {}
    for column, field_spec in parameter_columns().items():
        if column not in row:
            continue
        table, field = column.split('.', 1)
        value = row[column]
        value = value.item() if hasattr(value, 'item') else value
        if field_spec.value_type is float:
            value = float(value)
        elif field_spec.value_type is int:
            value = int(value)
        changes.setdefault(table, {})[field] = value
    return base.replace(name=name, description=description, **changes)


def complete_columns(columns: Mapping[str, Any], n: Optional[int] = None,
                     base: Optional[Scenario] = None) -> Dict[str, np.ndarray]:
    """
    Fill in the columns a table lacks from a base scenario, and broadcast scalars.

    :param columns: column → value or (N,) array; unknown columns are refused.
    :param n: the number of rows (default: the length of the first array column).
    :param base: where missing values come from (default: the parameter defaults).
    :return: every column of :func:`parameter_columns`, each (N,).
    :raises ParameterError: on an unknown column or arrays of different lengths.
    """
    known = parameter_columns()
    unknown = [c for c in columns if c not in known]
    if unknown:
        raise ParameterError([f'{c}: unknown parameter column (known: <table>.<field> with '
                              f'table one of {", ".join(SIMULATED_TABLES)})' for c in unknown],
                             'parameter table')
    lengths = {c: len(v) for c, v in columns.items() if np.ndim(v) == 1}
    if n is None:
        n = next(iter(lengths.values()), 1)
    wrong = [f'{c}: {length} rows, expected {n}' for c, length in lengths.items() if length != n]
    if wrong:
        raise ParameterError(wrong, 'parameter table')
    base = base if base is not None else Scenario()
    out = {}
    for column, field_spec in known.items():
        table, field = column.split('.', 1)
        value = columns.get(column, getattr(getattr(base, table), field))
        dtype = object if field_spec.value_type is str else field_spec.value_type
        array = np.asarray(value, dtype=dtype)
        out[column] = np.broadcast_to(array, (n,)).copy() if array.ndim == 0 else array
    return out


def validate_columns(columns: Mapping[str, np.ndarray], limit: int = 10) -> List[str]:
    """
    Check every row of a complete parameter table against the tables' specs.

    :param columns: a complete table (:func:`complete_columns`).
    :param limit: report at most this many problems.
    :return: one message per problem (``row 12: controller.m1: -1.0 is below ...``).
    """
    problems: List[str] = []
    for column, field_spec in parameter_columns().items():
        values = columns[column]
        if field_spec.value_type is str:
            allowed = CODED_COLUMNS.get(column, field_spec.choices)
            if allowed is None:
                continue        # free text (a file name): checked where it is used
            bad = ~np.isin(values.astype(str), list(allowed))
            why = f'not one of {", ".join(map(repr, allowed))}'
        else:
            values = values.astype(float)
            bad = ~np.isfinite(values)
            if field_spec.minimum is not None:
                bad |= values < field_spec.minimum
            if field_spec.maximum is not None:
                bad |= values > field_spec.maximum
            why = f'outside [{field_spec.minimum}, {field_spec.maximum}] {field_spec.unit}'
        for row in np.nonzero(bad)[0][:limit - len(problems)]:
            problems.append(f'row {row}: {column}: {columns[column][row]!r} is {why}'.strip())
        if len(problems) >= limit:
            return problems
    kind = columns['trajectory.kind'].astype(str)
    still = ((np.isin(kind, ['circle', 'figure_eight'])
              & (columns['trajectory.angular_frequency'].astype(float) == 0.0))
             | ((kind == 'line') & (columns['trajectory.speed'].astype(float) == 0.0)))
    for row in np.nonzero(still)[0][:limit - len(problems)]:
        problems.append(f'row {row}: trajectory: the {kind[row]} does not move '
                        '(angular_frequency or speed is 0)')
    others = np.nonzero(columns['controller.law'].astype(str) != 'ismc')[0]
    for row in others[:max(limit - len(problems), 0)]:
        problems.append(f'row {row}: controller.law: {columns["controller.law"][row]!r}: '
                        f'{LAW_REFUSED}')
    adaptive = np.nonzero(columns['controller.gain_adaptation'].astype(bool))[0]
    for row in adaptive[:max(limit - len(problems), 0)]:
        problems.append(f'row {row}: controller.gain_adaptation: {ADAPTATION_REFUSED}')
    if np.any(columns['plant.duration'].astype(float) <= 0.0):
        row = int(np.nonzero(columns['plant.duration'].astype(float) <= 0.0)[0][0])
        problems.append(f'row {row}: plant.duration: a simulation needs a duration > 0')
    if not problems:
        # the cross-field checks of a path table, as the scalar table makes them (once a
        # field is out of its bounds they are not made, as in validate())
        for key, rows in _path_groups(columns).items():
            for message in validate_table(_path_params(key)):
                problems.append(f'{_rows_text(rows)}: trajectory: {message}')
    return problems[:limit]


def _path_groups(columns: Mapping[str, np.ndarray]) -> Dict[Tuple[Any, ...], List[int]]:
    """Return the rows of kind path by their (path_file, limits), in order of first row."""
    groups: Dict[Tuple[Any, ...], List[int]] = {}
    kind = columns['trajectory.kind'].astype(str)
    for row in np.nonzero(kind == 'path')[0].tolist():
        key = tuple(str(columns[c][row]) if c == 'trajectory.path_file'
                    else float(columns[c][row]) for c in PATH_COLUMNS)
        groups.setdefault(key, []).append(row)
    return groups


def _path_params(key: Tuple[Any, ...]) -> TrajectoryParams:
    """Return the trajectory table of a path key (the analytic fields at their defaults)."""
    fields = {column.split('.', 1)[1]: value for column, value in zip(PATH_COLUMNS, key)}
    return TrajectoryParams(kind='path', **fields)


def _rows_text(rows: Sequence[int], shown: int = 5) -> str:
    listed = ', '.join(str(r) for r in rows[:shown])
    more = f' … ({len(rows)} rows)' if len(rows) > shown else ''
    return f'row {listed}' if len(rows) == 1 else f'rows {listed}{more}'


def _path_problem(rows: Sequence[int], error: PathError) -> str:
    return f'{_rows_text(rows)}: trajectory.path_file: {error}'


@dataclasses.dataclass(frozen=True)
class PathReferences:
    """
    The distinct path trajectories of a table, each built once (module docstring, Paths).

    :ivar trajectories: one per distinct (``path_file``, ``path_*`` limits), by
        :func:`~ismc_controller.system.references.build_trajectory`.
    :ivar index: (N,) int: the trajectory each row follows, −1 for an analytic row.
    """

    trajectories: Tuple[Trajectory, ...]
    index: np.ndarray


def path_references(columns: Mapping[str, np.ndarray]) -> PathReferences:
    """
    Build the trajectory of every distinct path of a complete, validated table.

    :param columns: the table (:func:`complete_columns`).
    :return: the trajectories and which row follows which.
    :raises ParameterError: a path that cannot be built: its file not found, unreadable or
        malformed, or not timeable — one message per path, naming its rows and the file.
    """
    index = np.full(len(columns['trajectory.kind']), -1, dtype=np.int64)
    trajectories: List[Trajectory] = []
    problems: List[str] = []
    for key, rows in _path_groups(columns).items():
        try:
            trajectory = build_trajectory(_path_params(key))
        except PathError as error:
            problems.append(_path_problem(rows, error))
            continue
        index[rows] = len(trajectories)
        trajectories.append(trajectory)
    if problems:
        raise ParameterError(problems, 'parameter table')
    return PathReferences(tuple(trajectories), index)


def place_on_paths(columns: Mapping[str, np.ndarray], keep: Sequence[str] = ()
                   ) -> Dict[str, np.ndarray]:
    """
    Start every path row where its path starts, and run it for as long as a path run lasts.

    The table's :func:`~ismc_controller.system.scenarios.place_on_path`: the values are
    that function's own, applied to a scenario on the row's path (the plant at the reference
    at t = 0 — the first pose, heading along the path — and the run's duration), so what a
    scalar path run is given, a batched row is given too.  Analytic rows are left as they are.

    :param columns: a complete table (:func:`complete_columns`).
    :param keep: columns of :data:`PLACEMENT_COLUMNS` not to change (what a sweep sets or
        ranges itself, as ``ismc_run``'s ``--duration`` overrides the placement).
    :return: a new table, the path rows placed.
    :raises ParameterError: a path that cannot be built, naming its file and rows (as
        :func:`path_references`).
    """
    out = dict(columns)
    changed = [c for c in PLACEMENT_COLUMNS if c not in keep]
    for column in changed:
        out[column] = np.array(columns[column], dtype=float)
    problems: List[str] = []
    for key, rows in _path_groups(columns).items():
        try:
            plant = place_on_path(Scenario(trajectory=_path_params(key))).plant
        except PathError as error:
            problems.append(_path_problem(rows, error))
            continue
        for column in changed:
            out[column][rows] = getattr(plant, column.split('.', 1)[1])
    if problems:
        raise ParameterError(problems, 'parameter table')
    return out


@dataclasses.dataclass
class BatchResult:
    """
    What :func:`simulate_batch` returns.

    :ivar metrics: metric name → (N,) array (NaN for the scalar's None; ``samples`` int).
    :ivar failed: (N,) bool: the scenario stopped being finite (metrics NaN).
    :ivar series: with ``record=True`` only: per timing group, name → (samples, n) arrays
        and ``rows`` (the table rows of the group).
    """

    metrics: Dict[str, np.ndarray]
    failed: np.ndarray
    series: Optional[List[Dict[str, np.ndarray]]] = None


def _table(columns: Mapping[str, np.ndarray], table: str, rows: np.ndarray) -> Dict[str, Any]:
    """Return a table's columns for the core: codes, floats, ints (free text stays out)."""
    out = {}
    prefix = table + '.'
    known = parameter_columns()
    for column, values in columns.items():
        if column.startswith(prefix):
            field = column[len(prefix):]
            coded = CODED_COLUMNS.get(column)
            if coded is None and known[column].value_type is str:
                continue        # a file name: the core sees its trajectory (path_references)
            picked = values[rows]
            if coded is not None:
                picked = np.array([coded.index(v) for v in picked.tolist()], dtype=np.int64)
            else:
                picked = np.ascontiguousarray(picked.astype(float)
                                              if field != 'seed' else picked.astype(np.int64))
            out[field] = picked
    return out


def simulate_batch(columns: Mapping[str, Any], *, window: Optional[Tuple[float, float]] = None,
                   record: bool = False, base: Optional[Scenario] = None,
                   validate: bool = True,
                   disturbance_series: Optional[Tuple[np.ndarray, np.ndarray]] = None
                   ) -> BatchResult:
    """
    Run N closed loops together.

    :param columns: a parameter table (missing columns: from ``base``; scalars broadcast).
    :param window: the RMS window [s]; None: [3, 10] s, or the last 70 % of a shorter run
        (:func:`~ismc_controller.core.metrics.window_for`, per timing group).
    :param record: also return the series (memory O(N × samples): small batches only).
    :param base: the scenario missing columns come from.
    :param validate: check every row first (:func:`validate_columns`).
    :param disturbance_series: (times (K,) [s], values (K, 3) of p1, p2, p3): replayed for
        every row instead of the table's ``disturbance.*`` profile (module docstring).
    :return: the metrics of every row.
    :raises ParameterError: on a bad table (every reason, up to 10, with its row), or a path
        that cannot be built (:func:`path_references`).
    """
    table = complete_columns(columns, base=base)
    if validate:
        problems = validate_columns(table)
        if problems:
            raise ParameterError(problems, 'parameter table')
    if np.any(table['controller.law'].astype(str) != 'ismc'):
        raise ParameterError([f'controller.law: {LAW_REFUSED}'], 'parameter table')
    if np.any(table['controller.gain_adaptation'].astype(bool)):
        raise ParameterError([f'controller.gain_adaptation: {ADAPTATION_REFUSED}'],
                             'parameter table')
    references = path_references(table)
    n = len(table['controller.kx'])
    metrics = {key: np.full(n, np.nan) for key in METRIC_KEYS}
    metrics['samples'] = np.zeros(n, dtype=np.int64)
    failed = np.zeros(n, dtype=bool)
    series = [] if record else None
    timing = np.stack([table[c].astype(float) for c in TIMING_COLUMNS], axis=1)
    keys, group_of = np.unique(timing, axis=0, return_inverse=True)
    for g, key in enumerate(keys):
        rows = np.nonzero(group_of.reshape(-1) == g)[0]
        local = references.index[rows]
        paths = [(references.trajectories[number], np.nonzero(local == number)[0])
                 for number in np.unique(local[local >= 0]).tolist()]
        result = _simulate_group(table, rows, tuple(float(v) for v in key), window, record,
                                 paths, disturbance_series)
        for name, values in result['metrics'].items():
            metrics[name][rows] = values
        failed[rows] = result['failed']
        if record:
            series.append({**result['series'], 'rows': rows})
    for name in METRIC_KEYS:
        if name != 'samples':
            metrics[name][failed] = np.nan
    return BatchResult(metrics=metrics, failed=failed, series=series)


#: A group's paths: each trajectory with the group-local rows that follow it.
GroupPaths = Sequence[Tuple[Trajectory, np.ndarray]]


def _uniform_trajectory(trajectory: Mapping[str, np.ndarray], paths: GroupPaths, n: int
                        ) -> Optional[Trajectory]:
    """Return the scalar trajectory when every row has the same one, else None."""
    if paths:
        return paths[0][0] if len(paths) == 1 and paths[0][1].size == n else None
    analytic = {field: trajectory[field] for field in core_batch.TRAJECTORY_FIELDS}
    if not all(np.all(v == v[0]) for v in analytic.values()):
        return None
    values = {field: v[0].item() for field, v in analytic.items()}
    values['kind'] = core_batch.TRAJECTORY_KINDS[int(values['kind'])]
    return Trajectory(TrajectoryParams(**values))


def _sample_references(t: float, trajectory: Mapping[str, np.ndarray], paths: GroupPaths
                       ) -> Tuple[Tuple[np.ndarray, ...], Tuple[np.ndarray, ...]]:
    """Return the references (θr continuous) and what the law receives, of a mixed group."""
    reference = core_batch.sample_trajectories(t, trajectory)
    measured = reference[:2] + (core_batch.yaw_round_trip(reference[2]),) + reference[3:]
    for path, where in paths:
        # the scalar loop's own floats (module docstring, Paths)
        sample: ReferenceSample = path.sample(t)
        for column, value in zip(reference, sample):
            column[where] = value
        measured[2][where] = measured_reference(sample).theta
    return reference, measured


def _simulate_group(table: Mapping[str, np.ndarray], rows: np.ndarray,
                    timing: Tuple[float, float, float],
                    window: Optional[Tuple[float, float]], record: bool,
                    paths: GroupPaths = (),
                    disturbance_series: Optional[Tuple[np.ndarray, np.ndarray]] = None
                    ) -> Dict[str, Any]:
    rate, duration, max_step = timing
    period_ns = period_nanoseconds(rate)
    steps = step_count(duration, period_ns)
    period = seconds(period_ns)
    substeps = substep_count(period, max_step)
    n = rows.size
    law = core_batch.BatchController(_table(table, 'controller', rows))
    if disturbance_series is None:
        disturbance = BatchDisturbance(_table(table, 'disturbance', rows))
    else:
        disturbance = SampledDisturbance(*disturbance_series, n)
    trajectory = _table(table, 'trajectory', rows)
    scalar_trajectory = _uniform_trajectory(trajectory, paths, n)
    plant = _table(table, 'plant', rows)
    state = (plant['initial_x'].copy(), plant['initial_y'].copy(),
             plant['initial_theta'].copy())
    end = seconds(steps * period_ns)
    accumulator = core_batch.MetricsAccumulator(
        n, window_for(end) if window is None else window)
    names = ('t', 'q', 'qr', 'ur', 'u', 'uc', 'udisc', 's', 'qe', 'p')
    recorded: Dict[str, list] = {name: [] for name in names} if record else {}
    failed = np.zeros(n, dtype=bool)
    # A diverging row overflows on its way to being flagged; the others are not affected.
    with np.errstate(over='ignore', invalid='ignore'):
        for k in range(steps + 1):
            t = seconds(k * period_ns)
            if scalar_trajectory is not None:
                sample = scalar_trajectory.sample(t)
                seen = measured_reference(sample)
                # Shape (1,): broadcast against the (N,) states, the reference's own trig once.
                reference = tuple(np.array([value]) for value in sample)
                measured = tuple(np.array([value]) for value in seen)
            else:
                reference, measured = _sample_references(t, trajectory, paths)
            out = law.step(state[0], state[1], core_batch.yaw_round_trip(state[2]), measured,
                           period if k else 0.0)
            failed |= law.failed
            error = np.hypot(state[0] - reference[0], state[1] - reference[1])
            accumulator.add(t, error, out['v'], out['w'], out['s'][0], out['s'][1])
            if record:
                wide = tuple(np.broadcast_to(value, (n,)) for value in reference)
                for name, value in (('t', (np.full(n, t),)), ('q', state), ('qr', wide[:3]),
                                    ('ur', wide[3:]), ('u', (out['v'], out['w'])),
                                    ('uc', out['uc']), ('udisc', out['udisc']), ('s', out['s']),
                                    ('qe', out['qe']), ('p', disturbance(t))):
                    recorded[name].append(np.stack(value, axis=-1))
            if k < steps:
                state = integrate_batch(state, (out['v'], out['w']), t, period, substeps,
                                        disturbance)
                finite = np.isfinite(state[0]) & np.isfinite(state[1]) & np.isfinite(state[2])
                if not finite.all():
                    failed |= ~finite
                    law.failed |= ~finite
                    state = tuple(np.where(finite, value, 0.0) for value in state)
    result: Dict[str, Any] = {'metrics': accumulator.result(), 'failed': failed}
    if record:
        result['series'] = {name: np.stack(values, axis=0) for name, values in recorded.items()}
        result['series']['t'] = result['series']['t'][:, 0, 0]
    return result
