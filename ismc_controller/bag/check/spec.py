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
The spec of ``ismc_check``: the bounds a run is checked against, read from a YAML file.

The bag's scenario name (``ismc_run`` → ``scenario``) selects ``<scenario>.yaml`` from the
shipped specs by default (``config/specs/`` of the source tree, then
``share/ismc_controller/specs/`` under ``AMENT_PREFIX_PATH`` and ``sys.prefix``)::

    scenario: paper_b                  # what it was written for (a mismatch is reported)
    description: one line
    expected_verdict: pass             # optional, pass | fail: what the paper predicts
    window: [3.0, 10.0]                # optional: the error window of the metrics [s]
    metrics:                           # metric name -> a bound, or a list of bounds
      rms_position_error: {max: 0.005, why: matched disturbance rejected}
      settling_time: {is_null: false, max: 2.0, why: settles below 5 cm}
      first_time_below_threshold: {is_null: true}   # must be null
      max_abs_s1: [{max: 0.03}, {min: 0.0}]
    invariants:                        # optional: override the defaults
      surface_bound: 0.03              # a number, or false to skip
      no_missed_steps: true

A bound holds ``min`` and/or ``max`` (inclusive; a null value fails them: "never settles"
fails ``settling_time: {max: 2.0}``), and/or ``is_null`` (true: must be null, false: must
not be), and an optional ``why`` printed with a failure.  Metric names are those of
:data:`SPEC_METRICS`.  The invariants and their defaults are :data:`DEFAULT_INVARIANTS` (what
each asserts: :mod:`ismc_controller.bag.check.rules`); each can be switched off with
``false``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from ismc_controller.core.metrics import DEFAULT_WINDOW, METRIC_KEYS
import yaml

PathLike = Union[str, os.PathLike]

#: The invariants and their default settings (see :mod:`ismc_controller.bag.check.rules`).
DEFAULT_INVARIANTS: Mapping[str, Any] = {
    'surface_starts_at_zero': True,
    'surface_bound': 0.03,  # [rad] for s1, [m] for s2
    'command_limits': True,
    'finite_values': True,
    'monotonic_stamps': True,
    'no_missed_steps': True,
    'no_guard_trips': True,
    'wheel_limits': True,
    'goal_reached': True,              # path runs only
    'reference_within_profile': True,  # path runs only: an untimed path's reference
    'commands_within_profile': False,  # path runs only: the ISMC exceeds it today
}
#: Bag-level figures a spec may bound besides the metrics of :data:`METRIC_KEYS`.
BAG_FIGURES = ('commands_received', 'samples_missing_surface', 'samples_without_command',
               'expected_samples', 'missed_steps', 'odom_stamp_gaps', 'odom_missing_steps',
               'non_finite_values', 'max_abs_command_v', 'max_abs_command_w',
               'plant_reported_missed_steps', 'guard_trips', 'max_wheel_speed',
               'max_wheel_acceleration', 'wheel_saturated_fraction', 'odom_drift_end',
               'odom_drift_max', 'rms_true_position_error', 'max_true_position_error',
               'final_true_position_error')
#: The figures of a path run (:mod:`ismc_controller.bag.check.path_rules`), in report order;
#: none for another run.
PATH_FIGURES = ('paths_received', 'path_poses', 'path_length', 'planned_duration',
                'path_chord_error_bound', 'rms_cross_track_error', 'max_cross_track_error',
                'rms_heading_error', 'max_heading_error', 'goal_reached', 'time_to_goal',
                'time_to_goal_ratio', 'final_goal_position_error', 'final_yaw_error',
                'max_abs_reference_v', 'max_abs_reference_w', 'max_abs_reference_acceleration',
                'max_reference_lateral_acceleration', 'max_reference_wheel_speed',
                'max_abs_command_acceleration', 'max_command_wheel_speed')
#: Every name a spec may bound (``goal_reached`` is an invariant, not a number).
SPEC_METRICS = tuple(METRIC_KEYS) + BAG_FIGURES + tuple(
    name for name in PATH_FIGURES if name != 'goal_reached')

_SPEC_KEYS = ('scenario', 'description', 'expected_verdict', 'window', 'metrics',
              'invariants')
_BOUND_KEYS = ('min', 'max', 'is_null', 'why')
#: The repository root when running from the source tree (``ismc_controller/bag/check/``).
_SOURCE_ROOT = Path(__file__).resolve().parents[3]


class SpecError(ValueError):
    """A spec file cannot be used; the message is one line naming the file and the key."""


@dataclasses.dataclass(frozen=True)
class Bound:
    """
    One bound of a spec on one metric.

    :ivar metric: the metric name (one of :data:`SPEC_METRICS`).
    :ivar minimum: the value must be ≥ this (inclusive), or None.
    :ivar maximum: the value must be ≤ this (inclusive), or None.
    :ivar is_null: True: the value must be null; False: it must not be; None: either.
    :ivar why: what the bound stands for (printed with a failure).
    """

    metric: str
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    is_null: Optional[bool] = None
    why: str = ''

    def describe(self) -> str:
        """
        Write the bound for a table.

        :return: e.g. ``<= 0.005``, ``in [0.0328, 0.0401]``, ``null``, ``not null, <= 2``.
        """
        parts = []
        if self.is_null is True:
            parts.append('null')
        elif self.is_null is False:
            parts.append('not null')
        if self.minimum is not None and self.maximum is not None:
            parts.append(f'in [{self.minimum:g}, {self.maximum:g}]')
        elif self.maximum is not None:
            parts.append(f'<= {self.maximum:g}')
        elif self.minimum is not None:
            parts.append(f'>= {self.minimum:g}')
        return ', '.join(parts) or 'any'

    def holds(self, value: Optional[float]) -> bool:
        """
        Tell whether a value satisfies the bound (a null value fails ``min`` and ``max``).

        :param value: the metric's value, None when undefined (e.g. never settles).
        :return: True if it holds.
        """
        if self.is_null is True:
            return value is None
        if value is None:
            return self.is_null is None and self.minimum is None and self.maximum is None
        if not math.isfinite(value):
            return False
        if self.minimum is not None and value < self.minimum:
            return False
        return self.maximum is None or value <= self.maximum


@dataclasses.dataclass(frozen=True)
class Spec:
    """
    The bounds a run is checked against (see the module docstring for the file form).

    :ivar path: the file it was read from, or None.
    :ivar scenario: the scenario it was written for, or None.
    :ivar description: one line.
    :ivar expected_verdict: ``pass``/``fail`` as the paper predicts, or None.
    :ivar window: the error window of the metrics (t_a, t_b) [s].
    :ivar bounds: the metric bounds, in file order.
    :ivar invariants: the invariant settings (:data:`DEFAULT_INVARIANTS` with overrides).
    """

    path: Optional[str] = None
    scenario: Optional[str] = None
    description: str = ''
    expected_verdict: Optional[str] = None
    window: Tuple[float, float] = DEFAULT_WINDOW
    bounds: Tuple[Bound, ...] = ()
    invariants: Mapping[str, Any] = dataclasses.field(
        default_factory=lambda: dict(DEFAULT_INVARIANTS))


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


def _parse_bound(where: str, metric: str, entry: Any) -> Bound:
    if not isinstance(entry, Mapping):
        raise SpecError(f'{where}: expected a mapping with min, max, is_null or why, '
                        f'got {entry!r}')
    unknown = [k for k in entry if k not in _BOUND_KEYS]
    if unknown:
        raise SpecError(f'{where}: unknown key(s) {", ".join(map(str, unknown))} '
                        f'(known: {", ".join(_BOUND_KEYS)})')
    for key in ('min', 'max'):
        if key in entry and not _is_number(entry[key]):
            raise SpecError(f'{where}: {key} must be a finite number, got {entry[key]!r}')
    if 'is_null' in entry and not isinstance(entry['is_null'], bool):
        raise SpecError(f'{where}: is_null must be true or false, got {entry["is_null"]!r}')
    if not any(k in entry for k in ('min', 'max', 'is_null')):
        raise SpecError(f'{where}: a bound needs min, max or is_null')
    if entry.get('is_null') is True and ('min' in entry or 'max' in entry):
        raise SpecError(f'{where}: is_null: true contradicts min/max')
    if 'min' in entry and 'max' in entry and entry['min'] > entry['max']:
        raise SpecError(f'{where}: min {entry["min"]} > max {entry["max"]}')
    return Bound(metric, minimum=entry.get('min'), maximum=entry.get('max'),
                 is_null=entry.get('is_null'), why=str(entry.get('why', '') or ''))


def _parse_invariants(where: str, entry: Any) -> Dict[str, Any]:
    invariants = dict(DEFAULT_INVARIANTS)
    if entry is None:
        return invariants
    if not isinstance(entry, Mapping):
        raise SpecError(f'{where}: invariants must be a mapping')
    for key, value in entry.items():
        if key not in DEFAULT_INVARIANTS:
            raise SpecError(f'{where}: invariants.{key}: unknown invariant (known: '
                            f'{", ".join(DEFAULT_INVARIANTS)})')
        if key == 'surface_bound':
            if value is not False and not (_is_number(value) and value > 0):
                raise SpecError(f'{where}: invariants.surface_bound must be a positive '
                                f'number or false, got {value!r}')
        elif not isinstance(value, bool):
            raise SpecError(f'{where}: invariants.{key} must be true or false, '
                            f'got {value!r}')
        invariants[key] = value
    return invariants


def parse_spec(data: Any, path: Optional[PathLike] = None) -> Spec:
    """
    Build a spec from its parsed YAML.

    :param data: the mapping (see the module docstring).
    :param path: the file it came from (for messages).
    :return: the spec.
    :raises SpecError: on any bad key or value.
    """
    where = str(path) if path is not None else 'spec'
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise SpecError(f'{where}: a spec must be a YAML mapping')
    unknown = [k for k in data if k not in _SPEC_KEYS]
    if unknown:
        raise SpecError(f'{where}: unknown key(s) {", ".join(map(str, unknown))} '
                        f'(known: {", ".join(_SPEC_KEYS)})')
    expected = data.get('expected_verdict')
    if expected is not None and expected not in ('pass', 'fail'):
        raise SpecError(f'{where}: expected_verdict must be pass or fail, got {expected!r}')
    window = data.get('window', DEFAULT_WINDOW)
    if not (isinstance(window, Sequence) and len(window) == 2
            and all(_is_number(w) for w in window) and window[0] < window[1]):
        raise SpecError(f'{where}: window must be [t_a, t_b] with t_a < t_b [s], '
                        f'got {window!r}')
    metrics = data.get('metrics') or {}
    if not isinstance(metrics, Mapping):
        raise SpecError(f'{where}: metrics must map metric names to bounds')
    bounds: List[Bound] = []
    for metric, entries in metrics.items():
        if metric not in SPEC_METRICS:
            raise SpecError(f'{where}: metrics.{metric}: unknown metric (known: '
                            f'{", ".join(SPEC_METRICS)})')
        entries = entries if isinstance(entries, list) else [entries]
        for index, entry in enumerate(entries):
            label = f'{where}: metrics.{metric}' + (f'[{index}]' if len(entries) > 1 else '')
            bounds.append(_parse_bound(label, metric, entry))
    return Spec(path=None if path is None else str(path),
                scenario=None if data.get('scenario') is None else str(data['scenario']),
                description=str(data.get('description', '') or ''),
                expected_verdict=expected, window=(float(window[0]), float(window[1])),
                bounds=tuple(bounds),
                invariants=_parse_invariants(where, data.get('invariants')))


def spec_directories() -> List[Path]:
    """
    List the directories that hold the shipped specs, in search order.

    :return: ``config/specs`` of the source tree, then ``share/ismc_controller/specs`` under
        each ``AMENT_PREFIX_PATH`` entry and ``sys.prefix``; only those that exist.
    """
    candidates = [_SOURCE_ROOT / 'config' / 'specs']
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        candidates.append(Path(prefix) / 'share' / 'ismc_controller' / 'specs')
    found: List[Path] = []
    for directory in candidates:
        if directory.is_dir() and directory.resolve() not in [d.resolve() for d in found]:
            found.append(directory)
    return found


def find_spec(scenario: str) -> Optional[Path]:
    """
    Find the shipped spec of a scenario.

    :param scenario: the scenario name, e.g. ``paper_b``.
    :return: the first ``<scenario>.yaml`` of :func:`spec_directories`, or None.
    """
    for directory in spec_directories():
        candidate = directory / f'{scenario}.yaml'
        if candidate.is_file():
            return candidate
    return None


def load_spec(path_or_name: PathLike) -> Spec:
    """
    Read a spec file, or a shipped spec by scenario name.

    :param path_or_name: ``path/to/spec.yaml`` or ``paper_b``.
    :return: the spec.
    :raises SpecError: if it is not found, not YAML, or not a valid spec.
    """
    path = Path(path_or_name)
    if not path.is_file():
        shipped = find_spec(str(path_or_name)) if path.suffix == '' and \
            len(path.parts) == 1 else None
        if shipped is None:
            names = sorted({p.stem for d in spec_directories() for p in d.glob('*.yaml')})
            raise SpecError(f'{path_or_name}: no such spec file (shipped specs: '
                            f'{", ".join(names) or "none found"})')
        path = shipped
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as error:
        raise SpecError(f'{path}: cannot read: {error.strerror or error}') from error
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise SpecError(f'{path}: not valid YAML: {" ".join(str(error).split())}') \
            from error
    return parse_spec(data, path)


def choose_spec(spec: Union[None, PathLike, Spec],
                scenario: Optional[str]) -> Tuple[Spec, List[str]]:
    """
    Choose the spec a bag is checked against.

    :param spec: a :class:`Spec`, a spec file or a shipped spec's name; None: the shipped
        spec of the bag's scenario if there is one, else the invariants only.
    :param scenario: the bag's scenario name, or None.
    :return: the spec, and the notes on the choice (no shipped spec, a scenario mismatch).
    :raises SpecError: if the spec cannot be used.
    """
    notes: List[str] = []
    if isinstance(spec, Spec):
        chosen = spec
    elif spec is not None:
        chosen = load_spec(spec)
    else:
        path = find_spec(scenario) if scenario else None
        chosen = load_spec(path) if path is not None else Spec()
        if scenario and path is None:
            notes.append(f'no shipped spec for scenario {scenario!r}: invariants only (give '
                         'one with --spec)')
    if chosen.scenario and scenario and chosen.scenario != scenario:
        notes.append(f'the spec was written for {chosen.scenario!r}, the bag is '
                     f'{scenario!r}')
    return chosen, notes
