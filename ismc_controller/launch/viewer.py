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
The live viewer of a run: ``ismc_run … --foxglove [PORT]`` starts ``ismc_foxglove`` beside it.

The bridge (:mod:`ismc_controller.ros.foxglove_bridge`) runs as a process of its own, in the
run's namespace and time mode, and is *not* one of the ``odom`` subscribers a lock-step plant
waits for: a run starts and goes at its own speed whether a viewer is connected or not.
:func:`start_viewer` returns once the bridge says it listens (bounded), so a viewer
connected at that moment sees the run from its first step; :func:`connect_client` starts the
package's minimal protocol client on it (``make bench``'s connected viewer, the kill-gap
experiment's).
"""

from __future__ import annotations

import os
import pathlib
import socket
import subprocess
import sys
import time
from typing import List, Optional

from ismc_controller.system.scenarios import Scenario


BRIDGE_MODULE = 'ismc_controller.ros.foxglove_bridge'


START_TIMEOUT = 20.0  # [s] wall: the bridge's import of rclpy and the SDK takes a few seconds


def bridge_command(port: int, host: str, scenario: Scenario, lockstep: bool,
                   namespace: str = '') -> List[str]:
    """Return the command line of the run's ``ismc_foxglove`` process."""
    command = [sys.executable, '-m', BRIDGE_MODULE, '--port', str(port), '--host', host]
    if scenario.controller_node.use_stamped_cmd_vel:
        command.append('--stamped-cmd-vel')
    if lockstep:
        command.append('--use-sim-time')
    if namespace:
        command += ['--namespace', namespace]
    return command


class Viewer:
    """A running ``ismc_foxglove`` process."""

    def __init__(self, process: subprocess.Popen, url: str, log: pathlib.Path) -> None:
        """Hold the process, its URL and its log."""
        self.process, self.url, self.log = process, url, log

    def stop(self) -> Optional[int]:
        """Stop it (SIGINT, then SIGKILL); return its exit code."""
        from ismc_controller.launch.processes import stop_processes
        return stop_processes({'ismc_foxglove': self.process})['ismc_foxglove']


#: What the bridge logs once its port is bound (see FoxgloveBridge.__init__).
READY_LINE = 'Foxglove: serving'


#: The bridge's nice value: on a machine the loop keeps busy the viewer should take what is
#: left, not its share.  Measured (README, Live view): it did not remove the cost of a client
#: on every channel (0.75x niced or not, the client niced too: 0.79x); that cost is the
#: loop's writers serving one more reader per topic, which no priority of the reader removes.
BRIDGE_NICE = 10


def _lower_priority() -> None:
    try:
        os.nice(BRIDGE_NICE)
    except OSError:
        pass


def start_viewer(port: int, host: str, scenario: Scenario, lockstep: bool,
                 namespace: str, log_dir: pathlib.Path, env=None) -> Viewer:
    """
    Start the bridge and wait until it says it listens.

    :raises RuntimeError: if it exits or does not listen within :data:`START_TIMEOUT` (the
        message quotes the end of its log: a port in use, most often).
    """
    from ismc_controller.launch.environment import ros_environment
    log_dir.mkdir(parents=True, exist_ok=True)
    log = log_dir / 'ismc_foxglove.log'
    if port == 0:
        with socket.socket() as probe:
            probe.bind(('127.0.0.1', 0))
            port = probe.getsockname()[1]
    handle = open(log, 'w', encoding='utf-8')
    process = subprocess.Popen(bridge_command(port, host, scenario, lockstep, namespace),
                               env=env or ros_environment(), stdout=handle,
                               stderr=subprocess.STDOUT, start_new_session=True,
                               preexec_fn=_lower_priority)
    handle.close()
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline:
        if process.poll() is not None:
            tail = log.read_text(encoding='utf-8', errors='replace').strip().splitlines()[-3:]
            raise RuntimeError(f'ismc_foxglove exited with {process.returncode}: '
                               + ' / '.join(tail))
        if READY_LINE in log.read_text(encoding='utf-8', errors='replace'):
            return Viewer(process, f'ws://{host}:{port}', log)
        time.sleep(0.1)
    Viewer(process, '', log).stop()
    raise RuntimeError(f'ismc_foxglove did not listen on {host}:{port} within '
                       f'{START_TIMEOUT:g} s (log: {log})')


CLIENT_MODULE = 'ismc_controller.viewer.client'


def connect_client(url: str, log_dir: pathlib.Path,
                   log_name: str = 'client.log') -> subprocess.Popen:
    """
    Start the minimal protocol client; return once it has subscribed (bounded).

    It ends when the server closes (or on SIGINT, printing its counts on its stdout).

    :raises RuntimeError: if it has not subscribed within :data:`START_TIMEOUT`.
    """
    log = log_dir / log_name
    handle = open(log, 'w', encoding='utf-8')
    client = subprocess.Popen([sys.executable, '-m', CLIENT_MODULE, url, '--seconds', '3600'],
                              stdout=subprocess.PIPE, stderr=handle, text=True)
    handle.close()
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline and client.poll() is None:
        if 'subscribed to' in log.read_text(encoding='utf-8', errors='replace'):
            return client
        time.sleep(0.05)
    client.kill()
    raise RuntimeError(f'the protocol client did not subscribe within {START_TIMEOUT:g} s '
                       f'(log: {log})')
