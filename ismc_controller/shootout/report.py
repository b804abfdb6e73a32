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
The generated page ``docs/shootout.md``: the shoot-out's tables and conclusions, from the summary.

Every number on the page is read from ``summary.json`` (the aggregates of
``results.parquet``); the conclusions are computed, not written: for each condition and rate,
ISMC's figure (``tuned`` variant) against the best of the other laws' — a **win** when ISMC's
is lower, by 1 − ratio; a **loss** when higher, by the ratio ×.  The page is stamped once with
the commit the table was made at.

ROS-free: the standard library.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.shootout.conditions import CONDITIONS

#: The law the conclusions are about.
SUBJECT = 'ismc'


def _value(aggregates: Mapping[str, Any], law: str, key: str, variant: str,
           metric: str) -> Optional[float]:
    value = aggregates.get(law, {}).get(key, {}).get(variant, {}).get(metric)
    return None if value is None or not math.isfinite(float(value)) else float(value)


def _format(value: Optional[float], scale: float = 1.0, digits: int = 1) -> str:
    if value is None:
        return '—'
    return f'{value * scale:.{digits}f}'


def condition_keys(aggregates: Mapping[str, Any]) -> List[str]:
    """Return the summary's condition@rate keys in the page's order (condition, then rate)."""
    keys = {key for law in aggregates.values() for key in law}
    order = list(CONDITIONS)

    def rank(key: str) -> Tuple[int, float]:
        condition, rate = key.split('@')
        return (order.index(condition) if condition in order else len(order),
                float(rate[:-2]))
    return sorted(keys, key=rank)


def metric_table(aggregates: Mapping[str, Any], laws: Sequence[str], metric: str,
                 variant: str, scale: float = 1.0, digits: int = 1,
                 lower_is_better: bool = True) -> List[str]:
    """
    Return a Markdown table: condition@rate rows, one column per law, the best in bold.

    :param aggregates: the summary's aggregates.
    :param laws: the columns.
    :param metric: the figure.
    :param variant: ``tuned`` or ``default``.
    :param scale: multiplies the values (1000: m → mm).
    :param digits: decimals.
    :param lower_is_better: which end is bold.
    :return: the lines.
    """
    lines = ['| condition @ rate | ' + ' | '.join(laws) + ' |',
             '|---|' + '---:|' * len(laws)]
    for key in condition_keys(aggregates):
        values = [_value(aggregates, law, key, variant, metric) for law in laws]
        present = [v for v in values if v is not None]
        best = (min(present) if lower_is_better else max(present)) if present else None
        cells = []
        for value in values:
            text = _format(value, scale, digits)
            if value is not None and best is not None and value == best and len(present) > 1:
                text = f'**{text}**'
            cells.append(text)
        lines.append(f'| {key} | ' + ' | '.join(cells) + ' |')
    return lines


def conclusions(aggregates: Mapping[str, Any], laws: Sequence[str],
                variant: str = 'tuned', metric: str = 'cross_track_rms') -> Dict[str, Any]:
    """
    Compute where ISMC wins and loses on a figure, and by how much (module docstring).

    :param aggregates: the summary's aggregates.
    :param laws: the laws compared.
    :param variant: the variant compared.
    :param metric: the figure (lower is better).
    :return: {'wins': [(key, ratio, best peer, its value, ismc's)], 'losses': [...],
        'ties': [...]}; ratio = ISMC / best peer.
    """
    peers = [law for law in laws if law != SUBJECT]
    out: Dict[str, Any] = {'wins': [], 'losses': [], 'ties': []}
    for key in condition_keys(aggregates):
        mine = _value(aggregates, SUBJECT, key, variant, metric)
        others = [(law, _value(aggregates, law, key, variant, metric)) for law in peers]
        others = [(law, value) for law, value in others if value is not None]
        if mine is None or not others:
            continue
        law, best = min(others, key=lambda item: item[1])
        ratio = mine / best if best > 0.0 else math.inf
        entry = (key, ratio, law, best, mine)
        if abs(ratio - 1.0) < 0.02:
            out['ties'].append(entry)
        elif ratio < 1.0:
            out['wins'].append(entry)
        else:
            out['losses'].append(entry)
    return out


def _sentences(result: Mapping[str, Any], metric: str, unit_scale: float,
               unit: str) -> List[str]:
    lines = []
    wins, losses = result['wins'], result['losses']
    lines.append(f'- **ISMC has the lowest {metric}** in {len(wins)} of '
                 f'{len(wins) + len(losses) + len(result["ties"])} condition/rate '
                 f'combinations:')
    for key, ratio, law, best, mine in wins:
        lines.append(f"  - {key}: {mine * unit_scale:.1f} {unit} against {law}'s "
                     f'{best * unit_scale:.1f} {unit} ({(1.0 - ratio) * 100.0:.0f} % lower)')
    lines.append(f'- **ISMC loses** in {len(losses)}:')
    for key, ratio, law, best, mine in losses:
        lines.append(f'  - {key}: {mine * unit_scale:.1f} {unit}, {ratio:.2f}× the best '
                     f'({law}, {best * unit_scale:.1f} {unit})')
    if result['ties']:
        lines.append('- within 2 % of the best: ' + ', '.join(
            f'{key} ({law})' for key, _, law, _, _ in result['ties']))
    return lines


def compute_table(aggregates: Mapping[str, Any], laws: Sequence[str]) -> List[str]:
    """Return the compute-time table: per law the mean over conditions of mean and p99 [µs]."""
    lines = ['| law | mean step [µs] | p99 step [µs] |', '|---|---:|---:|']
    for law in laws:
        means, tails = [], []
        for key in aggregates.get(law, {}):
            for variant in ('default', 'tuned'):
                mean = _value(aggregates, law, key, variant, 'step_us_mean')
                tail = _value(aggregates, law, key, variant, 'step_us_p99')
                if mean is not None:
                    means.append(mean)
                if tail is not None:
                    tails.append(tail)
        lines.append(f'| {law} | {_format(sum(means) / len(means) if means else None, 1, 0)} '
                     f'| {_format(sum(tails) / len(tails) if tails else None, 1, 0)} |')
    return lines


def render(summary: Mapping[str, Any]) -> str:
    """
    Return the page's Markdown.

    :param summary: the shoot-out's summary.
    :return: the text.
    """
    aggregates = summary['aggregates']
    laws = list(summary.get('laws') or aggregates)
    tuned = summary.get('tuned', {})
    mode = 'quick pass' if summary.get('quick') else 'full set'
    lines = [
        '# Shoot-out: ISMC against the laws ROS users run',
        '',
        f'Generated by `make shootout` (`python -m ismc_controller.tools.shootout --docs`) '
        f'from `runs/shootout/summary.json` at commit `{summary.get("commit", "unknown")}` '
        f'({mode}, {summary.get("runs")} runs, MPPI batch {summary.get("mppi_batch")}); do '
        'not edit by hand.  Conditions, metrics, tuning and success are defined in '
        '`ismc_controller/shootout/` (module docstrings); the per-run table is '
        '`runs/shootout/results.parquet` and the plots `runs/shootout/plots/`.',
        '',
        "Every law drives at the reference's speed; ISMC and Kanayama track the timed "
        'reference, pure pursuit, RPP and MPPI its path.  Figures are means over the '
        'scenarios and seeds of a condition; each law with the gains tuned once on the '
        'separate tuning set (`tuned`) unless said.',
        '',
        "Reading it: the curves start 0.5 m off the reference (the paper's start); the "
        'path-following laws drive at vr and never win back the along-track distance lost '
        'on the approach, and they read the path only within `max_robot_pose_search_dist` '
        "of the reference's present point (tuned: 1.5 or 5 m), so their timed and "
        'along-track errors are not their task and their cross-track figures include the '
        'lag; on the paths (start on the path) they are not behind.  Success: on a path, the '
        'goal reached (Nav2 goal checker) without abort and within 0.25 m; off a path, the '
        'cross-track error within 0.25 m after the approach.  Compute times are wall-clock '
        'on a machine shared with other jobs (p99 inflated).',
        '',
        '## Conditions', '',
    ]
    lines += [f'- `{name}`: {text}' for name, text in CONDITIONS.items()
              if not name.startswith('tune')]
    lines += ['', '## Conclusions (computed from the tables below)', '']
    result = conclusions(aggregates, laws)
    lines += _sentences(result, 'cross-track RMS', 1000.0, 'mm')
    if 'kanayama' in laws:
        nominal = conclusions(aggregates, [SUBJECT, 'kanayama'])
        lines += ['', '- Against its own nominal law alone (Kanayama: (36) without the '
                  "switching term, each tuned on the tuning set), ISMC's cross-track RMS is "
                  'lower in '
                  f'{len(nominal["wins"])} and higher in {len(nominal["losses"])} '
                  'combinations: ' + '; '.join(
                      f'{key} ×{ratio:.2f}' for key, ratio, _, _, _ in
                      nominal['wins'] + nominal['losses'] + nominal['ties'])]
        timed = conclusions(aggregates, [SUBJECT, 'kanayama'], metric='position_rms')
        lines += ['', "- On the paper's own figure, the timed position error ‖p − p_r(t)‖ "
                  '(RMS; the path-following laws do not track time, so only these two), '
                  f'ISMC is lower than Kanayama in {len(timed["wins"])} and higher in '
                  f'{len(timed["losses"])} combinations: ' + '; '.join(
                      f'{key} {mine * 1000.0:.1f} vs {best * 1000.0:.1f} mm' for key, _, _,
                      best, mine in timed['wins'] + timed['losses'] + timed['ties'])]
    chatter = conclusions(aggregates, laws, metric='chatter_w')
    lines += ['', '- Chattering of w (reversals/s), ISMC against the smoothest other law: '
              + '; '.join(f'{key} {mine:.0f} vs {law} {best:.0f}' for key, _, law, best, mine
                          in chatter['wins'] + chatter['losses'] + chatter['ties'])]
    lines += ['', '## Cross-track RMS [mm] (tuned)', '']
    lines += metric_table(aggregates, laws, 'cross_track_rms', 'tuned', 1000.0)
    lines += ['', "## Cross-track RMS [mm] (each law's defaults)", '']
    lines += metric_table(aggregates, laws, 'cross_track_rms', 'default', 1000.0)
    lines += ['', "## Timed position error RMS [mm] (tuned; the paper's figure)", '']
    lines += metric_table(aggregates, laws, 'position_rms', 'tuned', 1000.0)
    lines += ['', '## Success rate (tuned)', '']
    lines += metric_table(aggregates, laws, 'success', 'tuned', 1.0, 2, lower_is_better=False)
    lines += ['', '## Heading RMS [mrad] (tuned)', '']
    lines += metric_table(aggregates, laws, 'heading_rms', 'tuned', 1000.0)
    lines += ['', '## Along-track RMS [mm] (tuned)', '']
    lines += metric_table(aggregates, laws, 'along_track_rms', 'tuned', 1000.0)
    lines += ['', '## Final goal error [mm] (tuned; off a path the final timed error)', '']
    lines += metric_table(aggregates, laws, 'goal_error', 'tuned', 1000.0)
    lines += ['', '## Chattering index of w [reversals/s] (tuned)', '']
    lines += metric_table(aggregates, laws, 'chatter_w', 'tuned', 1.0, 0)
    lines += ['', '## Total variation of w [rad/s] (tuned)', '']
    lines += metric_table(aggregates, laws, 'tv_w', 'tuned', 1.0, 1)
    lines += ['', '## RMS jerk of v [m/s³] (tuned)', '']
    lines += metric_table(aggregates, laws, 'jerk_v_rms', 'tuned', 1.0, 0)
    lines += ['', '## Compute time per control step (this machine, shared)', '']
    lines += compute_table(aggregates, laws)
    lines += ['', '## Tuned gains (score: ' + str(summary.get('tuning_score')) + ')', '',
              '| law | chosen | score | default score |', '|---|---|---:|---:|']
    for law in laws:
        entry = tuned.get(law, {})
        scores = entry.get('scores') or [None]
        lines.append(f'| {law} | `{entry.get("chosen")}` | {_format(entry.get("score"), 1, 4)} '
                     f'| {_format(scores[0], 1, 4)} |')
    lines.append('')
    return '\n'.join(lines)
