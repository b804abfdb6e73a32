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
Kill each node again and again (issue 25, part 3): the survivors' gaps.

One real-time loop — case (b) at 100 Hz, stamped commands, the real-time limits, the nodes as
processes as ``ismc_run`` starts them — runs with, beside the plant, the controller and the
reference publisher: the recorder (``ismc_record``), the Foxglove bridge (``ismc_foxglove``)
with the package's protocol client subscribed to every channel (so the bridge reads the
nodes' viewer taps), and an *unrelated subscriber*: a plain rclpy process written here from
the public interface only (:data:`SUBSCRIBER_SOURCE`), reading ``odom`` with the default QoS
(reliable, volatile, depth 10), as any tool on a robot might.

Each victim of :data:`VICTIMS` in turn is SIGKILLed ``kills`` times (20 by default), each time
at a seeded moment 0.2-1.0 s after it is up again; the loop is then left alone for
:data:`WINDOW` s with the victim dead, and the victim restarted, as a supervisor's respawn
would, and waited for (bounded: up means its output arrives, or its log says it is ready).
No matching is waited for with a sleep: the waits are the experiment's design.

The survivors' gaps (:mod:`.gaps`): the plant's odometry stamps (stamped at its tick: its
timer and its ``publish()``), the reference publisher's stamps (its timer), the controller's
commands (stamped as the odometry each answers: a gap there is a tick it did not answer) —
over ``[kill - BEFORE, kill + WINDOW]`` of each kill, the **stamp gap** (the publisher's own
clock: a reader that lags makes none) — and the **arrival gap**, the same messages as an
independent reader (the observer, in this process) received them, which also holds the
observer's own delays.  The quiet loop's floor is reported: the same gaps over the
:data:`QUIET` s before the first kill.

Rows (:class:`~.rows.Row`): per victim, ``kills`` (== the kills asked for: each restarted and
up again) and per survivor ``<survivor>_stamp_gap_s`` (<= :data:`GAP_PERIODS` periods, the
largest over the kills) and ``<survivor>_arrival_gap_s`` (reported).  ``make kill-gaps``
(``python -m ismc_controller.faults.kill_gaps``) writes ``runs/kill_gaps/kill_gaps.json``
(the rows and every kill's gaps) and prints the table; ``make test`` runs two kills of one
victim, and the process-fault scenarios (:mod:`.process_faults`) bound the survivors' gap of
their own kill.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

from ismc_controller.faults.gaps import BEFORE, GAP_PERIODS, window_gaps
from ismc_controller.faults.process_faults import scenario
from ismc_controller.faults.process_loop import ProcessLoop
from ismc_controller.faults.rows import Row
from ismc_controller.launch.environment import DISCOVERY_VARIABLE, require_discovery_range
from ismc_controller.launch.recording import recorder_command
from ismc_controller.launch.viewer import bridge_command, CLIENT_MODULE, READY_LINE
from ismc_controller.system import contract

#: The victims, in the order they are killed.
VICTIMS = ('ismc_controller', 'reference_publisher', 'recorder', 'bridge', 'subscriber')
#: The survivors measured: node → the topic whose stamps are its own.
SURVIVORS = {'sim_plant': contract.ODOM, 'reference_publisher': contract.REFERENCE,
             'ismc_controller': contract.CMD_VEL}
KILLS = 20             # per victim
WINDOW = 2.5           # [s] the victim stays dead: covers the 2.0 s stall once seen
QUIET = 3.0            # [s] of tracking before the first kill: the loop's floor
ALIVE = (0.2, 1.0)     # [s] the seeded time a victim lives once up again
READY_TIMEOUT = 30.0   # [s] wall: a restarted victim is up (a loaded 2-core host)

#: The unrelated subscriber: public rclpy only, nothing of this package.
SUBSCRIBER_SOURCE = """
import sys
import rclpy
from nav_msgs.msg import Odometry
rclpy.init()
node = rclpy.create_node('unrelated_subscriber')
seen = []
def on_odom(msg):
    if not seen:
        print('receiving odom', flush=True)
    seen.append(1)
node.create_subscription(Odometry, 'odom', on_odom, 10)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


@dataclasses.dataclass
class Kill:
    """One kill: when (system [ns] and monotonic [s]), and how long the restart took."""

    victim: str
    index: int
    killed_ns: int
    killed: float
    up_after_s: Optional[float] = None


@dataclasses.dataclass
class GapRun:
    """
    What an experiment left: the observer's series, the kills, what went wrong.

    :ivar data: topic → [(arrival [s, monotonic], stamp [ns], value)].
    :ivar kills: every kill, in order.
    :ivar kills_asked: the kills asked per victim.
    :ivar victims: the victims, in order.
    :ivar period: the control period [s].
    :ivar failures: one line each: a victim that did not come up, nothing tracked.
    :ivar tracebacks: log name → Python tracebacks in it.
    :ivar wall: wall seconds.
    """

    data: Dict[str, list]
    kills: List[Kill]
    kills_asked: int
    victims: Sequence[str]
    period: float
    failures: List[str]
    tracebacks: Dict[str, int]
    wall: float = 0.0

    def with_data(self, topic: str, series: list) -> 'GapRun':
        """Return a copy with one topic's series replaced (the tests damage data so)."""
        return dataclasses.replace(self, data={**self.data, topic: list(series)})


# ------------------------------------------------------------------------------ the victims
class _Victims:
    """Start each victim and tell when it is up (a restart gets a log of its own)."""

    def __init__(self, loop: ProcessLoop, work_dir: pathlib.Path) -> None:
        self.loop, self.work_dir = loop, work_dir
        with socket.socket() as probe:
            probe.bind(('127.0.0.1', 0))
            self.port = probe.getsockname()[1]
        self.clients: Dict[int, subprocess.Popen] = {}

    def start(self, victim: str, index: int) -> Callable[[], bool]:
        """Start ``victim`` (its ``index``-th life); return a predicate: it is up."""
        loop, name = self.loop, f'{victim}_{index}'
        if victim in ('ismc_controller', 'reference_publisher'):
            topic = contract.CMD_VEL if victim == 'ismc_controller' else contract.REFERENCE
            series, since = loop.observer.data[topic], time.monotonic()
            loop.start(victim, name)
            return lambda: bool(series) and series[-1][0] > since
        if victim == 'recorder':
            ready = self.work_dir / f'{name}.ready'
            loop.start(victim, name, recorder_command(self.work_dir / f'{name}.mcap',
                                                      loop.scenario, False, ready_file=ready))
            return ready.exists
        if victim == 'subscriber':
            loop.start(victim, name, [sys.executable, '-c', SUBSCRIBER_SOURCE])
            return lambda: loop.log_count(name, 'receiving odom') > 0
        if victim == 'bridge':
            loop.start(victim, name, bridge_command(self.port, '127.0.0.1', loop.scenario,
                                                    False))
            return lambda: self._client_on(name, index)
        raise ValueError(f'unknown victim {victim!r}: choose from {", ".join(VICTIMS)}')

    def _client_on(self, name: str, index: int) -> bool:
        """Once the bridge listens, start a client on it; True once the client subscribed."""
        if self.loop.log_count(name, READY_LINE) == 0:
            return False
        log = self.work_dir / f'client_{index}.log'
        if index not in self.clients:
            with open(log, 'w', encoding='utf-8') as handle:
                self.clients[index] = subprocess.Popen(
                    [sys.executable, '-m', CLIENT_MODULE, f'ws://127.0.0.1:{self.port}',
                     '--seconds', '3600'], stdout=subprocess.DEVNULL, stderr=handle)
        return 'subscribed to' in log.read_text(encoding='utf-8', errors='replace')

    def close(self) -> None:
        """Stop the clients still running."""
        for client in self.clients.values():
            if client.poll() is None:
                client.kill()
                client.wait(timeout=10)


# ------------------------------------------------------------------------------- the run
def run(work_dir: pathlib.Path, kills: int = KILLS, victims: Sequence[str] = VICTIMS,
        seed: int = 0) -> GapRun:
    """Run the experiment (see the module doc); return what it observed."""
    unknown = [v for v in victims if v not in VICTIMS]
    if unknown:
        raise ValueError(f'unknown victim(s) {", ".join(unknown)}: choose from '
                         f'{", ".join(VICTIMS)}')
    started = time.monotonic()
    rng = random.Random(seed)
    loop = ProcessLoop(scenario(0.0), False, work_dir)
    starter = _Victims(loop, work_dir)
    failures: List[str] = []
    records: List[Kill] = []
    try:
        if _start_loop(loop, starter, failures):
            loop.spin_for(QUIET)
            for victim in victims:
                _kill_repeatedly(loop, starter, victim, kills, rng, records, failures)
            loop.spin_for(0.5)
    finally:
        starter.close()
        loop.close()
    return GapRun(loop.observer.data, records, kills, tuple(victims),
                  1.0 / loop.scenario.plant.odom_rate, failures, loop.tracebacks(),
                  time.monotonic() - started)


def _start_loop(loop: ProcessLoop, starter: _Victims, failures: List[str]) -> bool:
    """Start every node, the plant last; True once all are up and odometry arrives."""
    up = {v: starter.start(v, 0) for v in VICTIMS}
    if not loop.spin_until(lambda: loop.matched((contract.CMD_VEL, contract.REFERENCE)),
                           READY_TIMEOUT):
        failures.append('the controller and reference publisher were not seen')
        return False
    loop.start('sim_plant')
    odom = loop.observer.data[contract.ODOM]
    if loop.spin_until(lambda: bool(odom) and all(ready() for ready in up.values()),
                       READY_TIMEOUT):
        return True
    down = [v for v, ready in up.items() if not ready()] or ['sim_plant']
    failures.append(f'not up at the start: {", ".join(down)}')
    return False


def _kill_repeatedly(loop: ProcessLoop, starter: _Victims, victim: str, kills: int,
                     rng: random.Random, records: List[Kill], failures: List[str]) -> None:
    """Kill ``victim`` ``kills`` times, each time restarting it after :data:`WINDOW` s."""
    for index in range(1, kills + 1):
        loop.spin_for(rng.uniform(*ALIVE))
        killed = time.monotonic()
        record = Kill(victim, index, loop.kill(victim), killed)
        records.append(record)
        loop.spin_for(WINDOW)
        ready = starter.start(victim, index)
        restarted = time.monotonic()
        if not loop.spin_until(ready, READY_TIMEOUT):
            failures.append(f'{victim} not up {READY_TIMEOUT:g} s after restart {index}')
            return
        record.up_after_s = round(time.monotonic() - restarted, 3)


# ------------------------------------------------------------------------------ the rows
def _arrival_gaps(series: list, kills: Sequence[Kill]) -> List[float]:
    """Return the largest gap [s] between arrivals at the observer, per kill's window."""
    arrivals = sorted(int(arrival * 1e9) for arrival, _, _ in series)
    return window_gaps(arrivals, [int(k.killed * 1e9) for k in kills], BEFORE, WINDOW)


def kill_figures(result: GapRun) -> List[Dict[str, Any]]:
    """Return every kill's figures: when, how long the restart took, each survivor's gaps."""
    figures = []
    for kill in result.kills:
        entry: Dict[str, Any] = dataclasses.asdict(kill)
        for survivor, topic in SURVIVORS.items():
            if survivor == kill.victim:
                continue
            series = result.data.get(topic, [])
            stamps = sorted(stamp for _, stamp, _ in series)
            entry[f'{survivor}_stamp_gap_s'] = round(
                window_gaps(stamps, [kill.killed_ns], BEFORE, WINDOW)[0], 4)
            entry[f'{survivor}_arrival_gap_s'] = round(_arrival_gaps(series, [kill])[0], 4)
        figures.append(entry)
    return figures


def floor(result: GapRun) -> Dict[str, float]:
    """Return each survivor's largest stamp gap [s] over the quiet loop before the first kill."""
    if not result.kills:
        return {}
    end = result.kills[0].killed_ns - int(BEFORE * 1e9)
    start = end - int((QUIET - BEFORE) * 1e9)
    out = {}
    for survivor, topic in SURVIVORS.items():
        stamps = sorted(s for _, s, _ in result.data.get(topic, []) if start <= s <= end)
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        out[survivor] = round(max(gaps, default=float('inf')) * 1e-9, 4)
    return out


def rows(result: GapRun) -> List[Row]:
    """Return the rows of an experiment (see the module doc)."""
    bound = GAP_PERIODS * result.period
    quiet = floor(result)
    figures = kill_figures(result)
    total = sum(result.tracebacks.values())
    out = [Row('kill_gaps', 'all victims', 'node_tracebacks', total,
               '== 0, experiment complete' + (f' ({"; ".join(result.failures)})'
                                              if result.failures else ''),
               total == 0 and not result.failures)]
    for victim in result.victims:
        mine = [f for f in figures if f['victim'] == victim]
        done = sum(1 for f in mine if f['up_after_s'] is not None)
        level = f'{victim} SIGKILLed {len(mine)}x'
        ups = [f['up_after_s'] for f in mine if f['up_after_s'] is not None]
        out.append(Row('kill_gaps', level, 'kills', done,
                       f'== {result.kills_asked}, each restarted after {WINDOW:g} s and up '
                       f'again (median {statistics.median(ups) if ups else float("nan"):.2f} s '
                       'to up)', done == result.kills_asked))
        for survivor in SURVIVORS:
            if survivor == victim or not mine:
                continue
            stamp = [f[f'{survivor}_stamp_gap_s'] for f in mine]
            arrival = [f[f'{survivor}_arrival_gap_s'] for f in mine]
            worst = max(stamp)
            out.append(Row('kill_gaps', level, f'{survivor}_stamp_gap_s', worst,
                           f'<= {GAP_PERIODS} periods ({bound:g} s): the largest over the '
                           f'kills, [kill - {BEFORE:g}, kill + {WINDOW:g}] s; median '
                           f'{statistics.median(stamp):g}; quiet floor '
                           f'{quiet.get(survivor, float("nan")):g}', worst <= bound + 1e-9))
            out.append(Row('kill_gaps', level, f'{survivor}_arrival_gap_s', max(arrival),
                           f'reported: as the observer received them (its own delays '
                           f'too); median {statistics.median(arrival):g}', True))
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the experiment, print the rows, write them as JSON; 1 if a bound failed."""
    from ismc_controller.faults.process_faults import plain
    from ismc_controller.faults.rows import table
    parser = argparse.ArgumentParser(prog='kill_gaps', description=__doc__.split('\n')[1])
    parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path('runs/kill_gaps'))
    parser.add_argument('--kills', type=int, default=KILLS, help='kills per victim')
    parser.add_argument('--seed', type=int, default=0, help='seed of the kill moments')
    parser.add_argument('victims', nargs='*', metavar='VICTIM',
                        help=f'any of {", ".join(VICTIMS)} (default: all)')
    args = parser.parse_args(argv)
    unknown = [name for name in args.victims if name not in VICTIMS]
    if unknown or args.kills < 1:
        parser.error(f'unknown victim(s) {", ".join(unknown)}: choose from '
                     f'{", ".join(VICTIMS)}' if unknown else '--kills must be >= 1')
    os.environ.setdefault(DISCOVERY_VARIABLE, 'LOCALHOST')
    require_discovery_range()
    args.out.mkdir(parents=True, exist_ok=True)
    work = pathlib.Path(tempfile.mkdtemp(prefix='work_', dir=args.out))
    result = run(work, args.kills, args.victims or VICTIMS, args.seed)
    out_rows = plain(rows(result))
    (args.out / 'kill_gaps.json').write_text(json.dumps({
        'seed': args.seed, 'kills': args.kills, 'period': result.period,
        'wall_seconds': round(result.wall, 1), 'quiet_floor_s': floor(result),
        'rows': [row.to_json() for row in out_rows], 'per_kill': kill_figures(result),
        'failures': result.failures}, indent=1) + '\n', encoding='utf-8')
    print(table(out_rows))
    print(f'\n{len(result.kills)} kills in {result.wall:.0f} s; logs and bags: {work}')
    return 0 if all(row.held for row in out_rows) else 1


if __name__ == '__main__':
    sys.exit(main())
