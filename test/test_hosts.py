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
Plant and controller on different hosts: two network namespaces joined by a veth pair.

Needs root and ``ip netns`` (skipped, saying why, where that is not available; CI here runs
as root).  The test process itself stays on LOCALHOST (test/conftest.py); only the processes
inside the namespaces use the deployment settings (SUBNET, or static peers), and there the
only interfaces are ``lo`` and the veth end — checked, and confirmed by a capture on the
host's own interfaces that must see no RTPS frame.
"""

import os
import socket
import struct
import subprocess

from ismc_controller.launch.hosts import (classify, discovery_environment, Link, netns_unavailable,
                                          run_across)
from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
import numpy as np
import pytest


def _frame(ethertype: int, ip: bytes) -> bytes:
    return b'\x00' * 12 + struct.pack('!H', ethertype) + ip


def _ipv4_udp(payload: bytes, protocol: int = 17) -> bytes:
    header = struct.pack('!BBHHHBBH4s4s', 0x45, 0, 20 + 8 + len(payload), 0, 0, 64, protocol,
                         0, socket.inet_aton('10.213.0.1'), socket.inet_aton('10.213.0.2'))
    return header + struct.pack('!HHHH', 7400, 7410, 8 + len(payload), 0) + payload


def test_a_capture_tells_rtps_from_other_udp_and_from_other_protocols():
    assert classify(_frame(0x0800, _ipv4_udp(b'RTPS\x02\x03'))) == (
        '10.213.0.1', '10.213.0.2', True)
    assert classify(_frame(0x0800, _ipv4_udp(b'DNS?'))) == ('10.213.0.1', '10.213.0.2', False)
    assert classify(_frame(0x0800, _ipv4_udp(b'RTPS', protocol=6))) is None  # TCP
    assert classify(_frame(0x0806, b'\x00' * 28)) is None  # ARP
    assert classify(b'\x00' * 10) is None
    ipv6 = struct.pack('!IHBB16s16s', 0x60000000, 12, 17, 64,
                       socket.inet_pton(socket.AF_INET6, 'fd00::1'),
                       socket.inet_pton(socket.AF_INET6, 'ff02::1')) \
        + struct.pack('!HHHH', 7400, 7400, 12, 0) + b'RTPS'
    assert classify(_frame(0x86DD, ipv6)) == ('fd00::1', 'ff02::1', True)


def test_the_discovery_settings_of_a_deployment():
    assert discovery_environment('subnet', '10.0.0.1') == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': ''}
    assert discovery_environment('static', '10.0.0.1') == {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.1'}
    with pytest.raises(ValueError, match='subnet or static'):
        discovery_environment('everywhere', '10.0.0.1')


UNAVAILABLE = netns_unavailable()


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.skipif(UNAVAILABLE is not None, reason=f'needs network namespaces: {UNAVAILABLE}')
# make test: static peers (the deployment on a known network, and the profile's one-host rule);
# SUBNET multicast on the veth is make test-extended's (9 s).
@pytest.mark.parametrize('discovery', [pytest.param('subnet', marks=pytest.mark.extended),
                                       'static'])
def test_plant_and_controller_on_two_hosts_run_the_solo_run_and_nothing_leaves(
        discovery, tmp_path):
    scenario = presets()['paper_b'].replace(plant={'duration': 1.0})
    link = Link(prefix=f'it{os.getpid() % 100000}{discovery[0]}')
    with link:
        report = run_across(scenario, link, discovery=discovery, work_dir=tmp_path,
                            timeout=240)
    assert not report['failures'], report['failures']
    # the loop over the link is the loop on one machine: lock-step equals the simulation
    expected = simulate(scenario)
    commands = np.array(report['series']['cmd_vel'])
    assert commands.shape == expected.u.shape
    np.testing.assert_allclose(commands, expected.u, rtol=0, atol=1e-9)
    assert report['metrics']['missed_steps'] == 0
    # each side had lo and its veth end only
    assert sorted(report['interfaces'][link.plant_host]) == sorted(['lo', link.plant_interface])
    # the DDS traffic went over the veth, between the two addresses (and, with SUBNET, the
    # DDS multicast group), and not one RTPS frame appeared on the host's own interfaces
    on_link = report['captures'][f'link:{link.plant_interface}']
    assert on_link['rtps'] > 100
    allowed = {link.plant_address, link.controller_address, '239.255.0.1'}
    for pair in on_link['rtps_pairs']:
        assert set(pair.split(' > ')) <= allowed, pair
    if discovery == 'static':
        assert '239.255.0.1' not in ' '.join(on_link['rtps_pairs'])
    host = {name: stats for name, stats in report['captures'].items()
            if name.startswith('host:')}
    assert host, 'no host interface was captured'
    assert report['leaks'] == 0 and all(s['rtps'] == 0 for s in host.values()), host
    # nothing is left behind
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert link.plant_host not in listed
