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
Plant and controller on different hosts, emulated on one machine with network namespaces.

``python -m ismc_controller.launch.hosts SCENARIO`` (root, ``ip netns``) creates two network
namespaces — the "robot side" with the plant and the "operator side" with the reference
publisher, the controller, the monitor and the recorder — joined by a veth pair with addresses
of their own (10.213.0.1/24 and 10.213.0.2/24 by default), runs the scenario across them with
the discovery settings a deployment uses, and captures on both ends of the link and on every
interface of the host itself:

* ``--discovery subnet``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (multicast discovery on
  the namespace's interfaces);
* ``--discovery static``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
  ``ROS_STATIC_PEERS=<the other side's address>`` (unicast discovery of one known peer).

Why this stays on the machine (the loopback-only rule): a network namespace sees only its own
interfaces; each one here holds exactly ``lo`` and its veth end (checked before the run:
:func:`namespace_interfaces`), and a veth pair is a cable between two namespaces of this
kernel — a frame sent into one end comes out of the other and nowhere else.  SUBNET multicast
therefore reaches the other namespace only, and static peers name only the veth address.
The host's own interfaces (``eth0`` …) are in the root namespace, which these processes do not
see; the capture on them (:class:`Capture`) counts the RTPS frames that appear there during
the run, and the run fails when there is one.

Time: lock-step across hosts is still lock-step (the plant's ``/clock`` crosses the link, and
the run equals the ROS-free simulation); a deployment on a real robot runs in real time
without ``use_sim_time`` (see the README).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List, Optional

from ismc_controller.system import contract

MODULE = 'ismc_controller.launch.hosts'
RTPS_MAGIC = b'RTPS'
_ETH_P_ALL = 0x0003


def netns_unavailable() -> Optional[str]:
    """Return why network namespaces cannot be used here, or None when they can."""
    if not hasattr(os, 'geteuid') or os.geteuid() != 0:
        return 'network namespaces need root (ip netns add)'
    if shutil.which('ip') is None:
        return 'the ip command (iproute2) is not installed'
    probe = f'ismc_probe_{os.getpid()}'
    result = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if result.returncode != 0:
        return f'ip netns add failed: {result.stderr.strip() or result.returncode}'
    subprocess.run(['ip', 'netns', 'del', probe], capture_output=True)
    return None


def _ip(*args: str) -> None:
    result = subprocess.run(['ip', *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)}: {result.stderr.strip()}')


@dataclasses.dataclass
class Link:
    """
    Two network namespaces joined by a veth pair (the two "hosts").

    :ivar prefix: namespace and interface names start with it (distinct per test run).
    :ivar subnet: the first three octets of the link's /24.
    """

    prefix: str = 'ismc'
    subnet: str = '10.213.0'

    @property
    def plant_host(self) -> str:
        """Name of the robot side's namespace."""
        return f'{self.prefix}_robot'

    @property
    def controller_host(self) -> str:
        """Name of the operator side's namespace."""
        return f'{self.prefix}_operator'

    @property
    def plant_interface(self) -> str:
        """Name the veth end in the robot side (at most 15 characters)."""
        return f'{self.prefix[:10]}_vr'

    @property
    def controller_interface(self) -> str:
        """Name the veth end in the operator side."""
        return f'{self.prefix[:10]}_vo'

    @property
    def plant_address(self) -> str:
        """Give the robot side's address."""
        return f'{self.subnet}.1'

    @property
    def controller_address(self) -> str:
        """Give the operator side's address."""
        return f'{self.subnet}.2'

    def create(self) -> 'Link':
        """Create both namespaces, the veth pair, the addresses; bring everything up."""
        self.destroy()
        try:
            _ip('netns', 'add', self.plant_host)
            _ip('netns', 'add', self.controller_host)
            _ip('link', 'add', self.plant_interface, 'type', 'veth', 'peer', 'name',
                self.controller_interface)
            for host, interface, address in (
                    (self.plant_host, self.plant_interface, self.plant_address),
                    (self.controller_host, self.controller_interface,
                     self.controller_address)):
                _ip('link', 'set', interface, 'netns', host)
                _ip('-n', host, 'addr', 'add', f'{address}/24', 'dev', interface)
                _ip('-n', host, 'link', 'set', 'lo', 'up')
                _ip('-n', host, 'link', 'set', interface, 'up')
                # Multicast discovery (SUBNET) leaves through the veth: the only interface.
                _ip('-n', host, 'route', 'add', '224.0.0.0/4', 'dev', interface)
        except RuntimeError:
            self.destroy()
            raise
        return self

    def destroy(self) -> None:
        """Remove both namespaces (the veth pair goes with them)."""
        for host in (self.plant_host, self.controller_host):
            subprocess.run(['ip', 'netns', 'del', host], capture_output=True)

    def __enter__(self) -> 'Link':
        """Create the link."""
        return self.create()

    def __exit__(self, *exc) -> None:
        """Remove the link."""
        self.destroy()

    def exec_prefix(self, host: str, **env: str) -> List[str]:
        """Return the command prefix that runs a command in ``host`` (with ``env`` set)."""
        prefix = ['ip', 'netns', 'exec', host]
        if env:
            prefix += ['env', *(f'{k}={v}' for k, v in env.items())]
        return prefix


def namespace_interfaces(host: str) -> List[str]:
    """Return the interfaces a network namespace has (``ip -n host -o link``)."""
    result = subprocess.run(['ip', '-n', host, '-o', 'link'], capture_output=True, text=True,
                            check=True)
    return [line.split(':')[1].strip().split('@')[0] for line in result.stdout.splitlines()]


def host_interfaces() -> List[str]:
    """Return this namespace's interfaces other than ``lo`` (the host's: eth0 …)."""
    return sorted(name for name in os.listdir('/sys/class/net') if name != 'lo')


def discovery_environment(discovery: str, peer: str) -> Dict[str, str]:
    """
    Return the DDS discovery settings of one side.

    :param discovery: ``subnet`` or ``static``.
    :param peer: the other side's address (static peers).
    """
    if discovery == 'subnet':
        return {contract.DISCOVERY_VARIABLE: 'SUBNET', 'ROS_STATIC_PEERS': ''}
    if discovery == 'static':
        return {contract.DISCOVERY_VARIABLE: 'LOCALHOST', 'ROS_STATIC_PEERS': peer}
    raise ValueError(f'discovery {discovery!r}: subnet or static')


# -------------------------------------------------------------------------------- capture
def classify(frame: bytes) -> Optional[tuple]:
    """
    Return (source, destination, is_rtps) of an Ethernet frame carrying UDP, else None.

    IPv4 and IPv6 (no extension headers); RTPS = a UDP payload starting ``RTPS``.
    """
    if len(frame) < 14:
        return None
    ethertype = struct.unpack('!H', frame[12:14])[0]
    if ethertype == 0x0800 and len(frame) >= 34:
        header = (frame[14] & 0x0F) * 4
        if frame[23] != 17:
            return None
        payload = frame[14 + header + 8:14 + header + 12]
        return (socket.inet_ntoa(frame[26:30]), socket.inet_ntoa(frame[30:34]),
                payload == RTPS_MAGIC)
    if ethertype == 0x86DD and len(frame) >= 62:
        if frame[20] != 17:
            return None
        payload = frame[14 + 40 + 8:14 + 40 + 12]
        return (socket.inet_ntop(socket.AF_INET6, frame[22:38]),
                socket.inet_ntop(socket.AF_INET6, frame[38:54]), payload == RTPS_MAGIC)
    return None


class Capture:
    """Counts frames, UDP and RTPS frames on interfaces of this namespace (AF_PACKET, root)."""

    def __init__(self, interfaces: List[str]) -> None:
        """Open one raw socket per interface."""
        self.stats = {name: {'frames': 0, 'udp': 0, 'rtps': 0, 'rtps_pairs': set()}
                      for name in interfaces}
        self._sockets = {}
        for name in interfaces:
            sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
            sock.bind((name, 0))
            sock.settimeout(0.1)
            self._sockets[name] = sock
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._read, args=(n,), daemon=True)
                         for n in interfaces]

    def start(self) -> 'Capture':
        """Start capturing."""
        for thread in self._threads:
            thread.start()
        return self

    def _read(self, name: str) -> None:
        sock, stats = self._sockets[name], self.stats[name]
        while not self._stop.is_set():
            try:
                frame = sock.recv(65535)
            except socket.timeout:
                continue
            except OSError:
                return
            stats['frames'] += 1
            found = classify(frame)
            if found is None:
                continue
            stats['udp'] += 1
            if found[2]:
                stats['rtps'] += 1
                stats['rtps_pairs'].add(f'{found[0]} > {found[1]}')

    def stop(self) -> Dict[str, dict]:
        """Stop; return the counts per interface (pairs as sorted lists)."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        for sock in self._sockets.values():
            sock.close()
        return {name: dict(s, rtps_pairs=sorted(s['rtps_pairs']))
                for name, s in self.stats.items()}


def _capture_main(interfaces: List[str], out: str) -> int:
    """Capture until SIGINT/SIGTERM, then write the counts as JSON (run inside a namespace)."""
    capture = Capture(interfaces).start()
    done = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: done.set())
    pathlib.Path(out + '.ready').write_text('1')
    while not done.wait(0.1):
        pass
    pathlib.Path(out).write_text(json.dumps(capture.stop()))
    return 0


# ---------------------------------------------------------------------------------- a run
def _inside_main(args) -> int:
    """Run the operator side: the scenario, with the plant started on the robot side."""
    from ismc_controller.launch.runner import run_processes
    from ismc_controller.system.scenarios import load_scenario
    scenario = load_scenario(args.scenario_file)
    plant_env = json.loads(args.plant_env)
    outcome = run_processes(scenario, lockstep=not args.real_time, work_dir=args.work_dir,
                            record=args.record or None, timeout=args.timeout,
                            node_prefixes={'sim_plant': ['ip', 'netns', 'exec',
                                                         args.plant_host, 'env',
                                                         *(f'{k}={v}' for k, v in
                                                           plant_env.items())]})
    report = outcome.to_json()
    report['series'] = {topic: outcome.monitor_data[topic] for topic in
                        ('cmd_vel', 'ismc/tracking_error', 'odom')}
    pathlib.Path(args.out).write_text(json.dumps(report), encoding='utf-8')
    return 0


def run_across(scenario, link: Link, *, discovery: str = 'subnet', lockstep: bool = True,
               work_dir: Optional[pathlib.Path] = None, record: Optional[pathlib.Path] = None,
               domain_id: Optional[int] = None, timeout: float = 300.0) -> dict:
    """
    Run ``scenario`` with the plant on the robot side of ``link`` and the rest on the other.

    :return: the run's report (metrics, failures, ``series``), ``captures`` (per interface:
        frames, udp, rtps and the RTPS address pairs; ``host:<if>`` for the host's own
        interfaces, ``link:<if>`` for the robot side's veth end), ``leaks`` (RTPS frames on
        the host's interfaces) and ``interfaces`` (what each side has).
    :raises RuntimeError: when a side has an interface other than ``lo`` and its veth end.
    """
    from ismc_controller.system.scenarios import dump_scenario
    work_dir = pathlib.Path(work_dir or tempfile.mkdtemp(prefix='ismc_hosts_'))
    work_dir.mkdir(parents=True, exist_ok=True)
    interfaces = {host: namespace_interfaces(host)
                  for host in (link.plant_host, link.controller_host)}
    for host, expected in ((link.plant_host, link.plant_interface),
                           (link.controller_host, link.controller_interface)):
        if sorted(interfaces[host]) != sorted(['lo', expected]):
            raise RuntimeError(f'{host} has interfaces {interfaces[host]}: DDS would not be '
                               f'confined to lo and {expected}')
    scenario_file = work_dir / 'scenario.yaml'
    dump_scenario(scenario, scenario_file)
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env.update(discovery_environment(discovery, link.plant_address))
    plant_env = discovery_environment(discovery, link.controller_address)
    plant_env['ROS_DOMAIN_ID'] = env.get('ROS_DOMAIN_ID', '0')
    link_out = str(work_dir / 'capture_link.json')
    link_capture = subprocess.Popen(
        ['ip', 'netns', 'exec', link.plant_host, sys.executable, '-m', MODULE, '_capture',
         '--out', link_out, link.plant_interface], start_new_session=True)
    ready = time.monotonic() + 20.0
    while not os.path.exists(link_out + '.ready') and time.monotonic() < ready \
            and link_capture.poll() is None:
        time.sleep(0.05)
    host_capture = Capture(host_interfaces()).start()
    out = work_dir / 'outcome.json'
    command = ['ip', 'netns', 'exec', link.controller_host, sys.executable, '-m', MODULE,
               '_inside', '--scenario-file', str(scenario_file), '--out', str(out),
               '--work-dir', str(work_dir / 'logs'), '--plant-host', link.plant_host,
               '--plant-env', json.dumps(plant_env), '--timeout', str(timeout)]
    if record is not None:
        command += ['--record', str(record)]
    if not lockstep:
        command.append('--real-time')
    try:
        with open(work_dir / 'operator.log', 'w', encoding='utf-8') as log:
            code = subprocess.run(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                                  timeout=timeout + 60).returncode
    finally:
        host = host_capture.stop()
        if link_capture.poll() is None:
            os.killpg(link_capture.pid, signal.SIGINT)
        link_capture.wait(timeout=10)
    report = json.loads(out.read_text()) if out.exists() else {
        'failures': [f'the operator side exited with {code} (log: {work_dir}/operator.log)']}
    captures = {f'host:{name}': stats for name, stats in host.items()}
    if os.path.exists(link_out):
        captures.update({f'link:{name}': stats for name, stats in
                         json.loads(pathlib.Path(link_out).read_text()).items()})
    report['captures'] = captures
    report['leaks'] = sum(stats['rtps'] for name, stats in captures.items()
                          if name.startswith('host:'))
    report['interfaces'] = interfaces
    report['discovery'] = {'operator': discovery_environment(discovery, link.plant_address),
                           'robot': discovery_environment(discovery, link.controller_address)}
    if report['leaks']:
        report.setdefault('failures', []).append(
            f'{report["leaks"]} RTPS frames on the host\'s own interfaces')
    return report


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m ismc_controller.launch.hosts SCENARIO [--discovery subnet|static]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['_capture']:
        parser = argparse.ArgumentParser(prog='hosts _capture')
        parser.add_argument('--out', required=True)
        parser.add_argument('interfaces', nargs='+')
        args = parser.parse_args(argv[1:])
        return _capture_main(args.interfaces, args.out)
    if argv[:1] == ['_inside']:
        parser = argparse.ArgumentParser(prog='hosts _inside')
        for name in ('--scenario-file', '--out', '--work-dir', '--plant-host', '--plant-env'):
            parser.add_argument(name, required=True)
        parser.add_argument('--record', default='')
        parser.add_argument('--timeout', type=float, default=300.0)
        parser.add_argument('--real-time', action='store_true')
        return _inside_main(parser.parse_args(argv[1:]))
    parser = argparse.ArgumentParser(prog='python -m ismc_controller.launch.hosts',
                                     description=__doc__.strip().split('\n')[0])
    parser.add_argument('scenario', help='a preset or a parameters file')
    parser.add_argument('--discovery', choices=('subnet', 'static'), default='subnet')
    parser.add_argument('--duration', type=float, help='run length [s]')
    parser.add_argument('--real-time', action='store_true')
    parser.add_argument('--out', type=pathlib.Path, help='work dir (logs, outcome, captures)')
    args = parser.parse_args(argv)
    reason = netns_unavailable()
    if reason:
        print(f'hosts: {reason}', file=sys.stderr)
        return 2
    from ismc_controller.system.scenarios import load_scenario
    scenario = load_scenario(args.scenario)
    if args.duration:
        scenario = scenario.replace(plant={'duration': args.duration})
    with Link(prefix=f'ismc{os.getpid() % 100000}') as link:
        report = run_across(scenario, link, discovery=args.discovery,
                            lockstep=not args.real_time, work_dir=args.out)
    metrics = report.get('metrics', {})
    print(f'{scenario.name} across two network namespaces ({args.discovery} discovery): '
          f'RMS {metrics.get("rms_position_error")}, missed {metrics.get("missed_steps")}')
    for name, stats in report['captures'].items():
        print(f'  {name:16s} frames {stats["frames"]:7d}  udp {stats["udp"]:7d}  rtps '
              f'{stats["rtps"]:7d}  {", ".join(stats["rtps_pairs"][:4])}')
    for failure in report.get('failures', []):
        print(f'  FAILURE: {failure}')
    return 1 if report.get('failures') else 0


if __name__ == '__main__':
    raise SystemExit(main())
