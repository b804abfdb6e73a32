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
Read rosbag2-compatible MCAP files without ROS, failing with one clear line.

:func:`open_bag` checks the file before anything is read from it:

1. it exists and starts with the MCAP magic;
2. it *ends* with the magic, preceded by a Footer record (opcode 0x02, 20 bytes).  A file
   that does not is unfinished (recorder killed, disk full): the error says so and points to
   :func:`ismc_controller.bag.recover.recover`, like ``ros2 bag play`` that refuses it too;
3. the summary CRC matches when the footer carries one;
4. the Header profile is ``ros2``.

Then messages come in log-time order (``mcap.reader.make_reader``, chunk CRCs validated),
decoded by ``mcap_ros2.decoder.DecoderFactory`` (``cdr`` messages with ``ros2msg``
schemas) or raw.  Every failure of the libraries — a truncated or corrupt record, a chunk
CRC mismatch, an undecodable message, an unsupported schema encoding, bad QoS YAML — is
raised as :class:`BagError`, whose message is one line naming the file and, where known, the
topic and the byte offset.  Caller errors (asking for a topic the bag lacks) are
:class:`BagError` too, since the caller cannot tell them from a damaged bag.

Decoded values follow mcap_ros2: ``byte`` and ``uint8`` fields read as int (arrays as
``bytes``), ``char`` as int8.
"""

import os
from pathlib import Path
import struct
from typing import Any, Iterable, Iterator, NamedTuple, Optional, Union
import zlib

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader, McapReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import get_chunk_data_stream, StreamReader
from mcap_ros2.decoder import DecoderFactory
import yaml

from . import validation
from .columns import LAYOUTS
from .qos import from_offered_qos_yaml, QosProfile
from .schema import InterfaceNotFoundError, type_hash

#: The eight bytes that open and close every MCAP file.
MCAP_MAGIC = b'\x89MCAP0\r\n'

#: Footer record size: opcode (1) + length (8) + summary_start (8) + summary_offset_start
#: (8) + summary_crc (4).
FOOTER_RECORD_SIZE = 29


class BagError(Exception):
    """A bag cannot be read; the message is one line: file, what, and where."""

    def __init__(self, path: Union[str, os.PathLike], what: str, *,
                 offset: Optional[int] = None, topic: Optional[str] = None) -> None:
        """
        Build the message ``<path>: [topic <t>: ]<what>[ (at byte <offset>)]``.

        :param path: the bag file.
        :param what: what is wrong (newlines are folded).
        :param offset: the byte offset of the bad record, if known.
        :param topic: the topic concerned, if any.
        """
        self.path = str(path)
        self.what = ' '.join(str(what).split())
        self.offset = offset
        self.topic = topic
        message = f'{self.path}: '
        if topic is not None:
            message += f'topic {topic}: '
        message += self.what
        if offset is not None:
            message += f' (at byte {offset})'
        super().__init__(message)


class TopicInfo(NamedTuple):
    """One topic of a bag."""

    name: str
    type_name: str
    message_count: int
    qos_profiles: tuple[QosProfile, ...]
    type_hash: str
    message_encoding: str
    schema_encoding: str


class BagMessage(NamedTuple):
    """One message: ``message`` is the decoded object, or the CDR bytes when not decoding."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    message: Any


def _describe(error: BaseException) -> str:
    text = str(error) or ''
    return f'{type(error).__name__}: {text}' if text else type(error).__name__


def storage_file(path: Union[str, os.PathLike]) -> Path:
    """
    Return the ``.mcap`` file of a bag given as the file or as its directory.

    A bag directory is what ``ros2 bag record -s mcap -o DIR`` (and ``ismc_record -o DIR``)
    makes: ``metadata.yaml`` and the storage file.  Its file is the one that
    ``metadata.yaml`` names in ``relative_file_paths``, or, without a readable
    ``metadata.yaml`` (a recorder killed before it wrote it), the one ``.mcap`` file there.

    :param path: a ``.mcap`` file or a bag directory.
    :return: the ``.mcap`` file (a file path is returned as it is).
    :raises BagError: if a directory names or holds no ``.mcap``, or more than one (split
        bags are not supported).
    """
    path = Path(path)
    if not path.is_dir():
        return path
    metadata = path / 'metadata.yaml'
    named: list[str] = []
    if metadata.is_file():
        try:
            data = yaml.safe_load(metadata.read_text(encoding='utf-8'))
            named = list(data['rosbag2_bagfile_information']['relative_file_paths'])
        except (OSError, yaml.YAMLError, KeyError, TypeError) as error:
            raise BagError(metadata, f'unreadable bag metadata: {_describe(error)}') from error
        if len(named) == 1:
            return path / named[0]
        raise BagError(path, f'metadata.yaml names {len(named)} storage files, expected '
                       'exactly one (split bags are not supported)')
    candidates = sorted(path.glob('*.mcap'))
    if len(candidates) != 1:
        raise BagError(path, f'bag directory holds {len(candidates)} .mcap files, '
                       'expected exactly one (split bags are not supported)')
    return candidates[0]


class BagContents:
    """
    An open, checked bag file; a context manager.  Create it with :func:`open_bag`.

    :ivar path: the file.
    :ivar profile: the MCAP header profile (``ros2``).
    :ivar library: the MCAP header library string of the writer.
    :ivar file_size: the file size [bytes].
    :ivar message_count: messages in the bag, all topics.
    :ivar start_time_ns: smallest log time [ns] (0 without messages).
    :ivar end_time_ns: largest log time [ns] (0 without messages).
    """

    def __init__(self, path: Union[str, os.PathLike]) -> None:
        """
        Open and check the file (see the module docstring).

        :param path: the ``.mcap`` file, or a bag directory holding exactly one.
        :raises BagError: if the file is missing, unfinished, corrupt or not ``ros2``.
        """
        self.path = Path(path)
        self.file_size = 0
        self.path = storage_file(self.path)
        try:
            self._file = open(self.path, 'rb')
        except OSError as error:
            raise BagError(path, f'cannot open: {error.strerror or error}') from error
        try:
            self._check_framing()
            self._reader: McapReader = make_reader(self._file, validate_crcs=True)
            header = self._reader.get_header()
            self.profile = header.profile
            self.library = header.library
            if header.profile != 'ros2':
                raise BagError(self.path, f"MCAP profile is {header.profile!r}, not 'ros2'",
                               offset=8)
            self._load_summary()
            self._topics = self._build_topics()
        except BagError:
            self._file.close()
            raise
        except Exception as error:
            self._file.close()
            raise BagError(self.path, f'cannot read the file structure: {_describe(error)}') \
                from error
        self._decoder_factory = DecoderFactory()
        self._decoders: dict[int, Any] = {}
        self._sizers: Optional[dict[int, validation.MessageSizer]] = None
        #: Remarks on a readable bag (log times that run backwards, a type hash that could
        #: not be compared); filled by :meth:`check_readable`.
        self.warnings: list[str] = []

    # ---------------------------------------------------------------------------- checks
    def _check_framing(self) -> None:
        size = os.fstat(self._file.fileno()).st_size
        self.file_size = size
        head = self._file.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise BagError(self.path, 'not an MCAP file (no MCAP magic at the start)', offset=0)
        if size < 2 * len(MCAP_MAGIC) + FOOTER_RECORD_SIZE:
            raise BagError(self.path, f'truncated: only {size} bytes, no footer; the writer '
                           'did not finish the file (use ismc_controller.bag.recover)',
                           offset=size)
        self._file.seek(size - len(MCAP_MAGIC))
        if self._file.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(self.path, 'truncated or unfinished: no closing MCAP magic, so no '
                           'summary or footer (recorder killed?); use '
                           'ismc_controller.bag.recover to write a finished copy', offset=size)
        footer_offset = size - len(MCAP_MAGIC) - FOOTER_RECORD_SIZE
        self._file.seek(footer_offset)
        footer = self._file.read(FOOTER_RECORD_SIZE)
        opcode, length, summary_start, _, summary_crc = struct.unpack('<BQQQI', footer)
        if opcode != Opcode.FOOTER or length != FOOTER_RECORD_SIZE - 9:
            raise BagError(self.path, 'no valid footer before the closing magic',
                           offset=footer_offset)
        if summary_start != 0 and not len(MCAP_MAGIC) < summary_start <= footer_offset:
            raise BagError(self.path, f'footer points to a summary at byte {summary_start}, '
                           'outside the file', offset=footer_offset)
        if summary_crc != 0 and summary_start != 0:
            self._file.seek(summary_start)
            covered = self._file.read(size - len(MCAP_MAGIC) - 4 - summary_start)
            if zlib.crc32(covered) != summary_crc:
                raise BagError(self.path, 'summary section CRC mismatch (corrupt summary)',
                               offset=summary_start)
        self._file.seek(0)

    def _load_summary(self) -> None:
        summary = self._reader.get_summary()
        self._metadata_offsets: list[tuple[str, Optional[int]]] = []
        self._scanned_metadata: Optional[list[Metadata]] = None
        if summary is not None and summary.statistics is not None:
            self._schemas = dict(summary.schemas)
            self._channels = dict(summary.channels)
            statistics = summary.statistics
            self._counts = dict(statistics.channel_message_counts)
            self.message_count = statistics.message_count
            self.start_time_ns = statistics.message_start_time
            self.end_time_ns = statistics.message_end_time
            self._chunk_offsets = [c.chunk_start_offset for c in summary.chunk_indexes]
            self._metadata_offsets = [(m.name, m.offset) for m in summary.metadata_indexes]
            self._check_chunk_framing(summary.chunk_indexes)
            return
        self._scan_without_summary()

    def _check_chunk_framing(self, chunk_indexes) -> None:
        # Readers seek to a chunk by its index and never read the chunk record's own length,
        # so a damaged length (up to 2^63) would pass unseen while --recover, which walks the
        # framing, stops there: check that each record says what its index says (9 bytes a
        # chunk, no allocation).
        for index in chunk_indexes:
            offset = index.chunk_start_offset
            if not len(MCAP_MAGIC) <= offset <= self.file_size - 9:
                raise BagError(self.path, 'chunk index points outside the file',
                               offset=offset)
            self._file.seek(offset)
            opcode, length = struct.unpack('<BQ', self._file.read(9))
            if opcode != Opcode.CHUNK or length + 9 != index.chunk_length:
                raise BagError(self.path, f'chunk record at byte {offset} (opcode 0x{opcode:02x}, '
                               f'{length} bytes) differs from its index ({index.chunk_length} '
                               'bytes)', offset=offset)
        self._file.seek(0)

    def _scan_without_summary(self) -> None:
        # A finished file without summary or statistics: count by reading it through, as
        # rosbag2 does (ReadSummaryMethod::AllowFallbackScan).
        self._schemas, self._channels, self._counts = {}, {}, {}
        self._chunk_offsets = []
        self._scanned_metadata = []
        times = []
        self._file.seek(0)
        for record in StreamReader(self._file, validate_crcs=True).records:
            if isinstance(record, Schema):
                self._schemas[record.id] = record
            elif isinstance(record, Channel):
                self._channels[record.id] = record
            elif isinstance(record, Metadata):
                self._scanned_metadata.append(record)
                self._metadata_offsets.append((record.name, None))
            elif isinstance(record, Message):
                self._counts[record.channel_id] = self._counts.get(record.channel_id, 0) + 1
                times.append(record.log_time)
        self.message_count = sum(self._counts.values())
        self.start_time_ns = min(times) if times else 0
        self.end_time_ns = max(times) if times else 0
        self._file.seek(0)

    def _build_topics(self) -> dict[str, TopicInfo]:
        topics: dict[str, TopicInfo] = {}
        for channel_id, channel in sorted(self._channels.items()):
            schema = self._schemas.get(channel.schema_id)
            try:
                qos = tuple(from_offered_qos_yaml(
                    channel.metadata.get('offered_qos_profiles', '')))
            except ValueError as error:
                raise BagError(self.path, f'offered_qos_profiles: {error}',
                               topic=channel.topic) from error
            topics[channel.topic] = TopicInfo(
                name=channel.topic,
                type_name=schema.name if schema is not None else '',
                message_count=int(self._counts.get(channel_id, 0)),
                qos_profiles=qos,
                type_hash=channel.metadata.get('topic_type_hash', ''),
                message_encoding=channel.message_encoding,
                schema_encoding=schema.encoding if schema is not None else '')
        return topics

    # --------------------------------------------------------------------------- queries
    def topics(self) -> dict[str, TopicInfo]:
        """
        Describe each channel of the bag: type, message count, QoS and hash.

        :return: ``{topic: TopicInfo}``, in channel order.
        """
        return dict(self._topics)

    def messages(
            self, topics: Optional[Iterable[str]] = None, *, start_ns: Optional[int] = None,
            end_ns: Optional[int] = None, decode: bool = True) -> Iterator[BagMessage]:
        """
        Iterate over messages in log-time order.

        :param topics: only these topics (all when ``None``).
        :param start_ns: skip messages logged before this time [ns] (inclusive bound).
        :param end_ns: skip messages logged at or after this time [ns] (exclusive bound).
        :param decode: decode the CDR (``True``) or yield the raw bytes (``False``).
        :return: an iterator of :class:`BagMessage`.
        :raises BagError: at the call for an unknown topic or a schema that cannot be
            decoded; during the iteration for a damaged chunk or an undecodable message.
        """
        wanted = None if topics is None else list(topics)
        if wanted is not None:
            missing = [t for t in wanted if t not in self._topics]
            if missing:
                raise BagError(self.path, f'no topic {", ".join(missing)} in the bag '
                               f'(topics: {", ".join(self._topics) or "none"})')
        decoders = self._prepare_decoders(wanted) if decode else {}
        return self._iterate(wanted, start_ns, end_ns, decoders)

    def _prepare_decoders(self, wanted: Optional[list[str]]) -> dict[int, Any]:
        decoders = {}
        for channel_id, channel in self._channels.items():
            if wanted is not None and channel.topic not in wanted:
                continue
            decoders[channel_id] = self._decoder(channel)
        return decoders

    def _decoder(self, channel: Channel) -> Any:
        if channel.id in self._decoders:
            return self._decoders[channel.id]
        schema = self._schemas.get(channel.schema_id)
        encoding = schema.encoding if schema is not None else '(no schema)'
        try:
            decoder = self._decoder_factory.decoder_for(channel.message_encoding, schema)
        except Exception as error:
            raise BagError(self.path, f'schema {schema.name!r} ({encoding}) does not parse: '
                           f'{_describe(error)}', topic=channel.topic) from error
        if decoder is None:
            raise BagError(self.path, f'cannot decode message encoding '
                           f'{channel.message_encoding!r} with schema encoding {encoding!r} '
                           "(supported: 'cdr' with 'ros2msg')", topic=channel.topic)
        self._decoders[channel.id] = decoder
        return decoder

    def _iterate(self, wanted: Optional[list[str]], start_ns: Optional[int],
                 end_ns: Optional[int], decoders: dict[int, Any]) -> Iterator[BagMessage]:
        try:
            iterator = self._reader.iter_messages(
                topics=wanted, log_time_order=True, starting_at=start_ns,
                ending_before=end_ns)
        except Exception as error:
            raise BagError(self.path, f'cannot read messages: {_describe(error)}') from error
        while True:
            try:
                schema, channel, message = next(iterator)
            except StopIteration:
                return
            except Exception as error:
                raise BagError(self.path, f'damaged data: {_describe(error)}',
                               offset=self._locate_bad_chunk()) from error
            type_name = schema.name if schema is not None else ''
            payload: Any = message.data
            decoder = decoders.get(message.channel_id)
            if decoder is not None:
                try:
                    payload = decoder(message.data)
                except Exception as error:
                    raise BagError(
                        self.path, f'message logged at {message.log_time} ns does not decode '
                        f'as {type_name}: {_describe(error)}', topic=channel.topic) from error
            yield BagMessage(channel.topic, type_name, message.log_time, message.publish_time,
                             payload)

    def check_readable(self) -> None:
        """
        Check, once, what the standard readers need of every channel and of the metadata.

        Per channel (:mod:`ismc_controller.bag.validation`): message encoding ``cdr``, a
        ``ros2msg`` schema that is not empty, parses and defines every type it uses, that
        mcap-ros2-support builds a decoder for, whose fields are the fixed layout the column
        reader assumes (for the types of :data:`ismc_controller.bag.columns.LAYOUTS`), and a
        ``topic_type_hash`` (where present) equal to the installed interface's.  Then the
        last ``rosbag2`` metadata record, if any, must hold every key rosbag2 reads.
        ``raw_by_topic(check=True)`` calls it and then checks the per-message sizes.

        :raises BagError: naming the channel (or record) and what is wrong.
        """
        if self._sizers is not None:
            return
        sizers: dict[int, validation.MessageSizer] = {}
        installed: dict[str, Optional[str]] = {}
        for channel_id, channel in sorted(self._channels.items()):
            sizers[channel_id] = self._check_channel(channel, installed)
        self._check_rosbag2_record()
        self._sizers = sizers

    def _check_channel(self, channel: Channel,
                       installed: dict[str, Optional[str]]) -> validation.MessageSizer:
        where = f'channel {channel.id}'

        def refuse(what: str) -> BagError:
            return BagError(self.path, f'{where}: {what}', topic=channel.topic)
        if channel.message_encoding != validation.MESSAGE_ENCODING:
            raise refuse(f'message encoding {channel.message_encoding!r}, not '
                         f'{validation.MESSAGE_ENCODING!r} (rosbag2 records CDR; other readers '
                         f'would read these payloads as {channel.message_encoding!r})')
        schema = self._schemas.get(channel.schema_id)
        if schema is None:
            raise refuse(f'schema id {channel.schema_id} is not in the file (no schema: '
                         'nothing to decode with)')
        if schema.encoding != validation.SCHEMA_ENCODING:
            raise refuse(f'schema {schema.name!r} has encoding {schema.encoding!r}, not '
                         f'{validation.SCHEMA_ENCODING!r} (supported: '
                         f"'{validation.MESSAGE_ENCODING}' with '{validation.SCHEMA_ENCODING}')")
        try:
            text = schema.data.decode('utf-8')
            definitions = validation.parse_definitions(schema.name, text)
        except (UnicodeDecodeError, validation.SchemaProblem) as error:
            raise refuse(str(error)) from error
        root = validation.short_name(schema.name)
        missing = validation.missing_definition(definitions, root)
        if missing is not None:
            raise refuse(f'schema {schema.name!r} uses {missing} but does not define it '
                         '(Foxglove and mcap-ros2-support decode from the schema text alone)')
        layout = LAYOUTS.get(schema.name)
        if layout is not None:
            fields = validation.flatten(definitions, root)
            if fields != layout:
                differ = next((f'{a} against {b}' for a, b in zip(fields, layout) if a != b),
                              f'{len(fields)} fields against {len(layout)}')
                raise refuse(f'schema {schema.name!r} does not define the layout of '
                             f'{schema.name} that the column reader reads ({differ})')
        self._decoder(channel)  # mcap-ros2-support builds its decoder from the same text
        if schema.name not in installed:
            try:
                installed[schema.name] = type_hash(schema.name)
            except (InterfaceNotFoundError, ValueError):
                installed[schema.name] = None
        found = channel.metadata.get('topic_type_hash', '')
        problem = validation.type_hash_problem(found, installed[schema.name])
        if problem is not None:
            raise refuse(problem)
        if found and installed[schema.name] is None:
            self.warnings.append(f'topic {channel.topic}: topic_type_hash not compared: '
                                 f'{schema.name} is not installed')
        return validation.MessageSizer(definitions, root)

    def _check_rosbag2_record(self) -> None:
        names = self.metadata_names()
        if 'rosbag2' not in names:
            return
        problems = validation.rosbag2_metadata_problems(self.rosbag2_metadata())
        if problems:
            raise BagError(self.path, f"metadata record 'rosbag2' (the last of "
                           f"{names.count('rosbag2')}): {problems[0]}; rosbag2 cannot read "
                           'this metadata (ros2 bag play throws)')

    def raw_by_topic(self, *, check: bool = False) -> dict[str, tuple[list[bytes], list[int]]]:
        """
        Read every message once, undecoded, grouped by topic, each topic in log-time order.

        The fast path of the checker: the chunks are read straight from the summary's chunk
        index (decompressed, CRC-checked), their Message records cut out with ``struct`` and
        nothing else built per message; the columns are then read with numpy
        (:mod:`ismc_controller.bag.columns`).  The order within a topic is the order
        :meth:`messages` gives (log time, ties in file order).  A bag without a chunk index
        is read through the ``mcap`` reader instead.

        A topic whose log times run backwards in the file gets a warning (:attr:`warnings`).
        With ``check`` (the checker's way), :meth:`check_readable` first, then each payload's
        size against its schema
        (:meth:`ismc_controller.bag.validation.MessageSizer.first_problem`); without, the
        bytes are given as they are (a tool that reads raw bytes on purpose).

        :param check: refuse what the standard readers cannot read.
        :return: ``{topic: ([cdr bytes, ...], [log_time_ns, ...])}`` for the topics with
            messages, in channel order.
        :raises BagError: on a damaged chunk (with its offset), a channel that the standard
            readers cannot read, or a payload that does not fit its schema (with the topic,
            the message's index in the topic and its log time).
        """
        if check:
            self.check_readable()
        by_channel: dict[int, tuple[list[bytes], list[int]]] = {
            channel_id: ([], []) for channel_id in sorted(self._channels)}
        if self._chunk_offsets and self._scanned_metadata is None:
            self._raw_from_chunks(by_channel)
        else:
            self._raw_from_reader(by_channel)
        result = {}
        for channel_id, (payloads, times) in by_channel.items():
            if not payloads:
                continue
            topic = self._channels[channel_id].topic
            if any(b < a for a, b in zip(times, times[1:])):
                back = next(i for i in range(1, len(times)) if times[i] < times[i - 1])
                self.warnings.append(
                    f'topic {topic}: log times run backwards in the file (message {back} in '
                    f'file order at {times[back]} ns, after {times[back - 1]} ns); read in '
                    'log-time order, as players schedule them')
                order = sorted(range(len(times)), key=times.__getitem__)  # stable
                payloads = [payloads[i] for i in order]
                times = [times[i] for i in order]
            sizer = self._sizers.get(channel_id) if check and self._sizers else None
            bad = sizer.first_problem(payloads) if sizer is not None else None
            if bad is not None:
                index, problem = bad
                type_name = self._topics[topic].type_name
                raise BagError(self.path, f'message {index} logged at {times[index]} ns does '
                               f'not decode as {type_name}: {problem}', topic=topic)
            result[topic] = (payloads, times)
        return result

    def _raw_from_reader(self, by_channel) -> None:
        try:
            for _, _, message in self._reader.iter_messages(log_time_order=True):
                entry = by_channel.setdefault(message.channel_id, ([], []))
                entry[0].append(message.data)
                entry[1].append(message.log_time)
        except Exception as error:
            raise BagError(self.path, f'damaged data: {_describe(error)}',
                           offset=self._locate_bad_chunk()) from error

    def _raw_from_chunks(self, by_channel) -> None:
        unpack = struct.Struct('<BQ').unpack_from
        message_header = struct.Struct('<HIQQ').unpack_from
        message_opcode = int(Opcode.MESSAGE)
        for offset in sorted(self._chunk_offsets):
            try:
                self._file.seek(offset)
                if self._file.read(1) != bytes([Opcode.CHUNK]):
                    raise ValueError('no chunk record at the indexed offset')
                self._file.seek(offset + 9)
                chunk = Chunk.read(ReadDataStream(self._file))
                stream, size = get_chunk_data_stream(chunk, validate_crc=True)
                data = stream.read(size)
            except Exception as error:
                raise BagError(self.path, f'damaged data: {_describe(error)}',
                               offset=offset) from error
            position = 0
            try:
                while position < size:
                    opcode, length = unpack(data, position)
                    start = position + 9
                    position = start + length
                    if opcode != message_opcode:
                        continue
                    channel_id, _, log_time, _ = message_header(data, start)
                    entry = by_channel.get(channel_id)
                    if entry is None:
                        entry = by_channel[channel_id] = ([], [])
                    entry[0].append(data[start + 22:position])
                    entry[1].append(log_time)
            except struct.error as error:
                raise BagError(self.path, f'damaged data: a record overruns its chunk '
                               f'({error})', offset=offset) from error
            if position != size:
                raise BagError(self.path, 'damaged data: a record overruns its chunk',
                               offset=offset)

    def decoder(self, topic: str) -> Any:
        """
        Return a function that decodes one message of ``topic`` (mcap-ros2-support).

        :raises BagError: for an unknown topic or a schema that cannot be decoded; the
            function raises BagError for bytes that do not decode.
        """
        channel = next((c for c in self._channels.values() if c.topic == topic), None)
        if channel is None:
            raise BagError(self.path, f'no topic {topic} in the bag')
        decode = self._decoder(channel)

        def checked(data: bytes) -> Any:
            try:
                return decode(data)
            except Exception as error:
                raise BagError(self.path, f'a message does not decode: {_describe(error)}',
                               topic=topic) from error
        return checked

    def _locate_bad_chunk(self) -> Optional[int]:
        # The mcap reader does not say which chunk failed; find the first one that does not
        # read, decompress and pass its CRC.
        for offset in self._chunk_offsets:
            try:
                self._file.seek(offset)
                if self._file.read(1) != bytes([Opcode.CHUNK]):
                    return offset
                self._file.seek(offset + 9)
                chunk = Chunk.read(ReadDataStream(self._file))
                get_chunk_data_stream(chunk, validate_crc=True)
            except Exception:
                return offset
        return None

    def metadata_names(self) -> list[str]:
        """
        List the names of the metadata records, in file order (repeats included).

        :return: e.g. ``['rosbag2', 'ismc_run', 'rosbag2']``.
        """
        return [name for name, _ in self._metadata_offsets]

    def metadata(self, name: str) -> dict[str, str]:
        """
        Read the last metadata record with this name (rosbag2's rule for ``rosbag2``).

        :param name: the record name, e.g. ``'ismc_run'``.
        :return: its key/value pairs.
        :raises KeyError: if the bag has no such record.
        :raises BagError: if the record cannot be read.
        """
        if name not in self.metadata_names():
            raise KeyError(f'{self.path}: no metadata record named {name!r} '
                           f'(present: {sorted(set(self.metadata_names()))})')
        if self._scanned_metadata is not None:
            records = [m for m in self._scanned_metadata if m.name == name]
            return dict(records[-1].metadata)
        offset = [o for n, o in self._metadata_offsets if n == name][-1]
        try:
            self._file.seek(offset)
            record = next(StreamReader(self._file, skip_magic=True).records)
        except Exception as error:
            raise BagError(self.path, f'metadata record {name!r} unreadable: '
                           f'{_describe(error)}', offset=offset) from error
        if not isinstance(record, Metadata) or record.name != name:
            raise BagError(self.path, f'metadata index for {name!r} points to another record',
                           offset=offset)
        return dict(record.metadata)

    def rosbag2_metadata(self) -> dict[str, Any]:
        """
        Parse the ``serialized_metadata`` of the last ``rosbag2`` record.

        :return: the bag metadata mapping (``version``, ``topics_with_message_count``, ...).
        :raises KeyError: if the bag has no ``rosbag2`` record.
        :raises BagError: if the record or its YAML is unreadable.
        """
        record = self.metadata('rosbag2')
        try:
            # libyaml when there is one: the record lists every topic's QoS, and the pure
            # Python parser takes ~70 ms on a 13-topic bag (the checker reads it every time).
            data = yaml.load(record['serialized_metadata'],
                             Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
        except (KeyError, yaml.YAMLError) as error:
            raise BagError(self.path, f'rosbag2 metadata unreadable: {_describe(error)}') \
                from error
        if not isinstance(data, dict):
            raise BagError(self.path, 'rosbag2 serialized_metadata is not a YAML mapping')
        return data

    # ---------------------------------------------------------------------------- closing
    def close(self) -> None:
        """Close the file (again: nothing)."""
        self._file.close()

    def __enter__(self) -> 'BagContents':
        """:return: the bag itself."""
        return self

    def __exit__(self, *exc_info: Any) -> None:
        """Close the file."""
        self.close()


def open_bag(path: Union[str, os.PathLike]) -> BagContents:
    """
    Open and check a rosbag2 ``.mcap`` file.

    :param path: the file, or a bag directory holding exactly one ``.mcap``.
    :return: the open bag (close it, or use it in a ``with`` block).
    :raises BagError: if the file is missing, unfinished, corrupt or not a ``ros2`` MCAP.
    """
    return BagContents(path)


def read_topics(path: Union[str, os.PathLike],
                topics: Iterable[str]) -> dict[str, list[tuple[int, Any]]]:
    """
    Read the decoded messages of some topics, in log-time order.

    :param path: the ``.mcap`` file.
    :param topics: the topics to read; every one must be in the bag.
    :return: ``{topic: [(log_time_ns, message), ...]}`` with a key for every topic asked.
    :raises BagError: on any failure (missing topic included).
    """
    wanted = list(dict.fromkeys(topics))
    result: dict[str, list[tuple[int, Any]]] = {t: [] for t in wanted}
    with open_bag(path) as bag:
        for item in bag.messages(wanted):
            result[item.topic].append((item.log_time_ns, item.message))
    return result


__all__ = ['BagContents', 'BagError', 'BagMessage', 'MCAP_MAGIC', 'TopicInfo', 'open_bag',
           'read_topics']
