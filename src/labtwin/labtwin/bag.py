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
record by record (mcap's record parsers); the messages of the unfinished chunk are lost.

Integrity (MCAP spec: Chunk.uncompressed_crc, DataEnd.data_section_crc, Footer.summary_crc,
each a zlib CRC-32; 0 = not computed): rosbags writes all three as 0. BagWriter writes every
chunk with its CRC and, at close, the data section's and the summary's. Every reader here
checks each chunk's CRC (when non-zero: older bags read as before) and skips a chunk that
fails it or cannot be parsed, with one BagWarning line per chunk naming the file, the chunk's
byte offset, its log-time range and the messages lost (`BagSource.damaged`), and goes on.
"""

from __future__ import annotations

import heapq
import struct
import time
import warnings
import zlib
from collections import defaultdict
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from io import BytesIO
from pathlib import Path
from types import MethodType

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import breakup_chunk, get_chunk_data_stream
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
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import PendingChunk
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from labtwin.cdr import header_stamp_ns, header_stamps_ns, row_stamps_ns
from labtwin.diskspace import Headroom, give_back
from labtwin.sampling import sample_indices
from labtwin.share import share_candidates

INTERFACE_PACKAGE = "lab_interfaces"


class BagError(ValueError):
    """A bag path that is missing, empty, not a rosbag2 bag, or lacks a needed topic."""


class BagWarning(UserWarning):
    """A damaged chunk was skipped while reading: its messages are missing."""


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
CHUNK_SECONDS = 1.0  # or this long (wall time) after its first message, whichever is first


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
    message). A chunk is closed, and pushed to the OS, at CHUNK_BYTES or CHUNK_SECONDS after
    its first message; `flush()` closes the pending chunk at once, so a recorder killed later
    loses at most what came after its last flush: the chunks before it stay readable
    (read_tolerant). Chunks are closed by `_close_chunk` (rosbags' layout, with the CRC) and
    the data-section and summary CRCs set at close (module docstring). Falls back to
    rosbags' public write (no CRCs) if its MCAP storage ever changes.

    The file keeps a diskspace.Headroom past its end: when the disk fills (another writer),
    `disk_full` says why, and `salvage()` still writes what is in memory into it.
    """

    def __init__(self, path: str | Path, topics: Sequence[tuple[str, str]],
                 latched: Collection[str] = (), chunk_seconds: float = CHUNK_SECONDS) -> None:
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
        fast = all(hasattr(storage, a) for a in ("chunk", "channel_stats", "close_chunk", "bio",
                                                 "chunks", "compressor", "compression", "path"))
        self._storage = storage if fast and hasattr(storage.chunk, "msgs") else None
        self.chunk_seconds, self._opened = chunk_seconds, 0.0  # when the chunk got its first
        self._room: Headroom | None = None
        if self._storage is not None:
            _checksummed(storage)
            self._room = Headroom(storage.bio.fileno())
            self._room.renew(storage.bio.tell())

    @property
    def disk_full(self) -> str | None:
        """Why the headroom could not be renewed ('no space left on device'): the disk is
        full, what is in memory still fits (salvage); None while there is room."""
        return None if self._room is None else self._room.full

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
        if not chunk.msgs:  # its first message (the first chunk also holds the schemas)
            self._opened = time.monotonic()
        start = chunk.bio.tell()
        chunk.msgs[cid].extend(zip(stamps, range(start, start + len(stamps) * size, size)))
        chunk.bio.write(records)
        if (chunk.bio.tell() > CHUNK_BYTES
                or time.monotonic() - self._opened >= self.chunk_seconds):
            self._end_chunk()

    def _end_chunk(self) -> None:
        """Close the pending chunk (if any), push the file to the OS, renew the headroom."""
        storage = self._storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        self._room.renew(storage.bio.tell())

    def flush(self) -> None:
        """Close the pending chunk and push the file to the OS: survives a SIGKILL."""
        if self._writer is None or self._storage is None:
            return
        self._end_chunk()

    def salvage(self) -> None:
        """On a full disk (disk_full): what is in memory into the headroom, as whole chunks,
        and the rest of the headroom given back; the bag stays without summary (no room for
        it: BagSource reads such a bag) and takes no more writes."""
        writer, self._writer = self._writer, None
        if writer is None or self._storage is None:
            return
        self._end_chunk()
        self._room.give_back()
        self._storage.bio.close()

    def close(self) -> None:
        """Write the index and metadata; a second call (e.g. from a signal) does nothing."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        storage = self._storage
        if storage is None:
            writer.close()
            return
        if storage.chunk.bio.tell():
            storage.close_chunk()
        data_end = storage.bio.tell(), storage.bio.crc  # the rest: rosbags' Metadata record
        try:
            writer.close()  # the summary lands in the headroom
            _seal(storage.path, *data_end)
        finally:  # also when metadata.yaml finds the disk full
            give_back(storage.path)


class _CrcFile:
    """The .mcap file being written, with the running CRC-32 of every byte written."""

    def __init__(self, file, crc: int) -> None:
        self.file, self.crc = file, crc

    def write(self, data) -> int:
        self.crc = zlib.crc32(data, self.crc)
        return self.file.write(data)

    def __getattr__(self, name: str):
        return getattr(self.file, name)


def _checksummed(storage) -> None:
    """rosbags' McapWriter, just opened, made to write chunk CRCs and count the data CRC."""
    storage.bio.flush()
    storage.bio = _CrcFile(storage.bio, zlib.crc32(storage.path.read_bytes()))  # magic, Header
    storage.close_chunk = MethodType(_close_chunk, storage)


def _close_chunk(storage) -> None:
    """rosbags' McapWriter.close_chunk with Chunk.uncompressed_crc set: the Chunk record,
    a MessageIndex per channel, the ChunkIndex kept for the summary (MCAP spec records)."""
    chunk, out = storage.chunk, storage.bio
    records = chunk.bio.getvalue()
    data = storage.compressor(records)
    compression = storage.compression.encode()
    times = struct.pack("<QQ", chunk.message_start_time, chunk.message_end_time)
    head = (times + struct.pack("<QII", len(records), zlib.crc32(records), len(compression))
            + compression + struct.pack("<Q", len(data)))
    start = out.tell()
    out.write(struct.pack("<BQ", 0x06, len(head) + len(data)) + head)
    out.write(data)
    end = out.tell()
    offsets = []
    for cid, msgs in chunk.msgs.items():
        offsets.append(struct.pack("<HQ", cid, out.tell()))
        pairs = np.asarray(msgs, dtype="<u8").tobytes()  # (log time, offset) per message
        out.write(struct.pack("<BQHI", 0x07, 6 + len(pairs), cid, len(pairs)) + pairs)
    index = BytesIO()
    index.write(times + struct.pack("<QQI", start, end - start, 10 * len(offsets))
                + b"".join(offsets) + struct.pack("<QI", out.tell() - end, len(compression))
                + compression + struct.pack("<QQ", len(data), len(records)))
    storage.chunks.append(index)  # rosbags writes it as a ChunkIndex record at close
    storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc


def _seal(mcap: Path, data_pos: int, data_crc: int) -> None:
    """Set DataEnd.data_section_crc and Footer.summary_crc of a .mcap rosbags just closed:
    `data_crc` covers the file up to `data_pos`; only the rest of the data section (rosbags'
    Metadata record) and the summary are read back."""
    with mcap.open("r+b") as file:
        size = file.seek(0, 2)
        footer_at = size - 8 - _FOOTER.size
        file.seek(footer_at)
        opcode, _, summary_start, _, _ = _FOOTER.unpack(file.read(_FOOTER.size))
        data_end = summary_start - 13  # DataEnd: opcode, length, data_section_crc
        file.seek(data_end)
        if opcode != 0x02 or file.read(9) != struct.pack("<BQ", 0x0F, 4) or data_pos > data_end:
            return  # not rosbags' layout: leave the CRCs unset (0), as rosbags writes them
        file.seek(data_pos)
        data_crc = zlib.crc32(file.read(data_end - data_pos), data_crc)
        file.seek(data_end + 9)
        file.write(struct.pack("<I", data_crc))
        file.seek(summary_start)
        summary_crc = zlib.crc32(file.read(footer_at + _FOOTER.size - 4 - summary_start))
        file.seek(footer_at + _FOOTER.size - 4)
        file.write(struct.pack("<I", summary_crc))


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


Report = Callable[[tuple, str], None]  # (what was damaged, the line saying so)
_DAMAGE = (McapError, ValueError, struct.error, RuntimeError, EOFError, OverflowError) + (
    (_zstandard.ZstdError,) if _zstandard is not None else ())  # a chunk that cannot be used


def _warn(_key: tuple, line: str) -> None:
    warnings.warn(line, BagWarning, stacklevel=3)


def _damage_line(mcap: Path, offset: int, start_ns: int, end_ns: int, lost: int | None,
                 exc: BaseException) -> str:
    """The one line naming a skipped chunk (BagWarning, BagSource.damaged)."""
    why = " ".join(str(exc).split()) or "cannot be parsed"
    lost_text = "its messages are" if lost is None else f"its {lost} messages are"
    return (f"{mcap}: chunk at byte {offset} (log time {start_ns / 1e9:.3f} s to "
            f"{end_ns / 1e9:.3f} s) is damaged ({type(exc).__name__}: {why}): skipped, "
            f"{lost_text} missing")


def _indexed_count(index_bytes: bytes) -> int | None:
    """Messages listed by the MessageIndex records after a chunk (None: unreadable)."""
    try:
        return sum(len(at) for at in _channel_offsets(index_bytes).values())
    except _DAMAGE:
        return None


def _index_agrees(data: bytes, offsets: Mapping[int, np.ndarray]) -> bool:
    """Every offset of the (unchecksummed) MessageIndex records is a Message record of its
    channel in the (checksummed) chunk."""
    u8 = np.frombuffer(data, dtype=np.uint8)
    for channel, at in offsets.items():
        if len(at) and (at.min() < 0 or at.max() + _MESSAGE_DATA > len(data)
                        or (u8[at] != 0x05).any()
                        or ((u8[at + 9] | (u8[at + 10].astype(np.int64) << 8)) != channel).any()):
            return False
    return True


def _read_chunk(stream, index) -> tuple[bytes, dict[int, np.ndarray], bool]:
    """(uncompressed records, channel -> Message record offsets, whether its MessageIndex
    records were usable) of an indexed chunk, its CRC checked; one of `_DAMAGE` for a chunk
    that cannot be used."""
    stream.seek(index.chunk_start_offset + 9)  # past opcode and record length
    record = stream.read(index.chunk_length - 9 + index.message_index_length)
    index_bytes = record[index.chunk_length - 9:]
    chunk = Chunk.read(ReadDataStream(BytesIO(record[:index.chunk_length - 9])))
    if chunk.uncompressed_size != index.uncompressed_size:  # before allocating it
        raise McapError(f"uncompressed size {chunk.uncompressed_size}, the index says "
                        f"{index.uncompressed_size}")
    data_stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    if size != index.uncompressed_size:
        raise McapError(f"{size} bytes uncompressed, expected {index.uncompressed_size}")
    data = data_stream.read(size)
    if not index.message_index_offsets:
        return data, _scan_offsets(data), True
    try:
        offsets = _channel_offsets(index_bytes)
    except _DAMAGE:
        offsets = None
    if offsets is None or not _index_agrees(data, offsets):
        return data, _scan_offsets(data), False  # a damaged index: the records themselves
    return data, offsets, True


def _usable_chunk(stream, index, mcap: Path, report: Report
                  ) -> tuple[bytes, dict[int, np.ndarray]] | None:
    """_read_chunk's records and offsets, or None with the damage reported (a damaged
    MessageIndex reported too: the chunk is then read by scanning its records)."""
    try:
        data, offsets, index_ok = _read_chunk(stream, index)
        if not index_ok:
            report((str(mcap), index.chunk_start_offset, "index"), (
                f"{mcap}: the MessageIndex records of the chunk at byte "
                f"{index.chunk_start_offset} are damaged (they do not match its records): "
                "read by scanning the chunk instead"))
        return data, offsets
    except _DAMAGE as exc:
        stream.seek(index.chunk_start_offset + index.chunk_length)
        lost = _indexed_count(stream.read(index.message_index_length))
        report((str(mcap), index.chunk_start_offset), _damage_line(
            mcap, index.chunk_start_offset, index.message_start_time, index.message_end_time,
            lost, exc))
        return None


def _wanted_chunks(summary: Summary, wanted: Collection[int]) -> list:
    """The ChunkIndex of every chunk that may hold a wanted channel, in file order."""
    return [index for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            if not index.message_index_offsets or set(index.message_index_offsets) & set(wanted)]


def iter_chunk_batches(mcap: Path, topics: Iterable[str], summary: Summary | None = None,
                       report: Report | None = None) -> Iterator[MessageBatch]:
    """MessageBatch per topic and chunk of an indexed .mcap file, in file order. BagError
    (before any batch) if the file cannot be read by chunks (see the module docstring);
    `summary`: its chunk_summary, when already read. A damaged chunk is skipped and given to
    `report` (default: a BagWarning)."""
    topics = set(topics)
    summary = summary or chunk_summary(mcap)
    wanted = {cid: c.topic for cid, c in summary.channels.items() if c.topic in topics}
    with mcap.open("rb") as stream:
        for index in _wanted_chunks(summary, wanted):
            chunk = _usable_chunk(stream, index, mcap, report or _warn)
            if chunk is not None:
                yield from _chunk_batches(*chunk, wanted)


def iter_chunk_messages(mcap: Path, topics: Iterable[str], summary: Summary | None = None,
                        report: Report | None = None) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time ns, serialized bytes) of an indexed .mcap file in log-time order (ties:
    file order, as rosbags' Reader.messages gives them), read by chunks as
    iter_chunk_batches does (a damaged chunk skipped and reported); a chunk is read only
    when the merge reaches its first log time."""
    topics = set(topics)
    summary = summary or chunk_summary(mcap)
    wanted = {cid: c.topic for cid, c in summary.channels.items() if c.topic in topics}
    with mcap.open("rb") as stream:
        chunks = [_log_ordered(stream, index, mcap, wanted, report or _warn)
                  for index in _wanted_chunks(summary, wanted)]
        for log_ns, _, at, topic, raw in heapq.merge(*chunks):
            if at >= 0:
                yield topic, log_ns, raw


def _log_ordered(stream, index, mcap: Path, wanted: Mapping[int, str], report: Report
                 ) -> Iterator[tuple[int, int, int, str, bytes]]:
    """(log time, chunk offset, record offset, topic, bytes) of one chunk's wanted messages
    in log-time order, after a marker at the chunk's first log time (record offset -1)."""
    offset = index.chunk_start_offset
    yield index.message_start_time, offset, -1, "", b""
    chunk = _usable_chunk(stream, index, mcap, report)
    batches = [] if chunk is None else list(_chunk_batches(*chunk, wanted))
    if not batches:
        return
    log_ns = np.concatenate([b.log_ns for b in batches])
    starts = np.concatenate([b.starts for b in batches])
    ends = np.concatenate([b.ends for b in batches]).tolist()
    topic = np.repeat(np.arange(len(batches)), [len(b) for b in batches]).tolist()
    data, names = batches[0].buffer, [b.topic for b in batches]
    logs, firsts = log_ns.tolist(), starts.tolist()
    for k in np.lexsort((starts, log_ns)).tolist():
        yield logs[k], offset, firsts[k], names[topic[k]], data[firsts[k]:ends[k]]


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


_MAGIC = b"\x89MCAP0\r\n"


def _data_records(stream) -> Iterator[tuple[int, int, bytes]]:
    """(byte offset, opcode, body) of the records of an MCAP data section, up to its DataEnd;
    EndOfFile / McapError where the file ends before it (inside a record or between)."""
    magic = stream.read(8)
    if magic != _MAGIC:
        raise InvalidMagic(tuple(magic))
    size = stream.seek(0, 2)
    at = stream.seek(8)
    while True:
        head = stream.read(9)
        if len(head) < 9:
            raise EndOfFile()
        opcode, length = struct.unpack("<BQ", head)
        if at + 9 + length > size:
            raise McapError(f"the record at byte {at} ({length} bytes) runs past the end "
                            f"of the file ({size} bytes)")
        if opcode == 0x0F:  # DataEnd
            return
        yield at, opcode, stream.read(length)
        at += 9 + length


def _parsed(opcode: int, body: bytes) -> Sequence:
    """The Channel and Message records of one data-section record (a chunk's: its CRC
    checked); one of `_DAMAGE` for a record that cannot be parsed."""
    stream = ReadDataStream(BytesIO(body))
    if opcode == 0x06:
        return breakup_chunk(Chunk.read(stream), validate_crc=True)
    if opcode == 0x04:
        return [Channel.read(stream)]
    if opcode == 0x05:
        return [Message.read(stream, len(body))]
    return ()


def _summary_damage(mcap: Path) -> str | None:
    """Why the summary of a .mcap cannot be trusted (its Footer.summary_crc fails), or None:
    it matches, or there is no summary CRC (not BagWriter's file, or no footer)."""
    with mcap.open("rb") as file:
        size = file.seek(0, 2)
        if size < 16 + _FOOTER.size + 8:
            return None
        file.seek(size - 8 - _FOOTER.size)
        opcode, length, start, _, crc = _FOOTER.unpack(file.read(_FOOTER.size))
        if opcode != 0x02 or length != 20 or not crc:
            return None
        if 8 <= start < size - 12:
            file.seek(start)
            if zlib.crc32(file.read(size - 12 - start)) == crc:
                return None
    return f"{mcap}: its summary (the chunk index) is damaged (Footer.summary_crc mismatch)"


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
        summary = (next(filter(None, map(_summary_damage, self._mcaps)), None)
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
                _warn(key, line)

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
                for at, opcode, body in _data_records(stream):
                    if opcode == 0x07:  # MessageIndex: channel (2 bytes), records length
                        if bad is not None and len(body) >= 6:
                            bad[4] += struct.unpack_from("<I", body, 2)[0] // 16
                        continue
                    if bad is not None:
                        self._report_streamed(mcap, *bad)
                        bad = None
                    try:
                        records = _parsed(opcode, body)
                    except _DAMAGE as exc:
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
        if opcode == 0x06 and len(body) >= 16:
            start_ns, end_ns = struct.unpack_from("<QQ", body)
            line = _damage_line(mcap, at, start_ns, end_ns, lost or None, exc)
        else:
            line = (f"{mcap}: record at byte {at} (opcode {opcode:#04x}) is damaged "
                    f"({type(exc).__name__}: {' '.join(str(exc).split())}): skipped")
        self._report((str(mcap), at), line)

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None
