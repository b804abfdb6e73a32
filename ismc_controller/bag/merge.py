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
Merge several MCAP bags into one: the nodes' own bags of a run into the run's bag.

``ismc_run --record-in-nodes`` has each node write what it publishes to its own file
(:mod:`ismc_controller.ros.own_bag`); :func:`merge_bags` makes the one bag a recorder would
have written from them:

* **Channels**: one per topic, with the first source's schema and channel metadata
  (``offered_qos_profiles``, ``topic_type_hash``) verbatim; a topic several sources publish
  (``/diagnostics``) is one channel.  The same topic with two types is an error.  Channels
  come in ``topic_order`` first (the recorder's order), then as found.
* **Messages**: every message of every source, in log-time order (a k-way merge of the
  sources as the mcap reader yields them; a tie goes to the earlier source).  Times, bytes
  and sequence numbers are copied as they are.
* **Metadata**: the records given (the run's ``ismc_run`` record, a fleet's), then the
  sources' own records are not copied (they say which node wrote them, not what ran).
* **Unfinished sources** (a node killed with SIGKILL): recovered first
  (:func:`ismc_controller.bag.recover.recover`: every complete chunk), and said in the
  report; a missing source is reported too.  Nothing that is on disk is lost.
"""

from __future__ import annotations

import dataclasses
import heapq
import os
from pathlib import Path
import tempfile
from typing import Dict, List, Mapping, Sequence, Tuple, Union

from mcap.reader import make_reader, NonSeekingReader

from .reader import BagError
from .recover import recover
from .writer import BagWriter

PathLike = Union[str, os.PathLike]


@dataclasses.dataclass
class MergeReport:
    """
    What :func:`merge_bags` did.

    :ivar output: the merged bag.
    :ivar counts: messages per topic in the merged bag.
    :ivar sources: messages taken from each source (path → count).
    :ivar recovered: sources that were unfinished, with what recovery kept (path → summary).
    :ivar missing: sources that did not exist.
    """

    output: str
    counts: Dict[str, int] = dataclasses.field(default_factory=dict)
    sources: Dict[str, int] = dataclasses.field(default_factory=dict)
    recovered: Dict[str, str] = dataclasses.field(default_factory=dict)
    missing: List[str] = dataclasses.field(default_factory=list)

    def notes(self) -> List[str]:
        """Return one line for each source that was not a finished file."""
        lines = [f'{path}: missing (nothing recorded from it)' for path in self.missing]
        lines += [f'{path}: unfinished, recovered {self.sources.get(path, 0)} messages '
                  '(its last chunk may be lost)' for path in self.recovered]
        return lines


def finished(path: PathLike) -> bool:
    """Tell whether ``path`` is a finished MCAP file (its footer and summary readable)."""
    try:
        with open(path, 'rb') as handle:
            return make_reader(handle).get_summary() is not None
    except Exception:  # noqa: BLE001 - any failure to read the end means unfinished
        return False


def merge_bags(sources: Sequence[PathLike], output: PathLike, *,
               metadata: Sequence[Tuple[str, Mapping[str, str]]] = (),
               topic_order: Sequence[str] = (), compression: str = 'zstd',
               overwrite: bool = False) -> MergeReport:
    """
    Merge ``sources`` into the bag ``output`` (see the module docstring).

    :param sources: the ``.mcap`` files to merge.
    :param output: the merged ``.mcap`` file.
    :param metadata: (name, string pairs) records to write into the merged bag.
    :param topic_order: topics whose channels come first, in this order.
    :param compression: chunk compression of the merged bag.
    :param overwrite: replace an existing ``output``.
    :return: the report.
    :raises BagError: if a source is not MCAP at all, or two sources disagree on a type.
    :raises FileExistsError: if ``output`` exists and ``overwrite`` is false.
    """
    report = MergeReport(output=str(output))
    with tempfile.TemporaryDirectory(prefix='ismc_merge_') as scratch:
        readable: List[Tuple[str, Path]] = []
        for index, source in enumerate(sources):
            path = Path(source)
            if not path.exists():
                report.missing.append(str(path))
                continue
            if not finished(path):
                repaired = Path(scratch) / f'{index}.mcap'
                report.recovered[str(path)] = recover(path, repaired).summary()
                readable.append((str(path), repaired))
            else:
                readable.append((str(path), path))
        handles = [open(path, 'rb') for _, path in readable]
        try:
            _merge(report, [name for name, _ in readable], handles, output, metadata,
                   topic_order, compression, overwrite)
        finally:
            for handle in handles:
                handle.close()
    return report


def _channels(names, handles) -> Dict[str, tuple]:
    """Return topic → (schema, channel) of the first source that has it, in order found."""
    found: Dict[str, tuple] = {}
    for name, handle in zip(names, handles):
        summary = make_reader(handle).get_summary()
        handle.seek(0)
        for channel in sorted(summary.channels.values(), key=lambda c: c.id):
            schema = summary.schemas.get(channel.schema_id)
            known = found.get(channel.topic)
            if known is None:
                found[channel.topic] = (schema, channel)
            elif (known[0].name if known[0] else '') != (schema.name if schema else ''):
                raise BagError(name, f'has {channel.topic} as {schema.name if schema else "?"}, '
                               f'another source as {known[0].name if known[0] else "?"}')
    return found


def _merge(report, names, handles, output, metadata, topic_order, compression,
           overwrite) -> None:
    channels = _channels(names, handles)
    ordered = [t for t in topic_order if t in channels] + \
        [t for t in channels if t not in topic_order]

    def stream(source: int, handle):
        reader = NonSeekingReader(handle, validate_crcs=True)
        for position, (_, channel, message) in enumerate(reader.iter_messages()):
            yield message.log_time, source, position, channel.topic, message

    with BagWriter(output, compression=compression, overwrite=overwrite) as writer:
        for name, data in metadata:
            writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        for topic in ordered:
            schema, channel = channels[topic]
            writer.add_channel(topic, schema.name if schema else '',
                               schema_encoding=schema.encoding if schema else '',
                               schema_data=schema.data if schema else b'',
                               metadata=channel.metadata)
            report.counts[topic] = 0
        taken: List[int] = [0] * len(handles)
        for _, source, _, topic, message in heapq.merge(
                *(stream(k, handle) for k, handle in enumerate(handles))):
            writer.write(topic, message.data, message.log_time, message.publish_time,
                         sequence=message.sequence)
            report.counts[topic] += 1
            taken[source] += 1
    for name, count in zip(names, taken):
        report.sources[name] = count
