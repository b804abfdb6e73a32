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
A minimal client of the Foxglove WebSocket protocol (standard library only).

It connects (offering one subprotocol), reads the server's advertisements, subscribes to
every channel and counts the messages it receives, per topic, until told to stop.  It is the
"connected viewer" of ``make bench`` (a process of its own, so its work is not the
benchmark's); the test suite's client is another implementation (the npm
``@foxglove/ws-protocol``, ``test/foxglove_client``).

``python -m ismc_controller.viewer.client ws://127.0.0.1:8765 --seconds 30`` prints one JSON
object: the accepted subprotocol and ``{topic: messages}``; it ends after ``--seconds`` or on
SIGINT/SIGTERM, or when the server closes.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import signal
import socket
import struct
import sys
import time
from typing import Dict, List, Optional, Tuple
from urllib.parse import urlparse

#: Opcode of a server's binary message-data frame (the protocol's ``MESSAGE_DATA``).
MESSAGE_DATA = 0x01


class ProtocolClient:
    """One connection: handshake, frames, the subscribe-to-everything policy."""

    def __init__(self, url: str, subprotocol: str = 'foxglove.sdk.v1',
                 timeout: float = 10.0) -> None:
        """
        Connect and complete the WebSocket handshake.

        :raises ConnectionError: if the server refuses the handshake.
        :raises OSError: if it cannot be reached.
        """
        address = urlparse(url)
        self.sock = socket.create_connection((address.hostname, address.port or 8765),
                                             timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f'GET / HTTP/1.1\r\nHost: {address.hostname}:{address.port}\r\n'
                           'Upgrade: websocket\r\nConnection: Upgrade\r\n'
                           f'Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
                           f'Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n').encode())
        self._buffer = b''
        head = self._read_until(b'\r\n\r\n')
        status = head.split(b'\r\n', 1)[0]
        if b' 101 ' not in status + b' ':
            raise ConnectionError(f'{url}: handshake refused: {status.decode(errors="replace")}')
        self.subprotocol = None
        for line in head.decode('latin-1').split('\r\n')[1:]:
            name, _, value = line.partition(':')
            if name.strip().lower() == 'sec-websocket-protocol':
                self.subprotocol = value.strip()
        self.channels: Dict[int, str] = {}
        self.subscriptions: Dict[int, int] = {}
        self.counts: Dict[str, int] = {}
        self.on_subscribed = None

    def _read_until(self, marker: bytes) -> bytes:
        while marker not in self._buffer:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError('closed by the server')
            self._buffer += chunk
        end = self._buffer.index(marker) + len(marker)
        head, self._buffer = self._buffer[:end], self._buffer[end:]
        return head

    def _read(self, size: int) -> bytes:
        while len(self._buffer) < size:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError('closed by the server')
            self._buffer += chunk
        data, self._buffer = self._buffer[:size], self._buffer[size:]
        return data

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        length = len(payload)
        if length < 126:
            header = struct.pack('!BB', 0x80 | opcode, 0x80 | length)
        elif length < 1 << 16:
            header = struct.pack('!BBH', 0x80 | opcode, 0x80 | 126, length)
        else:
            header = struct.pack('!BBQ', 0x80 | opcode, 0x80 | 127, length)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(header + mask + masked)

    def read_frame(self) -> Tuple[int, bytes]:
        """:return: (opcode, payload) of the next complete message (fragments joined)."""
        payload, first_opcode = b'', None
        while True:
            byte0, byte1 = self._read(2)
            opcode, final = byte0 & 0x0F, bool(byte0 & 0x80)
            length = byte1 & 0x7F
            if length == 126:
                (length,) = struct.unpack('!H', self._read(2))
            elif length == 127:
                (length,) = struct.unpack('!Q', self._read(8))
            mask = self._read(4) if byte1 & 0x80 else None
            data = self._read(length)
            if mask:
                data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
            if opcode == 0x9:          # ping: answer, keep reading
                self._send(0xA, data)
                continue
            if opcode in (0x8, 0xA) and first_opcode is None:
                return opcode, data
            first_opcode = opcode if first_opcode is None else first_opcode
            payload += data
            if final:
                return first_opcode, payload

    def handle(self, opcode: int, payload: bytes) -> None:
        """Subscribe to advertised channels; count message data per topic."""
        if opcode == 0x1:
            message = json.loads(payload)
            if message.get('op') == 'advertise':
                subscriptions = []
                for channel in message['channels']:
                    self.channels[channel['id']] = channel['topic']
                    subscription = len(self.subscriptions) + 1
                    self.subscriptions[subscription] = channel['id']
                    subscriptions.append({'id': subscription, 'channelId': channel['id']})
                    self.counts.setdefault(channel['topic'], 0)
                self._send(0x1, json.dumps({'op': 'subscribe',
                                            'subscriptions': subscriptions}).encode())
                if self.on_subscribed is not None:
                    self.on_subscribed(self)
        elif opcode == 0x2 and payload[:1] == bytes([MESSAGE_DATA]):
            (subscription,) = struct.unpack_from('<I', payload, 1)
            topic = self.channels.get(self.subscriptions.get(subscription, -1))
            if topic is not None:
                self.counts[topic] += 1

    def run(self, seconds: float) -> None:
        """Read and handle frames for ``seconds`` (or until the server closes)."""
        deadline = time.monotonic() + seconds
        self.sock.settimeout(0.5)
        while time.monotonic() < deadline:
            try:
                opcode, payload = self.read_frame()
            except socket.timeout:
                continue
            except (ConnectionError, OSError):
                return
            if opcode == 0x8:
                return
            self.handle(opcode, payload)

    def close(self) -> None:
        """Close the socket."""
        try:
            self.sock.close()
        except OSError:
            pass


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m ismc_controller.viewer.client URL [--seconds S] [--subprotocol NAME]``."""
    parser = argparse.ArgumentParser(
        prog='python -m ismc_controller.viewer.client',
        description='Subscribe to every channel of a Foxglove WebSocket server and count the '
        'messages received; print them as JSON.',
        epilog='exit status: 0 done; 2 could not connect.')
    parser.add_argument('url', help='ws://HOST:PORT')
    parser.add_argument('--seconds', type=float, default=60.0,
                        help='how long to stay connected (default 60)')
    parser.add_argument('--subprotocol', default='foxglove.sdk.v1',
                        help='the subprotocol to offer (default foxglove.sdk.v1)')
    parser.add_argument('--connect-timeout', type=float, default=20.0,
                        help='keep trying to connect this long (default 20 s)')
    args = parser.parse_args(argv)

    def stop(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, stop)
    deadline = time.monotonic() + args.connect_timeout
    client = None
    while client is None:
        try:
            client = ProtocolClient(args.url, args.subprotocol)
        except (ConnectionError, OSError) as error:
            if time.monotonic() > deadline:
                print(f'client: {error}', file=sys.stderr)
                return 2
            time.sleep(0.2)
    client.on_subscribed = lambda c: print(f'subscribed to {len(c.channels)} channels',
                                           file=sys.stderr, flush=True)
    try:
        client.run(args.seconds)
    except KeyboardInterrupt:
        pass
    finally:
        client.close()
    print(json.dumps({'subprotocol': client.subprotocol, 'counts': client.counts}), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
