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
The shoot-out's plots: one PNG per figure, the laws' bars side by side per condition and rate.

Read from the summary's aggregates (the ``tuned`` variant: every law with its best gains);
matplotlib is imported inside :func:`write_plots` only (STYLE rule 12).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, List, Mapping, Sequence

#: The figures plotted, with their axis label and whether the axis is logarithmic.
PLOTTED = (('cross_track_rms', 'cross-track RMS [m]', True),
           ('heading_rms', 'heading RMS [rad]', True),
           ('success', 'success rate', False),
           ('chatter_w', 'chattering index of w [reversals/s]', False),
           ('tv_w', 'total variation of w [rad/s]', True),
           ('step_us_mean', 'compute time per step [µs]', True))


def write_plots(summary: Mapping[str, Any], directory: Path,
                variant: str = 'tuned', laws: Sequence[str] = ()) -> List[str]:
    """
    Write one bar chart per figure of :data:`PLOTTED`.

    :param summary: the shoot-out's summary (its ``aggregates``).
    :param directory: where the PNGs go (created).
    :param variant: ``tuned`` or ``default``.
    :param laws: the laws in plot order (default: the summary's).
    :return: the file names written.
    """
    import matplotlib  # noqa: PLC0415 - plotting only
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415
    aggregates = summary['aggregates']
    laws = list(laws or summary.get('laws') or aggregates)
    keys = sorted({key for law in laws for key in aggregates.get(law, {})})
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    width = 0.8 / max(len(laws), 1)
    for metric, label, log in PLOTTED:
        figure, axis = plt.subplots(figsize=(max(8.0, 0.9 * len(keys)), 4.5))
        for index, law in enumerate(laws):
            values = []
            for key in keys:
                figures = aggregates.get(law, {}).get(key, {}).get(variant, {})
                value = figures.get(metric)
                values.append(float('nan') if value is None else float(value))
            axis.bar([k + (index - (len(laws) - 1) / 2.0) * width for k in range(len(keys))],
                     values, width, label=law)
        axis.set_xticks(range(len(keys)))
        axis.set_xticklabels(keys, rotation=40, ha='right', fontsize=8)
        axis.set_ylabel(label)
        if log:
            axis.set_yscale('log')
        axis.set_title(f'{metric} by law and condition ({variant})')
        axis.legend(fontsize=8)
        figure.tight_layout()
        name = f'{metric}_{variant}.png'
        figure.savefig(directory / name, dpi=100)
        plt.close(figure)
        written.append(name)
    return written
