"""
``ismc_check``: check a recorded run offline, against the paper's claims and a spec of bounds.

Usage::

    ismc_check BAG [--spec SPEC] [--json OUT] [--plots DIR] [--namespace NS]
               [--recover [--repaired OUT.mcap]]

Exit status: 0 the run passes, 1 it fails (a bound or an invariant), 2 the bag (or the spec)
cannot be used — missing, not MCAP, truncated, corrupt, not ``ros2``, undecodable, a required
topic missing.  Errors are one line on stderr, never a traceback.

What is computed from the recorded topics (relative names resolve in the run's namespace,
found from the topic ``…/ismc/tracking_error`` or given with ``--namespace``):

* the run metrics of :func:`ismc_controller.core.run_series.series_metrics` — the same function
  the live monitor uses, over the same series: samples t_k = stamps of
  ``ismc/tracking_error`` (from the first), position error ‖(xe, ye)‖, u = ``cmd_vel`` in
  order, s from ``ismc/sliding_surface``.  RMS / max / final position error over the window
  [3, 10] s, max |s1| [rad], |s2| [m], max |v| [m/s], |w| [rad/s], control total variation,
  first time under 5 cm, settling time (see :mod:`ismc_controller.core.metrics`).  When the
  recording ends between a sample and its command (a recovered bag), the samples without a
  command are left out and counted (``samples_without_command``);
* message count and rate of every topic (rate = (n − 1) / log-time span [Hz]);
* lock-step completeness: expected samples N + 1 (N = duration·control_rate, from the
  ``parameters`` of the bag's ``ismc_run`` metadata record, as
  :func:`ismc_controller.tools.run.expected_samples`) against the samples present
  (``missed_steps``), and gaps in the ``odom`` stamps (a step of more than 1.5 periods);
* stamp monotonicity of every stamped topic of the run (header stamp; ``/clock``'s clock);
* NaN/Inf count over every decoded floating-point field of the run's topics.

Invariants that hold for any run of this package (each can be switched off in a spec):

==========================  ===============================================================
``surface_starts_at_zero``  the first ``ismc/sliding_surface`` sample is (0, 0) exactly — no
                            reaching phase, s(t0) = 0 by construction (eq. (10))
``surface_bound``           max |s1|, |s2| ≤ bound (default 0.03) — ISMC runs only; skipped
                            when the controller's ``mode`` parameter is ``nominal``
``command_limits``          every ``cmd_vel`` within ``v_max`` / ``w_max`` when those
                            controller parameters are non-zero
``finite_values``           no NaN/Inf in any decoded field of the run's topics
``monotonic_stamps``        no stamp earlier than its predecessor on any stamped topic
``no_missed_steps``         lock-step only: every expected sample present, no ``odom`` gap,
                            every sample with its surface and its command, and no missed
                            step in the plant's last ``/diagnostics`` report
==========================  ===============================================================

The spec: a YAML file; the bag's scenario name (``ismc_run`` → ``scenario``) selects
``<scenario>.yaml`` from the shipped specs by default (``config/specs/`` of the source tree,
then ``share/ismc_controller/specs/`` under ``AMENT_PREFIX_PATH`` and ``sys.prefix``)::

    scenario: paper_b                  # what it was written for (a mismatch is reported)
    description: one line
    expected_verdict: pass             # optional, pass | fail: what the paper predicts
    window: [3.0, 10.0]                # optional: the error window of the metrics [s]
    metrics:                           # metric name -> a bound, or a list of bounds
      rms_position_error: {max: 0.005, why: matched disturbance rejected}
      settling_time: {is_null: false, max: 2.0, why: settles below 5 cm}
      first_time_below_threshold: {is_null: true}   # must be null
      max_abs_s1: [{max: 0.03}, {min: 0.0}]
    invariants:                        # optional: override the defaults above
      surface_bound: 0.03              # a number, or false to skip
      no_missed_steps: true

A bound holds ``min`` and/or ``max`` (inclusive; a null value fails them: "never settles"
fails ``settling_time: {max: 2.0}``), and/or ``is_null`` (true: must be null, false: must
not be), and an optional ``why`` printed with a failure.  Metric names are those of
:data:`SPEC_METRICS`.

ROS-free: the bag is decoded by mcap_ros2 through :mod:`ismc_controller.bag.reader`;
matplotlib is imported only by ``--plots`` (:mod:`ismc_controller.bag.plots`).
"""

from __future__ import annotations

import argparse
import array
import dataclasses
import json
import math
import os
from pathlib import Path
import sys
from types import SimpleNamespace
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

from ismc_controller.bag.reader import BagError, open_bag
from ismc_controller.core.metrics import DEFAULT_WINDOW, METRIC_KEYS
from ismc_controller.core.run_series import series_metrics
from ismc_controller.core.timing import period_nanoseconds, seconds, stamp_nanoseconds, step_count
from ismc_controller.system.scenarios import Scenario
import numpy as np
import yaml

PathLike = Union[str, os.PathLike]

#: Topics the check cannot do without (relative: they resolve in the run's namespace).
REQUIRED_TOPICS = ('odom', 'reference', 'cmd_vel', 'ismc/tracking_error',
                   'ismc/sliding_surface')
#: The message types the check reads the required topics as.
REQUIRED_TYPES = {
    'odom': ('nav_msgs/msg/Odometry',),
    'reference': ('nav_msgs/msg/Odometry',),
    'cmd_vel': ('geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped'),
    'ismc/tracking_error': ('geometry_msgs/msg/Vector3Stamped',),
    'ismc/sliding_surface': ('geometry_msgs/msg/Vector3Stamped',),
}
#: The run's topics: their stamps and numeric fields are checked when present.
RUN_TOPICS = REQUIRED_TOPICS + ('ismc/nominal_cmd', 'ismc/switching_cmd',
                                'sim_plant/disturbance', 'reference_path', '/clock')
#: The topic whose name gives the namespace of the run.
ANCHOR_TOPIC = 'ismc/tracking_error'
#: Name of the bag's run-context metadata record (written by ``ismc_record``).
RUN_METADATA = 'ismc_run'
#: The invariants and their default settings (see the module docstring).
DEFAULT_INVARIANTS: Mapping[str, Any] = {
    'surface_starts_at_zero': True,
    'surface_bound': 0.03,  # [rad] for s1, [m] for s2
    'command_limits': True,
    'finite_values': True,
    'monotonic_stamps': True,
    'no_missed_steps': True,
}
#: Bag-level figures a spec may bound besides the metrics of :data:`METRIC_KEYS`.
BAG_FIGURES = ('commands_received', 'samples_missing_surface', 'samples_without_command',
               'expected_samples', 'missed_steps', 'odom_stamp_gaps', 'odom_missing_steps',
               'non_finite_values', 'max_abs_command_v', 'max_abs_command_w',
               'plant_reported_missed_steps')
#: Every name a spec may bound.
SPEC_METRICS = tuple(METRIC_KEYS) + BAG_FIGURES
#: A stamp step of more than this many periods is a gap in the odometry.
GAP_FACTOR = 1.5
#: Relative slack of the command-limit check (the clip is exact; this covers float rounding).
LIMIT_TOLERANCE = 1e-9

_SPEC_KEYS = ('scenario', 'description', 'expected_verdict', 'window', 'metrics',
              'invariants')
_BOUND_KEYS = ('min', 'max', 'is_null', 'why')


class SpecError(ValueError):
    """A spec file cannot be used; the message is one line naming the file and the key."""


# ------------------------------------------------------------------------------------- spec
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
    candidates = [Path(__file__).resolve().parents[2] / 'config' / 'specs']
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


# ------------------------------------------------------------------------------ the report
@dataclasses.dataclass
class Check:
    """
    One line of the verdict table.

    :ivar name: the metric or invariant name.
    :ivar kind: ``metric`` (a spec bound) or ``invariant``.
    :ivar value: the measured value (JSON-ready).
    :ivar bound: the bound as text.
    :ivar ok: True passed, False failed, None skipped.
    :ivar why: what the bound stands for, or why it was skipped.
    """

    name: str
    kind: str
    value: Any
    bound: str
    ok: Optional[bool]
    why: str = ''

    def reason(self) -> str:
        """:return: one line saying what failed (or was skipped) and why."""
        text = f'{self.name} = {_format_value(self.value)}, required {self.bound}'
        return text + (f' ({self.why})' if self.why else '')


@dataclasses.dataclass
class RunSeries:
    """
    The series of a run as recorded, for the plots (times from the first sample [s]).

    :ivar t: (N,) sample times (``ismc/tracking_error`` stamps) [s].
    :ivar s: (N, 2) sliding variable s1 [rad], s2 [m].
    :ivar u: (N, 2) command v [m/s], w [rad/s], the one answering each sample.
    :ivar position_error: (N,) ‖(xe, ye)‖ [m].
    :ivar odom_t: (M,) odometry stamps [s].
    :ivar odom: (M, 3) robot x, y [m], θ wrapped [rad].
    :ivar reference_t: (K,) reference stamps [s].
    :ivar reference: (K, 3) reference xr, yr [m], θr wrapped [rad].
    """

    t: np.ndarray
    s: np.ndarray
    u: np.ndarray
    position_error: np.ndarray
    odom_t: np.ndarray
    odom: np.ndarray
    reference_t: np.ndarray
    reference: np.ndarray


@dataclasses.dataclass
class CheckReport:
    """
    Everything ``ismc_check`` found in one bag.

    :ivar path: the bag checked.
    :ivar scenario: the scenario name from ``ismc_run``, or None.
    :ivar description: its description.
    :ivar namespace: the run's namespace (``''`` for none).
    :ivar run_mode: ``lockstep`` or ``real_time`` (None if unknown).
    :ivar controller_mode: ``ismc`` or ``nominal`` (None if unknown).
    :ivar control_rate: [Hz], or None.
    :ivar duration: the scenario's duration [s], or None.
    :ivar parameters: the scenario rebuilt from ``ismc_run`` → ``parameters``, or None.
    :ivar spec: the spec used.
    :ivar metrics: the run metrics (:data:`METRIC_KEYS` and the series counts; None values
        when they could not be computed, see ``metrics_error``).
    :ivar metrics_error: why the metrics could not be computed, or None.
    :ivar figures: the bag-level figures of :data:`BAG_FIGURES`.
    :ivar message_counts: messages per topic.
    :ivar rates: message rate per topic [Hz] from the log-time span (None below 2 messages).
    :ivar stamps: per stamped run topic: ``monotonic``, ``backwards``, ``repeated``.
    :ivar non_finite: NaN/Inf count per run topic.
    :ivar surface_at_start: (s1, s2) of the first sliding-surface sample, or None.
    :ivar checks: the verdict table.
    :ivar verdict: ``{"result": "pass"|"fail", "reasons": [...]}`` (+ ``expected``).
    :ivar notes: remarks (missing metadata, spec mismatch, ...).
    :ivar recovery: the :class:`~ismc_controller.bag.recover.RecoveryReport` when the bag was
        recovered first, or None.
    :ivar series: the recorded series (for the plots; not in the JSON).
    """

    path: str
    scenario: Optional[str] = None
    description: str = ''
    namespace: str = ''
    run_mode: Optional[str] = None
    controller_mode: Optional[str] = None
    control_rate: Optional[float] = None
    duration: Optional[float] = None
    parameters: Optional[Scenario] = None
    spec: Spec = dataclasses.field(default_factory=Spec)
    metrics: Dict[str, Any] = dataclasses.field(default_factory=dict)
    metrics_error: Optional[str] = None
    figures: Dict[str, Any] = dataclasses.field(default_factory=dict)
    message_counts: Dict[str, int] = dataclasses.field(default_factory=dict)
    rates: Dict[str, Optional[float]] = dataclasses.field(default_factory=dict)
    stamps: Dict[str, Dict[str, Any]] = dataclasses.field(default_factory=dict)
    non_finite: Dict[str, int] = dataclasses.field(default_factory=dict)
    surface_at_start: Optional[Tuple[float, float]] = None
    checks: List[Check] = dataclasses.field(default_factory=list)
    verdict: Dict[str, Any] = dataclasses.field(default_factory=dict)
    notes: List[str] = dataclasses.field(default_factory=list)
    recovery: Any = None
    series: Optional[RunSeries] = None

    @property
    def passed(self) -> bool:
        """:return: True if the verdict is pass."""
        return self.verdict.get('result') == 'pass'

    def values(self) -> Dict[str, Any]:
        """:return: every name a spec may bound → its value (metrics and bag figures)."""
        merged = {key: self.metrics.get(key) for key in METRIC_KEYS}
        merged.update(self.metrics)
        merged.update(self.figures)
        return merged

    def to_json(self) -> Dict[str, Any]:
        """
        Build the JSON report (non-finite floats become strings: JSON has no NaN).

        :return: a mapping with the metric keys at the top level, ``message_counts``,
            ``verdict`` and the rest (see the class attributes).
        """
        data: Dict[str, Any] = {
            'bag': self.path, 'scenario': self.scenario, 'description': self.description,
            'namespace': self.namespace, 'run_mode': self.run_mode,
            'controller_mode': self.controller_mode, 'control_rate': self.control_rate,
            'duration': self.duration,
            'spec': {'path': self.spec.path, 'scenario': self.spec.scenario,
                     'expected_verdict': self.spec.expected_verdict,
                     'window': list(self.spec.window)},
        }
        data.update({key: self.metrics.get(key) for key in METRIC_KEYS})
        data.update(self.metrics)
        data['metrics_error'] = self.metrics_error
        data.update(self.figures)
        data.update({
            'message_counts': dict(self.message_counts), 'rates': dict(self.rates),
            'stamps': self.stamps, 'non_finite': dict(self.non_finite),
            'surface_at_start': None if self.surface_at_start is None
            else list(self.surface_at_start),
            'checks': [dataclasses.asdict(c) for c in self.checks],
            'notes': list(self.notes),
            'recovery': None if self.recovery is None else _recovery_json(self.recovery),
            'verdict': dict(self.verdict),
        })
        return _json_safe(data)

    def to_text(self) -> str:
        """
        Write the report for a person: the run, the verdict table, the topics, the verdict.

        :return: the text (no trailing newline).
        """
        lines = [f'ismc_check {self.path}']
        if self.scenario:
            lines.append(f'  scenario {self.scenario}'
                         + (f': {self.description}' if self.description else ''))
        rate = f' at {self.control_rate:g} Hz' if self.control_rate else ''
        samples = self.metrics.get('samples')
        expected = self.figures.get('expected_samples')
        lines.append(f'  run: {self.run_mode or "unknown timing"}{rate}, law '
                     f'{self.controller_mode or "unknown"}, namespace '
                     f'{self.namespace or "/"}, {samples if samples is not None else "?"} '
                     'samples' + (f' ({expected} expected)' if expected is not None else ''))
        lines.append(f'  spec: {self.spec.path or "none (invariants only)"}'
                     + (f' — {self.spec.description}' if self.spec.description else ''))
        for note in self.notes:
            lines.append(f'  note: {note}')
        lines.append('')
        rows = [(c.name if c.kind == 'metric' else f'[inv] {c.name}', _format_value(c.value),
                 c.bound, {True: 'ok', False: 'FAIL', None: 'skip'}[c.ok]) for c in self.checks]
        lines.extend(_table(('check', 'value', 'bound', 'ok'), rows))
        bounded = {c.name for c in self.checks}
        others = [(k, _format_value(self.metrics.get(k))) for k in METRIC_KEYS
                  if k not in bounded]
        if others:
            lines.append('')
            lines.append('other metrics: ' + ', '.join(f'{k} {v}' for k, v in others))
        lines.append('')
        topic_rows = []
        for topic, count in self.message_counts.items():
            rate_value = self.rates.get(topic)
            stamp = self.stamps.get(topic)
            stamp_text = '-' if stamp is None else ('monotonic' if stamp['monotonic']
                                                    else f'{stamp["backwards"]} backwards')
            if stamp is not None and stamp['repeated']:
                stamp_text += f', {stamp["repeated"]} repeated'
            topic_rows.append((topic, str(count),
                               '-' if rate_value is None else f'{rate_value:.1f}', stamp_text,
                               str(self.non_finite.get(topic, '-'))))
        lines.extend(_table(('topic', 'messages', 'rate [Hz]', 'stamps', 'NaN/Inf'),
                            topic_rows))
        lines.append('')
        result = self.verdict.get('result', '?').upper()
        expected_verdict = self.verdict.get('expected')
        tail = ''
        if expected_verdict:
            agrees = expected_verdict == self.verdict.get('result')
            tail = (f' (as the spec expects: {self.spec.description or "the paper"})' if agrees
                    else f' (the spec expects {expected_verdict.upper()})')
        lines.append(f'verdict: {result}{tail}')
        for reason in self.verdict.get('reasons', []):
            lines.append(f'  - {reason}')
        return '\n'.join(lines)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> List[str]:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = ['  '.join(str(h).ljust(w) for h, w in zip(header, widths)).rstrip(),
             '  '.join('-' * w for w in widths)]
    for row in rows:
        lines.append('  '.join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip())
    return lines


def _format_value(value: Any) -> str:
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple)):
        return '(' + ', '.join(_format_value(v) for v in value) + ')'
    return str(value)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else str(value)
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    return value


def _recovery_json(recovery: Any) -> Dict[str, Any]:
    return {'source': recovery.path, 'repaired': recovery.out_path,
            'file_size': recovery.file_size, 'bytes_read': recovery.bytes_read,
            'stop_reason': recovery.stop_reason,
            'data_section_complete': recovery.data_section_complete,
            'chunks_recovered': recovery.chunks_recovered,
            'messages_recovered': recovery.messages_recovered,
            'messages_per_topic': dict(recovery.messages_per_topic),
            'dropped': dict(recovery.dropped)}


# ------------------------------------------------------------------------------ bag reading
def _count_non_finite(value: Any) -> int:
    """Count NaN/Inf in every float of a decoded message (SimpleNamespace tree)."""
    if isinstance(value, float):
        return 0 if math.isfinite(value) else 1
    if isinstance(value, SimpleNamespace):
        # mcap_ros2's message classes keep their fields in __slots__ (vars() is empty).
        fields = getattr(type(value), '__slots__', None) or list(vars(value))
        return sum(_count_non_finite(getattr(value, name)) for name in fields)
    if isinstance(value, array.array):
        return int(np.count_nonzero(~np.isfinite(value))) if value.typecode in 'fd' else 0
    if isinstance(value, (list, tuple)):
        if value and isinstance(value[0], float):
            return sum(1 for v in value if isinstance(v, float) and not math.isfinite(v))
        return sum(_count_non_finite(v) for v in value)
    return 0


def _stamp_ns(message: Any) -> Optional[int]:
    header = getattr(message, 'header', None)
    stamp = getattr(header, 'stamp', None) if header is not None \
        else getattr(message, 'clock', None)
    if stamp is None:
        return None
    return stamp_nanoseconds(stamp)


def _pose(message: Any) -> Tuple[float, float, float, float, float, float]:
    pose = message.pose.pose
    o = pose.orientation
    return (pose.position.x, pose.position.y, o.x, o.y, o.z, o.w)


def _yaw(quaternions: np.ndarray) -> np.ndarray:
    """Heading of (x, y, z, w) rows [rad], wrapped to (−π, π]."""
    x, y, z, w = (quaternions[:, i] for i in range(4))
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _resolve_namespace(path: PathLike, topics: Sequence[str],
                       namespace: Optional[str]) -> str:
    if namespace is not None:
        namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
        return namespace
    suffix = '/' + ANCHOR_TOPIC
    candidates = sorted({t[:-len(suffix)] for t in topics if t.endswith(suffix)})
    if not candidates:
        raise BagError(path, f'required topic {ANCHOR_TOPIC} is not in the bag (topics: '
                       f'{", ".join(topics) or "none"}): not a recording of an ISMC run?')
    if len(candidates) > 1:
        raise BagError(path, f'the bag holds several runs (namespaces '
                       f'{", ".join(c or "/" for c in candidates)}); choose one with '
                       '--namespace')
    return candidates[0]


def _resolve(namespace: str, topic: str) -> str:
    return topic if topic.startswith('/') else f'{namespace}/{topic}'


@dataclasses.dataclass
class _Recording:
    """What one pass over the bag collects."""

    counts: Dict[str, int] = dataclasses.field(default_factory=dict)
    first_log: Dict[str, int] = dataclasses.field(default_factory=dict)
    last_log: Dict[str, int] = dataclasses.field(default_factory=dict)
    non_finite: Dict[str, int] = dataclasses.field(default_factory=dict)
    stamps: Dict[str, List[int]] = dataclasses.field(default_factory=dict)
    error: List[Tuple[int, Tuple[float, float, float]]] = dataclasses.field(
        default_factory=list)
    surface: List[Tuple[int, Tuple[float, float, float]]] = dataclasses.field(
        default_factory=list)
    commands: List[Tuple[float, float]] = dataclasses.field(default_factory=list)
    # cmd_vel messages logged before the first tracking-error sample: in real time these are
    # the controller's watchdog zeros while it waited for odometry (they answer no sample).
    early_commands: int = 0
    odom: List[Tuple[int, Tuple[float, ...]]] = dataclasses.field(default_factory=list)
    reference: List[Tuple[int, Tuple[float, ...]]] = dataclasses.field(default_factory=list)
    diagnostics_mode: Optional[str] = None
    plant_missed_steps: Optional[int] = None


def _read(path: PathLike, namespace: Optional[str]
          ) -> Tuple[str, Dict[str, str], _Recording, List[str]]:
    """Read the bag once: its run metadata and every series and statistic the check needs."""
    with open_bag(path) as bag:
        topics = list(bag.topics())
        namespace = _resolve_namespace(path, topics, namespace)
        names = {topic: _resolve(namespace, topic) for topic in RUN_TOPICS}
        missing = [names[t] for t in REQUIRED_TOPICS if names[t] not in topics]
        if missing:
            raise BagError(path, f'required topic{"s" if len(missing) > 1 else ""} '
                           f'{", ".join(missing)} not in the bag (topics: '
                           f'{", ".join(topics)})')
        info = bag.topics()
        for relative, types in REQUIRED_TYPES.items():
            found = info[names[relative]].type_name
            if found not in types:
                raise BagError(path, f'has type {found or "(no schema)"}, expected '
                               f'{" or ".join(types)}', topic=names[relative])
        metadata: Dict[str, str] = {}
        notes: List[str] = []
        if RUN_METADATA in bag.metadata_names():
            metadata = bag.metadata(RUN_METADATA)
        else:
            notes.append(f'no {RUN_METADATA!r} metadata record: scenario, parameters and '
                         'timing unknown, the checks that need them are skipped')
        recording = _Recording(counts={topic: 0 for topic in topics})  # channel order
        run_topics = {name: relative for relative, name in names.items() if name in topics}
        for item in bag.messages():
            topic = item.topic
            recording.counts[topic] += 1
            recording.first_log.setdefault(topic, item.log_time_ns)
            recording.last_log[topic] = item.log_time_ns
            message = item.message
            relative = run_topics.get(topic)
            if relative is None:
                if topic.endswith('/diagnostics'):
                    _read_diagnostics(message, recording)
                continue
            recording.non_finite[topic] = recording.non_finite.get(topic, 0) \
                + _count_non_finite(message)
            stamp = _stamp_ns(message)
            if stamp is not None:
                recording.stamps.setdefault(topic, []).append(stamp)
            if relative == 'ismc/tracking_error':
                v = message.vector
                recording.error.append((stamp, (v.x, v.y, v.z)))
            elif relative == 'ismc/sliding_surface':
                v = message.vector
                recording.surface.append((stamp, (v.x, v.y, v.z)))
            elif relative == 'cmd_vel':
                twist = getattr(message, 'twist', message)  # Twist or TwistStamped
                recording.commands.append((twist.linear.x, twist.angular.z))
                if not recording.error:
                    recording.early_commands += 1
            elif relative == 'odom':
                recording.odom.append((stamp, _pose(message)))
            elif relative == 'reference':
                recording.reference.append((stamp, _pose(message)))
    return namespace, metadata, recording, notes


def _read_diagnostics(message: Any, recording: _Recording) -> None:
    for status in getattr(message, 'status', []):
        for pair in getattr(status, 'values', []):
            if pair.key == 'mode' and pair.value in ('ismc', 'nominal'):
                recording.diagnostics_mode = pair.value
            elif pair.key == 'missed_steps' and str(pair.value).isdigit():
                recording.plant_missed_steps = int(pair.value)


# --------------------------------------------------------------------------------- checking
def _run_context(report: CheckReport, metadata: Mapping[str, str],
                 recording: _Recording) -> None:
    report.scenario = metadata.get('scenario') or None
    report.description = metadata.get('description', '')
    mode = metadata.get('mode')
    report.run_mode = mode if mode in ('lockstep', 'real_time') else None
    if 'parameters' in metadata:
        try:
            data = yaml.safe_load(metadata['parameters'])
            report.parameters = Scenario.from_ros_parameters(
                data or {}, name=report.scenario or 'custom', description=report.description)
        except (yaml.YAMLError, ValueError) as error:
            report.notes.append(f'the parameters of {RUN_METADATA!r} do not parse '
                                f'({" ".join(str(error).split())[:200]}): the checks that '
                                'need them are skipped')
    elif metadata:
        report.notes.append(f'{RUN_METADATA!r} has no parameters: the checks that need them '
                            'are skipped')
    if report.parameters is not None:
        report.controller_mode = report.parameters.controller.mode
        report.control_rate = report.parameters.plant.odom_rate
        report.duration = report.parameters.plant.duration
    else:
        report.controller_mode = recording.diagnostics_mode
        try:
            report.control_rate = float(metadata['control_rate'])
        except (KeyError, ValueError):
            pass
    if report.run_mode is None and recording.counts.get('/clock'):
        report.run_mode = 'lockstep'  # only the lock-step plant publishes /clock
        if metadata:
            report.notes.append('timing not in the metadata: /clock present, taken as '
                                'lock-step')


def _compute_series(report: CheckReport, recording: _Recording) -> None:
    if report.run_mode == 'real_time' and recording.early_commands:
        # In lock-step the controller sends nothing before the first odometry, and a tie in
        # log time may put sample 0's command first; in real time these are watchdog zeros.
        report.notes.append(f'{recording.early_commands} command(s) before the first sample '
                            '(watchdog zeros while waiting for odometry) left out')
        recording.commands = recording.commands[recording.early_commands:]
    stamps = sorted({stamp for stamp, _ in recording.error})
    usable = len(stamps)
    without_command = max(0, len(stamps) - len(recording.commands))
    if without_command:
        usable = len(recording.commands)
        kept = set(stamps[:usable])
        report.notes.append(f'{without_command} sample(s) at the end have no command (the '
                            'recording stops between a sample and its cmd_vel); left out of '
                            'the metrics')
    else:
        kept = set(stamps)
    error = [(s, v) for s, v in recording.error if s in kept]
    report.figures['samples_without_command'] = without_command
    report.figures['max_abs_command_v'] = _finite_max_abs([c[0] for c in recording.commands])
    report.figures['max_abs_command_w'] = _finite_max_abs([c[1] for c in recording.commands])
    try:
        report.metrics = series_metrics(error, recording.surface, recording.commands,
                                        window=report.spec.window)
    except ValueError as problem:
        report.metrics_error = str(problem)
        report.metrics = {key: None for key in METRIC_KEYS}
        report.metrics['samples'] = len(stamps)
    if report.metrics.get('samples') is None:
        report.metrics['samples'] = len(stamps)
    origin = stamps[0] if stamps else 0
    errors = dict(error)
    surfaces = dict(recording.surface)
    used = stamps[:usable]
    report.series = RunSeries(
        t=np.array([seconds(s - origin) for s in used]),
        s=np.array([surfaces.get(s, (0.0, 0.0))[:2] for s in used], dtype=float).reshape(-1, 2),
        u=np.array(recording.commands[:usable], dtype=float).reshape(-1, 2),
        position_error=np.array([math.hypot(*errors[s][:2]) for s in used]),
        odom_t=np.array([seconds(s - origin) for s, _ in recording.odom]),
        odom=_poses(recording.odom),
        reference_t=np.array([seconds(s - origin) for s, _ in recording.reference]),
        reference=_poses(recording.reference))


def _poses(rows: List[Tuple[int, Tuple[float, ...]]]) -> np.ndarray:
    data = np.array([values for _, values in rows], dtype=float).reshape(-1, 6)
    return np.column_stack([data[:, 0], data[:, 1], _yaw(data[:, 2:6])])


def _finite_max_abs(values: Sequence[float]) -> Optional[float]:
    finite = [abs(v) for v in values if math.isfinite(v)]
    return max(finite) if finite else None


def _topic_statistics(report: CheckReport, recording: _Recording) -> None:
    report.message_counts = dict(recording.counts)
    for topic, count in recording.counts.items():
        span = recording.last_log.get(topic, 0) - recording.first_log.get(topic, 0)
        report.rates[topic] = (count - 1) / seconds(span) if count >= 2 and span > 0 else None
    for topic, stamps in recording.stamps.items():
        steps = np.diff(np.array(stamps, dtype=np.int64))
        backwards, repeated = int(np.sum(steps < 0)), int(np.sum(steps == 0))
        report.stamps[topic] = {'monotonic': backwards == 0, 'backwards': backwards,
                                'repeated': repeated}
    report.non_finite = dict(recording.non_finite)
    report.figures['non_finite_values'] = sum(recording.non_finite.values())
    if recording.surface:
        first = min(recording.surface, key=lambda item: item[0])[1]
        report.surface_at_start = (first[0], first[1])


def _step_statistics(report: CheckReport, recording: _Recording) -> None:
    figures = report.figures
    figures['commands_received'] = len(recording.commands)
    figures['samples_missing_surface'] = report.metrics.get('samples_missing_surface')
    if figures['samples_missing_surface'] is None:
        surfaces = {s for s, _ in recording.surface}
        figures['samples_missing_surface'] = sum(
            1 for s in {s for s, _ in recording.error} if s not in surfaces)
    figures['expected_samples'] = None
    figures['missed_steps'] = None
    figures['odom_stamp_gaps'] = None
    figures['odom_missing_steps'] = None
    figures['plant_reported_missed_steps'] = recording.plant_missed_steps
    if not report.control_rate or report.control_rate <= 0:
        return
    period = period_nanoseconds(report.control_rate)
    odom_stamps = np.array([s for s, _ in recording.odom], dtype=np.int64)
    steps = np.diff(odom_stamps)
    gaps = steps[steps > GAP_FACTOR * period]
    figures['odom_stamp_gaps'] = int(gaps.size)
    figures['odom_missing_steps'] = int(sum(round(g / period) - 1 for g in gaps))
    if report.run_mode == 'lockstep' and report.duration:
        expected = step_count(report.duration, period) + 1
        figures['expected_samples'] = expected
        figures['missed_steps'] = expected - len({s for s, _ in recording.error})


def _spec_checks(report: CheckReport) -> List[Check]:
    values = report.values()
    checks = []
    for bound in report.spec.bounds:
        value = values.get(bound.metric)
        why = bound.why
        if report.metrics_error and bound.metric in METRIC_KEYS:
            why = f'metrics not computed: {report.metrics_error}'
        checks.append(Check(bound.metric, 'metric', value, bound.describe(),
                            bound.holds(value), why))
    return checks


def _invariant_checks(report: CheckReport) -> List[Check]:
    settings = report.spec.invariants
    checks: List[Check] = []

    def add(name: str, value: Any, bound: str, ok: Optional[bool], why: str) -> None:
        if settings.get(name) is False:
            checks.append(Check(name, 'invariant', value, bound, None, 'switched off by the '
                                'spec'))
        else:
            checks.append(Check(name, 'invariant', value, bound, ok, why))

    start = report.surface_at_start
    add('surface_starts_at_zero', None if start is None else list(start), '(0, 0) exactly',
        None if start is None else (start[0] == 0.0 and start[1] == 0.0),
        's(t0) = 0: no reaching phase' if start is not None else 'no surface sample')

    bound = settings.get('surface_bound')
    s_max = [report.metrics.get('max_abs_s1'), report.metrics.get('max_abs_s2')]
    if report.controller_mode == 'nominal':
        checks.append(Check('surface_bound', 'invariant', s_max, f'<= {bound}'
                            if bound else 'off', None, 'nominal law: s is only monitored'))
    elif report.controller_mode is None:
        checks.append(Check('surface_bound', 'invariant', s_max, f'<= {bound}'
                            if bound else 'off', None, 'controller mode unknown'))
    elif bound is False:
        checks.append(Check('surface_bound', 'invariant', s_max, 'off', None,
                            'switched off by the spec'))
    else:
        ok = None if None in s_max else all(v <= bound for v in s_max)
        checks.append(Check('surface_bound', 'invariant', s_max, f'|s1|, |s2| <= {bound:g}',
                            ok, 'sliding kept' if ok is not None
                            else f'metrics not computed: {report.metrics_error}'))

    limits = report.parameters.controller if report.parameters is not None else None
    v_max = limits.v_max if limits is not None else 0.0
    w_max = limits.w_max if limits is not None else 0.0
    measured = [report.figures.get('max_abs_command_v'), report.figures.get('max_abs_command_w')]
    if limits is None or (v_max <= 0.0 and w_max <= 0.0):
        checks.append(Check('command_limits', 'invariant', measured, 'none set', None,
                            'no v_max/w_max in the parameters' if limits is not None
                            else 'parameters unknown'))
    else:
        ok = True
        for value, limit in zip(measured, (v_max, w_max)):
            if limit > 0.0 and value is not None and value > limit * (1 + LIMIT_TOLERANCE):
                ok = False
        text = ', '.join(f'|{n}| <= {lim:g}' for n, lim in (('v', v_max), ('w', w_max))
                         if lim > 0.0)
        add('command_limits', measured, text, ok, 'the v_max/w_max parameters')

    total = report.figures.get('non_finite_values', 0)
    bad_topics = {t: n for t, n in report.non_finite.items() if n}
    add('finite_values', total, '0', total == 0,
        'NaN/Inf in ' + ', '.join(f'{t} ({n})' for t, n in bad_topics.items())
        if bad_topics else 'no NaN/Inf in any decoded field')

    backwards = {t: s['backwards'] for t, s in report.stamps.items() if s['backwards']}
    add('monotonic_stamps', sum(backwards.values()), '0 backwards', not backwards,
        'backwards in ' + ', '.join(f'{t} ({n})' for t, n in backwards.items())
        if backwards else 'every stamped topic')

    figures = report.figures
    if report.run_mode != 'lockstep' or figures.get('expected_samples') is None:
        checks.append(Check('no_missed_steps', 'invariant', figures.get('missed_steps'),
                            '0', None, 'lock-step runs only' if report.run_mode != 'lockstep'
                            else 'duration or rate unknown'))
    else:
        problems = []
        samples = figures['expected_samples'] - figures['missed_steps']
        if figures['missed_steps'] > 0:
            last = report.series.t[-1] if report.series is not None and \
                report.series.t.size else 0.0
            problems.append(f'{samples} of {figures["expected_samples"]} samples '
                            f'({figures["missed_steps"]} missed; the last at {last:g} s)')
        elif figures['missed_steps'] < 0:
            problems.append(f'{samples} samples, {-figures["missed_steps"]} more than the '
                            f'{figures["expected_samples"]} expected')
        if figures.get('odom_missing_steps'):
            problems.append(f'{figures["odom_stamp_gaps"]} gap(s) in the odom stamps, '
                            f'{figures["odom_missing_steps"]} step(s) missing')
        if figures.get('samples_missing_surface'):
            problems.append(f'{figures["samples_missing_surface"]} sample(s) without a '
                            'sliding-surface message')
        if figures.get('samples_without_command'):
            problems.append(f'{figures["samples_without_command"]} sample(s) without a '
                            'command')
        if figures.get('plant_reported_missed_steps'):
            # A step the plant gave up waiting on may still have its sample (the answer came
            # late); the plant's own count in /diagnostics is the authority.
            problems.append(f'the plant reports {figures["plant_reported_missed_steps"]} '
                            'missed step(s) in /diagnostics')
        add('no_missed_steps', figures['missed_steps'], '0', not problems,
            '; '.join(problems) if problems else
            f'{figures["expected_samples"]} samples, one command each')
    return checks


def _verdict(report: CheckReport) -> None:
    checks = []
    if report.metrics_error:
        checks.append(Check('metrics', 'invariant', None, 'computable', False,
                            report.metrics_error))
    checks.extend(_spec_checks(report))
    checks.extend(_invariant_checks(report))
    report.checks = checks
    failed = [c.reason() for c in checks if c.ok is False]
    report.verdict = {'result': 'fail' if failed else 'pass', 'reasons': failed}
    if report.spec.expected_verdict:
        report.verdict['expected'] = report.spec.expected_verdict


def _choose_spec(report: CheckReport, spec: Union[None, PathLike, Spec]) -> Spec:
    if isinstance(spec, Spec):
        return spec
    if spec is not None:
        return load_spec(spec)
    if report.scenario:
        path = find_spec(report.scenario)
        if path is not None:
            return load_spec(path)
        report.notes.append(f'no shipped spec for scenario {report.scenario!r}: invariants '
                            'only (give one with --spec)')
    return Spec()


def check_bag(path: PathLike, spec: Union[None, PathLike, Spec] = None, *,
              namespace: Optional[str] = None) -> CheckReport:
    """
    Check one recorded run.

    :param path: the ``.mcap`` file (or a bag directory holding one).
    :param spec: a :class:`Spec`, a spec file or a shipped spec's name; None: the shipped
        spec of the bag's scenario if there is one, else the invariants only.
    :param namespace: the run's namespace; None: found from ``…/ismc/tracking_error``.
    :return: the report (``.metrics``, ``.verdict``, ``.to_json()``, ``.to_text()``).
    :raises BagError: if the bag cannot be read, or a required topic is missing.
    :raises SpecError: if the spec cannot be used.
    """
    if isinstance(spec, (str, os.PathLike)):
        spec = load_spec(spec)  # a bad spec fails before the bag is read
    namespace, metadata, recording, notes = _read(path, namespace)
    report = CheckReport(path=str(path), namespace=namespace, notes=notes)
    _run_context(report, metadata, recording)
    report.spec = _choose_spec(report, spec)
    if report.spec.scenario and report.scenario and report.spec.scenario != report.scenario:
        report.notes.append(f'the spec was written for {report.spec.scenario!r}, the bag is '
                            f'{report.scenario!r}')
    _compute_series(report, recording)
    _topic_statistics(report, recording)
    _step_statistics(report, recording)
    _verdict(report)
    return report


def recover_and_check(path: PathLike, repaired: Optional[PathLike] = None,
                      spec: Union[None, PathLike, Spec] = None, *,
                      namespace: Optional[str] = None) -> CheckReport:
    """
    Recover an unfinished bag into a finished copy, then check the copy.

    :param path: the damaged (truncated, killed-recorder) ``.mcap`` file; left untouched.
    :param repaired: where the copy goes (replaced if it exists); default
        ``<BAG stem>.recovered.mcap`` beside it.
    :param spec: as for :func:`check_bag`.
    :param namespace: as for :func:`check_bag`.
    :return: the report of the copy, with ``.recovery`` set.
    :raises BagError: if nothing can be recovered or the copy cannot be checked.
    :raises SpecError: if the spec cannot be used.
    """
    from ismc_controller.bag.recover import recover

    if isinstance(spec, (str, os.PathLike)):
        spec = load_spec(spec)
    source = Path(path)
    target = Path(repaired) if repaired is not None else default_repaired_path(source)
    recovery = recover(source, target, overwrite=True)
    report = check_bag(target, spec, namespace=namespace)
    report.recovery = recovery
    return report


def default_repaired_path(path: PathLike) -> Path:
    """
    Name the repaired copy of a bag.

    :param path: ``dir/run.mcap``.
    :return: ``dir/run.recovered.mcap``.
    """
    path = Path(path)
    stem = path.stem if path.suffix == '.mcap' else path.name
    return path.with_name(f'{stem}.recovered.mcap')


# ------------------------------------------------------------------------------------- CLI
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ismc_check', description='Check a recorded ISMC run (MCAP) against the '
        "paper's claims and a spec of bounds. Exit 0 pass, 1 fail, 2 unusable bag or spec.")
    parser.add_argument('bag', help='the .mcap file (or a bag directory holding one)')
    parser.add_argument('--spec', help='a spec YAML, or a shipped spec name (default: the '
                        "bag's scenario)")
    parser.add_argument('--json', type=Path, metavar='OUT', help='write the report as JSON')
    parser.add_argument('--plots', type=Path, metavar='DIR',
                        help="write the paper's Figs. 4-7 as PNGs")
    parser.add_argument('--namespace', help='the run namespace (default: found in the bag)')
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
        else:
            report = check_bag(args.bag, args.spec, namespace=args.namespace)
        print(report.to_text())
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(report.to_json(), indent=2) + '\n',
                                 encoding='utf-8')
            print(f'JSON report written to {args.json}')
        if args.plots is not None:
            try:
                from ismc_controller.bag import plots
            except ImportError as error:
                print(f'ismc_check: --plots needs matplotlib ({error})', file=sys.stderr)
                return 2
            written = plots.write_figures(report, args.plots)
            print(f'plots written to {args.plots}: {", ".join(p.name for p in written)}')
    except BagError as error:
        hint = ''
        if not args.recover and ('unfinished' in str(error) or 'truncated' in str(error)):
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


if __name__ == '__main__':
    raise SystemExit(main())
