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
Recover the complete records of an unfinished (killed, truncated) MCAP bag.

A recorder killed with SIGKILL leaves an MCAP file without DataEnd, summary and footer, and
possibly with a half-written last record.  Readers that start from the footer (``ros2 bag
play``, :func:`ismc_controller.bag.reader.open_bag`) refuse it.  :func:`recover` walks the
record framing from the start instead (the mcap library's ``StreamReader`` raises on the
first short read without saying where, and tolerates short fields, so the walk is done here)::

    file    = magic(8) record*            record = opcode(1) length(8, little endian) body
    chunk   = start(8) end(8) uncompressed_size(8) crc(4) compression(str) size(8) data

and keeps every record that is complete and sound:

* Header (must come first), Schemas, Channels, Metadata records, unchunked Messages;
* Chunks whose data is complete, decompresses to the declared size, passes its CRC (when
  non-zero) and splits into complete Schema/Channel/Message records; a chunk is taken whole
  or not at all;
* index, statistics and summary-offset records are skipped (the repaired copy rebuilds
  them); attachments are dropped (counted); private records (opcode >= 0x80) are skipped.

The walk stops at the first record that is incomplete (its length runs past the end of the
file), corrupt (bad CRC, bad compression, malformed fields, reserved opcode), or at the
DataEnd record of a finished data section.  With ``out_path`` the kept records go to a new,
properly finished bag through :class:`ismc_controller.bag.writer.BagWriter`: schemas and
channel metadata verbatim, messages with their log/publish times and sequence numbers,
metadata records in order; the ``rosbag2`` record is rebuilt from the recovered counts and
keeps the ``custom_data`` and ``ros_distro`` of the last one found.
"""

from dataclasses import dataclass, field
from io import BytesIO
import os
from pathlib import Path
import struct
from typing import Any, Optional, Union

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import get_chunk_data_stream
import yaml

from .reader import BagError, MCAP_MAGIC
from .writer import BagWriter, DEFAULT_CHUNK_SIZE, ROSBAG2_METADATA_NAME

_RECORD_PREFIX = struct.Struct('<BQ')
_CHUNK_FIXED = struct.Struct('<QQQI')
_SKIPPED_OPCODES = frozenset({
    Opcode.MESSAGE_INDEX, Opcode.CHUNK_INDEX, Opcode.ATTACHMENT_INDEX,
    Opcode.METADATA_INDEX, Opcode.STATISTICS, Opcode.SUMMARY_OFFSET})
_PRIVATE_OPCODE_START = 0x80
_MESSAGE_FIXED_SIZE = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time


class _CorruptRecord(Exception):
    """A record is complete but cannot be parsed."""


@dataclass
class RecoveryReport:
    """What :func:`recover` found and kept."""

    path: str
    out_path: Optional[str] = None
    file_size: int = 0
    stop_offset: int = 0  # bytes read: every record before this offset was examined
    stop_reason: str = ''
    data_section_complete: bool = False  # the scan reached DataEnd (the file was finished)
    profile: str = ''
    library: str = ''
    chunks_recovered: int = 0
    schemas: int = 0
    channels: int = 0
    messages_per_topic: dict[str, int] = field(default_factory=dict)
    metadata_records: list[str] = field(default_factory=list)
    dropped: dict[str, int] = field(default_factory=dict)
    start_time_ns: Optional[int] = None
    end_time_ns: Optional[int] = None

    @property
    def bytes_read(self) -> int:
        """:return: how many bytes of the file were examined (the stop offset)."""
        return self.stop_offset

    @property
    def messages_recovered(self) -> int:
        """:return: the number of messages kept, all topics."""
        return sum(self.messages_per_topic.values())

    def summary(self) -> str:
        """
        Describe the recovery in a few lines for a person.

        :return: the text (no trailing newline).
        """
        share = 100.0 * self.stop_offset / self.file_size if self.file_size else 0.0
        state = 'finished data section' if self.data_section_complete else 'unfinished file'
        lines = [
            f'{self.path}: {state}; read {self.stop_offset} of {self.file_size} bytes '
            f'({share:.1f} %), stopped at byte {self.stop_offset}: {self.stop_reason}',
            f'  recovered {self.messages_recovered} messages in {self.chunks_recovered} '
            f'chunks, {self.schemas} schemas, {self.channels} channels, '
            f'{len(self.metadata_records)} metadata records'
            + (f' ({", ".join(self.metadata_records)})' if self.metadata_records else ''),
        ]
        for topic, count in self.messages_per_topic.items():
            lines.append(f'  {topic}: {count}')
        if self.start_time_ns is not None:
            lines.append(f'  log time {self.start_time_ns} .. {self.end_time_ns} ns')
        if self.dropped:
            lines.append('  dropped: ' + ', '.join(f'{k} {v}' for k, v in self.dropped.items()))
        lines.append(f'  repaired copy: {self.out_path}' if self.out_path
                     else '  no repaired copy written')
        return '\n'.join(lines)


class _Recovery:
    """The record walk, with the state it carries between records."""

    def __init__(self, report: RecoveryReport, writer: Optional[BagWriter]) -> None:
        self.report = report
        self.writer = writer
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.last_rosbag2: Optional[dict[str, str]] = None

    def drop(self, what: str) -> None:
        self.report.dropped[what] = self.report.dropped.get(what, 0) + 1

    # ------------------------------------------------------------------- record handlers
    def schema(self, schema: Schema) -> None:
        if schema.id == 0:
            raise _CorruptRecord('schema with id 0')
        if schema.id not in self.schemas:
            self.schemas[schema.id] = schema
            self.report.schemas += 1

    def channel(self, channel: Channel) -> None:
        if channel.id in self.channels:
            return
        schema = self.schemas.get(channel.schema_id)
        if channel.schema_id != 0 and schema is None:
            self.drop('channels without their schema')
            return
        if self.writer is not None:
            try:
                self.writer.add_channel(
                    channel.topic, schema.name if schema else '',
                    schema_encoding=schema.encoding if schema else '',
                    schema_data=schema.data if schema else b'', metadata=channel.metadata)
            except ValueError:
                self.drop('channels that reuse a topic name with another type')
                return
        self.channels[channel.id] = channel
        self.report.channels += 1
        self.report.messages_per_topic.setdefault(channel.topic, 0)

    def message(self, message: Message) -> None:
        channel = self.channels.get(message.channel_id)
        if channel is None:
            self.drop('messages without their channel')
            return
        if self.writer is not None:
            self.writer.write(channel.topic, message.data, message.log_time,
                              message.publish_time, sequence=message.sequence)
        report = self.report
        report.messages_per_topic[channel.topic] += 1
        if report.start_time_ns is None or message.log_time < report.start_time_ns:
            report.start_time_ns = message.log_time
        if report.end_time_ns is None or message.log_time > report.end_time_ns:
            report.end_time_ns = message.log_time

    def metadata(self, metadata: Metadata) -> None:
        self.report.metadata_records.append(metadata.name)
        if metadata.name == ROSBAG2_METADATA_NAME:
            self.last_rosbag2 = dict(metadata.metadata)
        elif self.writer is not None:
            self.writer.add_metadata(metadata.name, dict(metadata.metadata))

    def chunk(self, body: bytes) -> None:
        records = _chunk_records(body)  # raises _CorruptRecord before anything is applied
        for record in records:
            if isinstance(record, Schema):
                self.schema(record)
            elif isinstance(record, Channel):
                self.channel(record)
            else:
                self.message(record)
        self.report.chunks_recovered += 1

    def carry_rosbag2_fields(self) -> None:
        # Keep custom_data and ros_distro of the last rosbag2 record in the repaired copy.
        if self.writer is None or self.last_rosbag2 is None:
            return
        try:
            data = yaml.safe_load(self.last_rosbag2.get('serialized_metadata', ''))
        except yaml.YAMLError:
            return
        if not isinstance(data, dict):
            return
        if isinstance(data.get('custom_data'), dict):
            self.writer.update_custom_data(
                {str(k): str(v) for k, v in data['custom_data'].items()})
        if isinstance(data.get('ros_distro'), str) and data['ros_distro']:
            self.writer.ros_distro = data['ros_distro']


class _StrictStream(ReadDataStream):
    """A record body reader that fails on a short read (mcap's returns fewer bytes)."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise _CorruptRecord(f'field of {length} bytes overruns the record')
        return data


def _parse(record_type: Any, body: bytes, *extra: Any) -> Any:
    if record_type is Message and len(body) < _MESSAGE_FIXED_SIZE:
        raise _CorruptRecord(f'Message record of {len(body)} bytes is too short')
    stream = _StrictStream(BytesIO(body))
    try:
        return record_type.read(stream, *extra)
    except _CorruptRecord:
        raise
    except Exception as error:  # EndOfFile, struct.error, UnicodeDecodeError, ...
        raise _CorruptRecord(f'malformed {record_type.__name__} record ({error!r})') from error


def _read_chunk(body: bytes) -> Chunk:
    # Parsed by hand: mcap's Chunk.read accepts a data field shorter than it declares.
    try:
        start, end, uncompressed_size, crc = _CHUNK_FIXED.unpack_from(body, 0)
        offset = _CHUNK_FIXED.size
        (compression_length,) = struct.unpack_from('<I', body, offset)
        offset += 4
        compression = body[offset:offset + compression_length].decode('utf-8')
        offset += compression_length
        (data_length,) = struct.unpack_from('<Q', body, offset)
        offset += 8
    except (struct.error, UnicodeDecodeError) as error:
        raise _CorruptRecord(f'malformed chunk header ({error})') from error
    if offset + data_length > len(body):
        raise _CorruptRecord(
            f'chunk declares {data_length} data bytes, its record holds {len(body) - offset}')
    return Chunk(compression=compression, data=body[offset:offset + data_length],
                 message_end_time=end, message_start_time=start, uncompressed_crc=crc,
                 uncompressed_size=uncompressed_size)


def _chunk_records(body: bytes) -> list[Any]:
    chunk = _read_chunk(body)
    try:
        stream, length = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(length) if length else b''
    except Exception as error:  # CRCValidationError, zstd/lz4 errors, unknown compression
        raise _CorruptRecord(f'chunk does not decompress or fails its CRC ({error})') \
            from error
    if len(data) != chunk.uncompressed_size:
        raise _CorruptRecord(f'chunk holds {len(data)} bytes, declares '
                             f'{chunk.uncompressed_size}')
    records: list[Any] = []
    position = 0
    while position < len(data):
        if position + _RECORD_PREFIX.size > len(data):
            raise _CorruptRecord('chunk ends inside a record prefix')
        opcode, length = _RECORD_PREFIX.unpack_from(data, position)
        position += _RECORD_PREFIX.size
        if position + length > len(data):
            raise _CorruptRecord(f'record in chunk overruns it (opcode {opcode:#04x})')
        inner = data[position:position + length]
        position += length
        if opcode == Opcode.SCHEMA:
            records.append(_parse(Schema, inner))
        elif opcode == Opcode.CHANNEL:
            records.append(_parse(Channel, inner))
        elif opcode == Opcode.MESSAGE:
            records.append(_parse(Message, inner, length))
        elif opcode < _PRIVATE_OPCODE_START:
            raise _CorruptRecord(f'unexpected opcode {opcode:#04x} inside a chunk')
    return records


def _walk(handle: Any, size: int, recovery: _Recovery) -> None:
    report = recovery.report
    offset = len(MCAP_MAGIC)
    first = True
    while True:
        report.stop_offset = offset
        if offset == size:
            report.stop_reason = ('end of file after a complete record: the writer did not '
                                  'finish the file (no DataEnd, summary or footer)')
            return
        if offset + _RECORD_PREFIX.size > size:
            report.stop_reason = (f'incomplete record prefix: {size - offset} of '
                                  f'{_RECORD_PREFIX.size} bytes (file truncated)')
            return
        handle.seek(offset)
        opcode, length = _RECORD_PREFIX.unpack(handle.read(_RECORD_PREFIX.size))
        name = _opcode_name(opcode)
        available = size - offset - _RECORD_PREFIX.size
        if length > available:
            report.stop_reason = (f'incomplete {name} record: declares {length} bytes, only '
                                  f'{available} remain (file truncated)')
            return
        if opcode == 0 or Opcode.DATA_END < opcode < _PRIVATE_OPCODE_START:
            report.stop_reason = f'corrupt data: invalid opcode {opcode:#04x}'
            return
        if first and opcode != Opcode.HEADER:
            report.stop_reason = f'the first record is a {name}, not a Header'
            return
        body = handle.read(length)
        try:
            if _dispatch(opcode, body, length, recovery):
                report.stop_reason = 'reached DataEnd: the data section is complete'
                report.data_section_complete = True
                report.stop_offset = offset + _RECORD_PREFIX.size + length
                return
        except _CorruptRecord as error:
            report.stop_reason = f'corrupt {name} record: {error}'
            return
        first = False
        offset += _RECORD_PREFIX.size + length


def _dispatch(opcode: int, body: bytes, length: int, recovery: _Recovery) -> bool:
    """Handle one complete record; return True at DataEnd (the walk ends)."""
    if opcode == Opcode.HEADER:
        header = _parse(Header, body)
        recovery.report.profile, recovery.report.library = header.profile, header.library
    elif opcode == Opcode.SCHEMA:
        recovery.schema(_parse(Schema, body))
    elif opcode == Opcode.CHANNEL:
        recovery.channel(_parse(Channel, body))
    elif opcode == Opcode.MESSAGE:
        recovery.message(_parse(Message, body, length))
    elif opcode == Opcode.CHUNK:
        recovery.chunk(body)
    elif opcode == Opcode.METADATA:
        recovery.metadata(_parse(Metadata, body))
    elif opcode == Opcode.ATTACHMENT:
        recovery.drop('attachments')
    elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
        return True
    elif opcode not in _SKIPPED_OPCODES and opcode < _PRIVATE_OPCODE_START:
        raise _CorruptRecord(f'unexpected opcode {opcode:#04x}')
    return False


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name
    except ValueError:
        return f'opcode-{opcode:#04x}'


def recover(path: Union[str, os.PathLike], out_path: Union[str, os.PathLike, None] = None,
            *, compression: str = 'none', chunk_size: int = DEFAULT_CHUNK_SIZE,
            overwrite: bool = False) -> RecoveryReport:
    """
    Scan a possibly unfinished bag and optionally write a finished copy of what is sound.

    :param path: the damaged ``.mcap`` file (left untouched).
    :param out_path: where to write the repaired copy; ``None`` only reports.
    :param compression: chunk compression of the copy (``'none'``, ``'zstd'``, ``'lz4'``).
    :param chunk_size: chunk size of the copy [bytes].
    :param overwrite: replace an existing ``out_path``.
    :return: the report (see :meth:`RecoveryReport.summary`).
    :raises BagError: if ``path`` cannot be opened or is not an MCAP file at all.
    :raises ValueError: if ``out_path`` is ``path``.
    :raises FileExistsError: if ``out_path`` exists and ``overwrite`` is false.
    """
    from ismc_controller.bag.reader import storage_file
    source = storage_file(path)
    if out_path is not None and Path(out_path).resolve() == source.resolve():
        raise ValueError(f'out_path must differ from the damaged file {source}')
    try:
        handle = open(source, 'rb')
    except OSError as error:
        raise BagError(source, f'cannot open: {error.strerror or error}') from error
    with handle:
        size = os.fstat(handle.fileno()).st_size
        if handle.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(source, 'not an MCAP file (no MCAP magic at the start): nothing '
                           'to recover', offset=0)
        report = RecoveryReport(path=str(source), file_size=size)
        writer = None
        if out_path is not None:
            writer = BagWriter(out_path, compression=compression, chunk_size=chunk_size,
                               overwrite=overwrite)
            report.out_path = str(out_path)
        recovery = _Recovery(report, writer)
        try:
            _walk(handle, size, recovery)
            recovery.carry_rosbag2_fields()
        finally:
            if writer is not None:
                writer.close()
    return report
