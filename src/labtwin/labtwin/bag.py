"""rosbag2 (MCAP storage) writing and reading with rosbags, and the type store that knows
the twin's own interfaces (their .msg files from the ament index, or from src/ when the
package is not installed).

Bulk reading (`BagSource.batches`, `MessageBatch`): the messages of one topic in one MCAP
chunk as slices of the chunk's bytes, located through the chunk's MessageIndex records
(MCAP spec: one per channel after each chunk, (log_time, offset) pairs) with numpy instead
of one Python object per message, so a replay of the per-sample topics can work on whole
chunks. Chunks come in file order (mcap's summary: ChunkIndex), and the mcap package
decompresses them. A bag this cannot read so (no summary, a compression mcap lacks) is
read through rosbags' messages, grouped into the same batches.

Truncated recordings (`BagSource`): rosbags writes chunked MCAP (one chunk per ~1 MiB of
uncompressed messages, held in memory until full; schemas and channels in the first chunk)
and the summary, footer and metadata.yaml only on close. A recorder killed with SIGKILL
leaves an .mcap of whole chunks (plus maybe half a chunk) without footer and no
metadata.yaml: everything up to the last whole chunk is recovered by streaming the file
with mcap's NonSeekingReader; the messages of the unfinished chunk (<= ~1 MiB) are lost.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from io import BytesIO
from pathlib import Path

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import InvalidMagic, McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream
from mcap.stream_reader import lz4 as _lz4
from mcap.stream_reader import zstandard as _zstandard
from mcap.summary import Summary
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from labtwin.cdr import header_stamp_ns, header_stamps_ns, row_stamps_ns
from labtwin.sampling import sample_indices
from labtwin.share import share_candidates

INTERFACE_PACKAGE = "lab_interfaces"


class BagError(ValueError):
    """A bag path that is missing, empty, not a rosbag2 bag, or lacks a needed topic."""


def _interface_dir() -> Path:
    """lab_interfaces' .msg files: through the ament index, else in this Python's prefix (the
    pip venv is a ROS prefix, even with AMENT_PREFIX_PATH unset), else in the source tree."""
    candidates = share_candidates(INTERFACE_PACKAGE, "msg")
    for path in candidates:
        if path.is_dir():
            return path
    raise BagError(f"cannot find the {INTERFACE_PACKAGE} message definitions (looked in "
                   f"{', '.join(map(str, candidates))}): install the workspace (make install)")


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """ROS 2 Jazzy types plus lab_interfaces."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(_interface_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{INTERFACE_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


# rosbag2's offered QoS of a latched publisher (RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1),
# with its "infinite" deadline, lifespan and lease duration.
_INFINITE = QosTime(sec=9223372036, nsec=854775807)
LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                  _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)
_MESSAGE = struct.Struct("<BQHIQQ")  # MCAP Message record: opcode, length, channel, seq, 2 times
CHUNK_BYTES = 256 * 1024  # a chunk is closed at this size (rosbags: 1 MiB)


@lru_cache(maxsize=8)
def _message_records(size: int) -> np.dtype:
    """MCAP Message records (_MESSAGE's fields, packed) with `size` bytes of data each."""
    return np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"),
                     ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8"),
                     ("data", f"V{size}")])


class BagWriter:
    """rosbag2 directory (metadata.yaml + .mcap) written from serialized messages.

    Messages go straight into rosbags' pending MCAP chunk with one struct.pack (rosbags
    0.11.9's own write costs ~4x more per message, and the recorder writes every per-sample
    message). `flush()` closes the pending chunk and flushes the file, so a recorder killed
    later loses at most what came after its last flush: the chunks before it stay readable
    (read_tolerant). Falls back to rosbags' public write if its MCAP storage ever changes.
    """

    def __init__(self, path: str | Path, topics: Sequence[tuple[str, str]],
                 latched: Collection[str] = ()) -> None:
        """`latched`: topics whose QoS metadata says TRANSIENT_LOCAL (players re-send their
        last message on a seek, as they do for a latched publisher's)."""
        path = Path(path)
        if path.exists():
            raise BagError(f"bag {path} exists already: refusing to overwrite a recording")
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        store = typestore()
        self._connections = {
            topic: self._writer.add_connection(
                topic, msgtype, typestore=store,
                offered_qos_profiles=[LATCHED_QOS] if topic in latched else ())
            for topic, msgtype in topics}
        self.counts = dict.fromkeys(self._connections, 0)
        storage = self._writer.storage
        fast = all(hasattr(storage, a) for a in ("chunk", "channel_stats", "close_chunk", "bio"))
        self._storage = storage if fast and hasattr(storage.chunk, "msgs") else None

    def _check_open(self) -> None:
        if self._writer is None:
            raise BagError("write to a closed bag: its index and metadata are written already")

    def write(self, topic: str, stamp_ns: int, raw: bytes) -> None:
        self._check_open()
        connection = self._connections[topic]
        if self._storage is None:
            self._writer.write(connection, stamp_ns, raw)
        else:
            record = _MESSAGE.pack(0x05, 22 + len(raw), connection.id, 0, stamp_ns, stamp_ns)
            self._append(connection.id, [stamp_ns], record + raw, len(record) + len(raw))
        self.counts[topic] += 1

    def write_stamped(self, topic: str, raws: Sequence[bytes]) -> int | None:
        """write() of messages that start with a std_msgs/Header, each with its stamp as log
        time; the MCAP records built at once with numpy when they share one length (the
        per-sample topics). Returns the last message's stamp (ns), None for no message."""
        n = len(raws)
        if self._storage is None or n < 8 or any(len(r) != len(raws[0]) for r in raws):
            stamp = None
            for raw in raws:
                stamp = header_stamp_ns(raw)
                self.write(topic, stamp, raw)
            return stamp
        rows = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(n, len(raws[0]))
        stamps = row_stamps_ns(rows)
        self.write_rows(topic, stamps, rows)
        return int(stamps[-1])

    def write_rows(self, topic: str, log_ns: np.ndarray, rows: np.ndarray) -> None:
        """write() of N serialized messages of one length, given as the rows of an (N, size)
        uint8 array, message i at log time log_ns[i]: the MCAP records built at once."""
        self._check_open()
        n, size = rows.shape
        if self._storage is None or n == 0:
            for stamp, row in zip(np.asarray(log_ns).tolist(), rows):
                self.write(topic, int(stamp), row.tobytes())
            return
        cid = self._connections[topic].id
        records = np.empty(n, dtype=_message_records(size))
        records["opcode"], records["length"], records["channel"], records["sequence"] = (
            0x05, 22 + size, cid, 0)
        records["log_time"] = records["publish_time"] = log_ns
        records["data"] = np.ascontiguousarray(rows).view(f"V{size}").reshape(n)
        self._append(cid, np.asarray(log_ns, dtype=np.int64).tolist(), records.tobytes(),
                     records.itemsize)
        self.counts[topic] += n

    def _append(self, cid: int, stamps: list[int], records: bytes, size: int) -> None:
        """What rosbags' McapWriter.write and Writer.write do per message, for Message
        records of `size` bytes each: time ranges, channel statistics and counts, the
        pending chunk's message index; the chunk is closed once past CHUNK_BYTES."""
        storage = self._storage
        chunk = storage.chunk
        lo, hi = min(stamps), max(stamps)
        storage.message_start_time = min(storage.message_start_time, lo)
        storage.message_end_time = max(storage.message_end_time, hi)
        chunk.message_start_time = min(chunk.message_start_time, lo)
        chunk.message_end_time = max(chunk.message_end_time, hi)
        storage.channel_stats[cid] += len(stamps)
        writer = self._writer
        writer.counts[cid] += len(stamps)
        writer.min_timestamp = min(writer.min_timestamp, lo)  # metadata.yaml's starting_time
        writer.max_timestamp = max(writer.max_timestamp, hi)  # and duration
        start = chunk.bio.tell()
        chunk.msgs[cid].extend(zip(stamps, range(start, start + len(stamps) * size, size)))
        chunk.bio.write(records)
        if chunk.bio.tell() > CHUNK_BYTES:
            storage.close_chunk()

    def flush(self) -> None:
        """Close the pending chunk and push the file to the OS: survives a SIGKILL."""
        if self._writer is None or self._storage is None:
            return
        if self._storage.chunk.bio.tell():
            self._storage.close_chunk()
        self._storage.bio.flush()

    def close(self) -> None:
        """Write the index and metadata; a second call (e.g. from a signal) does nothing."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()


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
    lab_interfaces/SampleBatch of `topic`, in the order it was recorded (read by chunks:
    BagSource.batches; rosbags' messages() parses every record of every topic)."""
    store = typestore()
    for batch in source.batches([topic]):
        for raw in batch.raws():
            msg = store.deserialize_cdr(raw, "lab_interfaces/msg/SampleBatch")
            if msg.count:
                values = np.asarray(msg.values).reshape(len(msg.channels), msg.count, 3)
                yield msg.first_index, msg.rate_hz, dict(zip(msg.channels, values))


@dataclass(frozen=True)
class MessageBatch:
    """Serialized messages of one topic, in file order: message k is
    buffer[starts[k]:ends[k]]."""

    topic: str
    buffer: bytes
    starts: np.ndarray  # int64
    ends: np.ndarray  # int64
    log_ns: np.ndarray | None = None  # the recorder's log (receive) times, where read

    def __len__(self) -> int:
        return len(self.starts)

    def raws(self, picked: np.ndarray | None = None) -> list[bytes]:
        """The messages; only those at the positions `picked`, if given."""
        buffer, starts, ends = self.buffer, self.starts, self.ends
        if picked is not None:
            starts, ends = starts[picked], ends[picked]
        return [buffer[a:b] for a, b in zip(starts.tolist(), ends.tolist())]

    def sample_indices(self, rate_hz: float) -> np.ndarray:
        """Sample index of every message from its std_msgs/Header stamp."""
        return sample_indices(self.stamps_ns(), rate_hz)

    def stamps_ns(self) -> np.ndarray:
        """The std_msgs/Header stamp of every message (int64 ns)."""
        return header_stamps_ns(self.buffer, self.starts, self.ends)

    @classmethod
    def of(cls, topic: str, raws: Sequence[bytes], log_ns: Sequence[int] | None = None
           ) -> MessageBatch:
        """A batch of separate messages (joined into one buffer)."""
        lengths = np.array([len(r) for r in raws], dtype=np.int64)
        ends = np.cumsum(lengths)
        logs = None if log_ns is None else np.asarray(log_ns, dtype=np.int64)
        return cls(topic, b"".join(raws), ends - lengths, ends, logs)


GROUP = 4096  # messages per batch when read one by one (rosbags, a truncated file)
_MESSAGE_DATA = 1 + 8 + 22  # opcode, record length, channel/sequence/log/publish time


def grouped(messages: Iterable[tuple[str, int, bytes]], topics: Iterable[str]
            ) -> Iterator[MessageBatch]:
    """MessageBatch per topic of every GROUP messages (each topic's own order kept)."""
    topics = set(topics)
    pending: dict[str, tuple[list[bytes], list[int]]] = {}
    count = 0
    for topic, log_ns, raw in messages:
        if topic in topics:
            raws, logs = pending.setdefault(topic, ([], []))
            raws.append(raw)
            logs.append(log_ns)
            count += 1
            if count >= GROUP:
                yield from (MessageBatch.of(t, r, g) for t, (r, g) in pending.items())
                pending, count = {}, 0
    yield from (MessageBatch.of(t, r, g) for t, (r, g) in pending.items())


def _chunk_reader_refusal(summary) -> str | None:
    """Why mcap's summary does not allow reading by chunks, or None."""
    if summary is None or not summary.chunk_indexes:
        return "no chunk index in the summary"
    decompressors = {"": True, "zstd": _zstandard is not None, "lz4": _lz4 is not None}
    for index in summary.chunk_indexes:
        if not decompressors.get(index.compression, False):
            return f"chunk compression {index.compression!r} (not in the mcap package here)"
    return None


def _channel_offsets(index_bytes: bytes) -> dict[int, np.ndarray]:
    """channel id -> record offsets in the chunk, from the MessageIndex records after it."""
    out, pos = {}, 0
    view = memoryview(index_bytes)
    while pos + 15 <= len(view):
        opcode, length, channel, size = struct.unpack_from("<BQHI", view, pos)
        if opcode != 0x07:  # not a MessageIndex (the spec allows other records here)
            pos += 9 + length
            continue
        pairs = np.frombuffer(view, dtype="<u8", count=size // 8, offset=pos + 15)
        out[channel] = np.sort(pairs[1::2].astype(np.int64))
        pos += 9 + length
    return out


def _scan_offsets(data: bytes) -> dict[int, np.ndarray]:
    """channel id -> Message record offsets of a chunk without MessageIndex records."""
    out: dict[int, list[int]] = {}
    pos, end = 0, len(data)
    while pos + 9 <= end:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x05:
            (channel,) = struct.unpack_from("<H", data, pos + 9)
            out.setdefault(channel, []).append(pos)
        pos += 9 + length
    return {c: np.array(o, dtype=np.int64) for c, o in out.items()}


def chunk_summary(mcap: Path) -> Summary:
    """mcap's summary of a .mcap file that can be read by chunks; BagError naming why not."""
    with mcap.open("rb") as stream:
        try:
            summary = make_reader(stream).get_summary()
        except (McapError, struct.error, ValueError) as exc:
            raise BagError(f"{mcap}: no readable summary ({exc})") from exc
    refusal = _chunk_reader_refusal(summary)
    if refusal:
        raise BagError(f"{mcap} cannot be read by chunks: {refusal}")
    return summary


def iter_chunk_batches(mcap: Path, topics: Iterable[str], summary: Summary | None = None
                       ) -> Iterator[MessageBatch]:
    """MessageBatch per topic and chunk of an indexed .mcap file, in file order. BagError
    (before any batch) if the file cannot be read by chunks (see the module docstring);
    `summary`: its chunk_summary, when already read."""
    topics = set(topics)
    summary = summary or chunk_summary(mcap)
    with mcap.open("rb") as stream:
        wanted = {cid: c.topic for cid, c in summary.channels.items() if c.topic in topics}
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            channels = set(index.message_index_offsets) & set(wanted)
            if index.message_index_offsets and not channels:
                continue
            stream.seek(index.chunk_start_offset + 9)  # past opcode and record length
            record = stream.read(index.chunk_length - 9 + index.message_index_length)
            chunk = Chunk.read(ReadDataStream(BytesIO(record)))
            try:
                data_stream, _ = get_chunk_data_stream(chunk, validate_crc=True)
            except McapError as exc:  # a checksum mismatch: a damaged file
                raise BagError(f"{mcap}: chunk at byte {index.chunk_start_offset}: {exc}"
                               ) from exc
            data = data_stream.read(index.uncompressed_size)
            offsets = (_channel_offsets(record[index.chunk_length - 9:])
                       if index.message_index_offsets else _scan_offsets(data))
            yield from _chunk_batches(data, offsets, wanted)


def _chunk_batches(data: bytes, offsets: Mapping[int, np.ndarray], wanted: Mapping[int, str]
                   ) -> Iterator[MessageBatch]:
    """The wanted channels' messages of one uncompressed chunk."""
    u8 = np.frombuffer(data, dtype=np.uint8)
    for channel, at in offsets.items():
        if channel not in wanted or not len(at):
            continue
        if at.max() + _MESSAGE_DATA > len(data):
            raise BagError(f"chunk message index points past the chunk ({at.max()} of "
                           f"{len(data)} bytes)")
        length = u8[at[:, None] + np.arange(1, 9)].copy().view("<u8").ravel().astype(np.int64)
        starts = at + _MESSAGE_DATA
        log_ns = u8[at[:, None] + np.arange(15, 23)].copy().view("<u8").ravel().astype(np.int64)
        yield MessageBatch(wanted[channel], data, starts, starts + length - 22, log_ns)


def imu_errors_block(raw: bytes) -> dict:
    """truth block (gyro/accel: bias, scale_factor, misalignment 3x3) of a serialized
    lab_interfaces/ImuErrors (/imu/injected_errors)."""
    msg = typestore().deserialize_cdr(raw, "lab_interfaces/msg/ImuErrors")
    return {name: {"bias": getattr(msg, name).bias.tolist(),
                   "scale_factor": getattr(msg, name).scale_factor.tolist(),
                   "misalignment": getattr(msg, name).misalignment.reshape(3, 3).tolist()}
            for name in ("gyro", "accel")}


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
    read from a truncated file, `truncation` names where reading stopped."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._mcaps = _check_bag_dir(self.path)
        self.problem: str | None = None
        self.truncation: str | None = None
        self.recovered = 0
        self._reader: Reader | None = None
        try:
            self._reader = open_bag(self.path)
        except BagError as exc:
            if not self._mcaps:
                raise
            self.problem = str(exc)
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
        if self._reader is not None:
            yield from iter_raw(self._reader, sorted(topics))
            return
        for mcap in self._mcaps:
            yield from self._stream(mcap, topics)

    def batches(self, topics: Iterable[str]) -> Iterator[MessageBatch]:
        """The messages as MessageBatch: by chunks where the files allow it (the bulk path),
        else as `messages` gives them, grouped; each topic in its own order."""
        topics = set(topics)
        files = self._chunk_readable_files()
        if files is None:
            yield from grouped(self.messages(topics), topics)
            return
        for mcap, summary in files:
            yield from iter_chunk_batches(mcap, topics, summary)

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
        count = 0
        with mcap.open("rb") as stream:
            records = NonSeekingReader(stream).iter_messages(log_time_order=False)
            try:
                for _, channel, message in records:
                    count += 1
                    self.recovered += 1
                    if channel.topic in topics:
                        yield channel.topic, message.log_time, message.data
            except InvalidMagic as exc:
                raise BagError(f"{mcap} is not an MCAP file ({exc}): expected rosbag2 MCAP "
                               "storage") from exc
            except (McapError, struct.error) as exc:  # a record cut off by the kill
                self.truncation = (f"{mcap.name} ends inside a record after {count} messages, "
                                   f"{type(exc).__name__}: not closed by its recorder")

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None
