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
Bag corruption: damaged copies of a good bag, fed to ``ismc_check`` and ``--recover``.

:func:`corrupt` makes one damaged copy of a bag's bytes, of one :data:`KINDS`:

* ``truncate`` at an offset (a recorder killed, a disk full);
* ``flip_chunk`` / ``flip_summary`` / ``flip_header``: bytes XOR-ed inside a chunk record, in
  the summary section, in the header record;
* ``wrong_profile``: the header's profile ``ros2`` → ``ros1``;
* ``huge_length``: a record's declared length set to 2^63 (a reader must not allocate it);
* ``missing_schema`` / ``lying_schema``: a rewritten bag whose ``odom`` channel names a schema
  the file lacks, or one that says it is ``geometry_msgs/msg/Twist``.

:func:`check_copy` runs ``ismc_check`` in this process (its ``main``) under a wall-clock alarm
and returns the exit code and stderr.  What must hold for every copy: exit code 2 with one line
on stderr saying what is wrong (and where: offset or record), no traceback, no hang — or, for
damage that no reader can see (a flipped byte inside the header's library string), the same
verdict as the intact bag.  For truncations, ``--recover`` must keep every complete chunk
before the damage.

The draws come from ``numpy.random.default_rng(seed)`` here (``make robustness``) and from
hypothesis in the tests (``test/test_robustness_bags.py``).
"""

from __future__ import annotations

import contextlib
import io
import pathlib
import signal
import struct
from typing import Dict, List, NamedTuple, Optional, Tuple

KINDS = ('truncate', 'flip_chunk', 'flip_summary', 'flip_header', 'wrong_profile',
         'huge_length', 'missing_schema', 'lying_schema')
_MAGIC = 8
_PREFIX = struct.Struct('<BQ')
_CHUNK = 0x06
_HEADER = 0x01
_FOOTER_SIZE = 29


class Record(NamedTuple):
    """One top-level record of a bag: opcode, offset of its opcode byte, body length."""

    opcode: int
    offset: int
    length: int


def records(data: bytes) -> List[Record]:
    """Return the top-level records of an intact MCAP file, in file order."""
    out, offset = [], _MAGIC
    while offset + _PREFIX.size <= len(data) - _MAGIC:
        opcode, length = _PREFIX.unpack_from(data, offset)
        out.append(Record(opcode, offset, length))
        offset += _PREFIX.size + length
    return out


def summary_start(data: bytes) -> int:
    """Return the offset of the summary section (from the footer)."""
    start, = struct.unpack_from('<Q', data, len(data) - _MAGIC - _FOOTER_SIZE + 9)
    return start


def _flip(data: bytes, positions: List[int], mask: int) -> bytes:
    damaged = bytearray(data)
    for position in positions:
        damaged[position] ^= mask or 0xFF
    return bytes(damaged)


def corrupt(data: bytes, kind: str, where: float, mask: int = 0xFF, count: int = 1
            ) -> Tuple[bytes, str]:
    """
    Return a damaged copy of a bag's bytes and a description of the damage.

    :param data: the intact bag.
    :param kind: one of :data:`KINDS`.
    :param where: in [0, 1): where in the region the damage goes.
    :param mask: the XOR mask of a flip (0 counts as 0xFF).
    :param count: how many consecutive bytes a flip changes.
    """
    layout = records(data)
    if kind == 'truncate':
        offset = int(where * (len(data) - 1))
        return data[:offset], f'truncated at byte {offset}'
    if kind == 'flip_chunk':
        chunks = [r for r in layout if r.opcode == _CHUNK]
        chunk = chunks[min(int(where * len(chunks)), len(chunks) - 1)]
        body = chunk.offset + _PREFIX.size
        start = body + int((where * len(chunks)) % 1.0 * max(chunk.length - count, 1))
        return (_flip(data, list(range(start, start + count)), mask),
                f'{count} byte(s) flipped at byte {start} (chunk at {chunk.offset})')
    if kind == 'flip_summary':
        start = summary_start(data)
        end = len(data) - _MAGIC - _FOOTER_SIZE
        position = start + int(where * max(end - start - count, 1))
        return (_flip(data, list(range(position, position + count)), mask),
                f'{count} byte(s) flipped at byte {position} (summary)')
    if kind == 'flip_header':
        header = layout[0]
        position = header.offset + _PREFIX.size + int(where * max(header.length - count, 1))
        return (_flip(data, list(range(position, position + count)), mask),
                f'{count} byte(s) flipped at byte {position} (header)')
    if kind == 'wrong_profile':
        index = data.index(b'ros2', _MAGIC)
        return data[:index] + b'ros1' + data[index + 4:], 'header profile ros1'
    if kind == 'huge_length':
        # Records a reader reads: the chunks and the records of the summary section.
        start = summary_start(data)
        candidates = [r for r in layout if r.opcode == _CHUNK or r.offset >= start]
        record = candidates[min(int(where * len(candidates)), len(candidates) - 1)]
        damaged = bytearray(data)
        struct.pack_into('<Q', damaged, record.offset + 1, 2 ** 63)
        return bytes(damaged), (f'record 0x{record.opcode:02x} at byte {record.offset} '
                                'declares 2^63 bytes')
    if kind in ('missing_schema', 'lying_schema'):
        return _rewrite(data, kind), kind.replace('_', ' ') + ' on odom'
    raise ValueError(f'unknown corruption kind {kind!r}')


def _rewrite(data: bytes, kind: str) -> bytes:
    """Rewrite a bag with the mcap writer, damaging the ``odom`` channel's schema."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    out = io.BytesIO()
    writer = Writer(out)
    header = reader.get_header()
    writer.start(profile=header.profile, library=header.library)
    twist = next(s for s in summary.schemas.values() if s.name == 'geometry_msgs/msg/Twist')
    ids: Dict[int, int] = {}
    for schema in summary.schemas.values():
        ids[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
    lying = writer.register_schema('geometry_msgs/msg/Twist', twist.encoding, twist.data) \
        if kind == 'lying_schema' else None
    channels: Dict[int, int] = {}
    for channel in summary.channels.values():
        schema_id = ids[channel.schema_id]
        if channel.topic.endswith('/odom') or channel.topic == 'odom':
            schema_id = 4242 if kind == 'missing_schema' else lying
        channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                       schema_id, dict(channel.metadata))
    for _schema, channel, message in reader.iter_messages(log_time_order=False):
        writer.add_message(channels[channel.id], message.log_time, message.data,
                           message.publish_time, message.sequence)
    for metadata in reader.iter_metadata():
        writer.add_metadata(metadata.name, dict(metadata.metadata))
    writer.finish()
    return out.getvalue()


class CheckResult(NamedTuple):
    """What ``ismc_check`` did with one copy."""

    code: int
    stdout: str
    stderr: str


class _Hang(Exception):
    pass


def check_copy(path: pathlib.Path, *arguments: str, timeout: int = 60) -> CheckResult:
    """
    Run ``ismc_check PATH ARGUMENTS`` in this process under a wall-clock alarm.

    :raises TimeoutError: when it does not return within ``timeout`` seconds (a hang).
    """
    from ismc_controller.bag.check.cli import main

    def alarm(_signum, _frame):
        raise _Hang()

    stdout, stderr = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(timeout)
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main([str(path), *arguments])
    except _Hang:
        raise TimeoutError(f'ismc_check {path} did not return within {timeout} s') from None
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return CheckResult(code, stdout.getvalue(), stderr.getvalue())


def verdict_holds(result: CheckResult, intact: CheckResult) -> Optional[str]:
    """Return why a damaged copy's result breaks the rule, or None if it holds."""
    if 'Traceback' in result.stderr or 'Traceback' in result.stdout:
        return 'traceback'
    if result.code == 2:
        lines = result.stderr.strip().splitlines()
        if len(lines) != 1:
            return f'{len(lines)} lines on stderr'
        return None
    if result.code == intact.code and result.stdout == intact.stdout:
        return None  # damage no reader can see: the same verdict
    return f'exit code {result.code}, not 2, and a verdict differing from the intact bag'


def complete_chunks_before(data: bytes, offset: int) -> int:
    """Return how many chunk records of an intact bag end at or before ``offset``."""
    return sum(1 for r in records(data)
               if r.opcode == _CHUNK and r.offset + _PREFIX.size + r.length <= offset)


def fuzz_rows(bag: pathlib.Path, cases: int = 200, seed: int = 0) -> list:
    """Return the report rows of ``cases`` damaged copies of ``bag`` (seeded)."""
    import tempfile

    import numpy as np

    from ismc_controller.bag.recover import recover
    from ismc_controller.faults.rows import Row
    rng = np.random.default_rng(seed)
    data = bag.read_bytes()
    failures: Dict[str, List[str]] = {kind: [] for kind in KINDS}
    counts = dict.fromkeys(KINDS, 0)
    lost_chunks = 0
    with tempfile.TemporaryDirectory() as work:
        path = pathlib.Path(work) / 'copy.mcap'  # one name: the report names the file
        path.write_bytes(data)
        intact = check_copy(path)
        for index in range(cases):
            kind = KINDS[index % len(KINDS)]
            damaged, what = corrupt(data, kind, float(rng.random()), int(rng.integers(1, 256)),
                                    int(rng.integers(1, 9)))
            path.write_bytes(damaged)
            counts[kind] += 1
            try:
                problem = verdict_holds(check_copy(path), intact)
            except TimeoutError as error:
                problem = str(error)
            if problem is not None:
                failures[kind].append(f'{what}: {problem}')
            if kind == 'truncate':
                report = recover(path)
                if report.chunks_recovered < complete_chunks_before(data, len(damaged)):
                    lost_chunks += 1
    rows = [Row(f'bag_{kind}', f'{counts[kind]} copies', 'copies_breaking_the_rule',
                len(failures[kind]), '0 (exit 2 and one line, or the intact verdict)',
                not failures[kind]) for kind in KINDS]
    rows.append(Row('bag_truncate', f'{counts["truncate"]} copies',
                    'recover_lost_a_complete_chunk',
                    lost_chunks, '0', lost_chunks == 0))
    return rows
