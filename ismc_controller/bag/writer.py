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
Write rosbag2-compatible (ROS 2 Jazzy) MCAP files without ROS.

What the file holds, record by record (as ``rosbag2_storage_mcap`` writes it):

* magic, Header with profile ``ros2``;
* the ``rosbag2`` metadata record written at open (``SequentialWriter::open`` calls
  ``update_metadata`` once before any topic exists: no topics, ``message_count: 0``,
  ``starting_time`` = int64 max, the value rosbag2 starts from);
* chunks (default 768 KiB, uncompressed by default like rosbag2; ``zstd`` and ``lz4`` are
  valid), each followed by its message indexes.  mcap-python puts each Schema and Channel
  record into the chunk in progress, so they arrive on disk with the first chunk that
  completes after the topic was added;
* one Schema per message type (name ``pkg/msg/Type``, encoding ``ros2msg``, text from
  :mod:`ismc_controller.bag.schema`), one Channel per topic (message encoding ``cdr``,
  metadata ``offered_qos_profiles`` (:mod:`ismc_controller.bag.qos`) and ``topic_type_hash``);
* Messages: ``log_time`` = receive time (playback is scheduled on it), ``publish_time`` = the
  sender's stamp, ``sequence`` = 0 unless given;
* at :meth:`BagWriter.close`: the last chunk, the final ``rosbag2`` metadata record (readers
  take the *last* record named ``rosbag2``: ``MCAPStorage::read_metadata`` decodes each in
  index order into the same struct), then DataEnd, the summary (schemas, channels,
  statistics, chunk and metadata indexes, summary offsets), Footer and magic.

The ``rosbag2`` record has one key, ``serialized_metadata``: the YAML of
``convert<BagMetadata>::encode`` (``rosbag2_storage/yaml.hpp``, version 9), every key
present, in this order: ``version, storage_identifier, duration{nanoseconds},
starting_time{nanoseconds_since_epoch}, message_count, topics_with_message_count
[{topic_metadata{name, type, serialization_format, offered_qos_profiles,
type_description_hash}, message_count}], compression_format, compression_mode,
relative_file_paths, files[{path, starting_time, duration, message_count}], custom_data,
ros_distro``.  In version 9 ``offered_qos_profiles`` there is a YAML *sequence* (the decoder
requires one), unlike the channel metadata where it is a string.  ``duration`` is
``max(log_time) - min(log_time)``.  ``compression_format``/``compression_mode`` are empty:
MCAP chunk compression is not rosbag2 file/message compression.

CRCs: rosbag2 turns chunk CRCs off by default; this writer keeps them on (``chunk_crc``),
so a reader or :func:`ismc_controller.bag.recover.recover` can tell a damaged chunk.  With
mcap-python the summary CRC goes with the same switch.

What survives a SIGKILL of the recording process: the output stream is unbuffered (each
record goes to the OS in one ``write`` as soon as mcap-python emits it), so on disk are the
header, the open-time ``rosbag2`` record, every :meth:`BagWriter.add_metadata` record, and
every *completed* chunk with its schemas, channels and messages; a chunk completes when it
grows past ``chunk_size`` or on :meth:`BagWriter.flush`.  Lost are the messages of the open
chunk (and topics whose Channel is still in it).  The killed file has no summary or footer:
:func:`ismc_controller.bag.reader.open_bag` refuses it and
:func:`ismc_controller.bag.recover.recover` writes a finished copy.  Against power loss only
what :meth:`BagWriter.flush` with ``fsync=True`` pushed is safe.
"""

import os
from pathlib import Path
import struct
import threading
from typing import Any, Mapping, Optional, Sequence, Union

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, IndexType, LIBRARY_IDENTIFIER, Writer
import yaml

from .qos import from_offered_qos_yaml, QosProfile, to_offered_qos_yaml
from .schema import message_definition, type_hash as lookup_type_hash

#: rosbag2's default MCAP chunk size [bytes].
DEFAULT_CHUNK_SIZE = 768 * 1024

#: The bag metadata version of ROS 2 Jazzy.
METADATA_VERSION = 9

#: ``std::chrono::nanoseconds::max()``: rosbag2's starting time before the first message.
NO_MESSAGE_START_TIME = 2**63 - 1

#: Name of the metadata record rosbag2 reads.
ROSBAG2_METADATA_NAME = 'rosbag2'

_COMPRESSIONS = {
    'none': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}
_UINT64_LIMIT = 2**64


_MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # opcode, length, channel, sequence, log, publish


class _MessageAppender:
    """
    ``mcap.writer.Writer.add_message`` for a chunked writer, without a record object per call.

    The same bytes and the same bookkeeping (statistics, the chunk's message index and time
    range, finishing a chunk past its size) as the library's method, which builds a
    ``Message`` and writes it field by field: that was most of a recorder's time per message.
    It reaches into the writer's private state, so it is tied to the pinned mcap version;
    ``test_bag_writer`` compares its files byte for byte with the library's own.
    """

    def __init__(self, writer: Writer, chunk_size: int) -> None:
        self._writer = writer
        self._statistics = writer._Writer__statistics
        self._finalize = writer._Writer__finalize_chunk
        self._chunk_size = chunk_size

    def add(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
            sequence: int) -> bool:
        """Append one message; return True when that completed (wrote) a chunk."""
        statistics = self._statistics
        if statistics.message_count == 0 or log_time < statistics.message_start_time:
            statistics.message_start_time = log_time
        if log_time > statistics.message_end_time:
            statistics.message_end_time = log_time
        statistics.channel_message_counts[channel_id] += 1
        statistics.message_count += 1
        builder = self._writer._Writer__chunk_builder
        if builder.num_messages == 0 or log_time < builder.message_start_time:
            builder.message_start_time = log_time
        if log_time > builder.message_end_time:
            builder.message_end_time = log_time
        index = builder.message_indices.get(channel_id)
        if index is None:
            index = builder.message_indices[channel_id] = MessageIndex(
                channel_id=channel_id, records=[])
        buffer = builder.record_writer._buffer
        index.records.append((log_time, buffer.tell()))
        builder.num_messages += 1
        buffer.write(_MESSAGE_HEADER.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence,
                                          log_time, publish_time))
        buffer.write(data)
        if buffer.tell() > self._chunk_size:
            self._finalize()
            return True
        return False


class _WriteThroughFile:
    """A binary file without a user-space buffer (mcap-python re-buffers ``RawIOBase``)."""

    def __init__(self, path: Path, overwrite: bool) -> None:
        self._raw = open(path, 'wb' if overwrite else 'xb', buffering=0)

    def write(self, data: Union[bytes, bytearray, memoryview]) -> int:
        view = memoryview(data)
        while view:
            written = self._raw.write(view)
            if not written:
                raise OSError(f'short write to {self._raw.name}')
            view = view[written:]
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        self._raw.flush()

    def fileno(self) -> int:
        return self._raw.fileno()

    def close(self) -> None:
        self._raw.close()


class _Topic:
    """What the writer keeps per topic for the bag metadata."""

    def __init__(self, type_name: str, channel_id: int, qos: list, type_hash: str) -> None:
        self.type_name = type_name
        self.channel_id = channel_id
        self.qos = qos  # list of QosProfile.to_dict() mappings
        self.type_hash = type_hash
        self.message_count = 0
        self.on_disk = 0


def rosbag2_metadata(
        *, file_name: str, topics: Sequence[Mapping[str, Any]], start_time_ns: Optional[int],
        end_time_ns: Optional[int], custom_data: Optional[Mapping[str, str]] = None,
        ros_distro: str = 'jazzy') -> dict[str, Any]:
    """
    Build the version-9 bag metadata mapping that rosbag2 serializes into its record.

    :param file_name: the ``.mcap`` file name (no directory) for ``relative_file_paths``.
    :param topics: per topic a mapping with ``name, type, offered_qos_profiles`` (list of
        profile mappings), ``type_description_hash`` and ``message_count``.
    :param start_time_ns: smallest log time [ns], ``None`` without messages.
    :param end_time_ns: largest log time [ns], ``None`` without messages.
    :param custom_data: string pairs for ``custom_data``.
    :param ros_distro: the value of ``ros_distro``.
    :return: the mapping, keys in rosbag2's order.
    """
    message_count = sum(int(t['message_count']) for t in topics)
    if start_time_ns is None or end_time_ns is None:
        starting_time, duration = NO_MESSAGE_START_TIME, 0
    else:
        starting_time, duration = int(start_time_ns), int(end_time_ns) - int(start_time_ns)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': starting_time},
        'message_count': message_count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': str(t['name']),
                    'type': str(t['type']),
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': list(t['offered_qos_profiles']),
                    'type_description_hash': str(t['type_description_hash']),
                },
                'message_count': int(t['message_count']),
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{
            'path': file_name,
            'starting_time': {'nanoseconds_since_epoch': starting_time},
            'duration': {'nanoseconds': duration},
            'message_count': message_count,
        }],
        'custom_data': {str(k): str(v) for k, v in (custom_data or {}).items()},
        'ros_distro': ros_distro,
    }


def dump_rosbag2_metadata(metadata: Mapping[str, Any]) -> str:
    """
    Serialize bag metadata as the ``serialized_metadata`` YAML text.

    :param metadata: the mapping of :func:`rosbag2_metadata`.
    :return: block-style YAML, keys in the given order.
    """
    return yaml.safe_dump(dict(metadata), sort_keys=False, default_flow_style=False,
                          width=1 << 16)


#: The file ``ros2 bag record`` writes beside the storage files of a bag directory.
METADATA_FILE = 'metadata.yaml'
#: Its top-level key (``rosbag2_storage::MetadataIo``).
METADATA_FILE_KEY = 'rosbag2_bagfile_information'


def bag_directory_paths(directory: Union[str, os.PathLike]) -> tuple[Path, Path]:
    """
    Name the files of a bag directory as ``ros2 bag record -s mcap -o DIR`` does.

    :param directory: the bag directory ``DIR``.
    :return: (``DIR/DIR_0.mcap``, ``DIR/metadata.yaml``).
    """
    directory = Path(directory)
    return directory / f'{directory.name}_0.mcap', directory / METADATA_FILE


def write_metadata_file(directory: Union[str, os.PathLike],
                        metadata: Mapping[str, Any]) -> Path:
    """
    Write ``metadata.yaml`` of a bag directory (rosbag2's ``MetadataIo::write_metadata``).

    The same version-9 mapping as the ``rosbag2`` record inside the ``.mcap``, under the key
    :data:`METADATA_FILE_KEY`; ``ros2 bag info DIR`` and ``ros2 bag play DIR`` read it.

    :param directory: the bag directory.
    :param metadata: the mapping of :func:`rosbag2_metadata` (e.g.
        :meth:`BagWriter.bag_metadata`).
    :return: the file written.
    """
    path = Path(directory) / METADATA_FILE
    temporary = path.with_name(METADATA_FILE + '.tmp')
    temporary.write_text(dump_rosbag2_metadata({METADATA_FILE_KEY: dict(metadata)}),
                         encoding='utf-8')
    os.replace(temporary, path)
    return path


class BagWriter:
    """
    Write one rosbag2-compatible ``.mcap`` file; a context manager.

    Usage::

        with BagWriter('run.mcap') as bag:
            bag.add_topic('/odom', 'nav_msgs/msg/Odometry', [QosProfile()])
            bag.write('/odom', cdr_bytes, log_time_ns, publish_time_ns)

    The methods are thread-safe (one lock), so subscription callbacks and a periodic
    :meth:`flush` may run on different executor threads.

    :ivar path: the file being written.
    :ivar ros_distro: the ``ros_distro`` of the bag metadata (may be changed before close).
    """

    def __init__(
            self, path: Union[str, os.PathLike], *, compression: str = 'none',
            chunk_size: int = DEFAULT_CHUNK_SIZE, chunk_crc: bool = True,
            ros_distro: str = 'jazzy', custom_data: Optional[Mapping[str, str]] = None,
            overwrite: bool = False, search_path: Optional[Sequence[str]] = None) -> None:
        """
        Create the file and write its header and the open-time ``rosbag2`` record.

        :param path: the ``.mcap`` file to create.
        :param compression: chunk compression, ``'none'`` (rosbag2's default), ``'zstd'`` or
            ``'lz4'``.
        :param chunk_size: a chunk is written once it grows past this many bytes.
        :param chunk_crc: store CRC32s of chunks and of the summary (rosbag2: off).
        :param ros_distro: the ``ros_distro`` of the bag metadata.
        :param custom_data: string pairs for the bag metadata's ``custom_data``.
        :param overwrite: replace an existing file instead of refusing.
        :param search_path: share directories for interface definitions (default: see
            :func:`ismc_controller.bag.schema.interface_search_path`).
        :raises ValueError: on a bad option.
        :raises FileExistsError: if ``path`` exists and ``overwrite`` is false.
        """
        if compression not in _COMPRESSIONS:
            raise ValueError(
                f'compression={compression!r} not one of {sorted(_COMPRESSIONS)}')
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f'chunk_size={chunk_size!r} must be a positive integer [bytes]')
        self.path = Path(path)
        self.compression = compression
        self.chunk_size = chunk_size
        self.ros_distro = str(ros_distro)
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._search_path = list(search_path) if search_path is not None else None
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._definitions: dict[str, tuple[str, str]] = {}
        self._schema_ids: dict[tuple[str, str, bytes], int] = {}
        self._start_time_ns: Optional[int] = None
        self._end_time_ns: Optional[int] = None
        self._closed = False
        self._file = _WriteThroughFile(self.path, overwrite)
        try:
            self._writer = Writer(
                self._file, chunk_size=chunk_size, compression=_COMPRESSIONS[compression],
                index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                use_chunking=True, use_statistics=True, use_summary_offsets=True,
                enable_crcs=chunk_crc)
            self._writer.start(profile='ros2', library=f'ismc_controller ({LIBRARY_IDENTIFIER})')
            self._append = _MessageAppender(self._writer, chunk_size).add
            self._write_rosbag2_record()
            self._position = self._file.tell()
        except BaseException:
            self._closed = True
            self._file.close()
            raise

    # ----------------------------------------------------------------------------- topics
    def add_topic(
            self, name: str, type_name: str, qos_profiles: Sequence[QosProfile], *,
            definition: Optional[str] = None, type_hash: Optional[str] = None) -> None:
        """
        Register a topic: its type's Schema (once per type) and its Channel.

        Adding a topic again with the same type does nothing (rosbag2 warns and returns).

        :param name: the topic name, e.g. ``'/odom'``.
        :param type_name: ``pkg/msg/Type``.
        :param qos_profiles: the QoS offered by the topic's publishers.
        :param definition: the ``ros2msg`` schema text; default: built from the installed
            ``.msg`` files (:func:`ismc_controller.bag.schema.message_definition`).
        :param type_hash: the ``RIHS01_...`` hash; default: read from the installed ``.json``.
        :raises ValueError: if the topic exists with another type, or the writer is closed.
        :raises LookupError: if the interface files cannot be found.
        """
        with self._lock:
            self._check_open()
            if self._existing_topic(name, type_name):
                return
            if definition is None or type_hash is None:
                if type_name not in self._definitions:
                    self._definitions[type_name] = (
                        message_definition(type_name, self._search_path),
                        lookup_type_hash(type_name, self._search_path))
                found_definition, found_hash = self._definitions[type_name]
                definition = found_definition if definition is None else definition
                type_hash = found_hash if type_hash is None else type_hash
            profiles = list(qos_profiles)
            self._register(
                name, type_name, 'ros2msg', definition.encode('utf-8'),
                {'offered_qos_profiles': to_offered_qos_yaml(profiles),
                 'topic_type_hash': type_hash},
                [p.to_dict() for p in profiles], type_hash)

    def add_channel(
            self, name: str, type_name: str, *, schema_encoding: str, schema_data: bytes,
            metadata: Mapping[str, str]) -> None:
        """
        Register a topic from records of an existing bag, verbatim (used by recovery).

        :param name: the topic name.
        :param type_name: the schema name, ``pkg/msg/Type``.
        :param schema_encoding: the schema encoding (``'ros2msg'``); ``''`` for no schema.
        :param schema_data: the schema bytes.
        :param metadata: the channel metadata, copied as is; its ``offered_qos_profiles`` and
            ``topic_type_hash`` also feed the bag metadata when they parse.
        :raises ValueError: if the topic exists with another type, or the writer is closed.
        """
        with self._lock:
            self._check_open()
            if self._existing_topic(name, type_name):
                return
            try:
                qos = [p.to_dict() for p in
                       from_offered_qos_yaml(metadata.get('offered_qos_profiles', ''))]
            except ValueError:
                qos = []
            self._register(name, type_name, schema_encoding, bytes(schema_data),
                           dict(metadata), qos, metadata.get('topic_type_hash', ''))

    def _existing_topic(self, name: str, type_name: str) -> bool:
        topic = self._topics.get(name)
        if topic is None:
            return False
        if topic.type_name != type_name:
            raise ValueError(
                f'topic {name!r} is already registered with type {topic.type_name!r}, '
                f'not {type_name!r}')
        return True

    def _register(self, name: str, type_name: str, schema_encoding: str, schema_data: bytes,
                  channel_metadata: dict[str, str], qos: list, type_hash: str) -> None:
        if schema_encoding:
            key = (type_name, schema_encoding, schema_data)
            if key not in self._schema_ids:
                self._schema_ids[key] = self._writer.register_schema(
                    name=type_name, encoding=schema_encoding, data=schema_data)
            schema_id = self._schema_ids[key]
        else:
            schema_id = 0
        channel_id = self._writer.register_channel(
            topic=name, message_encoding='cdr', schema_id=schema_id,
            metadata=channel_metadata)
        self._topics[name] = _Topic(type_name, channel_id, qos, type_hash)
        self._note_chunks_written()

    # --------------------------------------------------------------------------- messages
    def write(self, topic: str, cdr_bytes: Union[bytes, bytearray, memoryview],
              log_time_ns: int, publish_time_ns: int, *, sequence: int = 0) -> None:
        """
        Append one serialized message.

        :param topic: a topic added before.
        :param cdr_bytes: the CDR serialization (``rclpy.serialization.serialize_message``).
        :param log_time_ns: receive time [ns] (playback is scheduled on it).
        :param publish_time_ns: the sender's time stamp [ns].
        :param sequence: the MCAP sequence number (rosbag2 writes 0).
        :raises KeyError: if the topic was not added.
        :raises ValueError: if a time is not an integer in [0, 2**64), or the writer is closed.
        """
        if not (type(log_time_ns) is int and type(publish_time_ns) is int  # noqa: E721
                and type(sequence) is int and 0 <= log_time_ns < _UINT64_LIMIT  # noqa: E721
                and 0 <= publish_time_ns < _UINT64_LIMIT and 0 <= sequence < _UINT64_LIMIT):
            for label, value in (('log_time_ns', log_time_ns),
                                 ('publish_time_ns', publish_time_ns), ('sequence', sequence)):
                if isinstance(value, bool) or not isinstance(value, int) \
                        or not 0 <= value < _UINT64_LIMIT:
                    raise ValueError(f'{label}={value!r} must be an integer in [0, 2**64)')
        with self._lock:
            self._check_open()
            entry = self._topics.get(topic)
            if entry is None:
                raise KeyError(f'topic {topic!r} was not added to {self.path}')
            data = cdr_bytes if type(cdr_bytes) is bytes else bytes(cdr_bytes)  # noqa: E721
            wrote_chunk = self._append(entry.channel_id, log_time_ns, data, publish_time_ns,
                                       sequence)
            entry.message_count += 1
            if self._start_time_ns is None or log_time_ns < self._start_time_ns:
                self._start_time_ns = log_time_ns
            if self._end_time_ns is None or log_time_ns > self._end_time_ns:
                self._end_time_ns = log_time_ns
            if wrote_chunk:
                self._note_chunks_written()

    def _note_chunks_written(self) -> None:
        # add_message/register_* write to the stream only when they complete a chunk, and a
        # completed chunk holds every message added so far.
        position = self._file.tell()
        if position != self._position:
            self._position = position
            for entry in self._topics.values():
                entry.on_disk = entry.message_count

    # --------------------------------------------------------------------------- metadata
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """
        Write an MCAP metadata record now (e.g. the run context under ``'ismc_run'``).

        :param name: the record name; ``'rosbag2'`` is reserved for the writer.
        :param data: string keys and values.
        :raises ValueError: on the reserved name, a non-string pair, or a closed writer.
        """
        if name == ROSBAG2_METADATA_NAME:
            raise ValueError("the metadata name 'rosbag2' is written by BagWriter itself")
        bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise ValueError(f'metadata {name!r}: keys and values must be str (bad: {bad})')
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, dict(data))
            self._position = self._file.tell()

    def update_custom_data(self, data: Mapping[str, str]) -> None:
        """
        Add string pairs to the ``custom_data`` of the bag metadata written at close.

        :param data: string keys and values.
        """
        with self._lock:
            self._custom_data.update({str(k): str(v) for k, v in data.items()})

    def bag_metadata(self) -> dict[str, Any]:
        """
        Build the bag metadata as it stands (what :meth:`close` writes into the file).

        :return: the mapping of :func:`rosbag2_metadata`.
        """
        with self._lock:
            topics = [
                {'name': name, 'type': t.type_name, 'offered_qos_profiles': t.qos,
                 'type_description_hash': t.type_hash, 'message_count': t.message_count}
                for name, t in self._topics.items()
            ]
            return rosbag2_metadata(
                file_name=self.path.name, topics=topics, start_time_ns=self._start_time_ns,
                end_time_ns=self._end_time_ns, custom_data=self._custom_data,
                ros_distro=self.ros_distro)

    def _write_rosbag2_record(self) -> None:
        metadata = self.bag_metadata()
        self._writer.add_metadata(
            ROSBAG2_METADATA_NAME, {'serialized_metadata': dump_rosbag2_metadata(metadata)})

    # ------------------------------------------------------------------------ persistence
    def flush(self, fsync: bool = False) -> None:
        """
        Complete the open chunk now and hand it to the OS, so a kill loses nothing before it.

        Uses mcap-python's public ``Writer.flush`` (it writes nothing when the open chunk has
        no messages).  Frequent flushes make smaller chunks (worse compression).

        :param fsync: also ``os.fsync`` the file (survives power loss, costs milliseconds).
        :raises ValueError: if the writer is closed.
        """
        with self._lock:
            self._check_open()
            self._writer.flush()
            self._note_chunks_written()
            if fsync:
                os.fsync(self._file.fileno())

    def close(self) -> None:
        """
        Finish the file: last chunk, final ``rosbag2`` record, summary and footer.

        Calling it again does nothing.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.flush()
                self._note_chunks_written()
                self._write_rosbag2_record()
                self._writer.finish()
            finally:
                self._file.close()

    @property
    def closed(self) -> bool:
        """:return: whether :meth:`close` was called."""
        return self._closed

    def message_counts(self) -> dict[str, int]:
        """
        Count the messages written so far, per topic.

        :return: ``{topic: count}`` in the order the topics were added.
        """
        with self._lock:
            return {name: t.message_count for name, t in self._topics.items()}

    def messages_on_disk(self) -> dict[str, int]:
        """
        Count the messages in completed chunks, i.e. those a SIGKILL now would not lose.

        :return: ``{topic: count}`` in the order the topics were added.
        """
        with self._lock:
            return {name: t.on_disk for name, t in self._topics.items()}

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'BagWriter for {self.path} is closed')

    def __enter__(self) -> 'BagWriter':
        """:return: the writer itself."""
        return self

    def __exit__(self, *exc_info: Any) -> None:
        """Close the writer, also when the block raised."""
        self.close()
