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
The sweep spec of ``ismc_sweep``: which scenarios to run, and what a row of the table holds.

A spec is a YAML file::

    name: matched_boundary            # default: the file's stem
    description: one line
    base: paper_b                     # a preset or a ROS 2 parameters file (relative to the spec)
    set:                              # fixed changes of the base: column -> value
      plant.duration: 6.0
    seed: 0                           # of every random axis
    samples: 1                        # Monte Carlo samples per grid point
    axes:                             # column -> a grid or a distribution (file order)
      controller.m1: {linspace: [0.5, 6.0, 12]}        # also {values: [...]}
      disturbance.p1.sine_amplitude: {values: [0, 1, 2]}
      plant.initial_theta: {uniform: [-0.5, 0.5]}      # also normal: [mean, std],
                                                       # log-uniform: [low, high]
      trajectory.path.v_max: {values: [0.3, 0.8]}      # a path's limit (with set:
                                                       # trajectory.kind: path, path_file)
    parts:                            # optional, instead of axes: several grids in one table
      - {name: p1, set: {...}, axes: {...}}            # (the column ``part`` tells them apart)
    check:                            # the verdict of each row: an ismc_check spec, by name
      paper_c                         # (config/specs/), file, or inline mapping (same schema)
    plots:
      distributions: [rms_position_error, max_abs_s1]
      heatmaps:
        - {x: AXIS, y: AXIS, metric: NAME, part: p1, boundary: true,
           lines: [{label: 'M = A', slope: 1.0}]}

Columns are ``<table>.<field>`` of the simulated scenario tables (``controller``, ``plant``,
``disturbance``, ``trajectory``, the path's file and limits included;
:func:`~ismc_controller.system.batch.parameter_columns`), or
the ROS form ``disturbance.p1.sine_amplitude``, or one of the :data:`ALIASES`
(``control_rate``, ``mode``, ``initial_x`` …).  Grid axes span a Cartesian product (first
axis slowest); random axes are drawn per scenario.

Scenario i of a part is grid point i // samples, sample i % samples.  A random axis's value
for scenario i is drawn in blocks of :data:`BLOCK` scenarios: block b of axis a of part p is
``default_rng((seed, p, a, b))``, so the values depend on the seed and i alone, never on how
the sweep is cut into chunks or which worker runs them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.bag.check.spec import load_spec, parse_spec, Spec, SpecError
from ismc_controller.system.batch import parameter_columns
from ismc_controller.system.scenarios import load_scenario, Scenario
import numpy as np
import yaml

#: Short names for the usual axes.
ALIASES = {
    'control_rate': 'plant.odom_rate', 'mode': 'controller.mode',
    'initial_x': 'plant.initial_x', 'initial_y': 'plant.initial_y',
    'initial_theta': 'plant.initial_theta', 'duration': 'plant.duration',
}
#: Random values are drawn in blocks of this many scenarios (see the module docstring).
BLOCK = 4096
GRID_KINDS = ('values', 'linspace')
RANDOM_KINDS = ('uniform', 'normal', 'log-uniform')
_SPEC_KEYS = ('name', 'description', 'base', 'set', 'seed', 'samples', 'axes', 'parts',
              'check', 'plots')
_PART_KEYS = ('name', 'set', 'axes')


class SweepSpecError(ValueError):
    """A sweep spec cannot be used; the message names the file and the key."""


@dataclasses.dataclass(frozen=True)
class Axis:
    """
    One axis: a column and its grid values, or its distribution.

    :ivar column: ``<table>.<field>``.
    :ivar kind: ``values``/``linspace`` (grid) or ``uniform``/``normal``/``log-uniform``.
    :ivar values: the grid values (grid axes), else ().
    :ivar arguments: the distribution's (a, b) (random axes), else ().
    """

    column: str
    kind: str
    values: Tuple[Any, ...] = ()
    arguments: Tuple[float, ...] = ()

    @property
    def is_grid(self) -> bool:
        """Return True for a grid axis."""
        return self.kind in GRID_KINDS


@dataclasses.dataclass(frozen=True)
class Part:
    """
    One grid of the sweep (a spec without ``parts`` has one, named after the spec).

    :ivar name: the value of the ``part`` column.
    :ivar fixed: column → value, over the base.
    :ivar axes: in file order.
    :ivar samples: Monte Carlo samples per grid point.
    """

    name: str
    fixed: Mapping[str, Any]
    axes: Tuple[Axis, ...]
    samples: int

    @property
    def grid_axes(self) -> Tuple[Axis, ...]:
        """Return the grid axes."""
        return tuple(a for a in self.axes if a.is_grid)

    @property
    def size(self) -> int:
        """Return the number of scenarios of the part."""
        return int(np.prod([len(a.values) for a in self.grid_axes], dtype=np.int64)) \
            * self.samples


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """
    A parsed sweep spec (see the module docstring).

    :ivar name: the sweep's name.
    :ivar description: one line.
    :ivar base: the base scenario.
    :ivar seed: of the random axes.
    :ivar parts: the grids.
    :ivar check: the ismc_check spec of the verdict.
    :ivar plots: the plot settings, as given.
    :ivar text: the spec file's text (its hash identifies the sweep for a resume).
    """

    name: str
    description: str
    base: Scenario
    seed: int
    parts: Tuple[Part, ...]
    check: Spec
    plots: Mapping[str, Any]
    text: str

    @property
    def size(self) -> int:
        """Return the number of scenarios."""
        return sum(p.size for p in self.parts)

    @property
    def digest(self) -> str:
        """Return the SHA-256 of the spec text."""
        return hashlib.sha256(self.text.encode('utf-8')).hexdigest()

    @property
    def axis_columns(self) -> List[str]:
        """Return every column some part varies, in first-seen order."""
        seen: List[str] = []
        for part in self.parts:
            seen.extend(a.column for a in part.axes if a.column not in seen)
        return seen


def column_name(name: str, where: str = 'spec') -> str:
    """
    Return the table column an axis or ``set`` key names.

    :param name: ``controller.m1``, ``disturbance.p1.sine_amplitude`` or an alias.
    :param where: for the message.
    :return: ``<table>.<field>``.
    :raises SweepSpecError: if it names no simulated parameter.
    """
    name = ALIASES.get(name, name)
    columns = parameter_columns()
    if name in columns:
        return name
    table, _, rest = name.partition('.')
    by_ros = {f'{c.split(".", 1)[0]}.{s.ros_name}': c for c, s in columns.items()}
    if f'{table}.{rest}' in by_ros:
        return by_ros[f'{table}.{rest}']
    raise SweepSpecError(f'{where}: {name}: not a simulated parameter (use <table>.<field> '
                         f'with table controller, plant, disturbance or trajectory, e.g. '
                         f'controller.m1, or one of {", ".join(ALIASES)})')


def coerce_value(column: str, value: Any, where: str) -> Any:
    field_spec = parameter_columns()[column]
    if field_spec.value_type is str:
        if not isinstance(value, str) or value not in (field_spec.choices or (value,)):
            raise SweepSpecError(f'{where}: {column}: {value!r} is not one of '
                                 f'{", ".join(map(repr, field_spec.choices or ()))}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise SweepSpecError(f'{where}: {column}: expected a finite number, got {value!r}')
    if field_spec.value_type is int:
        if int(value) != value:
            raise SweepSpecError(f'{where}: {column}: expected an integer, got {value!r}')
        value = int(value)
    else:
        value = float(value)
    reason = field_spec.check(value)
    if reason is not None:
        raise SweepSpecError(f'{where}: {column}: {reason}')
    return value


def _parse_axis(where: str, name: str, entry: Any) -> Axis:
    column = column_name(str(name), where)
    if not isinstance(entry, Mapping) or len(entry) != 1:
        raise SweepSpecError(f'{where}: {name}: expected one of {", ".join(GRID_KINDS)} or '
                             f'{", ".join(RANDOM_KINDS)}, e.g. {{linspace: [0, 1, 5]}}; got '
                             f'{entry!r}')
    kind, arguments = next(iter(entry.items()))
    kind = str(kind).replace('_', '-') if kind == 'log_uniform' else str(kind)
    here = f'{where}: {name}: {kind}'
    if kind == 'values':
        if not isinstance(arguments, list) or not arguments:
            raise SweepSpecError(f'{here}: expected a non-empty list')
        return Axis(column, kind, tuple(coerce_value(column, v, here) for v in arguments))
    if kind not in ('linspace',) + RANDOM_KINDS:
        raise SweepSpecError(f'{where}: {name}: unknown kind {kind!r} (known: '
                             f'{", ".join(GRID_KINDS + RANDOM_KINDS)})')
    if parameter_columns()[column].value_type is not float:
        raise SweepSpecError(f'{here}: {column} is not a real number; use values: [...]')
    expected = 3 if kind == 'linspace' else 2
    if not (isinstance(arguments, list) and len(arguments) == expected
            and all(isinstance(a, (int, float)) and not isinstance(a, bool)
                    and math.isfinite(a) for a in arguments)):
        raise SweepSpecError(f'{here}: expected {expected} finite numbers, got {arguments!r}')
    if kind == 'linspace':
        low, high, count = arguments
        if int(count) != count or count < 1:
            raise SweepSpecError(f'{here}: the count must be a positive integer, got {count!r}')
        values = np.linspace(low, high, int(count)).tolist()
        return Axis(column, kind, tuple(coerce_value(column, v, here) for v in values))
    a, b = (float(v) for v in arguments)
    if kind == 'normal' and b < 0:
        raise SweepSpecError(f'{here}: the standard deviation must be >= 0, got {b}')
    if kind in ('uniform', 'log-uniform') and not a <= b:
        raise SweepSpecError(f'{here}: expected [low, high] with low <= high, got {arguments}')
    if kind == 'log-uniform' and a <= 0:
        raise SweepSpecError(f'{here}: log-uniform needs low > 0, got {a}')
    if kind != 'normal':
        for bound in (a, b):
            coerce_value(column, bound, here)
    return Axis(column, kind, arguments=(a, b))


def _parse_set(where: str, entry: Any) -> Dict[str, Any]:
    if entry is None:
        return {}
    if not isinstance(entry, Mapping):
        raise SweepSpecError(f'{where}: set must map columns to values')
    out = {}
    for name, value in entry.items():
        column = column_name(str(name), f'{where}: set')
        out[column] = coerce_value(column, value, f'{where}: set')
    return out


def _parse_axes(where: str, entry: Any) -> Tuple[Axis, ...]:
    if entry is None:
        return ()
    if not isinstance(entry, Mapping):
        raise SweepSpecError(f'{where}: axes must map columns to a grid or a distribution')
    axes = tuple(_parse_axis(f'{where}: axes', name, value) for name, value in entry.items())
    columns = [a.column for a in axes]
    twice = sorted({c for c in columns if columns.count(c) > 1})
    if twice:
        raise SweepSpecError(f'{where}: axes: {", ".join(twice)} given twice')
    return axes


def parse_sweep_spec(data: Any, path: Optional[Path] = None, text: str = '') -> SweepSpec:
    """
    Build a sweep spec from its parsed YAML.

    :param data: the mapping (see the module docstring).
    :param path: the file it came from (names the sweep, anchors relative paths).
    :param text: the file's text.
    :return: the spec.
    :raises SweepSpecError: on any bad key or value, naming it.
    """
    where = str(path) if path is not None else 'sweep spec'
    if not isinstance(data, Mapping):
        raise SweepSpecError(f'{where}: a sweep spec must be a YAML mapping')
    unknown = [k for k in data if k not in _SPEC_KEYS]
    if unknown:
        raise SweepSpecError(f'{where}: unknown key(s) {", ".join(map(str, unknown))} (known: '
                             f'{", ".join(_SPEC_KEYS)})')
    name = str(data.get('name') or (path.stem if path is not None else 'sweep'))
    base_name = data.get('base', 'paper_c')
    base_path = Path(str(base_name))
    if path is not None and not base_path.is_absolute() and base_path.suffix:
        base_path = path.parent / base_path
    try:
        base = load_scenario(str(base_path) if base_path.suffix else str(base_name))
    except ValueError as error:
        raise SweepSpecError(f'{where}: base: {error}') from None
    seed = data.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepSpecError(f'{where}: seed must be an integer >= 0, got {seed!r}')
    samples = data.get('samples', 1)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SweepSpecError(f'{where}: samples must be an integer >= 1, got {samples!r}')
    fixed = _parse_set(where, data.get('set'))
    if data.get('parts') is not None and data.get('axes') is not None:
        raise SweepSpecError(f'{where}: give axes or parts, not both')
    parts: List[Part] = []
    if data.get('parts') is not None:
        if not isinstance(data['parts'], list) or not data['parts']:
            raise SweepSpecError(f'{where}: parts must be a non-empty list')
        for index, entry in enumerate(data['parts']):
            here = f'{where}: parts[{index}]'
            if not isinstance(entry, Mapping) or 'name' not in entry:
                raise SweepSpecError(f'{here}: expected a mapping with name, set, axes')
            bad = [k for k in entry if k not in _PART_KEYS]
            if bad:
                raise SweepSpecError(f'{here}: unknown key(s) {", ".join(map(str, bad))}')
            parts.append(Part(str(entry['name']), {**fixed, **_parse_set(here, entry.get('set'))},
                              _parse_axes(here, entry.get('axes')), samples))
        names = [p.name for p in parts]
        if len(set(names)) != len(names):
            raise SweepSpecError(f'{where}: parts: names must differ, got {names}')
    else:
        parts.append(Part(name, fixed, _parse_axes(where, data.get('axes')), samples))
    check = data.get('check')
    try:
        if check is None:
            check_spec = Spec()
        elif isinstance(check, Mapping):
            check_spec = parse_spec(check, f'{where}: check')
        else:
            check_path = Path(str(check))
            if path is not None and check_path.suffix and not check_path.is_absolute():
                check_path = path.parent / check_path
            check_spec = load_spec(check_path if check_path.suffix else str(check))
    except SpecError as error:
        raise SweepSpecError(f'{where}: check: {error}') from None
    plots = data.get('plots') or {}
    if not isinstance(plots, Mapping):
        raise SweepSpecError(f'{where}: plots must be a mapping')
    spec = SweepSpec(name=name, description=str(data.get('description', '') or ''),
                     base=base, seed=seed, parts=tuple(parts), check=check_spec,
                     plots=plots, text=text)
    _check_plots(where, spec)
    return spec


def _check_plots(where: str, spec: SweepSpec) -> None:
    from ismc_controller.core.metrics import METRIC_KEYS
    for metric in spec.plots.get('distributions', []) or []:
        if metric not in METRIC_KEYS:
            raise SweepSpecError(f'{where}: plots.distributions: {metric}: unknown metric')
    for index, heatmap in enumerate(spec.plots.get('heatmaps', []) or []):
        here = f'{where}: plots.heatmaps[{index}]'
        if not isinstance(heatmap, Mapping) or not {'x', 'y', 'metric'} <= set(heatmap):
            raise SweepSpecError(f'{here}: expected x, y and metric')
        if heatmap['metric'] not in METRIC_KEYS + ('pass',):
            raise SweepSpecError(f'{here}: metric {heatmap["metric"]!r} unknown (a metric '
                                 'or pass)')
        part = heatmap.get('part')
        parts = [p for p in spec.parts if part is None or p.name == part]
        if not parts:
            raise SweepSpecError(f'{here}: no part named {part!r}')
        for key in ('x', 'y'):
            column = column_name(str(heatmap[key]), here)
            if not any(column in [a.column for a in p.grid_axes] for p in parts):
                raise SweepSpecError(f'{here}: {key}: {column} is not a grid axis of the '
                                     'part')


def load_sweep_spec(path_or_name: str) -> SweepSpec:
    """
    Read a sweep spec file, or a shipped one by name (``matched_boundary``).

    :param path_or_name: a YAML file, or the name of a file in :func:`sweep_directories`.
    :return: the spec.
    :raises SweepSpecError: if it is not found, not YAML, or not valid.
    """
    path = Path(path_or_name)
    if not path.is_file():
        found = [d / f'{path_or_name}.yaml' for d in sweep_directories()
                 if (d / f'{path_or_name}.yaml').is_file()]
        if not found:
            names = sorted({p.stem for d in sweep_directories() for p in d.glob('*.yaml')})
            raise SweepSpecError(f'{path_or_name}: no such sweep spec (shipped: '
                                 f'{", ".join(names) or "none found"})')
        path = found[0]
    try:
        text = path.read_text(encoding='utf-8')
        data = yaml.safe_load(text)
    except OSError as error:
        raise SweepSpecError(f'{path}: cannot read: {error.strerror or error}') from None
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise SweepSpecError(f'{path}: not valid YAML: {" ".join(str(error).split())}') \
            from None
    return parse_sweep_spec(data, path, text)


def sweep_directories() -> List[Path]:
    """
    List the directories of the shipped sweep specs.

    :return: ``config/sweeps`` of the source tree, then ``share/ismc_controller/sweeps``
        under ``AMENT_PREFIX_PATH`` and ``sys.prefix``; only those that exist.
    """
    import os
    import sys
    candidates = [Path(__file__).resolve().parents[2] / 'config' / 'sweeps']
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    candidates += [Path(p) / 'share' / 'ismc_controller' / 'sweeps'
                   for p in prefixes + [sys.prefix]]
    return [d for d in candidates if d.is_dir()]


def scenario_columns(spec: SweepSpec, start: int, stop: int) -> Dict[str, np.ndarray]:
    """
    Return the scenarios [start, stop) of the sweep: their parameter columns and identity.

    :param spec: the sweep.
    :param start: the first global index.
    :param stop: one past the last.
    :return: ``index``, ``part``, ``sample`` and the columns each part sets or varies
        (the others come from the base scenario).
    """
    out: Dict[str, List[np.ndarray]] = {}
    offset = 0
    pieces = []
    for part_index, part in enumerate(spec.parts):
        lo, hi = max(start, offset), min(stop, offset + part.size)
        if lo < hi:
            pieces.append((part_index, part, lo - offset, hi - offset, lo))
        offset += part.size
    columns = sorted({c for p in spec.parts for c in p.fixed} | set(spec.axis_columns))
    for part_index, part, lo, hi, global_lo in pieces:
        local = np.arange(lo, hi, dtype=np.int64)
        grid_index, sample = np.divmod(local, part.samples)
        values: Dict[str, np.ndarray] = {}
        sizes = [len(a.values) for a in part.grid_axes]
        rest = grid_index
        for axis, size in reversed(list(zip(part.grid_axes, sizes))):
            rest, position = np.divmod(rest, size)
            values[axis.column] = np.array(axis.values, dtype=object)[position]
        for axis_index, axis in enumerate(part.axes):
            if not axis.is_grid:
                values[axis.column] = _draw(spec.seed, part_index, axis_index, axis, local)
        piece = {'index': np.arange(global_lo, global_lo + hi - lo, dtype=np.int64),
                 'part': np.array([part.name] * (hi - lo), dtype=object), 'sample': sample}
        for column in columns:
            if column in values:
                piece[column] = values[column]
            elif column in part.fixed:
                piece[column] = np.array([part.fixed[column]] * (hi - lo), dtype=object)
            else:
                table, field = column.split('.', 1)
                default = getattr(getattr(spec.base, table), field)
                piece[column] = np.array([default] * (hi - lo), dtype=object)
        for key, value in piece.items():
            out.setdefault(key, []).append(value)
    result = {}
    for key, chunks in out.items():
        joined = np.concatenate(chunks) if chunks else np.array([])
        field_spec = parameter_columns().get(key)
        if field_spec is not None and field_spec.value_type is not str:
            joined = joined.astype(field_spec.value_type)
        result[key] = joined
    return result


def _draw(seed: int, part_index: int, axis_index: int, axis: Axis,
          local: np.ndarray) -> np.ndarray:
    """Values of a random axis for the part-local indices (block-wise, see the docstring)."""
    out = np.empty(local.size)
    blocks = local // BLOCK
    for block in np.unique(blocks).tolist():
        rng = np.random.default_rng((seed, part_index, axis_index, block))
        a, b = axis.arguments
        if axis.kind == 'uniform':
            values = rng.uniform(a, b, BLOCK)
        elif axis.kind == 'normal':
            values = rng.normal(a, b, BLOCK)
        else:
            values = np.exp(rng.uniform(math.log(a), math.log(b), BLOCK))
        rows = blocks == block
        out[rows] = values[local[rows] - block * BLOCK]
    return out


def default_axis_names(columns: Sequence[str]) -> List[str]:
    """Return the short labels of columns for plots (the part after the table)."""
    return [c.split('.', 1)[1] for c in columns]
