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
A WebSocket front that accepts both names of the Foxglove protocol.

The ``foxglove-sdk`` server (0.30) accepts a connection only when the client offers the
subprotocol ``foxglove.sdk.v1``; the protocol's older name ``foxglove.websocket.v1`` is what
the npm client ``@foxglove/ws-protocol`` (``FoxgloveClient.SUPPORTED_SUBPROTOCOL``), Foxglove
Studio before the SDK and Lichtblick offer.  The messages are the same, so this front listens
on the public port and relays every connection, byte for byte, to the SDK server on a private
loopback port; only the opening handshake is touched:

* a request that offers ``foxglove.sdk.v1`` (alone or among others) is relayed unchanged;
* a request that offers ``foxglove.websocket.v1`` and not ``foxglove.sdk.v1`` is relayed
  offering ``foxglove.sdk.v1``, and the server's answer ``Sec-WebSocket-Protocol:
  foxglove.sdk.v1`` is returned as ``foxglove.websocket.v1`` — the protocol the client asked
  for (RFC 6455 §4.1: a client fails a connection whose answer names a subprotocol it did not
  offer);
* anything else is relayed unchanged, and the SDK server refuses it as it would.

``Sec-WebSocket-Accept`` depends on the key only, so it stays valid.  After the handshake the
front copies bytes both ways until either side closes.  Standard library only (asyncio, on a
thread of its own).
"""

from __future__ import annotations

import asyncio
import threading
from typing import List, Optional, Tuple

SDK_SUBPROTOCOL = 'foxglove.sdk.v1'
LEGACY_SUBPROTOCOL = 'foxglove.websocket.v1'
#: Both names, newest first: what this front accepts.
SUBPROTOCOLS = (SDK_SUBPROTOCOL, LEGACY_SUBPROTOCOL)
_HEADER_LIMIT = 16 * 1024
_HANDSHAKE_TIMEOUT = 10.0
_CHUNK = 64 * 1024


def offered_subprotocols(head: bytes) -> List[str]:
    """
    List the subprotocols an HTTP upgrade request offers, in order.

    :param head: the request line and headers (up to the blank line).
    :return: the values of every ``Sec-WebSocket-Protocol`` header, split at commas.
    """
    offered: List[str] = []
    for line in head.decode('latin-1').split('\r\n')[1:]:
        name, sep, value = line.partition(':')
        if sep and name.strip().lower() == 'sec-websocket-protocol':
            offered += [item.strip() for item in value.split(',') if item.strip()]
    return offered


def rewrite_request(head: bytes) -> Tuple[bytes, Optional[str]]:
    """
    Make a request the SDK server accepts, if it offers a name of the protocol.

    :param head: the request head, ending with the blank line.
    :return: (the head to relay, the subprotocol to name in the answer instead of the
        server's, or None to relay the answer unchanged).
    """
    offered = offered_subprotocols(head)
    if SDK_SUBPROTOCOL in offered or LEGACY_SUBPROTOCOL not in offered:
        return head, None
    lines = head.decode('latin-1').split('\r\n')
    out = []
    for line in lines:
        name, sep, _ = line.partition(':')
        if sep and name.strip().lower() == 'sec-websocket-protocol':
            line = f'{name}: {SDK_SUBPROTOCOL}'
        out.append(line)
    return '\r\n'.join(out).encode('latin-1'), LEGACY_SUBPROTOCOL


def rewrite_response(head: bytes, subprotocol: Optional[str]) -> bytes:
    """
    Name ``subprotocol`` in the server's answer instead of ``foxglove.sdk.v1``.

    :param head: the response head, ending with the blank line.
    :param subprotocol: the name to give, or None for no change.
    :return: the head to return to the client.
    """
    if subprotocol is None:
        return head
    lines = head.decode('latin-1').split('\r\n')
    out = []
    for line in lines:
        name, sep, value = line.partition(':')
        if sep and name.strip().lower() == 'sec-websocket-protocol' \
                and value.strip() == SDK_SUBPROTOCOL:
            line = f'{name}: {subprotocol}'
        out.append(line)
    return '\r\n'.join(out).encode('latin-1')


async def _read_head(reader: asyncio.StreamReader) -> Tuple[bytes, bytes]:
    """Read up to and including the blank line; return (head, what came after it)."""
    data = b''
    while b'\r\n\r\n' not in data:
        if len(data) > _HEADER_LIMIT:
            raise ValueError('HTTP head too long')
        chunk = await reader.read(4096)
        if not chunk:
            raise ConnectionError('closed during the handshake')
        data += chunk
    end = data.index(b'\r\n\r\n') + 4
    return data[:end], data[end:]


async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    try:
        while True:
            chunk = await reader.read(_CHUNK)
            if not chunk:
                break
            writer.write(chunk)
            await writer.drain()
    except (ConnectionError, OSError):
        pass
    finally:
        try:
            writer.close()
        except (ConnectionError, OSError, RuntimeError):
            pass


class SubprotocolFront:
    """
    Listen on ``host:port`` and relay to the SDK server at ``127.0.0.1:backend_port``.

    Usage: ``front = SubprotocolFront('127.0.0.1', 8765, server.port); front.start()``;
    ``front.port`` is the bound port (useful with port 0); ``front.stop()``.
    """

    def __init__(self, host: str, port: int, backend_port: int,
                 backend_host: str = '127.0.0.1') -> None:
        """Remember the addresses; nothing is bound before :meth:`start`."""
        self.host, self.requested_port = host, int(port)
        self.backend = (backend_host, int(backend_port))
        self.port: Optional[int] = None
        self.connections = 0
        self.subprotocols: List[Optional[str]] = []
        self._loop: Optional[asyncio.AbstractEventLoop] = None
        self._server: Optional[asyncio.base_events.Server] = None
        self._thread: Optional[threading.Thread] = None
        self._tasks: set = set()

    def start(self, timeout: float = 10.0) -> int:
        """
        Bind and serve on a thread of its own.

        :return: the bound port.
        :raises OSError: if the address cannot be bound (in use, not local, ...).
        """
        started = threading.Event()
        failure: List[BaseException] = []

        def run() -> None:
            loop = asyncio.new_event_loop()
            self._loop = loop
            try:
                self._server = loop.run_until_complete(asyncio.start_server(
                    self._serve, self.host, self.requested_port))
                self.port = self._server.sockets[0].getsockname()[1]
            except BaseException as error:  # noqa: B902 - handed to the caller
                failure.append(error)
                started.set()
                loop.close()
                return
            started.set()
            try:
                loop.run_forever()
            finally:
                self._server.close()
                for task in list(self._tasks):
                    task.cancel()
                loop.run_until_complete(asyncio.sleep(0))
                loop.close()

        self._thread = threading.Thread(target=run, name='foxglove-front', daemon=True)
        self._thread.start()
        if not started.wait(timeout):
            raise OSError(f'the WebSocket front did not start within {timeout:g} s')
        if failure:
            raise failure[0]
        return self.port

    async def _serve(self, client_reader: asyncio.StreamReader,
                     client_writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        self._tasks.add(task)
        backend_writer = None
        try:
            head, rest = await asyncio.wait_for(_read_head(client_reader), _HANDSHAKE_TIMEOUT)
            head, answer_as = rewrite_request(head)
            backend_reader, backend_writer = await asyncio.open_connection(*self.backend)
            backend_writer.write(head + rest)
            await backend_writer.drain()
            response, after = await asyncio.wait_for(_read_head(backend_reader),
                                                     _HANDSHAKE_TIMEOUT)
            client_writer.write(rewrite_response(response, answer_as) + after)
            await client_writer.drain()
            self.connections += 1
            offered = offered_subprotocols(head)
            self.subprotocols.append(answer_as or (SDK_SUBPROTOCOL if SDK_SUBPROTOCOL in offered
                                                   else None))
            await asyncio.gather(_pipe(client_reader, backend_writer),
                                 _pipe(backend_reader, client_writer))
        except (asyncio.TimeoutError, ConnectionError, OSError, ValueError):
            pass
        except asyncio.CancelledError:
            pass
        finally:
            for writer in (client_writer, backend_writer):
                if writer is not None:
                    try:
                        writer.close()
                    except (ConnectionError, OSError, RuntimeError):
                        pass
            self._tasks.discard(task)

    def stop(self) -> None:
        """Stop listening and drop every relayed connection (again: nothing)."""
        loop, self._loop = self._loop, None
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
