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
``make robustness``: the fault-injection suite's figures, as ``robustness.json`` and a table.

Every row is one (fault, level, metric): its measured ``value``, the ``bound`` it is held to
and whether it ``held``.  All figures are lock-step and seeded (seed 0), so each is exact and
repeatable; they come from the ROS-free faulty loop
(:func:`~ismc_controller.system.fault_simulation.simulate_faults`), which one run over DDS
through the fault relay reproduces (the ``relay_vs_simulation`` row).  Case (b) (ISMC, matched
disturbance, 200 Hz, 10 s) unless a row says otherwise; errors are the *true* position error
RMS over [3, 10] s in mm.  The bounds, and why:

* **loss** (odometry or commands, independent drops p): a lost message makes the wheels hold
  the last command one period longer, so loss acts like a lower control rate at the lost
  instants.  p ≤ 5 %: within 2× the no-loss error; p ≤ 20 %: within 3× (the loop at 100 Hz, all
  periods doubled, is 2.3×); the guard never trips.
* **delay** k periods: ISMC's discontinuous term acts on s of k periods ago, and the ripple of
  sliding grows with (k + 1)·T + τ; the nominal law has no switching term and barely notices.
  Bound for k ≤ 2: ISMC stays better than the nominal law under the same disturbance and delay
  (it still pays to run it); k = 5 (25 ms > τ): sliding is lost — the bound is that the loop
  **stops safely** (the guard trips, every command finite).
* **noise** σ (on x, y and, in rad, θ): in case (b) ISMC stays better than the nominal law
  without noise.  Without disturbance (case (d)) theory says ISMC *loses* to the nominal law
  under noise (the switching term switches on noise); the ratio ISMC / nominal is shown and
  its bound is that it exceeds 1 at σ ≥ 5 mm.
* **corruption** (NaN/Inf, bad quaternions, stamps backwards or duplicated, frozen, a jump) and
  **actuator** faults: commands finite and within the configured limits (4 m/s, 6 rad/s set
  for these rows), every bad message refused and counted; RMS within the stated bound.  A
  recent stamp with another pose is what a second odometry source looks like: the lock-step
  controller holds the robot for ``guard_clear_time`` (:mod:`ismc_controller.ros.intruders`),
  so those rows are rare events, bound: tracking back by the end.
* **process faults** (full run only; over DDS, the nodes as processes,
  :mod:`ismc_controller.faults.process_faults`): the controller killed and restarted in real
  time, the plant restarted in lock-step (time back to 0), the reference publisher and the
  recorder killed; the bounds are there (the robot stopped within the timeouts, s(t0) = 0,
  the restarted run equal to a clean one, at most the chunk in flight lost).
* **degraded link** (full run only; real time over DDS through the link relay,
  :mod:`ismc_controller.faults.link_faults`): one-way delay 0–100 ms × loss 0–5 %, RMS, max|s|,
  guard trips, the odometry answered; measured figures with bounds where the loop is meant to
  hold (the rest reported), about 6 minutes.
* **soak**: 60 simulated minutes; the RMS of the last 10 minutes within 1.1× that of the first
  (after the 3 s transient), max|s| of the last 10 minutes within 1.1× of the first (no drift of
  the integral), memory (RSS) growth between minute 10 and 60 below 5 MB.

Usage: ``python -m ismc_controller.tools.robustness [--out runs/robustness] [--quick]``
(``--quick`` skips the soak and the DDS runs: the subset the tests use).
"""

from __future__ import annotations

import math
import pathlib
import time
from typing import Callable, Dict, List, Optional, Sequence

from ismc_controller.core.faults import FaultParams
from ismc_controller.faults.rows import Row
from ismc_controller.system.fault_simulation import RunFigures, simulate_faults
from ismc_controller.system.scenarios import presets, Scenario

#: The command limits of the corruption and actuator rows (as ``ismc_run`` sets in real time).
LIMITS = {'v_max': 4.0, 'w_max': 6.0}
DROP_LEVELS = (0.0, 0.01, 0.05, 0.10, 0.20)
DELAY_LEVELS = (0, 1, 2, 5)
NOISE_LEVELS = (0.0, 0.001, 0.005, 0.010)


def _mm(value: float) -> float:
    return round(value * 1e3, 3)


def _limited(scenario: Scenario) -> Scenario:
    return scenario.replace(controller=LIMITS)


def _safe(figures: RunFigures, limits: Optional[dict] = None) -> bool:
    if not figures.finite:
        return False
    if limits is None:
        return True
    return figures.max_command[0] <= limits['v_max'] + 1e-12 and \
        figures.max_command[1] <= limits['w_max'] + 1e-12


# ---------------------------------------------------------------------------------- sweeps
def degradation_rows(run: Callable[..., RunFigures] = simulate_faults) -> List[Row]:
    """Return the graceful-degradation rows: loss, delay and noise sweeps of case (b)."""
    cases = presets()
    case_b, case_e = cases['paper_b'], cases['paper_e']
    case_d = cases['paper_d']
    base = run(case_b, FaultParams())
    guard = case_b.controller_node.surface_guard
    rows: List[Row] = []
    for path in ('odom', 'cmd'):
        for p in DROP_LEVELS:
            figures = run(case_b, FaultParams(**{f'{path}_drop_probability': p}))
            factor = 2.0 if p <= 0.05 else 3.0
            rows.append(Row(f'{path}_drop', f'{100 * p:g} %', 'rms_error_mm',
                            _mm(figures.rms_error), f'<= {factor:g} x no-loss '
                            f'({_mm(base.rms_error)})',
                            figures.rms_error <= factor * base.rms_error
                            and figures.max_surface < guard and _safe(figures)))
    for k in DELAY_LEVELS:
        figures = run(case_b, FaultParams(odom_delay=k))
        nominal = run(case_e, FaultParams(odom_delay=k))
        if k <= 2:
            rows.append(Row('odom_delay', f'{k} periods', 'rms_error_mm', _mm(figures.rms_error),
                            f'< nominal law, same delay ({_mm(nominal.rms_error)})',
                            figures.rms_error < nominal.rms_error and _safe(figures)))
        else:
            rows.append(Row('odom_delay', f'{k} periods', 'rms_error_mm', _mm(figures.rms_error),
                            f'stops safely: guard trips > 0 (tripped '
                            f'{figures.counters["guard_trips"]}), commands finite',
                            figures.counters['guard_trips'] > 0 and _safe(figures)))
        rows.append(Row('odom_delay', f'{k} periods', 'nominal_rms_error_mm',
                        _mm(nominal.rms_error), 'reported', True))
    for k in (1, 2):
        figures = run(case_b, FaultParams(cmd_delay=k))
        nominal = run(case_e, FaultParams(cmd_delay=k))
        rows.append(Row('cmd_delay', f'{k} periods', 'rms_error_mm', _mm(figures.rms_error),
                        f'< nominal law, same delay ({_mm(nominal.rms_error)})',
                        figures.rms_error < nominal.rms_error and _safe(figures)))
    plain_nominal = run(case_e, FaultParams())
    for sigma in NOISE_LEVELS:
        noise = FaultParams(position_noise=sigma, heading_noise=sigma)
        figures = run(case_b, noise)
        rows.append(Row('odom_noise', f'{1e3 * sigma:g} mm', 'rms_error_mm',
                        _mm(figures.rms_error), f'< nominal law without noise '
                        f'({_mm(plain_nominal.rms_error)})',
                        figures.rms_error < plain_nominal.rms_error and _safe(figures)))
        ismc = run(case_d.replace(controller={'mode': 'ismc'}), noise)
        nominal = run(case_d, noise)
        ratio = ismc.rms_error / nominal.rms_error
        rows.append(Row('odom_noise, no disturbance', f'{1e3 * sigma:g} mm',
                        'ismc_over_nominal_rms', round(ratio, 3),
                        '> 1 (theory: ISMC loses under noise)' if sigma >= 0.005 else 'reported',
                        ratio > 1.0 if sigma >= 0.005 else True))
    return rows


#: The corruption and actuator rows: (fault, level, faults, bound), bound one of
#: ``('rms', factor)`` (RMS within factor x the clean run's), ``'final'`` (the final error
#: back within the clean run's max error over [3, 10] s), ``'nominal'`` (RMS below the
#: nominal law's under the same fault: ISMC still pays), ``'burst'`` (RMS below the drift one
#: burst can cause) or None (reported).
CORRUPTIONS = (
    ('nonfinite', '5 %', FaultParams(nonfinite_probability=0.05), ('rms', 2.0)),
    ('bad_quaternion', '5 %', FaultParams(bad_quaternion_probability=0.05), ('rms', 2.0)),
    ('stamp_back', '0.1 % (seed 3)', FaultParams(stamp_back_probability=0.001, seed=3),
     'final'),
    ('stamp_duplicate', '0.1 % (seed 3)',
     FaultParams(stamp_duplicate_probability=0.001, seed=3), 'final'),
    ('frozen', '0.2 s at 5 s', FaultParams(freeze_time=5.0, freeze_duration=0.2), 'final'),
    ('odom_burst', '10 steps, 1 %', FaultParams(odom_burst_probability=0.01), 'burst'),
    ('reorder', 'jitter 0-2 periods', FaultParams(odom_jitter=2), None),
    ('saturation', 'v 3 m/s', FaultParams(saturation_v=3.0), 'nominal'),
    ('dead_zone', 'v, w 0.05', FaultParams(dead_zone_v=0.05, dead_zone_w=0.05), 'nominal'),
    ('scale', 'v x 0.8', FaultParams(scale_v=0.8), 'nominal'),
    ('stuck', '0.1 s at 5 s', FaultParams(stuck_time=5.0, stuck_duration=0.1), 'final'),
)

#: One 10-step (50 ms) burst leaves the wheels holding one command while the matched p1 =
#: 2 sin 20t acts uncompensated: at most ∫ 2 sin 20t dt over 50 ms = 2 (1 − cos 1) / 20 m.
BURST_DRIFT = 2.0 * (1.0 - math.cos(1.0)) / 20.0


def corruption_rows(run: Callable[..., RunFigures] = simulate_faults) -> List[Row]:
    """Return the rows of the odometry corruption and actuator faults (limits on)."""
    case_b = _limited(presets()['paper_b'])
    case_e = _limited(presets()['paper_e'])
    base = run(case_b, FaultParams())
    band = base.max_error
    rows = [Row('none', '-', 'rms_error_mm', _mm(base.rms_error), 'the baseline (limits on)',
                _safe(base, LIMITS))]
    for fault, level, faults, bound in CORRUPTIONS:
        figures = run(case_b, faults)
        refused = figures.counters['rejected_odom']
        bad = figures.injected.get('nonfinite', 0) + figures.injected.get('bad_quaternion', 0)
        safe = _safe(figures, LIMITS) and refused == bad
        rms = _mm(figures.rms_error)
        if bound is None:
            rows.append(Row(fault, level, 'rms_error_mm', rms,
                            'commands finite, within limits (reported)', safe))
        elif bound == 'final':
            # Open loop meanwhile (a repeated message, a stuck command) or held (a stamp seen
            # with two poses: a second source): sliding may be lost and the guard stop the
            # robot; tracking must be back by the end.
            rows.append(Row(fault, level, 'rms_error_mm', rms,
                            f'reported (guard trips: {figures.counters["guard_trips"]})', safe))
            rows.append(Row(fault, level, 'final_error_mm', _mm(figures.final_error),
                            f'<= {_mm(band)} (the max error of the clean run: tracking resumed)',
                            safe and figures.final_error <= band))
        elif bound == 'nominal':
            nominal = run(case_e, faults)
            rows.append(Row(fault, level, 'rms_error_mm', rms,
                            f'< nominal law, same fault ({_mm(nominal.rms_error)})',
                            safe and figures.rms_error < nominal.rms_error))
        elif bound == 'burst':
            rows.append(Row(fault, level, 'rms_error_mm', rms,
                            f'<= {_mm(BURST_DRIFT)} (the drift of one burst under p1)',
                            safe and figures.rms_error <= BURST_DRIFT))
        else:
            factor = bound[1]
            rows.append(Row(fault, level, 'rms_error_mm', rms,
                            f'<= {factor:g} x baseline, every bad message refused',
                            safe and figures.rms_error <= factor * base.rms_error))
    jump = run(case_b, FaultParams(jump_time=5.0, jump_x=0.5))
    # After an odometry reset the robot tracks in the jumped frame: the true error becomes
    # the jump, the loop stays safe.  Final true error within the clean band of 0.5 m.
    rows.append(Row('jump', '0.5 m at 5 s', 'final_error_mm', _mm(jump.final_error),
                    f'500 ± {_mm(band)} (tracks in the jumped frame)',
                    abs(jump.final_error - 0.5) <= band and _safe(jump, LIMITS)))
    return rows


def _rss_mb() -> float:
    with open('/proc/self/statm', encoding='ascii') as handle:
        import os
        return int(handle.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 2 ** 20


def soak_rows(minutes: float = 60.0) -> List[Row]:
    """Return the soak's rows: 60 simulated minutes of case (b), lock-step, full speed."""
    scenario = presets()['paper_b'].replace(plant={'duration': 60.0 * minutes})
    memory: Dict[int, float] = {}
    segment = 60.0 * minutes / 6.0          # 10 minutes of the hour
    first_mark = int(round(segment * 200))  # 200 Hz: the end of the first segment

    def progress(step, _controller):
        if step >= first_mark:
            memory[step] = _rss_mb()

    started = time.monotonic()
    figures = simulate_faults(scenario, FaultParams(), window=(3.0, 60.0 * minutes),
                              progress=progress, segment=segment)
    wall = time.monotonic() - started
    first, last = figures.segments[0], figures.segments[-1]
    growth = max(memory.values()) - memory[min(memory)] if memory else math.nan
    level = f'{minutes:g} min'
    return [
        Row('soak', level, 'rms_error_mm', _mm(figures.rms_error), 'reported', figures.finite),
        Row('soak', level, 'last_over_first_sixth_rms', round(last[1] / first[1], 4),
            '<= 1.1', last[1] <= 1.1 * first[1]),
        Row('soak', level, 'last_over_first_sixth_max_s', round(last[2] / first[2], 4),
            '<= 1.1 (no drift of the integral)', last[2] <= 1.1 * first[2]),
        Row('soak', level, 'rss_growth_mb', round(growth, 2), '< 5 (after the first sixth)',
            growth < 5.0),
        Row('soak', level, 'wall_seconds', round(wall, 1), 'reported', True),
    ]


def relay_rows(faults: FaultParams = FaultParams(odom_drop_probability=0.05, cmd_delay=1,
                                                 position_noise=0.001)) -> List[Row]:
    """Return the row comparing one lock-step run over DDS through the relay to the loop."""
    import numpy as np

    from ismc_controller.launch.runner import run_in_process
    from ismc_controller.ros.conversions import stamp_to_ns  # noqa: F401 - needs rclpy
    scenario = presets()['paper_b']
    outcome = run_in_process(scenario, faults=faults, timeout=300.0)
    expected = simulate_faults(scenario, faults, keep_series=True)
    commands = outcome.monitor_data['cmd_vel']
    applied = np.array([row[-2:] for row in commands][:len(expected.applied)])
    simulated = np.array(expected.applied[:len(applied)])
    difference = float(np.max(np.abs(applied - simulated))) if len(applied) else math.inf
    complete = len(applied) == len(expected.applied) and not outcome.failures
    return [Row('relay_vs_simulation', ', '.join(faults.active), 'max_abs_command_difference',
                difference, '<= 1e-9, every step', complete and difference <= 1e-9)]


# ---------------------------------------------------------------------------------- report
def plot(rows: Sequence[Row], path: pathlib.Path) -> pathlib.Path:
    """Plot case (b)'s RMS against each fault level (loss, delay, noise)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    panels = (('odom_drop', 'odometry loss p [%]', lambda level: float(level.split()[0])),
              ('cmd_drop', 'command loss p [%]', lambda level: float(level.split()[0])),
              ('odom_delay', 'odometry delay k [periods]', lambda level: int(level.split()[0])),
              ('odom_noise', 'odometry noise σ [mm]', lambda level: float(level.split()[0])))
    figure, axes = plt.subplots(1, len(panels), figsize=(14, 3.4))
    for axis, (fault, label, level_of) in zip(axes, panels):
        for metric, style, name in (('rms_error_mm', 'o-', 'ISMC, case (b)'),
                                    ('nominal_rms_error_mm', 's--', 'nominal law, same')):
            points = [(level_of(r.level), r.value) for r in rows
                      if r.fault == fault and r.metric == metric]
            if points:
                axis.plot(*zip(*points), style, label=name)
        axis.set_xlabel(label)
        axis.set_ylabel('RMS error [mm]')
        axis.set_yscale('log')
        axis.grid(True, which='both', alpha=0.3)
        axis.legend(fontsize=7)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def build(quick: bool = False, bag: Optional[pathlib.Path] = None,
          work_dir: Optional[pathlib.Path] = None) -> List[Row]:
    """Return every row (``quick``: no soak, no DDS runs, a short fuzz; logs to ``work_dir``)."""
    rows = degradation_rows() + corruption_rows()
    if bag is not None:
        from ismc_controller.faults.bag_fuzz import fuzz_rows
        rows += fuzz_rows(bag, cases=30 if quick else 200)
    if not quick:
        from ismc_controller.faults import link_faults
        from ismc_controller.faults.process_faults import process_fault_rows
        from ismc_controller.launch import scheduling
        rows += relay_rows() + process_fault_rows(work_dir)
        priority, _ = scheduling.resolve('auto', True)
        link_dir = None if work_dir is None else work_dir.parent / 'link_faults'
        rows += link_faults.rows(link_faults.build(False, priority, link_dir)) + soak_rows()
    return rows
