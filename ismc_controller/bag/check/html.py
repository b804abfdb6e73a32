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
``ismc_check BAG --html report.html``: the check of one run as one self-contained HTML page.

What a person reads, in this order: the verdict (and why, and whether it is what the spec
expects), the verdict table (each metric against its spec bound, each invariant), the
paper's Figs. 4–7 redrawn from the bag, the sliding health (r over time, the WARN and
ERROR intervals: :mod:`ismc_controller.bag.check.health`), the run (scenario, timing, law,
spec, notes), its parameters and the ``ismc_run`` metadata (version, commit), and the
topics (message counts, rates, stamps, NaN/Inf).

Self-contained: the figures are inline SVG drawn by :mod:`ismc_controller.bag.plots`
(matplotlib's SVG backend, text kept as text), the style is inline, and there is no script,
no font, image or stylesheet to fetch: the file opens from a disk, an e-mail or a CI artefact
in any browser, without a server.  Every figure is a ``<figure class="paper-figure">`` with
an ``id`` (``fig4`` … ``fig7``); the verdict has ``id="verdict"`` and the verdict table
``id="checks"``, which the browser test reads.  The health's chart of r is drawn in HTML
and CSS (one bar per time bin, the bin's largest r, coloured by its worst level, the two
thresholds as dashed lines: ``id="health-chart"``), so the paper's figures stay the page's
only SVG and ``<figure>`` elements; its tables are ``id="health-figures"`` and
``id="health-intervals"``.  :func:`verdict_text` names a thin margin of a passed ISMC run
(:func:`ismc_controller.bag.check.health.margin_text`).

:func:`write_index` writes the page ``make demo`` puts beside the reports of its cases: one
row per case with its verdict and headline metrics, linking each report.
"""

from __future__ import annotations

import html
import math
import os
from pathlib import Path
from typing import Any, Iterable, List, Mapping, Sequence, Tuple, Union

from ismc_controller.bag.check.health import margin_text
from ismc_controller.bag.check.rules import format_value
from ismc_controller.bag.check.spec import PATH_FIGURES
from ismc_controller.core.metrics import METRIC_KEYS

#: The figures, in the paper's order: (id, caption, plots function name).
FIGURES = (
    ('fig4', 'Fig. 4 — robot and reference paths in the plane', 'figure_paths'),
    ('fig5', 'Fig. 5 — x, y, θ of robot and reference', 'figure_states'),
    ('fig6', 'Fig. 6 — the sliding variable s1, s2', 'figure_surface'),
    ('fig7', 'Fig. 7 — the control inputs v, w', 'figure_inputs'),
)
#: The headline metrics of the index page: (key, title, format).
INDEX_COLUMNS = (('rms_position_error', 'RMS error [m]', '{:.4f}'),
                 ('max_position_error', 'max error [m]', '{:.4f}'),
                 ('settling_time', 'settles [s]', '{:.2f}'),
                 ('max_abs_s1', 'max|s1|', '{:.4f}'),
                 ('max_abs_s2', 'max|s2|', '{:.4f}'))

_STYLE = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1d1d1f;
       max-width: 1100px; margin: 1.5em auto; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.2em; margin-top: 1.8em; }
.verdict { padding: 0.8em 1.1em; border-radius: 8px; font-size: 1.15em; margin: 1em 0; }
.verdict.pass { background: #e3f5e6; border: 2px solid #2e8540; }
.verdict.fail { background: #fbe4e4; border: 2px solid #b3261e; }
.verdict.expected-fail { background: #fff4d6; border: 2px solid #a66b00; }
.verdict strong { font-size: 1.3em; } .verdict ul { margin: 0.4em 0 0 0; font-size: 0.85em; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
th, td { border: 1px solid #d0d0d5; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #f2f2f5; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.ok { color: #2e8540; font-weight: 600; } td.FAIL { color: #b3261e; font-weight: 700; }
td.skip { color: #777; } td.WARN { color: #a66b00; font-weight: 600; }
td.ERROR { color: #b3261e; font-weight: 700; }
.figures { display: grid; grid-template-columns: repeat(auto-fill, minmax(520px, 1fr));
           gap: 1em; }
figure.paper-figure { margin: 0; border: 1px solid #e0e0e5; border-radius: 6px;
                      padding: 0.5em; background: #fff; }
figure.paper-figure svg { width: 100%; height: auto; display: block; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.3em; }
pre { background: #f6f6f8; padding: 0.8em; overflow-x: auto; font-size: 0.85em;
      max-height: 28em; }
.muted { color: #666; font-size: 0.9em; }
.health-chart { position: relative; height: 160px; display: flex; align-items: flex-end;
                border-left: 1px solid #888; border-bottom: 1px solid #888;
                margin: 0.6em 0 0.2em 3em; background: #fff; }
.health-chart i { flex: 1 1 0; min-width: 1px; background: #1f77b4; }
.health-chart i.WARN { background: #e69500; } .health-chart i.ERROR { background: #b3261e; }
.health-chart .threshold { position: absolute; left: 0; right: 0; height: 0;
                           border-top: 1px dashed; font-size: 0.75em; }
.health-chart .threshold span { position: absolute; right: 0.3em; bottom: 0.1em;
                                background: #fff; }
.health-chart .ymax { position: absolute; left: -3em; top: -0.5em; font-size: 0.75em; }
.health-axis { display: flex; justify-content: space-between; margin-left: 3em;
               font-size: 0.8em; color: #666; }
"""


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _table(header: Sequence[str], rows: Iterable[Sequence[Tuple[str, str]]],
           table_id: str = '') -> str:
    """Rows are sequences of (text, css class)."""
    out = [f'<table{f" id={chr(34)}{table_id}{chr(34)}" if table_id else ""}><thead><tr>']
    out += [f'<th>{_e(h)}</th>' for h in header]
    out.append('</tr></thead><tbody>')
    for row in rows:
        out.append('<tr>' + ''.join(f'<td class="{css}">{_e(text)}</td>' if css
                                    else f'<td>{_e(text)}</td>' for text, css in row)
                   + '</tr>')
    out.append('</tbody></table>')
    return ''.join(out)


def verdict_class(report: Any) -> str:
    """:return: ``pass``, ``fail``, or ``expected-fail`` (fails as the spec expects)."""
    result = report.verdict.get('result', 'fail')
    if result == 'fail' and report.verdict.get('expected') == 'fail':
        return 'expected-fail'
    return 'pass' if result == 'pass' else 'fail'


def verdict_text(report: Any) -> str:
    """
    Say the verdict in one line.

    A passed ISMC run whose health reached WARN or ERROR says so: ``PASS, thin margin: r
    reached 0.87 (WARN ≥ 0.8) at t = 4.21 s``.

    :return: the verdict line, e.g. ``PASS`` or ``FAIL — as the spec expects``.
    """
    result = report.verdict.get('result', '?')
    expected = report.verdict.get('expected')
    head = result.upper()
    if result == 'pass' and getattr(report, 'controller_mode', None) == 'ismc':
        margin = margin_text(getattr(report, 'health', None))
        if margin:
            head = f'{head}, {margin}'
    if expected and expected == result:
        return f'{head} — as the spec expects'
    if expected:
        return f'{head} — the spec expects {expected.upper()}'
    return head


#: Time bins of the health chart (at most; fewer for a shorter run).
HEALTH_BINS = 240


def health_chart(health: Any, bins: int = HEALTH_BINS) -> str:
    """
    Draw r over time in HTML and CSS (see the module docstring).

    :param health: a :class:`~ismc_controller.bag.check.health.HealthSeries`.
    :param bins: the largest number of bars.
    :return: the chart's ``<div>`` and its time axis.
    """
    import numpy as np
    count = health.t.size
    if not count:
        return '<p class="muted">no samples</p>'
    params = health.params
    finite = health.ratio[np.isfinite(health.ratio)]
    peak = float(finite.max()) if finite.size else 0.0
    top = max(1.2 * params.error_ratio, min(1.05 * peak, 3.0))
    edges = np.linspace(0, count, min(bins, count) + 1).astype(int)
    bars = []
    for start, end in zip(edges[:-1], edges[1:]):
        if end <= start:
            continue
        ratio = float(np.max(health.ratio[start:end]))
        level = int(np.max(health.level[start:end]))
        height = 100.0 * min(ratio / top, 1.0) if math.isfinite(ratio) else 100.0
        name = ('OK', 'WARN', 'ERROR')[level]
        bars.append(f'<i class="{name}" style="height:{height:.1f}%" title="t '
                    f'{health.t[start]:.2f}–{health.t[end - 1]:.2f} s: r {ratio:.3f}, '
                    f'{name}"></i>')
    lines = ''.join(
        f'<div class="threshold" style="bottom:{100.0 * value / top:.1f}%;color:{color}">'
        f'<span>{label} {value:g}</span></div>'
        for value, label, color in ((params.warn_ratio, 'WARN', '#a66b00'),
                                    (params.error_ratio, 'ERROR', '#b3261e')))
    return (f'<div id="health-chart" class="health-chart" role="img" aria-label="the '
            f'health ratio r over time, peak {peak:.2f}"><span class="ymax">{top:.2f}</span>'
            f'{lines}{"".join(bars)}</div><div class="health-axis"><span>'
            f't = {health.t[0]:g} s</span><span>r = ‖(p̂1/M1, p̂3/M2)‖ against t (bar: the '
            f'largest r of its bin)</span><span>t = {health.t[-1]:g} s</span></div>')


def health_section(report: Any) -> List[str]:
    """
    Write the health section: what r is, its figures, the chart, the WARN/ERROR intervals.

    :param report: a check report (``health``, ``health_missing``).
    :return: the HTML parts.
    """
    health = getattr(report, 'health', None)
    parts = ['<h2 id="health">Sliding health</h2>']
    if health is None:
        why = getattr(report, 'health_missing', '') or 'not computed'
        parts.append(f'<p class="muted">no health: {_e(why)}</p>')
        return parts
    params = health.params
    source = ("from the controller's <code>ismc/disturbance_estimate</code>"
              if health.source == 'topic' else 'computed offline from the recorded internals '
              '(<code>ismc/switching_cmd</code>, <code>ismc/sliding_surface</code>, '
              "<code>ismc/tracking_error</code>) with the core's <code>SlidingHealth</code>")
    parts.append(
        '<p class="muted">the disturbance estimate d̂ = (p̂1, p̂3) (the equivalent control) '
        'against the switching gain: r = ‖(p̂1/M1, p̂3/M2)‖ is the share of its reach in '
        f'use (sliding needs r &lt; 1). d̂ {source}; M1 = {health.gain[0]:g} m/s, '
        f'M2 = {health.gain[1]:g} rad/s. WARN at r ≥ {params.warn_ratio:g} or an '
        f'on-surface share below {params.warn_share:.0%}, ERROR at r ≥ '
        f'{params.error_ratio:g} or a share below {params.error_share:.0%}.</p>')
    figures = health.figures()
    rows = [(('largest r', ''), (f'{figures["health_max_ratio"]:.3f} at t = '
                                 f'{figures["health_max_ratio_time"]:.2f} s', 'num')),
            (('lowest on-surface share', ''),
             (f'{figures["health_min_on_surface"]:.1%}', 'num')),
            (('worst level', ''), (figures['health_max_level'], '')),
            (('time at WARN', ''), (f'{figures["health_warn_time"]:.3f} s', 'num')),
            (('time at ERROR', ''), (f'{figures["health_error_time"]:.3f} s', 'num'))]
    if getattr(report, 'controller_mode', None) == 'nominal':
        parts.append('<p class="muted">nominal law: no switching term acts, s is only '
                     'monitored — the health says how far the run is from sliding, and what '
                     'share of an ISMC gain M its disturbance would use.</p>')
    parts.append(_table(('health', 'value'), rows, 'health-figures'))
    parts.append(health_chart(health))
    intervals = health.intervals
    if intervals:
        parts.append(_table(
            ('level', 'start [s]', 'end [s]', 'peak r', 'at t [s]', 'why'),
            [((i.level, i.level), (f'{i.start:.3f}', 'num'), (f'{i.end:.3f}', 'num'),
              (f'{i.peak_ratio:.3f}', 'num'), (f'{i.peak_time:.3f}', 'num'),
              (i.reason, 'muted')) for i in intervals], 'health-intervals'))
    else:
        parts.append('<p id="health-intervals">no WARN or ERROR interval: OK throughout</p>')
    parts.extend(f'<p class="muted">note: {_e(note)}</p>' for note in health.notes)
    return parts


def _run_metadata(path: str) -> Mapping[str, str]:
    from ismc_controller.bag.reader import BagError, open_bag
    from ismc_controller.system.contract import RUN_RECORD
    try:
        with open_bag(path) as bag:
            return dict(bag.metadata(RUN_RECORD))
    except (BagError, KeyError, OSError):
        return {}


def render(report: Any) -> str:
    """
    Write the report of one checked bag as a self-contained HTML page.

    :param report: a :class:`~ismc_controller.bag.check.report.CheckReport` with its series.
    :return: the page.
    :raises ValueError: if the report holds no series (nothing to draw).
    """
    from ismc_controller.bag import plots
    if report.series is None:
        raise ValueError('the report holds no series to draw')
    name = report.scenario or Path(report.path).stem
    css = verdict_class(report)
    parts: List[str] = [
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f'<title>ismc_check: {_e(name)} — {_e(report.verdict.get("result", "?").upper())}'
        '</title>', f'<style>{_STYLE}</style></head><body>',
        f'<h1>ismc_check: {_e(name)}</h1>',
        f'<p class="muted">{_e(report.description)}<br>bag <code>{_e(report.path)}</code></p>',
        f'<div id="verdict" class="verdict {css}" data-result="'
        f'{_e(report.verdict.get("result", "?"))}">verdict: <strong>{_e(verdict_text(report))}'
        '</strong>']
    reasons = report.verdict.get('reasons', [])
    if reasons:
        parts.append('<ul>' + ''.join(f'<li>{_e(r)}</li>' for r in reasons) + '</ul>')
    parts.append('</div>')

    parts.append('<h2>Checks against the spec</h2>')
    parts.append(f'<p class="muted">spec: {_e(report.spec.path or "none (invariants only)")}'
                 + (f' — {_e(report.spec.description)}' if report.spec.description else '')
                 + f'; error window t ∈ [{report.spec.window[0]:g}, {report.spec.window[1]:g}] s'
                 '</p>')
    rows = [((c.name if c.kind == 'metric' else f'[invariant] {c.name}', ''),
             (format_value(c.value), 'num'), (c.bound, ''),
             ({True: 'ok', False: 'FAIL', None: 'skip'}[c.ok],
              {True: 'ok', False: 'FAIL', None: 'skip'}[c.ok]), (c.why or '', 'muted'))
            for c in report.checks]
    parts.append(_table(('check', 'value', 'bound', 'ok', 'what it stands for'), rows,
                        'checks'))
    bounded = {c.name for c in report.checks}
    others = [((k, ''), (format_value(report.metrics.get(k)), 'num')) for k in METRIC_KEYS
              if k not in bounded]
    if others:
        parts.append('<h2>Other metrics</h2>')
        parts.append(_table(('metric', 'value'), others, 'metrics'))
    path_rows = [((k, ''), (format_value(report.figures[k]), 'num')) for k in PATH_FIGURES
                 if k in report.figures]
    if path_rows:       # a path run (path_rules): every path figure, bounded or not
        parts.append('<h2>The path</h2><p class="muted">cross-track and heading error '
                     'against the last <code>reference_path</code>, the goal (Nav2 goal '
                     'checker), the limits of the profile on the reference and the commands'
                     '</p>')
        parts.append(_table(('figure', 'value'), path_rows, 'path'))

    parts.append("<h2>The paper's figures, from this run</h2><div class=\"figures\">")
    bound = None
    invariants = getattr(report.spec, 'invariants', {})
    if report.controller_mode == 'ismc' and invariants.get('surface_bound'):
        bound = float(invariants['surface_bound'])
    for figure_id, caption, function in FIGURES:
        draw = getattr(plots, function)
        figure = draw(report, bound) if function == 'figure_surface' else draw(report)
        parts.append(f'<figure class="paper-figure" id="{figure_id}">{plots.inline_svg(figure)}'
                     f'<figcaption>{_e(caption)}</figcaption></figure>')
    parts.append('</div>')
    parts.extend(health_section(report))

    parts.append('<h2>The run</h2>')
    samples = report.metrics.get('samples')
    run_rows = [
        (('scenario', ''), (name, '')),
        (('timing', ''), (report.run_mode or 'unknown', '')),
        (('control rate', ''), (f'{report.control_rate:g} Hz' if report.control_rate
                                else 'unknown', '')),
        (('duration', ''), (f'{report.duration:g} s' if report.duration else 'unknown', '')),
        (('law', ''), (report.controller_mode or 'unknown', '')),
        (('namespace', ''), (report.namespace or '/', '')),
        (('samples', ''), (str(samples if samples is not None else '?')
                           + (f' ({report.figures["expected_samples"]} expected)'
                              if report.figures.get('expected_samples') is not None else ''),
                           '')),
    ]
    parts.append(_table(('run', ''), run_rows, 'run'))
    if report.notes:
        parts.append('<ul>' + ''.join(f'<li class="muted">note: {_e(n)}</li>'
                                      for n in report.notes) + '</ul>')
    metadata = _run_metadata(report.path)
    shown = {k: v for k, v in metadata.items() if k != 'parameters'}
    if shown:
        parts.append('<h2>Run metadata (<code>ismc_run</code> record)</h2>')
        parts.append(_table(('key', 'value'), [((k, ''), (v, '')) for k, v in shown.items()],
                            'metadata'))
    if report.parameters is not None:
        from ismc_controller.system.scenarios import dump_scenario
        parts.append('<h2>Parameters</h2><p class="muted">the run\'s ROS 2 parameters file '
                     '(rebuilt from the bag)</p>')
        parts.append(f'<pre id="parameters">{_e(dump_scenario(report.parameters))}</pre>')

    parts.append('<h2>Topics</h2>')
    topic_rows = []
    for topic, count in report.message_counts.items():
        rate = report.rates.get(topic)
        stamp = report.stamps.get(topic)
        stamp_text = '-' if stamp is None else ('monotonic' if stamp['monotonic']
                                                else f'{stamp["backwards"]} backwards')
        if stamp is not None and stamp['repeated']:
            stamp_text += f', {stamp["repeated"]} repeated'
        topic_rows.append(((topic, ''), (str(count), 'num'),
                           ('-' if rate is None else f'{rate:.1f}', 'num'), (stamp_text, ''),
                           (str(report.non_finite.get(topic, '-')), 'num')))
    parts.append(_table(('topic', 'messages', 'rate [Hz]', 'stamps', 'NaN/Inf'), topic_rows,
                        'topics'))
    from ismc_controller import __version__
    parts.append(f'<p class="muted">written by ismc_check (ismc_controller {_e(__version__)})'
                 '</p></body></html>\n')
    return '\n'.join(parts)


def write_report(report: Any, path: Union[str, os.PathLike]) -> Path:
    """
    Write :func:`render` of a report to ``path`` (its directory is created).

    :return: the path written.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(report), encoding='utf-8')
    return out


def write_index(entries: Sequence[Tuple[str, Any, str]], path: Union[str, os.PathLike],
                title: str = 'ismc_controller demo') -> Path:
    """
    Write the index page of several reports.

    :param entries: (case, report, relative link to its HTML report) per case.
    :param path: the index file.
    :param title: the page's title.
    :return: the path written.
    """
    rows = []
    for case, report, link in entries:
        cells = [f'<td><a href="{_e(link)}">{_e(case)}</a></td>',
                 f'<td>{_e(report.description)}</td>',
                 f'<td class="verdict-cell {verdict_class(report)}">'
                 f'{_e(verdict_text(report))}</td>']
        for key, _, fmt in INDEX_COLUMNS:
            value = report.metrics.get(key)
            text = ('never' if key == 'settling_time' else '-') if value is None \
                else fmt.format(value)
            cells.append(f'<td class="num">{_e(text)}</td>')
        rows.append('<tr>' + ''.join(cells) + '</tr>')
    header = ''.join(f'<th>{_e(h)}</th>' for h in
                     ('case', 'what', 'verdict', *(t for _, t, _ in INDEX_COLUMNS)))
    page = ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<title>{_e(title)}</title><style>{_STYLE}'
            '.verdict-cell.pass { color: #2e8540; font-weight: 600; }'
            '.verdict-cell.fail { color: #b3261e; font-weight: 700; }'
            '.verdict-cell.expected-fail { color: #a66b00; font-weight: 600; }</style>'
            f'</head><body><h1>{_e(title)}</h1><p class="muted">one report per case '
            '(ismc_check --html), each self-contained</p>'
            f'<table id="cases"><thead><tr>{header}</tr></thead><tbody>{"".join(rows)}'
            '</tbody></table></body></html>\n')
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding='utf-8')
    return out
