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
The report of ``ismc_check``: what was found in one bag, assembled from the rules' results.

:func:`check_bag` reads the bag (:mod:`~ismc_controller.bag.check.extract`), chooses the
spec (:mod:`~ismc_controller.bag.check.spec`), measures the bag figures
(:mod:`~ismc_controller.bag.check.figures`) and a path run's
(:mod:`~ismc_controller.bag.check.path_rules`), runs the rules
(:mod:`~ismc_controller.bag.check.rules`, and a path run's) and puts it all in one
:class:`CheckReport`, which writes itself as JSON (:meth:`CheckReport.to_json`: the metric
keys at the top level, non-finite floats as strings) or as text for a person
(:meth:`CheckReport.to_text`: the run, the verdict table, the other figures, the topics, the
verdict).  :func:`recover_and_check` first recovers an
unfinished bag (:mod:`ismc_controller.bag.recover`) and checks the repaired copy.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

from ismc_controller.bag.check import extract, figures as bag_figures, path_rules, rules
from ismc_controller.bag.check import health as bag_health
from ismc_controller.bag.check.extract import RunSeries
from ismc_controller.bag.check.rules import Check, format_value
from ismc_controller.bag.check.spec import (choose_spec, load_spec, PATH_FIGURES, PathLike,
                                            Spec)
from ismc_controller.core.metrics import METRIC_KEYS
from ismc_controller.system.scenarios import Scenario
from ismc_controller.system.tables import json_safe, text_table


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
    :ivar figures: the bag-level figures of
        :data:`~ismc_controller.bag.check.spec.BAG_FIGURES`.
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
    :ivar health: the run's sliding health
        (:class:`~ismc_controller.bag.check.health.HealthSeries`: r over time, the WARN and
        ERROR intervals; its figures and intervals in the JSON under ``health``), or None.
    :ivar health_missing: why there is no health, or ''.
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
    health: Optional[bag_health.HealthSeries] = None
    health_missing: str = ''

    @property
    def passed(self) -> bool:
        """:return: True if the verdict is pass."""
        return self.verdict.get('result') == 'pass'

    def values(self) -> Dict[str, Any]:
        """:return: every name a spec may bound → its value (metrics and bag figures)."""
        return rules.spec_values(self.metrics, self.figures)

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
            'health': None if self.health is None else self.health.to_json(),
        })
        return json_safe(data)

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
        rows = [(c.name if c.kind == 'metric' else f'[inv] {c.name}', format_value(c.value),
                 c.bound, {True: 'ok', False: 'FAIL', None: 'skip'}[c.ok]) for c in self.checks]
        lines.extend(text_table(('check', 'value', 'bound', 'ok'), rows).splitlines())
        bounded = {c.name for c in self.checks}
        others = [(k, format_value(self.metrics.get(k))) for k in METRIC_KEYS
                  if k not in bounded]
        if others:
            lines.append('')
            lines.append('other metrics: ' + ', '.join(f'{k} {v}' for k, v in others))
        wheel_lines = [(k, format_value(self.figures.get(k))) for k in bag_figures.WHEEL_FIGURES
                       if k not in bounded and self.figures.get(k) is not None]
        if wheel_lines:
            lines.append('wheels and ground truth: '
                         + ', '.join(f'{k} {v}' for k, v in wheel_lines))
        path_lines = [(k, format_value(self.figures[k])) for k in PATH_FIGURES
                      if k not in bounded and k in self.figures]
        if path_lines:
            lines.append('path: ' + ', '.join(f'{k} {v}' for k, v in path_lines))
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
        lines.extend(text_table(('topic', 'messages', 'rate [Hz]', 'stamps', 'NaN/Inf'),
                                topic_rows).splitlines())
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


def _recovery_json(recovery: Any) -> Dict[str, Any]:
    return {'source': recovery.path, 'repaired': recovery.out_path,
            'file_size': recovery.file_size, 'bytes_read': recovery.bytes_read,
            'stop_reason': recovery.stop_reason,
            'data_section_complete': recovery.data_section_complete,
            'chunks_recovered': recovery.chunks_recovered,
            'messages_recovered': recovery.messages_recovered,
            'messages_per_topic': dict(recovery.messages_per_topic),
            'dropped': dict(recovery.dropped)}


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
    recording = extract.read(path, namespace)
    context = extract.run_context(recording)
    chosen, spec_notes = choose_spec(spec, context.scenario)
    measures = extract.measure_series(recording, context.run_mode, chosen.window)
    statistics = bag_figures.topic_statistics(recording)
    figures = dict(measures.figures)
    figures['non_finite_values'] = statistics.non_finite_values
    figures.update(bag_figures.step_figures(recording, measures, context))
    figures.update(bag_figures.wheel_figures(recording, context, chosen.window))
    series = measures.series
    path_run = path_rules.measure_path(recording, context.parameters, series.t, series.u)
    if path_run is not None:        # a path run only: another run's report is unchanged
        figures.update(path_run.figures)
    evidence = rules.Evidence(
        run_mode=context.run_mode, controller_mode=context.controller_mode,
        controller=context.parameters.controller if context.parameters is not None else None,
        wheels=context.parameters.wheels if context.parameters is not None else None,
        metrics=measures.metrics, metrics_error=measures.metrics_error, figures=figures,
        stamps=statistics.stamps, non_finite=statistics.non_finite,
        surface_at_start=statistics.surface_at_start,
        last_sample_time=series.t[-1] if series.t.size else 0.0)
    checks = rules.evaluate(chosen, evidence) + path_rules.path_checks(path_run,
                                                                       chosen.invariants)
    health, health_missing = bag_health.from_recording(recording, context.parameters)
    return CheckReport(
        path=str(path), scenario=context.scenario, description=context.description,
        namespace=recording.namespace, run_mode=context.run_mode,
        controller_mode=context.controller_mode, control_rate=context.control_rate,
        duration=context.duration, parameters=context.parameters, spec=chosen,
        metrics=measures.metrics, metrics_error=measures.metrics_error, figures=figures,
        message_counts=statistics.message_counts, rates=statistics.rates,
        stamps=statistics.stamps, non_finite=statistics.non_finite,
        surface_at_start=statistics.surface_at_start, checks=checks,
        verdict=rules.verdict(checks, chosen.expected_verdict),
        notes=[*recording.notes, *context.notes, *spec_notes, *measures.notes,
               *(health.notes if health is not None else ())],
        series=series, health=health, health_missing=health_missing)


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
    return dataclasses.replace(check_bag(target, spec, namespace=namespace), recovery=recovery)


def default_repaired_path(path: PathLike) -> Path:
    """
    Name the repaired copy of a bag.

    :param path: ``dir/run.mcap``.
    :return: ``dir/run.recovered.mcap``.
    """
    path = Path(path)
    stem = path.stem if path.suffix == '.mcap' else path.name
    return path.with_name(f'{stem}.recovered.mcap')
