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
The rules of ``ismc_check``: the spec's bounds and the invariants, each a function of the run.

Every rule takes what was measured (:class:`Evidence`) and the spec's settings and returns
its :class:`Check` (a line of the verdict table); nothing is shared or mutated.
:func:`evaluate` runs them all, :func:`verdict` sums them up: the run fails if any check
fails (a skipped one does not count).

A bound of the spec (:class:`~ismc_controller.bag.check.spec.Bound`) is checked against the
run's value of its metric (:func:`spec_values`: the metrics and the bag figures); when the
metrics could not be computed, the check says why, and a ``metrics`` check fails.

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
``no_guard_trips``          the controller's sliding-loss guard never tripped (its
                            ``guard_trips`` in ``/diagnostics``); skipped for bags whose
                            controller reports no such counter
``wheel_limits``            wheel layer with limits: max |ωi| and |Δωi|/Δt of
                            ``joint_states`` within ``wheels.wheel_speed_max`` /
                            ``wheel_acceleration_max``; skipped without limits
==========================  ===============================================================

An invariant that does not apply to the run (a nominal law, no limits set, a real-time run)
is skipped with the reason, whatever the spec says; one that applies but is switched off by
the spec is skipped as such (:func:`unless_switched_off`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.bag.check.spec import Bound, Spec
from ismc_controller.core.metrics import METRIC_KEYS

#: Relative slack of the command-limit check (the clip is exact; this covers float rounding).
LIMIT_TOLERANCE = 1e-9
#: Why a check is skipped when the spec switches its invariant off.
SWITCHED_OFF = 'switched off by the spec'


def format_value(value: Any) -> str:
    """
    Write a measured value for a table or a reason.

    :param value: None, a bool, a number, or a list or tuple of them.
    :return: ``null``, ``yes``/``no``, ``%.6g`` for floats, ``(a, b)`` for sequences.
    """
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple)):
        return '(' + ', '.join(format_value(v) for v in value) + ')'
    return str(value)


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
        text = f'{self.name} = {format_value(self.value)}, required {self.bound}'
        return text + (f' ({self.why})' if self.why else '')


def spec_values(metrics: Mapping[str, Any], figures: Mapping[str, Any]) -> Dict[str, Any]:
    """
    Gather every value a spec may bound.

    :param metrics: the run metrics.
    :param figures: the bag figures.
    :return: name → value: :data:`METRIC_KEYS` (None when missing), the metrics, the figures.
    """
    merged = {key: metrics.get(key) for key in METRIC_KEYS}
    merged.update(metrics)
    merged.update(figures)
    return merged


@dataclasses.dataclass(frozen=True)
class Evidence:
    """
    What the rules look at: the run as measured from the bag.

    :ivar run_mode: ``lockstep`` or ``real_time`` (None if unknown).
    :ivar controller_mode: ``ismc`` or ``nominal`` (None if unknown).
    :ivar controller: the controller parameters of the run (``v_max``, ``w_max``), or None.
    :ivar wheels: the plant's wheel-layer parameters of the run, or None.
    :ivar metrics: the run metrics.
    :ivar metrics_error: why the metrics could not be computed, or None.
    :ivar figures: the bag figures (:data:`~ismc_controller.bag.check.spec.BAG_FIGURES`).
    :ivar stamps: per stamped run topic: ``monotonic``, ``backwards``, ``repeated``.
    :ivar non_finite: NaN/Inf count per run topic.
    :ivar surface_at_start: (s1, s2) of the first sliding-surface sample, or None.
    :ivar last_sample_time: the time of the last sample used [s] (0 without samples).
    """

    run_mode: Optional[str] = None
    controller_mode: Optional[str] = None
    controller: Any = None
    wheels: Any = None
    metrics: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    metrics_error: Optional[str] = None
    figures: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    stamps: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    non_finite: Mapping[str, int] = dataclasses.field(default_factory=dict)
    surface_at_start: Optional[Tuple[float, float]] = None
    last_sample_time: float = 0.0


def unless_switched_off(check: Check, settings: Mapping[str, Any]) -> Check:
    """
    Skip the check of an invariant the spec switches off.

    :param check: the invariant's check, as computed.
    :param settings: the spec's invariant settings.
    :return: ``check``, or a copy skipped "switched off by the spec" when its setting is
        ``false``.
    """
    if settings.get(check.name) is False:
        return dataclasses.replace(check, ok=None, why=SWITCHED_OFF)
    return check


# ----------------------------------------------------------------------------- the metrics
def metrics_computable(evidence: Evidence) -> List[Check]:
    """
    Fail the run whose metrics could not be computed.

    :param evidence: the run.
    :return: one failed ``metrics`` check with the reason, or nothing.
    """
    if not evidence.metrics_error:
        return []
    return [Check('metrics', 'invariant', None, 'computable', False, evidence.metrics_error)]


def spec_checks(bounds: Sequence[Bound], evidence: Evidence) -> List[Check]:
    """
    Check each bound of the spec (see :meth:`Bound.holds`).

    :param bounds: the spec's bounds, in file order.
    :param evidence: the run.
    :return: one check per bound.
    """
    values = spec_values(evidence.metrics, evidence.figures)
    checks = []
    for bound in bounds:
        value = values.get(bound.metric)
        why = bound.why
        if evidence.metrics_error and bound.metric in METRIC_KEYS:
            why = f'metrics not computed: {evidence.metrics_error}'
        checks.append(Check(bound.metric, 'metric', value, bound.describe(),
                            bound.holds(value), why))
    return checks


# -------------------------------------------------------------------------- the invariants
def surface_starts_at_zero(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """s(t0) = (0, 0) exactly: the integral surface has no reaching phase (eq. (10))."""
    start = evidence.surface_at_start
    return unless_switched_off(Check(
        'surface_starts_at_zero', 'invariant', None if start is None else list(start),
        '(0, 0) exactly', None if start is None else (start[0] == 0.0 and start[1] == 0.0),
        's(t0) = 0: no reaching phase' if start is not None else 'no surface sample'),
        settings)


def surface_bound(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """Check max |s1|, |s2| ≤ the bound: sliding is kept (ISMC runs only)."""
    bound = settings.get('surface_bound')
    s_max = [evidence.metrics.get('max_abs_s1'), evidence.metrics.get('max_abs_s2')]
    if evidence.controller_mode == 'nominal':
        return Check('surface_bound', 'invariant', s_max, f'<= {bound}' if bound else 'off',
                     None, 'nominal law: s is only monitored')
    if evidence.controller_mode is None:
        return Check('surface_bound', 'invariant', s_max, f'<= {bound}' if bound else 'off',
                     None, 'controller mode unknown')
    if bound is False:
        return unless_switched_off(Check('surface_bound', 'invariant', s_max, 'off', None),
                                   settings)
    ok = None if None in s_max else all(v <= bound for v in s_max)
    return Check('surface_bound', 'invariant', s_max, f'|s1|, |s2| <= {bound:g}', ok,
                 'sliding kept' if ok is not None
                 else f'metrics not computed: {evidence.metrics_error}')


def command_limits(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """Every command within the ``v_max`` / ``w_max`` parameters that are set (non-zero)."""
    limits = evidence.controller
    v_max = limits.v_max if limits is not None else 0.0
    w_max = limits.w_max if limits is not None else 0.0
    measured = [evidence.figures.get('max_abs_command_v'),
                evidence.figures.get('max_abs_command_w')]
    if limits is None or (v_max <= 0.0 and w_max <= 0.0):
        return Check('command_limits', 'invariant', measured, 'none set', None,
                     'no v_max/w_max in the parameters' if limits is not None
                     else 'parameters unknown')
    ok = True
    for value, limit in zip(measured, (v_max, w_max)):
        if limit > 0.0 and value is not None and value > limit * (1 + LIMIT_TOLERANCE):
            ok = False
    text = ', '.join(f'|{n}| <= {lim:g}' for n, lim in (('v', v_max), ('w', w_max))
                     if lim > 0.0)
    return unless_switched_off(Check('command_limits', 'invariant', measured, text, ok,
                                     'the v_max/w_max parameters'), settings)


def finite_values(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """No NaN/Inf in any decoded field of the run's topics."""
    total = evidence.figures.get('non_finite_values', 0)
    bad_topics = {t: n for t, n in evidence.non_finite.items() if n}
    return unless_switched_off(Check(
        'finite_values', 'invariant', total, '0', total == 0,
        'NaN/Inf in ' + ', '.join(f'{t} ({n})' for t, n in bad_topics.items())
        if bad_topics else 'no NaN/Inf in any decoded field'), settings)


def monotonic_stamps(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """No stamp earlier than its predecessor on any stamped topic."""
    backwards = {t: s['backwards'] for t, s in evidence.stamps.items() if s['backwards']}
    return unless_switched_off(Check(
        'monotonic_stamps', 'invariant', sum(backwards.values()), '0 backwards',
        not backwards, 'backwards in ' + ', '.join(f'{t} ({n})' for t, n in backwards.items())
        if backwards else 'every stamped topic'), settings)


def no_missed_steps(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """Lock-step: every sample present, with its surface and command; none the plant missed."""
    figures = evidence.figures
    if evidence.run_mode != 'lockstep' or figures.get('expected_samples') is None:
        return Check('no_missed_steps', 'invariant', figures.get('missed_steps'), '0', None,
                     'lock-step runs only' if evidence.run_mode != 'lockstep'
                     else 'duration or rate unknown')
    problems = []
    samples = figures['expected_samples'] - figures['missed_steps']
    if figures['missed_steps'] > 0:
        problems.append(f'{samples} of {figures["expected_samples"]} samples '
                        f'({figures["missed_steps"]} missed; the last at '
                        f'{evidence.last_sample_time:g} s)')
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
        problems.append(f'{figures["samples_without_command"]} sample(s) without a command')
    if figures.get('plant_reported_missed_steps'):
        # A step the plant gave up waiting on may still have its sample (the answer came
        # late); the plant's own count in /diagnostics is the authority.
        problems.append(f'the plant reports {figures["plant_reported_missed_steps"]} '
                        'missed step(s) in /diagnostics')
    return unless_switched_off(Check(
        'no_missed_steps', 'invariant', figures['missed_steps'], '0', not problems,
        '; '.join(problems) if problems else
        f'{figures["expected_samples"]} samples, one command each'), settings)


def no_guard_trips(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """Check that the sliding-loss guard never stopped the robot."""
    trips = evidence.figures.get('guard_trips')
    if trips is None:
        return Check('no_guard_trips', 'invariant', None, '0', None,
                     'the controller reports no guard counter in /diagnostics')
    return unless_switched_off(Check(
        'no_guard_trips', 'invariant', trips, '0', trips == 0,
        f'the sliding-loss guard tripped {trips} time(s): |s| left surface_guard and the '
        'controller stopped the robot' if trips else 'the guard never tripped'), settings)


def wheel_limits(evidence: Evidence, settings: Mapping[str, Any]) -> Check:
    """Every wheel speed and acceleration in ``joint_states`` within the motor limits."""
    wheels = evidence.wheels
    measured = [evidence.figures.get('max_wheel_speed'),
                evidence.figures.get('max_wheel_acceleration')]
    if wheels is None or not wheels.enabled:
        return Check('wheel_limits', 'invariant', measured, 'none set', None,
                     'no wheel layer in the parameters' if wheels is not None
                     else 'parameters unknown')
    limits = (wheels.wheel_speed_max, wheels.wheel_acceleration_max)
    if limits == (0.0, 0.0):
        return Check('wheel_limits', 'invariant', measured, 'none set', None,
                     'no wheel_speed_max/wheel_acceleration_max set')
    if measured[0] is None:
        return Check('wheel_limits', 'invariant', measured, 'set', False,
                     'the wheel layer is on but the bag has no joint_states')
    # The acceleration is measured between samples, so a ramp is exact to rounding only.
    ok = all(value is None or limit == 0.0 or value <= limit * (1 + 1e-6)
             for value, limit in zip(measured, limits))
    text = ', '.join(f'{n} <= {lim:g}' for n, lim in (('|ω|', limits[0]), ('|dω/dt|', limits[1]))
                     if lim > 0.0)
    return unless_switched_off(Check('wheel_limits', 'invariant', measured, text, ok,
                                     'the wheels.wheel_speed_max / wheel_acceleration_max '
                                     'motor limits'), settings)


#: The invariant rules, in the order of the verdict table.
INVARIANT_RULES: Tuple[Callable[[Evidence, Mapping[str, Any]], Check], ...] = (
    surface_starts_at_zero, surface_bound, command_limits, finite_values, monotonic_stamps,
    no_missed_steps, no_guard_trips, wheel_limits)


# ----------------------------------------------------------------------------- the verdict
def evaluate(spec: Spec, evidence: Evidence) -> List[Check]:
    """
    Run every rule.

    :param spec: the bounds and the invariant settings.
    :param evidence: the run.
    :return: the verdict table: the ``metrics`` check (if they failed), the spec's bounds,
        then the invariants.
    """
    checks = metrics_computable(evidence) + spec_checks(spec.bounds, evidence)
    checks.extend(rule(evidence, spec.invariants) for rule in INVARIANT_RULES)
    return checks


def verdict(checks: Sequence[Check], expected: Optional[str] = None) -> Dict[str, Any]:
    """
    Sum the checks up.

    :param checks: the verdict table.
    :param expected: the verdict the spec expects (``pass``/``fail``), or None.
    :return: ``{"result": "pass"|"fail", "reasons": [...]}`` (+ ``expected``); the reasons
        are those of the failed checks.
    """
    failed = [c.reason() for c in checks if c.ok is False]
    result: Dict[str, Any] = {'result': 'fail' if failed else 'pass', 'reasons': failed}
    if expected:
        result['expected'] = expected
    return result
