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
The paper's Figs. 4–7 (Bessas et al. 2016, Sec. 5) redrawn from a recorded run.

=========================  ==============================================================
``fig4_paths.png``         robot path (``odom``) and reference path in the x–y plane, equal
                           aspect, start points marked
``fig5_states.png``        x, y [m] and θ [rad] of robot and reference against t [s]; both
                           headings unwrapped (``numpy.unwrap``: odometry carries θ wrapped,
                           the paper plots θ up to 10 rad)
``fig6_sliding_surface``   s1 [rad] and s2 [m] against t, with the spec's bound if any
``fig7_inputs.png``        v [m/s] and w [rad/s] against t, y-limits ±10 m/s and ±5 rad/s as
                           in the paper; the start-up spike (vc(0) = 2 − 10·2·2 = −38 m/s for
                           the paper's start) is clipped and the figure says so
=========================  ==============================================================

Times are counted from the first control sample (0 in lock-step).  The figures are drawn on
``matplotlib.figure.Figure`` with the Agg canvas: no pyplot, no global figure state, no
display needed.  This is the only module of the package that imports matplotlib;
:mod:`ismc_controller.bag.check` imports it only when asked for plots.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any, List, Optional, Tuple, Union

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

#: The paper's Fig. 7 axes: v within ±10 m/s, w within ±5 rad/s.
INPUT_LIMITS = (10.0, 5.0)
#: Resolution of the PNGs [dots per inch].
DPI = 120
ROBOT_STYLE = {'color': 'tab:blue', 'linewidth': 1.4, 'label': 'robot (odom)'}
# Drawn over the robot's line (zorder), dashed, so that both show where they coincide.
REFERENCE_STYLE = {'color': 'tab:red', 'linewidth': 1.2, 'linestyle': '--',
                   'label': 'reference', 'zorder': 3}


def _new_figure(rows: int, height: float) -> Tuple[Figure, Any]:
    figure = Figure(figsize=(7.5, height), dpi=DPI, layout='constrained')
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, 1, sharex=rows > 1, squeeze=False)[:, 0]
    return figure, axes


def _save(figure: Figure, path: Path) -> Path:
    figure.savefig(path, format='png')
    return path


def inline_svg(figure: Figure) -> str:
    """
    Draw a figure as SVG to put inside an HTML page (``ismc_check --html``).

    Text stays text (``svg.fonttype`` none: searchable, small), the ids are salted
    deterministically and the metadata (with the drawing's date) is left out, so the same run
    gives the same page.

    :param figure: the figure.
    :return: the ``<svg …>…</svg>`` element, without the XML prolog.
    """
    buffer = io.StringIO()
    with matplotlib.rc_context({'svg.fonttype': 'none', 'svg.hashsalt': 'ismc_check'}):
        figure.savefig(buffer, format='svg')
    text = buffer.getvalue()
    text = text[text.index('<svg'):]
    # matplotlib's RDF metadata holds the time of drawing: the same run must give the same
    # page.
    start, end = text.find('<metadata>'), text.find('</metadata>')
    if 0 <= start < end:
        text = text[:start] + text[end + len('</metadata>'):]
    return text


def _title(report: Any) -> str:
    name = report.scenario or Path(report.path).stem
    return f'{name}: {report.description}' if report.description else name


def figure_paths(report: Any) -> Figure:
    """
    Draw Fig. 4: the paths in the x–y plane.

    :param report: a :class:`~ismc_controller.bag.check.CheckReport` with its series.
    :return: the figure.
    """
    series = report.series
    figure, (axes,) = _new_figure(1, 6.5)
    axes.plot(series.reference[:, 0], series.reference[:, 1], **REFERENCE_STYLE)
    axes.plot(series.odom[:, 0], series.odom[:, 1], **ROBOT_STYLE)
    if len(series.reference):
        axes.plot(*series.reference[0, :2], 'x', color='tab:red', markersize=9,
                  label='reference start')
    if len(series.odom):
        axes.plot(*series.odom[0, :2], 'o', color='tab:blue', markersize=7,
                  label='robot start')
    axes.set_aspect('equal', adjustable='datalim')
    axes.set_xlabel('x [m]')
    axes.set_ylabel('y [m]')
    axes.grid(True, alpha=0.3)
    axes.legend(loc='lower left', fontsize=9)
    figure.suptitle(f'Fig. 4 - paths in the plane\n{_title(report)}', fontsize=11)
    return figure


def figure_states(report: Any) -> Figure:
    """
    Draw Fig. 5: x, y, θ of robot and reference against time (headings unwrapped).

    :param report: a check report with its series.
    :return: the figure.
    """
    series = report.series
    figure, axes = _new_figure(3, 8.0)
    robot_theta = np.unwrap(series.odom[:, 2]) if len(series.odom) else series.odom[:, 2]
    reference_theta = np.unwrap(series.reference[:, 2]) if len(series.reference) \
        else series.reference[:, 2]
    rows = (('x [m]', series.odom[:, 0], series.reference[:, 0]),
            ('y [m]', series.odom[:, 1], series.reference[:, 1]),
            ('θ [rad] (unwrapped)', robot_theta, reference_theta))
    for ax, (label, robot, reference) in zip(axes, rows):
        ax.plot(series.reference_t, reference, **REFERENCE_STYLE)
        ax.plot(series.odom_t, robot, **ROBOT_STYLE)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='best')
    axes[-1].set_xlabel('t [s]')
    figure.suptitle(f'Fig. 5 - robot and reference states\n{_title(report)}', fontsize=11)
    return figure


def figure_surface(report: Any, bound: Optional[float] = None) -> Figure:
    """
    Draw Fig. 6: the sliding variable s1, s2 against time.

    :param report: a check report with its series.
    :param bound: the spec's |s| bound to draw (None: none).
    :return: the figure.
    """
    series = report.series
    figure, axes = _new_figure(2, 6.0)
    for index, (ax, label) in enumerate(zip(axes, ('s1 [rad]', 's2 [m]'))):
        ax.plot(series.t, series.s[:, index], color='tab:green', linewidth=1.0,
                label=label.split()[0])
        if bound:
            for sign in (1.0, -1.0):
                ax.axhline(sign * bound, color='0.4', linestyle=':', linewidth=1.0,
                           label=f'|s| bound {bound:g}' if sign > 0 else None)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper right')
    axes[-1].set_xlabel('t [s]')
    mode = getattr(report, 'controller_mode', None)
    note = ' (nominal law: s is only monitored)' if mode == 'nominal' else ''
    figure.suptitle(f'Fig. 6 - sliding variable{note}\n{_title(report)}', fontsize=11)
    return figure


def figure_inputs(report: Any, limits: Tuple[float, float] = INPUT_LIMITS) -> Figure:
    """
    Draw Fig. 7: the applied inputs v, w against time, clipped to the paper's axes.

    :param report: a check report with its series.
    :param limits: the y half-ranges (v [m/s], w [rad/s]).
    :return: the figure.
    """
    series = report.series
    figure, axes = _new_figure(2, 6.0)
    for index, (ax, label, limit, color) in enumerate(zip(
            axes, ('v [m/s]', 'w [rad/s]'), limits, ('tab:blue', 'tab:purple'))):
        values = series.u[:, index]
        ax.plot(series.t, values, color=color, linewidth=0.9, label=label.split()[0])
        ax.set_ylim(-limit, limit)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper right')
        outside = np.nonzero(np.abs(values) > limit)[0]
        if outside.size:
            peak = int(np.argmax(np.abs(values)))
            ax.text(0.99, 0.04, f'clipped: {outside.size} sample(s) beyond ±{limit:g}, up to '
                    f't = {series.t[outside[-1]]:.3g} s; peak {values[peak]:.3g} at '
                    f't = {series.t[peak]:.3g} s (start-up spike)',
                    transform=ax.transAxes, ha='right', va='bottom', fontsize=8,
                    bbox={'boxstyle': 'round', 'facecolor': 'white', 'alpha': 0.85})
    axes[-1].set_xlabel('t [s]')
    figure.suptitle(f'Fig. 7 - control inputs (axes as in the paper)\n{_title(report)}',
                    fontsize=11)
    return figure


def write_figures(report: Any, directory: Union[str, os.PathLike]) -> List[Path]:
    """
    Write Figs. 4–7 of a checked run as PNGs.

    :param report: a :class:`~ismc_controller.bag.check.CheckReport` (with ``series``).
    :param directory: where the PNGs go (created if needed).
    :return: the four paths, in figure order.
    :raises ValueError: if the report has no series.
    """
    if report.series is None:
        raise ValueError('the report holds no series to plot')
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    bound = None
    invariants = getattr(report.spec, 'invariants', {})
    if report.controller_mode == 'ismc' and invariants.get('surface_bound'):
        bound = float(invariants['surface_bound'])
    figures = (('fig4_paths.png', figure_paths(report)),
               ('fig5_states.png', figure_states(report)),
               ('fig6_sliding_surface.png', figure_surface(report, bound)),
               ('fig7_inputs.png', figure_inputs(report)))
    return [_save(figure, out / name) for name, figure in figures]
