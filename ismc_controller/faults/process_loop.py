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
The loop of a process-fault run: the nodes as processes, an observer node, the faults.

:class:`ProcessLoop` starts the nodes with the command lines of
:mod:`ismc_controller.launch.processes` (as ``ismc_run`` does), or any other command (a
bridge, a client, a subscriber of someone else's), SIGKILLs them, and spins an observer in
this process that keeps, per topic, ``(arrival [s, monotonic], stamp [ns], value)`` — what
:mod:`.process_faults` and :mod:`.kill_gaps` compute their rows from.
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import time
from typing import Callable, Dict, List, Optional, Sequence

from ismc_controller.launch import runner as launch
from ismc_controller.launch.environment import ros_environment
from ismc_controller.launch.processes import (node_command, NODES, spawn_node, stop_processes,
                                              write_params_file)
from ismc_controller.launch.recording import recorder_command
from ismc_controller.system import contract
from ismc_controller.system.scenarios import Scenario

#: The nodes' Fast DDS builtin transports (set unless the caller set it): UDP only, against the
#: publishers' stall after a SIGKILL over shared memory.  It applies with the discovery ranges
#: other than LOCALHOST; under LOCALHOST, what these runs use, rmw_fastrtps installs its own
#: transports (shared memory and UDPv4) and the package's profile keeps the topics' data on
#: UDPv4 loopback instead (``ros/fastdds_localhost.xml``, item 4).
TRANSPORTS = ('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')


def observer_node(context, data: Optional[Dict[str, list]] = None):
    """Return a node that keeps what the scenarios check (into ``data``), with arrival times."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy

    from ismc_controller.core.geometry import quaternion_to_yaw
    from ismc_controller.ros.conversions import stamp_to_ns
    from ismc_controller.ros.qos import recording_qos

    class Observer(Node):
        def __init__(self):
            super().__init__('process_fault_observer', context=context)
            self.data: Dict[str, list] = {} if data is None else data
            qos = recording_qos(DurabilityPolicy.VOLATILE)

            def odometry(msg):
                q = msg.pose.pose.orientation
                return (msg.pose.pose.position.x, msg.pose.pose.position.y,
                        quaternion_to_yaw(q.x, q.y, q.z, q.w))

            def twist(msg):
                return (msg.twist.linear.x, msg.twist.angular.z)

            def vector(msg):
                return (msg.vector.x, msg.vector.y, msg.vector.z)

            def diagnostics(msg):
                return [(status.name, status.level[0] if isinstance(status.level, bytes)
                         else int(status.level), status.message,
                         {kv.key: kv.value for kv in status.values}) for status in msg.status]

            for topic, kind, convert in (
                    (contract.ODOM, Odometry, odometry),
                    (contract.REFERENCE, Odometry, odometry),
                    (contract.CMD_VEL, TwistStamped, twist),
                    (contract.APPLIED_CMD, TwistStamped, twist),
                    (contract.SLIDING_SURFACE, Vector3Stamped, vector),
                    (contract.TRACKING_ERROR, Vector3Stamped, vector),
                    (contract.DIAGNOSTICS, DiagnosticArray, diagnostics)):
                store = self.data.setdefault(topic, [])

                def keep(msg, store=store, convert=convert):
                    store.append((time.monotonic(), stamp_to_ns(msg.header.stamp),
                                  convert(msg)))
                self.create_subscription(kind, topic, keep, qos)
            self._subscriptions_of = {s.topic_name: s for s in self.subscriptions}

        def publishers(self, topic: str) -> int:
            return self._subscriptions_of[self.resolve_topic_name(topic)].get_publisher_count()

    return Observer()


class ProcessLoop:
    """The nodes of one scenario as processes, the observer, and the faults done to them."""

    def __init__(self, scenario_: Scenario, lockstep: bool, work_dir: pathlib.Path,
                 recorder: Optional[pathlib.Path] = None) -> None:
        from ismc_controller.launch.environment import private_context
        from ismc_controller.launch.runner import make_executor
        self.lockstep = lockstep
        self.work_dir = work_dir
        self.context = private_context()
        self.observer = observer_node(self.context)
        self.executor = make_executor('events', self.context)
        self.executor.add_node(self.observer)
        # The controller, the observer (and the recorder) read odom: the plant waits for them.
        self.scenario = launch.prepare(scenario_, lockstep, 2 + (recorder is not None))
        self.params_file = write_params_file(self.scenario,
                                             work_dir / 'parameters.yaml')
        self.recorder = recorder
        self.processes: Dict[str, subprocess.Popen] = {}
        self.logs: Dict[str, pathlib.Path] = {}
        self._handles: list = []

    def start(self, name: str, log_name: Optional[str] = None,
              command: Optional[List[str]] = None) -> None:
        """
        Start one node as a process: ``recorder``, a name of :data:`NODES`, or ``command``.

        :param log_name: its log's name (default ``name``); a restarted node's differs.
        :param command: any other command line, started under ``name`` (a bridge, a client).
        """
        if command is None and name == 'recorder':
            command = recorder_command(self.recorder, self.scenario, self.lockstep)
        elif command is None:
            command = node_command(NODES[name], self.params_file, self.lockstep)
        log = self.work_dir / f'{log_name or name}.log'
        handle = open(log, 'w', encoding='utf-8')
        self._handles.append(handle)
        self.logs[log_name or name] = log
        env = ros_environment()
        env.setdefault(*TRANSPORTS)
        self.processes[name] = spawn_node(command, handle, env)

    def kill(self, name: str) -> int:
        """SIGKILL one node's process group; return the system time of the kill [ns]."""
        process = self.processes[name]
        killed = time.time_ns()
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
        return killed

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin the observer until ``predicate`` holds; False after ``timeout`` s."""
        from ismc_controller.ros.node_main import spin_for
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            spin_for(self.executor, 0.02)  # not one spin_once per message: it kept up badly
        return predicate()

    def spin_for(self, duration: float) -> None:
        """Spin the observer for ``duration`` s."""
        self.spin_until(lambda: False, duration)

    def matched(self, topics: Sequence[str]) -> bool:
        """Tell whether every topic has a publisher the observer sees."""
        return all(self.observer.publishers(topic) >= 1 for topic in topics)

    def running(self, name: str) -> bool:
        """Tell whether a node's process is still running."""
        return self.processes[name].poll() is None

    def renew_observer(self) -> None:
        """
        Replace the observer by a new participant that goes on filling the same series.

        Started with a restarted node, it discovers that node as soon as the loop's nodes do
        (both announce themselves at start-up); the old observer learnt of a restarted
        controller 1-3 s after the plant did (measured), and missed its first steps.
        """
        from ismc_controller.launch.environment import private_context
        from ismc_controller.launch.runner import make_executor
        data = self.observer.data
        self.observer.destroy_node()
        self.context.try_shutdown()
        self.context = private_context()
        self.observer = observer_node(self.context, data)
        self.executor = make_executor('events', self.context)
        self.executor.add_node(self.observer)

    def close(self) -> Dict[str, Optional[int]]:
        """Stop what is left (SIGINT, then SIGKILL), close the logs; return the exit codes."""
        codes = stop_processes({n: p for n, p in self.processes.items()
                                if p.poll() is None})
        for handle in self._handles:
            handle.close()
        self.observer.destroy_node()
        self.context.try_shutdown()
        return codes

    def tracebacks(self) -> Dict[str, int]:
        """Return each log's number of Python tracebacks."""
        return {name: path.read_text(encoding='utf-8', errors='replace').count('Traceback')
                for name, path in self.logs.items()}

    def log_count(self, name: str, text: str) -> int:
        """Return how often ``text`` occurs in one node's log."""
        return self.logs[name].read_text(encoding='utf-8', errors='replace').count(text)
