"""Reading a rosbag2 bag directory (MCAP storage): `BagSource`, the reader everyone uses, and
the helpers on rosbags' Reader (`open_bag`, `iter_raw`) and on a source (`iter_batches`).

A closed bag is read through its index: by chunks (mcap_chunks, every chunk's CRC checked, a
damaged one skipped) where its files allow it, else through rosbags' messages. Truncated
recordings: rosbags writes chunked MCAP (schemas and channels in the first chunk) and the
summary, footer and metadata.yaml only on close. A recorder killed with SIGKILL leaves an
.mcap of whole chunks (plus maybe half a chunk) without footer and no metadata.yaml:
everything up to the last whole chunk is recovered by streaming the file record by record
(mcap's record parsers, each chunk's CRC checked); the messages of the unfinished chunk are
lost. A bag whose summary fails its CRC is streamed the same way.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
from mcap.exceptions import InvalidMagic, McapError
from mcap.records import Channel, Message
from mcap.summary import Summary
from rosbags.rosbag2 import Reader, ReaderError

from labtwin.bag_batches import MessageBatch, grouped
from labtwin.bag_types import BagError, typestore
from labtwin.batch_channels import with_zeros
from labtwin.mcap_chunks import (
    chunk_summary,
    damage_line,
    iter_chunk_batches,
    iter_chunk_messages,
    summary_damage,
    warn_damage,
)
from labtwin.mcap_records import (
    DAMAGE,
    OP_CHUNK,
    OP_MESSAGE_INDEX,
    data_records,
    parsed_records,
)


def open_bag(path: str | Path) -> Reader:
    """Open a rosbag2 directory, with one clear error for whatever is wrong with the path."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist: expected a rosbag2 directory")
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a rosbag2 bag: no metadata.yaml in it")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise BagError(f"{path} cannot be read as a rosbag2 bag: {exc}") from exc
    return reader


def iter_raw(reader: Reader, topics: Sequence[str]) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time ns, serialized bytes) of the given topics, in log-time order."""
    connections = [c for c in reader.connections if c.topic in topics]
    for connection, timestamp, raw in reader.messages(connections=connections):
        yield connection.topic, timestamp, raw


def iter_batches(source: BagSource, topic: str
                 ) -> Iterator[tuple[int, float, dict[str, np.ndarray]]]:
    """(first_index, rate_hz, {channel: (count, 3) array}) of every non-empty
    lab_interfaces/SampleBatch of `topic`, in the order it was recorded, every channel it
    left out as zeros (labtwin.batch_channels; read by chunks: BagSource.batches; rosbags'
    messages() parses every record of every topic)."""
    for batch in source.batches([topic]):
        yield from decoded_batches(batch)


def decoded_batches(batch: MessageBatch) -> Iterator[tuple[int, float, dict[str, np.ndarray]]]:
    """iter_batches' tuples of one MessageBatch of SampleBatch messages (for a caller that
    reads the batches of several topics in one pass)."""
    store = typestore()
    for raw in batch.raws():
        msg = store.deserialize_cdr(raw, "lab_interfaces/msg/SampleBatch")
        if msg.count:
            values = np.asarray(msg.values).reshape(len(msg.channels), msg.count, 3)
            yield msg.first_index, msg.rate_hz, with_zeros(
                batch.topic, msg.count, dict(zip(msg.channels, values)))


def _check_bag_dir(path: Path) -> list[Path]:
    """The directory's .mcap files; BagError for a path that cannot be a bag at all."""
    if not path.exists():
        raise BagError(f"bag {path} does not exist: expected a rosbag2 directory")
    if not path.is_dir():
        raise BagError(f"bag {path} is a file: expected a rosbag2 directory "
                       "(metadata.yaml and .mcap files)")
    mcaps = sorted(path.glob("*.mcap"))
    if not mcaps and not (path / "metadata.yaml").is_file():
        what = "is empty" if not any(path.iterdir()) else "has no metadata.yaml and no .mcap file"
        raise BagError(f"{path} {what}: expected a rosbag2 bag (metadata.yaml and .mcap files)")
    return mcaps


class BagSource:
    """The messages of a bag directory: through its index when the bag was closed, else
    streamed from its .mcap files in file order (a truncated recording, see the module
    docstring). `problem` says why the index was not used; `recovered` counts the messages
    read from a truncated file, `truncation` names where reading stopped; `damaged` has a
    line per skipped chunk (each also a BagWarning unless `warn` is False: for a caller
    that reports `damaged` itself)."""

    def __init__(self, path: str | Path, warn: bool = True) -> None:
        self.path = Path(path)
        self._mcaps = _check_bag_dir(self.path)
        self.problem: str | None = None
        self.truncation: str | None = None
        self.recovered = 0
        self.damaged: list[str] = []
        self._damaged_keys: set[tuple] = set()
        self._warn = warn
        self._reader: Reader | None = None
        try:
            self._reader = open_bag(self.path)
        except BagError as exc:
            if not self._mcaps:
                raise
            self.problem = str(exc)
        summary = (next(filter(None, map(summary_damage, self._mcaps)), None)
                   if self._reader is not None else None)
        if summary:  # an index that cannot be trusted: streamed as if truncated
            self._reader.close()
            self._reader, self.problem = None, summary
        self.complete = self._reader is not None  # closed properly: read through its index

    def topic_types(self) -> dict[str, str] | None:
        """topic -> message type of a complete bag; None for a truncated one (known only
        once read)."""
        if self._reader is None:
            return None
        return {c.topic: c.msgtype for c in self._reader.connections}

    def messages(self, topics: Iterable[str]) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, serialized bytes): log-time order from the index, file order
        from a truncated bag."""
        topics = set(topics)
        if self._reader is None:
            for mcap in self._mcaps:
                yield from self._stream(mcap, topics)
            return
        files = self._chunk_readable_files()
        if files is not None:  # by chunks: a damaged one skipped, not the end of the bag
            for mcap, summary in files:
                yield from iter_chunk_messages(mcap, topics, summary, self._report)
            return
        try:
            yield from iter_raw(self._reader, sorted(topics))
        except ReaderError as exc:  # rosbags checks chunk CRCs too, but stops at a bad one
            raise BagError(f"bag {self.path} cannot be read: {exc}") from exc

    def _report(self, key: tuple, line: str) -> None:
        """A damaged part of the bag, named once however often it is read."""
        if key not in self._damaged_keys:
            self._damaged_keys.add(key)
            self.damaged.append(line)
            if self._warn:
                warn_damage(key, line)

    def batches(self, topics: Iterable[str]) -> Iterator[MessageBatch]:
        """The messages as MessageBatch: by chunks where the files allow it (the bulk path),
        else as `messages` gives them, grouped; each topic in its own order."""
        topics = set(topics)
        files = self._chunk_readable_files()
        if files is None:
            yield from grouped(self.messages(topics), topics)
            return
        for mcap, summary in files:
            yield from iter_chunk_batches(mcap, topics, summary, self._report)

    def _chunk_readable_files(self) -> list[tuple[Path, Summary]] | None:
        """The .mcap files rosbags reads (decompressed copies of a file-compressed bag) with
        their summaries, if every one can be read by chunks."""
        if self._reader is None:
            return None
        storages = getattr(getattr(self._reader, "storage", None), "storages", None)
        if not storages:
            return None
        paths = [Path(getattr(s, "path", "")) for s in storages]
        if any(path.suffix != ".mcap" or not path.is_file() for path in paths):
            return None
        try:
            return [(path, chunk_summary(path)) for path in paths]
        except BagError:
            return None

    def _stream(self, mcap: Path, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """The messages of a .mcap file in file order, record by record (no index needed);
        every chunk's CRC checked, a damaged chunk skipped and reported (with the count of
        its MessageIndex records), reading stopped at a record cut off (`truncation`)."""
        count, orphans = 0, 0
        channels: dict[int, str] = {}
        bad: list | None = None  # a damaged record: offset, opcode, body, exception, lost
        with mcap.open("rb") as stream:
            try:
                for at, opcode, body in data_records(stream):
                    if opcode == OP_MESSAGE_INDEX:  # channel (2 bytes), records length
                        if bad is not None and len(body) >= 6:
                            bad[4] += struct.unpack_from("<I", body, 2)[0] // 16
                        continue
                    if bad is not None:
                        self._report_streamed(mcap, *bad)
                        bad = None
                    try:
                        records = parsed_records(opcode, body)
                    except DAMAGE as exc:
                        bad = [at, opcode, body, exc, 0]
                        continue
                    for record in records:
                        if isinstance(record, Channel):
                            channels[record.id] = record.topic
                        elif isinstance(record, Message):
                            topic = channels.get(record.channel_id)
                            if topic is None:
                                orphans += 1
                                continue
                            count += 1
                            self.recovered += 1
                            if topic in topics:
                                yield topic, record.log_time, record.data
            except InvalidMagic as exc:
                raise BagError(f"{mcap} is not an MCAP file ({exc}): expected rosbag2 MCAP "
                               "storage") from exc
            except (McapError, struct.error) as exc:  # a record cut off by the kill
                self.truncation = (f"{mcap.name} ends inside a record after {count} messages, "
                                   f"{type(exc).__name__}: not closed by its recorder")
        if bad is not None:
            self._report_streamed(mcap, *bad)
        if orphans:
            self._report((str(mcap), "orphans"), f"{mcap}: {orphans} messages of channels "
                         "defined only in a damaged chunk: skipped")

    def _report_streamed(self, mcap: Path, at: int, opcode: int, body: bytes,
                         exc: BaseException, lost: int) -> None:
        if opcode == OP_CHUNK and len(body) >= 16:
            start_ns, end_ns = struct.unpack_from("<QQ", body)
            line = damage_line(mcap, at, start_ns, end_ns, lost or None, exc)
        else:
            line = (f"{mcap}: record at byte {at} (opcode {opcode:#04x}) is damaged "
                    f"({type(exc).__name__}: {' '.join(str(exc).split())}): skipped")
        self._report((str(mcap), at), line)

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None
