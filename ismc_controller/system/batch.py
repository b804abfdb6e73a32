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
(strings for ``controller.mode``, ``disturbance.mode``, ``trajectory.kind``).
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

A row with ``controller.gain_adaptation`` on is refused (:data:`ADAPTATION_REFUSED`): the
batched law keeps M1, M2 fixed, and a batch must not silently run another law than the scalar
loop would.

Memory: O(N) for the state and the metrics; the series only with ``record=True`` (tests).

ROS-free core: numpy and the standard library.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.core import batch as core_batch
from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.metrics import METRIC_KEYS, window_for
from ismc_controller.core.parameters import ParameterError, specs
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
from ismc_controller.core.trajectories import Trajectory, TrajectoryParams
from ismc_controller.system.scenarios import Scenario
from ismc_controller.system.simulation import measured_reference
import numpy as np
from sim_plant.batch import BatchDisturbance, DISTURBANCE_MODES, integrate_batch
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
            for s in specs(cls)
            # a batch samples the analytic kinds only (a path file is not batched yet)
            if table != 'trajectory' or s.name in core_batch.TRAJECTORY_FIELDS}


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
            allowed = CODED_COLUMNS.get(column, field_spec.choices) or ()
            bad = ~np.isin(values.astype(str), list(allowed))
            why = f'not one of {", ".join(map(repr, allowed))}'
            if column == 'trajectory.kind':
                why += ' (a path file is not batched yet: simulate it one by one)'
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
    adaptive = np.nonzero(columns['controller.gain_adaptation'].astype(bool))[0]
    for row in adaptive[:max(limit - len(problems), 0)]:
        problems.append(f'row {row}: controller.gain_adaptation: {ADAPTATION_REFUSED}')
    if np.any(columns['plant.duration'].astype(float) <= 0.0):
        row = int(np.nonzero(columns['plant.duration'].astype(float) <= 0.0)[0][0])
        problems.append(f'row {row}: plant.duration: a simulation needs a duration > 0')
    return problems[:limit]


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
    out = {}
    prefix = table + '.'
    for column, values in columns.items():
        if column.startswith(prefix):
            field = column[len(prefix):]
            picked = values[rows]
            coded = CODED_COLUMNS.get(column)
            if coded is not None:
                picked = np.array([coded.index(v) for v in picked.tolist()], dtype=np.int64)
            else:
                picked = np.ascontiguousarray(picked.astype(float)
                                              if field != 'seed' else picked.astype(np.int64))
            out[field] = picked
    return out


def simulate_batch(columns: Mapping[str, Any], *, window: Optional[Tuple[float, float]] = None,
                   record: bool = False, base: Optional[Scenario] = None,
                   validate: bool = True) -> BatchResult:
    """
    Run N closed loops together.

    :param columns: a parameter table (missing columns: from ``base``; scalars broadcast).
    :param window: the RMS window [s]; None: [3, 10] s, or the last 70 % of a shorter run
        (:func:`~ismc_controller.core.metrics.window_for`, per timing group).
    :param record: also return the series (memory O(N × samples): small batches only).
    :param base: the scenario missing columns come from.
    :param validate: check every row first (:func:`validate_columns`).
    :return: the metrics of every row.
    :raises ParameterError: on a bad table (every reason, up to 10, with its row).
    """
    table = complete_columns(columns, base=base)
    if validate:
        problems = validate_columns(table)
        if problems:
            raise ParameterError(problems, 'parameter table')
    elif np.any(table['controller.gain_adaptation'].astype(bool)):
        raise ParameterError([f'controller.gain_adaptation: {ADAPTATION_REFUSED}'],
                             'parameter table')
    n = len(table['controller.kx'])
    metrics = {key: np.full(n, np.nan) for key in METRIC_KEYS}
    metrics['samples'] = np.zeros(n, dtype=np.int64)
    failed = np.zeros(n, dtype=bool)
    series = [] if record else None
    timing = np.stack([table[c].astype(float) for c in TIMING_COLUMNS], axis=1)
    keys, group_of = np.unique(timing, axis=0, return_inverse=True)
    for g, key in enumerate(keys):
        rows = np.nonzero(group_of.reshape(-1) == g)[0]
        result = _simulate_group(table, rows, tuple(float(v) for v in key), window, record)
        for name, values in result['metrics'].items():
            metrics[name][rows] = values
        failed[rows] = result['failed']
        if record:
            series.append({**result['series'], 'rows': rows})
    for name in METRIC_KEYS:
        if name != 'samples':
            metrics[name][failed] = np.nan
    return BatchResult(metrics=metrics, failed=failed, series=series)


def _uniform_trajectory(trajectory: Mapping[str, np.ndarray]) -> Optional[Trajectory]:
    """Return the scalar trajectory when every row has the same one, else None."""
    if not all(np.all(v == v[0]) for v in trajectory.values()):
        return None
    values = {field: v[0].item() for field, v in trajectory.items()}
    values['kind'] = core_batch.TRAJECTORY_KINDS[int(values['kind'])]
    return Trajectory(TrajectoryParams(**values))


def _simulate_group(table: Mapping[str, np.ndarray], rows: np.ndarray,
                    timing: Tuple[float, float, float],
                    window: Optional[Tuple[float, float]], record: bool) -> Dict[str, Any]:
    rate, duration, max_step = timing
    period_ns = period_nanoseconds(rate)
    steps = step_count(duration, period_ns)
    period = seconds(period_ns)
    substeps = substep_count(period, max_step)
    n = rows.size
    law = core_batch.BatchController(_table(table, 'controller', rows))
    disturbance = BatchDisturbance(_table(table, 'disturbance', rows))
    trajectory = _table(table, 'trajectory', rows)
    scalar_trajectory = _uniform_trajectory(trajectory)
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
                reference = core_batch.sample_trajectories(t, trajectory)
                measured = reference[:2] + (core_batch.yaw_round_trip(reference[2]),) \
                    + reference[3:]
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
