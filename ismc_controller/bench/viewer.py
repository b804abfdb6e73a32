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
``make bench``'s viewer figures: a lock-step run without a viewer, with the bridge, with a client.

The bridge and the client are started as :mod:`ismc_controller.launch.viewer` starts them for
``ismc_run … --foxglove``.
"""

from __future__ import annotations

import json
import pathlib
import signal
import statistics
from typing import Dict, List

from ismc_controller.launch.viewer import connect_client, start_viewer
from ismc_controller.system.scenarios import Scenario


def bench_viewer(scenario: Scenario, repeat: int, directory: pathlib.Path) -> Dict[str, list]:
    """
    Measure a lock-step three-process run without a viewer and with one (``make bench``).

    Three layouts, interleaved ``repeat`` times (so a machine that slows down or speeds up
    meanwhile affects all alike): no bridge; ``ismc_foxglove`` running, no client; the bridge
    with a client subscribed to every channel (:mod:`ismc_controller.viewer.client`, a
    process of its own).

    :return: {layout: [steps/s per run]}, and under ``'received'`` the messages per second
        the client got in each run with it.
    """
    from ismc_controller.launch.runner import run_processes
    results: Dict[str, list] = {'no viewer': [], 'bridge, no client': [],
                                'bridge + client on every channel': [], 'received': []}
    for index in range(repeat):
        work = directory / f'viewer{index}'
        outcome = run_processes(scenario, work_dir=work / 'plain')
        results['no viewer'].append(outcome.wall['steps_per_second'])
        viewer = start_viewer(0, '127.0.0.1', scenario, True, '', work / 'idle')
        try:
            outcome = run_processes(scenario, work_dir=work / 'idle')
            results['bridge, no client'].append(outcome.wall['steps_per_second'])
        finally:
            viewer.stop()
        viewer = start_viewer(0, '127.0.0.1', scenario, True, '', work / 'client')
        client = None
        try:
            client = connect_client(viewer.url, work / 'client')
            outcome = run_processes(scenario, work_dir=work / 'client')
            results['bridge + client on every channel'].append(
                outcome.wall['steps_per_second'])
            client.send_signal(signal.SIGINT)
            counts = json.loads(client.communicate(timeout=30)[0])['counts']
            results['received'].append(sum(counts.values()) / outcome.wall['run_seconds'])
        finally:
            if client is not None and client.poll() is None:
                client.kill()
            viewer.stop()
    return results


def format_bench(results: Dict[str, list]) -> List[str]:
    """:return: the lines ``make bench`` prints for :func:`bench_viewer`."""
    base = statistics.median(results['no viewer'])
    lines = ['live viewer (ismc_foxglove), lock-step, three processes, interleaved runs:']
    for label in ('no viewer', 'bridge, no client', 'bridge + client on every channel'):
        values = results[label]
        median = statistics.median(values)
        lines.append(f'  {label:36s} {median:7.0f} steps/s [{min(values):.0f}, '
                     f'{max(values):.0f}]  {median / base:5.2f} of no viewer')
    if results['received']:
        lines.append(f'  the client received {statistics.median(results["received"]):.0f} '
                     'messages/s (median), at most max_rate per topic')
    return lines
