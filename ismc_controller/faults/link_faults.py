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
The real-time loop over a degraded link: one-way delay and loss between plant and controller.

Case (b) (ISMC, matched disturbance) at 200 Hz, 10 s, in real time, three processes over DDS
under the scheduling ``ismc_run`` uses (``--rt-priority auto``), with the link relay
(:mod:`ismc_controller.ros.link_relay`, at the loop's priority) between the plant and the
controller: every message of ``odom``, ``sim_plant/applied_cmd`` and ``cmd_vel`` is delayed by
d (one way, wall clock) and lost with probability p (seeded).  This kernel has no ``netem``,
so the relay stands in for the network between two hosts.  The grid: d ∈ {0, 1, 5, 20} ms ×
p ∈ {0, 1, 5} %, the direct run without relay (the baseline of the same session), and
further delays (10, 50, 100 ms, no loss) to find where the loop stops being useful.

What each run yields (rows of :class:`~ismc_controller.faults.suite.Row`, fault
``link``): RMS of the position error over [3, 10] s [mm], max|s1|, max|s2|, the controller's
guard trips (the ERROR line it logs at each trip, unthrottled: an exact count), the share of
the odometry the controller answered (``ismc/tracking_error`` samples / odometry delivered by
the relay: the rest was skipped as older than ``max_odom_age``), and the largest |v|, |w| the
plant received.

"Useful" is the spec of case (b) (``config/specs/paper_b.yaml``): RMS ≤ 5 mm, max|s| ≤ 0.03,
and no guard trip.  What the controller can do about the delay: it measures the odometry's
age on arrival (≈ d) and predicts over it (``latency_compensation: predict``), but it cannot
see the command path's d (only ``command_transport``, default 0.3 ms, tells it), and
odometry older than ``max_odom_age`` (0.05 s) on arrival is skipped, not answered — so
beyond 50 ms one way nothing is answered and the robot holds the last command it received
until the plant's ``cmd_timeout`` (off by default) or the controller's ``odom_timeout`` —
which it never reaches, since odometry keeps arriving (late).

Bounds (``held``): every command within the real-time limits (4 m/s, 6 rad/s) and finite, at
every level; with d ≤ 1 ms and p ≤ 1 %: RMS within 2× the direct run (a link that fast must
not cost tracking); above ``max_odom_age``: the controller answers no odometry (it holds
rather than tracking on stale data).  The other figures are reported.

Usage: ``python -m ismc_controller.faults.link_faults [--out DIR] [--quick]`` (``--quick``:
the direct run, 0/0 through the relay, 5 ms × 1 % and 100 ms; real time takes its 10 s per
run, about 15 s each with start-up).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pathlib
import sys
import tempfile
from typing import Dict, List, Optional, Sequence, Tuple

from ismc_controller.core.link import LinkParams
from ismc_controller.faults.rows import Row, table
from ismc_controller.launch.relays import LINK_RELAY_REPORT
from ismc_controller.system import contract
from ismc_controller.system.scenarios import presets, Scenario
from ismc_controller.system.tables import markdown_table

RATE = 100.0                                  # [Hz] the loop's rate here
DELAYS = (0.0, 0.001, 0.005, 0.020)           # [s] one way
LOSSES = (0.0, 0.01, 0.05)
EXTRA_DELAYS = (0.010, 0.050, 0.100)          # [s] no loss: where does it stop?
#: [s] no loss, the controller told the command path's delay (command_transport = d).
TOLD_DELAYS = (0.005, 0.020)
#: Useful: RMS within this factor of the direct run of the same session (and no guard trip).
USEFUL_FACTOR = 2.0
#: [m] RMS beyond this: the loop is lost (test/test_realtime.py's divergence bound).
DIVERGED = 0.1
#: The guard's ERROR line (ismc_controller/ros/controller_node.py), one per trip.
GUARD_LINE = 'sliding lost at t ='


@dataclasses.dataclass
class LinkRun:
    """
    The figures of one real-time run over the link (``delay`` None: no relay).

    :ivar delay: one-way delay d [s], or None for the direct run.
    :ivar loss: loss probability p.
    :ivar told: the controller's ``command_transport`` was set to d (it knows the command
        path's delay; by default it assumes 0.3 ms).
    :ivar metrics: the run's metrics (``rms_position_error`` [m], ``max_abs_s1`` …).
    :ivar wall: its wall-clock figures (rate reached, latency at the monitor).
    :ivar guard_trips: the controller's guard trips (from its log).
    :ivar answered: ``ismc/tracking_error`` samples / odometry messages delivered to the
        controller (None for the direct run).
    :ivar max_command: the largest |v| [m/s], |w| [rad/s] the plant received.
    :ivar relay: the relay's counters per line (from its log).
    :ivar load: the 1-minute load average at the end of the run.
    :ivar failures: what went wrong, one line each.
    """

    delay: Optional[float]
    loss: float
    told: bool
    metrics: dict
    wall: dict
    guard_trips: int
    answered: Optional[float]
    max_command: Tuple[float, float]
    relay: dict
    load: float
    failures: List[str]

    @property
    def level(self) -> str:
        """Return the row's level: ``5 ms, 1 %`` or ``direct (no relay)``."""
        if self.delay is None:
            return 'direct (no relay)'
        told = f', command_transport {self.delay * 1e3:g} ms' if self.told else ''
        return f'{self.delay * 1e3:g} ms, {100 * self.loss:g} %{told}'

    def to_json(self) -> dict:
        """Return the run as JSON."""
        return dataclasses.asdict(self)


def scenario(duration: float = 10.0, rate: float = RATE) -> Scenario:
    """Return case (b) at ``rate`` for ``duration`` [s] (the tool's and the test's run)."""
    return presets()['paper_b'].replace(plant={'odom_rate': rate, 'duration': duration})


def _log(work_dir: pathlib.Path, name: str) -> str:
    path = work_dir / f'{name}.log'
    return path.read_text(encoding='utf-8', errors='replace') if path.exists() else ''


def relay_counters(work_dir: pathlib.Path) -> dict:
    """
    Return the counters the link relay wrote on shutdown ({} if it wrote none).

    :raises ValueError: naming the file, if it is not a JSON object.
    """
    path = pathlib.Path(work_dir) / LINK_RELAY_REPORT
    try:
        counters = json.loads(path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        return {}
    except json.JSONDecodeError as exc:
        raise ValueError(f'{path}: not a link relay report ({exc})') from exc
    if not isinstance(counters, dict):
        raise ValueError(f'{path}: not a link relay report (a JSON object is expected)')
    return counters


def run_link(delay: Optional[float], loss: float = 0.0, *, told: bool = False,
             duration: float = 10.0,
             rate: float = RATE, seed: int = 0, rt_priority: int = 0,
             work_dir: Optional[pathlib.Path] = None, timeout: float = 120.0) -> LinkRun:
    """
    Run case (b) in real time over the link (``delay`` None: without the relay).

    :param delay: one-way delay d [s], or None.
    :param loss: loss probability p.
    :param told: set the controller's ``command_transport`` to d.
    :param duration: the run's length [s].
    :param rate: the plant's rate [Hz].
    :param seed: the seed of the loss draws.
    :param rt_priority: the base SCHED_FIFO priority (0: normal scheduler).
    :param work_dir: where the logs go (a temporary directory if None).
    :param timeout: wall-clock limit [s].
    :return: the run's figures.
    """
    from ismc_controller.launch.relays import with_relay
    from ismc_controller.launch.runner import run_processes
    work_dir = pathlib.Path(work_dir or tempfile.mkdtemp(prefix='ismc_link_'))
    link = None if delay is None else LinkParams(delay=delay, loss_probability=loss, seed=seed)
    # Stamped commands in the direct run too: the runs differ by the link only.
    case = with_relay(scenario(duration, rate))
    if told and delay is not None:
        case = case.replace(controller_node={'command_transport': delay})
    outcome = run_processes(case, lockstep=False, timeout=timeout, rt_priority=rt_priority,
                            work_dir=work_dir, link=link)
    commands = [tuple(row[-2:]) for row in outcome.monitor_data.get('cmd_vel') or []]
    largest = (max((abs(v) for v, _ in commands), default=0.0),
               max((abs(w) for _, w in commands), default=0.0))
    counters = relay_counters(work_dir) if link is not None else {}
    samples = len({stamp for stamp, _ in outcome.monitor_data.get('ismc/tracking_error') or []})
    delivered = counters.get('odom', {}).get('delivered')
    # No sample at all is a figure here (beyond max_odom_age nothing is answered), not a
    # failure of the run.
    failures = [f for f in outcome.failures if not (f.startswith('no metrics') and samples == 0)]
    return LinkRun(delay, loss, told and delay is not None, dict(outcome.metrics),
                   dict(outcome.wall),
                   _log(work_dir, 'ismc_controller').count(GUARD_LINE),
                   samples / delivered if delivered else None, largest, counters,
                   round(os.getloadavg()[0], 2), failures)


def spec_bounds() -> Dict[str, float]:
    """Return the spec's RMS and surface bounds of case (b) (``config/specs/paper_b.yaml``)."""
    from ismc_controller.bag.check.spec import load_spec
    bounds = {bound.metric: bound.maximum for bound in load_spec('paper_b').bounds}
    return {'rms': bounds['rms_position_error'],
            'surface': min(bounds['max_abs_s1'], bounds['max_abs_s2'])}


def _rms(run: Optional[LinkRun]) -> Optional[float]:
    return None if run is None else run.metrics.get('rms_position_error')


def useful(run: LinkRun, direct: Optional[LinkRun]) -> bool:
    """
    Tell whether the loop over the link is still useful.

    Useful: the run completed, tracked (an error sample exists), its RMS is within
    :data:`USEFUL_FACTOR` of the direct run of the same session, and the guard never tripped.
    Relative, because the spec's absolute 5 mm belongs to 200 Hz: at this tool's 100 Hz the
    lock-step loop itself reaches 9.7 mm (the README's real-time table).
    """
    rms, base = _rms(run), _rms(direct)
    return not run.failures and rms is not None and base is not None and \
        rms <= USEFUL_FACTOR * base and run.guard_trips == 0


def rows(runs: Sequence[LinkRun], max_odom_age: float = 0.05) -> List[Row]:
    """
    Return the report's rows of a set of runs (the direct run is the baseline).

    :param runs: the runs, the direct one among them.
    :param max_odom_age: the controller's ``max_odom_age`` [s] (its default).
    """
    from ismc_controller.launch.runner import REAL_TIME_LIMITS
    bounds = spec_bounds()
    direct = next((run for run in runs if run.delay is None), None)
    base = _rms(direct)
    out: List[Row] = []
    for run in runs:
        level, m = run.level, run.metrics
        safe = not run.failures and \
            run.max_command[0] <= REAL_TIME_LIMITS['v_max'] + 1e-9 and \
            run.max_command[1] <= REAL_TIME_LIMITS['w_max'] + 1e-9
        rms = _rms(run)
        if rms is None:
            pass  # nothing answered: no error or surface sample exists (odometry_answered)
        elif run.delay is not None and run.delay <= 0.001 and run.loss <= 0.01 and base:
            out.append(Row('link', level, 'rms_error_mm', round(rms * 1e3, 3),
                           f'<= {USEFUL_FACTOR:g} x direct ({base * 1e3:.3f})',
                           safe and rms <= USEFUL_FACTOR * base))
        else:
            out.append(Row('link', level, 'rms_error_mm', round(rms * 1e3, 3),
                           f'reported (spec at 200 Hz: {bounds["rms"] * 1e3:g})', True))
        for metric in ('max_abs_s1', 'max_abs_s2'):
            if metric in m:
                out.append(Row('link', level, metric, round(m[metric], 4),
                               f'reported (spec {bounds["surface"]:g})', True))
        out.append(Row('link', level, 'guard_trips', run.guard_trips, 'reported', True))
        if run.answered is not None:
            if run.delay > max_odom_age:
                out.append(Row('link', level, 'odometry_answered', round(run.answered, 3),
                               f'0: older than max_odom_age {max_odom_age:g} s, skipped',
                               safe and run.answered == 0.0))
            else:
                out.append(Row('link', level, 'odometry_answered', round(run.answered, 3),
                               'reported', True))
        out.append(Row('link', level, 'max_abs_v', round(run.max_command[0], 3),
                       f'<= {REAL_TIME_LIMITS["v_max"]:g}, finite (max|w| '
                       f'{run.max_command[1]:.3f} <= {REAL_TIME_LIMITS["w_max"]:g})', safe))
        out.append(Row('link', level, 'useful', int(useful(run, direct)),
                       f'reported: RMS <= {USEFUL_FACTOR:g} x direct, no guard trip '
                       f'(load {run.load:g})', True))
    return out


def statement(runs: Sequence[LinkRun], max_odom_age: float = 0.05) -> str:
    """
    Return, measured, where the loop stops being useful, degrades and is lost (no loss).

    Useful: :func:`useful`.  Lost: the guard trips or the RMS exceeds :data:`DIVERGED`.
    Held: above ``max_odom_age`` no odometry is answered.
    """
    direct = next((run for run in runs if run.delay is None), None)
    if _rms(direct) is None:
        return 'no statement: the direct run has no figures.'
    clean = sorted((run for run in runs if run.delay is not None and run.loss == 0.0
                    and not run.told), key=lambda run: run.delay)
    parts = []
    bad = [run.delay for run in clean if not useful(run, direct)]
    good = [run.delay for run in clean if useful(run, direct) and
            (not bad or run.delay < min(bad))]
    criterion = (f'RMS <= {USEFUL_FACTOR:g} x the direct run ({_rms(direct) * 1e3:.1f} mm), '
                 'no guard trip')
    if not bad:
        return f'the loop stayed useful ({criterion}) at every delay measured without loss.'
    parts.append(f'without loss the loop stays useful ({criterion}) up to a one-way delay of '
                 f'{max(good) * 1e3:g} ms' if good else
                 f'without loss the loop is not useful ({criterion}) at any delay measured')
    degraded = [run for run in clean if run.delay in bad and run.answered
                and run.guard_trips == 0 and (_rms(run) or math.inf) <= DIVERGED]
    if degraded:
        parts.append('bounded but degraded at ' + ', '.join(
            f'{run.delay * 1e3:g} ms ({_rms(run) / _rms(direct):.1f}x)' for run in degraded))
    lost = [run for run in clean if run.answered and
            (run.guard_trips > 0 or (_rms(run) or 0.0) > DIVERGED)]
    if lost:
        run = lost[0]
        parts.append(f'lost from {run.delay * 1e3:g} ms ({_rms(run) * 1e3:.0f} mm, '
                     f'{run.guard_trips} guard trips: the guard stops the robot, tracking '
                     'restarts and sliding is lost again)')
    held = [run for run in clean if run.answered == 0.0]
    if held:
        parts.append(f'from {held[0].delay * 1e3:g} ms (>= max_odom_age {max_odom_age:g} s '
                     'with the transport) no odometry is answered: the controller sends '
                     'nothing and the robot holds what it last received (here the zero '
                     'command before the first odometry)')
    told = [run for run in runs if run.told and _rms(run) is not None]
    if told:
        parts.append("told the command path's delay (command_transport = d) the predictor "
                     'covers it: ' + ', '.join(
                         f'{run.delay * 1e3:g} ms {_rms(run) * 1e3:.1f} mm '
                         f'({_rms(run) / _rms(direct):.1f}x, {run.guard_trips} guard trips)'
                         for run in told))
    return '; '.join(parts) + '.'


def cases(quick: bool = False) -> List[Tuple[Optional[float], float, bool]]:
    """Return the grid: (delay [s] or None, loss, told) per run, the direct run first."""
    grid: List[Tuple[Optional[float], float, bool]] = [(None, 0.0, False)]
    if quick:
        return grid + [(0.0, 0.0, False), (0.005, 0.01, False), (0.1, 0.0, False)]
    grid += [(d, p, False) for d in DELAYS for p in LOSSES]
    grid += [(d, 0.0, False) for d in EXTRA_DELAYS]
    return grid + [(d, 0.0, True) for d in TOLD_DELAYS]


def build(quick: bool = False, rt_priority: int = 0,
          out: Optional[pathlib.Path] = None) -> List[LinkRun]:
    """Run the grid; each run's logs under ``out``/logs if given."""
    runs = []
    for delay, loss, told in cases(quick):
        name = 'direct' if delay is None else \
            f'd{delay * 1e3:g}ms_p{100 * loss:g}' + ('_told' if told else '')
        work_dir = None if out is None else out / 'logs' / name
        run = run_link(delay, loss, told=told, rt_priority=rt_priority, work_dir=work_dir)
        rms = _rms(run)
        print(f'{run.level}: RMS {"-" if rms is None else f"{rms * 1e3:.2f} mm"}, guard trips '
              f'{run.guard_trips}, load {run.load}', file=sys.stderr)
        runs.append(run)
    return runs


def _figure(value: Optional[float], scale: float = 1.0, digits: int = 1) -> str:
    return '-' if value is None or not math.isfinite(value) else f'{value * scale:.{digits}f}'


def summary_table(runs: Sequence[LinkRun]) -> str:
    """
    Return the runs as one Markdown table (one line per run; '-': no sample answered).

    No latency column: the monitor's (odometry stamp → the next command it sees) is not the
    round trip over the link (the error sample comes from the controller's side).
    """
    header = ('one-way delay, loss', 'RMS [mm]', 'max\\|s1\\|', 'max\\|s2\\|', 'guard trips',
              'odometry answered', 'max\\|v\\|', 'answered [Hz]', 'load')
    rows = []
    for run in runs:
        m, w = run.metrics, run.wall
        answered = '-' if run.answered is None else f'{100 * run.answered:.1f} %'
        rows.append((run.level, _figure(m.get('rms_position_error'), 1e3),
                     _figure(m.get('max_abs_s1'), digits=3),
                     _figure(m.get('max_abs_s2'), digits=3), run.guard_trips, answered,
                     f'{run.max_command[0]:.2f}', _figure(w.get('rate_reached')),
                     f'{run.load:g}'))
    return markdown_table(header, rows)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the grid; write link_faults.json and the tables; 1 if a bound failed."""
    from ismc_controller.launch import scheduling
    parser = argparse.ArgumentParser(prog='link_faults', description=__doc__.split('\n')[1])
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('runs/link_faults'))
    parser.add_argument('--quick', action='store_true', help='four runs instead of 18')
    parser.add_argument('--rt-priority', default='auto',
                        help='auto (default), off or 1-98, as ismc_run')
    args = parser.parse_args(argv)
    contract.localhost_discovery_by_default()
    base, message = scheduling.resolve(args.rt_priority, True)
    print(message, file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = build(args.quick, base, args.out)
    report = rows(runs)
    text = statement(runs)
    (args.out / 'link_faults.json').write_text(json.dumps(
        {'scheduling': message, 'runs': [run.to_json() for run in runs],
         'rows': [row.to_json() for row in report], 'statement': text}, indent=1) + '\n',
        encoding='utf-8')
    summary = summary_table(runs)
    (args.out / 'link_faults.md').write_text(summary + '\n\n' + table(report) + '\n\n' + text
                                             + '\n', encoding='utf-8')
    print(summary)
    print()
    print(table(report))
    print()
    print(text)
    failed = [row for row in report if not row.held]
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
