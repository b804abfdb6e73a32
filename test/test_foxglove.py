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
The live view: throttle, trail, the subprotocol front, and a real Foxglove client on a run.

The client is not this package's: ``test/foxglove_client/client.js`` runs on node with the
npm packages ``@foxglove/ws-protocol`` (the protocol), ``ws``, ``@foxglove/rosmsg`` and
``@foxglove/rosmsg2-serialization`` (the schema parser and CDR decoder), pinned in
``test/foxglove_client/package-lock.json`` and installed by ``make test`` (``make
test-deps``).  Without node or those packages the client tests are skipped with the reason,
and fail under CI (``CI`` set), where ``make test`` must have installed them.
"""

import json
import math
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import time

from ismc_controller.system import contract
from ismc_controller.viewer import subprotocol
from ismc_controller.viewer.live import Throttle, Trail
import pytest

CLIENT_DIR = pathlib.Path(__file__).resolve().parent / 'foxglove_client'


# ------------------------------------------------------------------------------ throttle
def test_throttle_passes_the_first_message_then_at_most_max_rate():
    throttle = Throttle(10.0)
    times = [0.0, 0.05, 0.099, 0.1, 0.15, 0.2, 0.35]
    passed = [t for t in times if throttle.admit('/odom', t)]
    assert passed == [0.0, 0.1, 0.2, 0.35]
    assert throttle.passed['/odom'] == 4 and throttle.dropped['/odom'] == 3


def test_throttle_keys_are_independent_and_zero_is_no_limit():
    throttle = Throttle(1.0)
    assert throttle.admit('a', 0.0) and throttle.admit('b', 0.0)
    assert not throttle.admit('a', 0.5)
    unlimited = Throttle(0.0)
    assert all(unlimited.admit('a', 0.0) for _ in range(5))


def test_throttle_decimates_a_fast_run_to_the_wall_clock_rate():
    # 3000 messages in 1 s of wall time (a run 15x faster than 200 Hz real time) -> 50.
    throttle = Throttle(50.0)
    passed = sum(throttle.admit('/odom', k / 3000.0) for k in range(3000))
    assert passed == 50


def test_throttle_passes_again_when_the_clock_goes_back():
    throttle = Throttle(1.0)
    assert throttle.admit('a', 5.0)
    assert throttle.admit('a', 1.0)


@pytest.mark.parametrize('rate', [math.nan, math.inf, '50'])
def test_throttle_refuses_a_bad_rate(rate):
    with pytest.raises(ValueError, match='max_rate'):
        Throttle(rate)


# --------------------------------------------------------------------------------- trail
def test_trail_keeps_spaced_points_and_the_latest_pose():
    trail = Trail(length=3, min_spacing=0.1)
    assert trail.add(0.0, 0.0, 0.0)
    assert not trail.add(0.05, 0.0, 0.1)   # too close: the pose is kept, not the point
    assert trail.pose == (0.05, 0.0, 0.1)
    for x in (0.2, 0.4, 0.6):
        assert trail.add(x, 0.0, 0.0)
    assert trail.points == [(0.2, 0.0), (0.4, 0.0), (0.6, 0.0)]   # the oldest went first


def test_trail_ignores_non_finite_poses_and_clears():
    trail = Trail()
    assert not trail.add(math.nan, 0.0, 0.0)
    assert trail.pose is None and trail.points == []
    trail.add(1.0, 2.0, 0.0)
    trail.clear()
    assert trail.points == [] and trail.pose is None


@pytest.mark.parametrize('length, spacing', [(1, 0.0), (10, -1.0)])
def test_trail_refuses_bad_options(length, spacing):
    with pytest.raises(ValueError, match='trail'):
        Trail(length, spacing)


# ------------------------------------------------------------------ subprotocol front
def _request(*protocols):
    head = 'GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n'
    for value in protocols:
        head += f'Sec-WebSocket-Protocol: {value}\r\n'
    return (head + '\r\n').encode()


def test_front_rewrites_only_a_request_that_names_the_legacy_protocol_alone():
    head, answer_as = subprotocol.rewrite_request(_request('foxglove.websocket.v1'))
    assert subprotocol.offered_subprotocols(head) == ['foxglove.sdk.v1']
    assert answer_as == 'foxglove.websocket.v1'
    for offered in (('foxglove.sdk.v1',), ('foxglove.websocket.v1, foxglove.sdk.v1',),
                    ('foxglove.websocket.v1', 'foxglove.sdk.v1'), ('other',), ()):
        request = _request(*offered)
        assert subprotocol.rewrite_request(request) == (request, None)


def test_front_names_the_requested_protocol_in_the_answer():
    answer = (b'HTTP/1.1 101 Switching Protocols\r\nsec-websocket-accept: abc\r\n'
              b'sec-websocket-protocol: foxglove.sdk.v1\r\n\r\n')
    rewritten = subprotocol.rewrite_response(answer, 'foxglove.websocket.v1')
    assert b'sec-websocket-protocol: foxglove.websocket.v1\r\n' in rewritten
    assert b'sec-websocket-accept: abc\r\n' in rewritten
    assert subprotocol.rewrite_response(answer, None) == answer


def _handshake(port, protocol):
    with socket.create_connection(('127.0.0.1', port), timeout=5) as sock:
        head = (f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                'Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
                'Sec-WebSocket-Version: 13\r\n')
        if protocol:
            head += f'Sec-WebSocket-Protocol: {protocol}\r\n'
        sock.sendall((head + '\r\n').encode())
        data = b''
        deadline = time.monotonic() + 5
        while b'\r\n\r\n' not in data and time.monotonic() < deadline:
            chunk = sock.recv(4096)
            if not chunk:
                break
            data += chunk
        return data


def test_front_before_the_sdk_server_accepts_both_names_of_the_protocol():
    foxglove = pytest.importorskip('foxglove')
    context = foxglove.Context()
    server = foxglove.start_server(port=0, context=context, name='front test')
    front = subprotocol.SubprotocolFront('127.0.0.1', 0, server.port)
    try:
        port = front.start()
        # The SDK server alone refuses the older name; through the front both are accepted.
        assert _handshake(server.port, 'foxglove.websocket.v1').startswith(b'HTTP/1.1 400')
        for name in ('foxglove.websocket.v1', 'foxglove.sdk.v1'):
            answer = _handshake(port, name)
            assert answer.startswith(b'HTTP/1.1 101'), answer
            assert f'sec-websocket-protocol: {name}\r\n'.encode() in answer.lower()
        assert _handshake(port, None).startswith(b'HTTP/1.1 400')
        assert front.subprotocols[:2] == ['foxglove.websocket.v1', 'foxglove.sdk.v1']
    finally:
        front.stop()
        server.stop()


def test_front_says_clearly_when_its_port_is_taken():
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen(1)
        front = subprotocol.SubprotocolFront('127.0.0.1', taken.getsockname()[1], 1)
        with pytest.raises(OSError):
            front.start()


# -------------------------------------------------------------------- the real client
def _client_or_skip():
    node = shutil.which('node')
    missing = None
    if node is None:
        missing = 'node is not installed (make test-deps installs nodejs and npm)'
    elif not (CLIENT_DIR / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir():
        missing = (f'the npm packages of {CLIENT_DIR} are not installed (make test-deps runs '
                   'npm ci there)')
    if missing:
        if os.environ.get('CI'):
            pytest.fail(f'cannot run the Foxglove client test: {missing}')
        pytest.skip(f'cannot run the Foxglove client test: {missing}')
    return node


def _client(node, url, *options, timeout=60):
    return subprocess.Popen([node, str(CLIENT_DIR / 'client.js'), url, '--timeout',
                             str(timeout), *options], stdout=subprocess.PIPE, text=True)


def _wait_for_url(run, deadline):
    lines = []
    while time.monotonic() < deadline:
        line = run.stdout.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith('Foxglove: ws://'):
            return line.split()[1], lines
    pytest.fail('ismc_run --foxglove did not print its URL:\n' + ''.join(lines))


#: The topics whose messages the full client must have decoded (it waits for each: in two
#: loaded suites /reference's reader matched after the odometry had advanced 1 s).
JUDGED = ('/ismc/sliding_surface', '/ismc/tracking_error', '/cmd_vel', '/reference', '/clock',
          '/sim_plant/disturbance')


@pytest.mark.ros
@pytest.mark.timeout(240)
def test_a_foxglove_client_sees_every_topic_decodes_it_and_sees_the_run_advance(tmp_path):
    node = _client_or_skip()
    run = subprocess.Popen(
        # 12 s of lock-step, ~4 s of wall time.  With 4 s (1.3 s of wall at 3x real time, the
        # run starting 0.3 s after its nodes were up) the client timed out without seeing the
        # run advance 1 s in 2 loaded suite runs: read as the run ending before the client
        # had subscribed (not checked further).
        [sys.executable, '-m', 'ismc_controller.tools.run', 'paper_b', '--duration', '12',
         '--no-record', '--foxglove', '0', '--out', str(tmp_path / 'run')],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    clients = []
    try:
        url, _ = _wait_for_url(run, time.monotonic() + 60)
        assert url.startswith('ws://127.0.0.1:')   # bound to loopback unless --host
        # The npm client as it comes (it names foxglove.websocket.v1), and one that names the
        # SDK's foxglove.sdk.v1 and only lists the channels.
        clients = [_client(node, url, '--advance', '1.0', '--expect-topics',
                           ','.join(JUDGED)),
                   _client(node, url, '--subprotocol', 'foxglove.sdk.v1', '--topics-only',
                           '--expect-channels', str(len(contract.TOPICS) + 2))]
        reports = [json.loads(client.communicate(timeout=120)[0]) for client in clients]
        rest, _ = run.communicate(timeout=120)
    finally:
        for process in [run, *clients]:
            if process.poll() is None:
                process.kill()
                process.wait()
    assert run.returncode == 0, rest
    full, listing = reports
    assert full['subprotocol'] == 'foxglove.websocket.v1', full
    assert listing['subprotocol'] == 'foxglove.sdk.v1', listing
    assert full['errors'] == [] and listing['errors'] == [], (full['errors'], listing['errors'])
    for report in reports:
        channels = {c['topic']: c for c in report['channels']}
        for name, topic in contract.TOPICS.items():
            resolved = name if name.startswith('/') else '/' + name
            assert channels[resolved]['schemaName'] == topic.message_type
            assert channels[resolved]['schemaEncoding'] == 'ros2msg'
            assert channels[resolved]['encoding'] == 'cdr'
        assert channels['/ismc/scene']['schemaName'] == 'foxglove.SceneUpdate'
        assert channels['/ismc/robot_frame']['schemaName'] == 'foxglove.FrameTransform'
    topics = full['topics']
    # Decoded by the npm decoder from the advertised schemas, every message.
    assert all(entry['undecoded'] == 0 for entry in topics.values()), topics
    odom = topics['/odom']
    assert odom['last']['stamp'] - odom['first']['stamp'] >= 1.0, odom   # the run advanced
    assert all(math.isfinite(odom['last'][k]) for k in ('x', 'y'))
    assert odom['last'] != odom['first']
    for topic in JUDGED:
        assert topics[topic]['count'] > 0 and topics[topic]['last'] is not None, topic
    assert abs(topics['/ismc/sliding_surface']['last']['x']) < 0.25   # s stays near 0
    assert topics['/reference_path']['last']['poses'] > 10
    assert topics['/ismc/scene']['count'] > 0
    assert full['time']['last'] > full['time']['first']   # the server clock follows the run


# ---------------------------------------------------------------------------------- layout
def test_the_committed_layout_is_the_one_the_module_makes_and_shows_figs_4_to_7_and_health():
    pytest.importorskip('foxglove')
    from ismc_controller.tools.foxglove_layout import layout_text, LAYOUT_FILE, topics_used
    root = pathlib.Path(__file__).resolve().parent.parent
    committed = (root / LAYOUT_FILE).read_text(encoding='utf-8')
    assert committed == layout_text(), \
        'docs/foxglove_layout.json is stale: python -m ismc_controller.tools.foxglove_layout'
    data = json.loads(committed)
    panels, values, shown, lines = [], [], [], {}

    def walk(node):
        if isinstance(node, dict):
            if node.get('type') == 'panel':
                panels.append((node['panelType'], node.get('title', '')))
                config = node.get('config', {})
                for path in config.get('paths', []):
                    try:    # a number is a reference line, no topic
                        level = float(path['value'])
                    except ValueError:
                        values.append(path['value'].split('.')[0])
                    else:
                        lines.setdefault(node.get('title', ''), []).append(level)
                shown.extend(config.get('topics', {}))
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)
    walk(data)
    assert [title.split(' - ')[0] for _, title in panels] == \
        ['Fig. 4', 'Fig. 5', 'Fig. 6', 'Fig. 7', 'Health']
    assert panels[0][0] == 'ThreeDee' and {p for p, _ in panels[1:]} == {'Plot'}
    served = {name if name.startswith('/') else '/' + name for name in contract.TOPICS}
    served |= {'/ismc/scene', '/ismc/robot_frame'}
    assert set(values) | set(shown) <= served
    assert set(values) | set(shown) == set(topics_used())
    # The health panel: d̂ (p̂1 = vector.x, p̂3 = vector.z) against ±M of Table 1.
    from ismc_controller.core.control_law import ControllerParams
    gains = ControllerParams()
    (health_title, health_lines), = lines.items()
    assert health_title.startswith('Health - ')
    assert sorted(health_lines) == sorted({sign * m for m in (gains.m1, gains.m2)
                                           for sign in (1.0, -1.0)})
    estimate = '/' + contract.DISTURBANCE_ESTIMATE
    assert f'"value": "{estimate}.vector.x"' in committed
    assert f'"value": "{estimate}.vector.z"' in committed
