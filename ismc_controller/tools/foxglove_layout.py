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
The Foxglove layout of ``docs/foxglove_layout.json``: the paper's Figs. 4–7 as panels.

Import it in Foxglove (*Layouts → Import from file*), then open a live run (*Open connection →
Foxglove WebSocket → ws://127.0.0.1:8765* while ``ismc_run … --foxglove`` or
``ismc_foxglove`` runs) or a bag (*Open local file*: the ``.mcap``): the topics are the same.

========  ===================================================================================
panel     what it shows
========  ===================================================================================
Fig. 4    3D, top-down on the ``odom`` frame: ``reference_path``, the bridge's ``ismc/scene``
          (reference path, robot trail and pose; live only) and ``odom`` as an arrow
Fig. 5    x and y of ``odom`` and ``reference`` against their header stamps
Fig. 6    s1, s2 (``ismc/sliding_surface`` vector.x, vector.y)
Fig. 7    v, w (``cmd_vel`` linear.x, angular.z; the command's receive time, Twist has no stamp)
Health    the disturbance estimate d̂ (``ismc/disturbance_estimate`` vector.x = p̂1 [m/s],
          vector.z = p̂3 [rad/s]) against ±M, the switching gains of Table 1 (the
          ``ControllerParams`` defaults M1 = M2 = 3) as reference lines: sliding holds while
          ‖(p̂1/M1, p̂3/M2)‖ < 1 (:mod:`ismc_controller.core.sliding_health`)
========  ===================================================================================

A reference line is a series whose value is a number: Foxglove's Plot panel draws it as a
horizontal line (no topic).  The layout is static, so the lines are the default gains; a run
with other gains (or ``gain_adaptation``, whose gain is not published) reads d̂ against its
own M.

Built with the ``foxglove-sdk``'s layout types (:mod:`foxglove.layouts`), so the file is the
SDK's own layout format; ``python -m ismc_controller.tools.foxglove_layout`` rewrites it and a
test compares the committed file with what this module makes.
"""

from __future__ import annotations

import pathlib
import sys
from typing import List, Optional

from ismc_controller.core.control_law import ControllerParams
from ismc_controller.system import contract

LAYOUT_FILE = pathlib.Path('docs') / 'foxglove_layout.json'
SCENE_TOPIC = '/ismc/scene'


def _topic(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def topics_used() -> List[str]:
    """:return: every topic the layout reads (all are channels of the bridge)."""
    return [_topic(contract.REFERENCE_PATH), SCENE_TOPIC, _topic(contract.ODOM),
            _topic(contract.REFERENCE), _topic(contract.SLIDING_SURFACE),
            _topic(contract.CMD_VEL), _topic(contract.DISTURBANCE_ESTIMATE)]


def gain_lines() -> List[tuple]:
    """:return: the reference lines of the health panel: (value, label), ±M1 and ±M2."""
    params = ControllerParams()
    if params.m1 == params.m2:
        names = [(params.m1, f'M (M1 = M2 = {params.m1:g})')]
    else:
        names = [(params.m1, f'M1 = {params.m1:g} m/s'), (params.m2, f'M2 = {params.m2:g} rad/s')]
    return [(sign * value, f'{"+" if sign > 0 else "-"}{label}')
            for value, label in names for sign in (1.0, -1.0)]


def layout():
    """:return: the :class:`foxglove.layouts.Layout` of the four figures and the health."""
    import foxglove.layouts as fl

    odom, reference = _topic(contract.ODOM), _topic(contract.REFERENCE)
    surface, command = _topic(contract.SLIDING_SURFACE), _topic(contract.CMD_VEL)
    estimate = _topic(contract.DISTURBANCE_ESTIMATE)

    def series(path, label, color, method='headerStamp', style=None):
        return fl.PlotSeries(value=path, label=label, color=color, timestamp_method=method,
                             line_style=style)

    camera = fl.ThreeDeeCameraState(perspective=False, distance=9.0, phi=0.0,
                                    theta_offset=0.0, target=(0.0, 2.0, 0.0))
    scene_topics = {
        _topic(contract.REFERENCE_PATH): fl.BaseRendererPosesTopicSettings(
            visible=True, type='line', line_width=0.03, gradient=('#d62728', '#d62728')),
        SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        odom: fl.BaseRendererPoseTopicSettings(visible=True, type='arrow', color='#1f77b4'),
    }
    paths = fl.ThreeDeePanel(title='Fig. 4 - paths (odom frame, top-down)',
                             config=fl.ThreeDeeConfig(follow_tf='odom',
                                                      follow_mode='follow-none',
                                                      camera_state=camera,
                                                      topics=scene_topics))
    states = fl.PlotPanel(title='Fig. 5 - x, y of robot and reference', config=fl.PlotConfig(
        paths=[series(f'{odom}.pose.pose.position.x', 'x robot', '#1f77b4'),
               series(f'{reference}.pose.pose.position.x', 'x reference', '#d62728',
                      style='dashed'),
               series(f'{odom}.pose.pose.position.y', 'y robot', '#2ca02c'),
               series(f'{reference}.pose.pose.position.y', 'y reference', '#ff7f0e',
                      style='dashed')],
        show_legend=True, y_axis_label='m'))
    sliding = fl.PlotPanel(title='Fig. 6 - sliding variable s1, s2', config=fl.PlotConfig(
        paths=[series(f'{surface}.vector.x', 's1 [rad]', '#2ca02c'),
               series(f'{surface}.vector.y', 's2 [m]', '#9467bd')],
        show_legend=True))
    inputs = fl.PlotPanel(title='Fig. 7 - inputs v, w', config=fl.PlotConfig(
        paths=[series(f'{command}.linear.x', 'v [m/s]', '#1f77b4', 'receiveTime'),
               series(f'{command}.angular.z', 'w [rad/s]', '#9467bd', 'receiveTime')],
        show_legend=True, min_y_value=-10.0, max_y_value=10.0))
    lines = [fl.PlotSeries(value=repr(value), label=label, color='#d62728', line_style='dashed')
             for value, label in gain_lines()]
    health = fl.PlotPanel(title='Health - disturbance estimate against the gain M',
                          config=fl.PlotConfig(
                              paths=[series(f'{estimate}.vector.x', 'p̂1 [m/s]', '#1f77b4'),
                                     series(f'{estimate}.vector.z', 'p̂3 [rad/s]', '#9467bd'),
                                     *lines],
                              show_legend=True, y_axis_label='m/s, rad/s'))
    return fl.Layout(content=fl.SplitContainer(direction='column', items=[
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction='row', items=[
            fl.SplitItem(proportion=1, content=paths),
            fl.SplitItem(proportion=1, content=states)])),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction='row', items=[
            fl.SplitItem(proportion=1, content=sliding),
            fl.SplitItem(proportion=1, content=inputs)])),
        fl.SplitItem(proportion=0.6, content=health),
    ]))


def layout_text() -> str:
    """:return: the layout file's text (indented JSON, keys sorted, newline at the end)."""
    import json
    return json.dumps(json.loads(layout().to_json()), indent=2, sort_keys=True,
                      ensure_ascii=False) + '\n'


def main(argv: Optional[List[str]] = None) -> int:
    """Write the layout: ``python -m ismc_controller.tools.foxglove_layout [FILE]``."""
    args = sys.argv[1:] if argv is None else argv
    path = pathlib.Path(args[0]) if args else LAYOUT_FILE
    path.write_text(layout_text(), encoding='utf-8')
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
