"""BagWriter: a rosbag2 directory (metadata.yaml + .mcap) written from serialized messages
through rosbags' MCAP writer, with every rosbags-private coupling of labtwin in this module.

rosbags writes chunked MCAP (one chunk per ~1 MiB of uncompressed messages, held in memory
until full; schemas and channels in the first chunk) and the summary, footer and
metadata.yaml only on close, with every CRC 0 (MCAP spec: Chunk.uncompressed_crc,
DataEnd.data_section_crc, Footer.summary_crc, each a zlib CRC-32; 0 = not computed).
BagWriter fills rosbags' pending chunk itself, closes chunks on size and time, writes every
chunk with its CRC and, at close, the data section's and the summary's (`_seal`). That
reaches into rosbags' private McapWriter (its pending chunk, close_chunk, bio, chunks), so
BagWriter refuses any rosbags but ROSBAGS_VERSION, the one this module was written for.
"""

from __future__ import annotations

import struct
import time
import zlib
from collections import defaultdict
from collections.abc import Collection, Sequence
from importlib.metadata import PackageNotFoundError, version
from io import BytesIO
from pathlib import Path
from types import MethodType

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from labtwin.bag_types import LATCHED_QOS, BagError, typestore
from labtwin.cdr import header_stamp_ns, row_stamps_ns, same_length
from labtwin.diskspace import Headroom, give_back
from labtwin.mcap_records import (
    FOOTER,
    MESSAGE,
    MESSAGE_FIELDS,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    RECORD,
    message_records,
)

ROSBAGS_VERSION = "0.11.9"  # the rosbags (requirements.txt) whose McapWriter is patched here
CHUNK_BYTES = 256 * 1024  # a chunk is closed at this size (rosbags: 1 MiB)
CHUNK_SECONDS = 1.0  # or this long (wall time) after its first message, whichever is first


def _require_rosbags() -> None:
    """RuntimeError unless the installed rosbags is ROSBAGS_VERSION."""
    try:
        found = version("rosbags")
    except PackageNotFoundError:
        found = "not installed"
    if found != ROSBAGS_VERSION:
        raise RuntimeError(
            f"labtwin.mcap_writer.BagWriter was written for rosbags {ROSBAGS_VERSION} (it "
            f"patches rosbags' private McapWriter), but rosbags is {found}: install "
            f"rosbags=={ROSBAGS_VERSION} (make install) or port labtwin/mcap_writer.py")


class BagWriter:
    """rosbag2 directory (metadata.yaml + .mcap) written from serialized messages.

    Messages go straight into rosbags' pending MCAP chunk with one struct.pack (rosbags
    0.11.9's own write costs ~4x more per message, and the recorder writes every per-sample
    message). A chunk is closed, and pushed to the OS, at CHUNK_BYTES or CHUNK_SECONDS after
    its first message; `flush()` closes the pending chunk at once, so a recorder killed later
    loses at most what came after its last flush: the chunks before it stay readable
    (bag_source.BagSource). Chunks are closed by `_close_chunk` (rosbags' layout, with the
    CRC) and the data-section and summary CRCs set at close (module docstring).

    The file keeps a diskspace.Headroom past its end: when the disk fills (another writer),
    `disk_full` says why, and `salvage()` still writes what is in memory into it.
    """

    def __init__(self, path: str | Path, topics: Sequence[tuple[str, str]],
                 latched: Collection[str] = (), chunk_seconds: float = CHUNK_SECONDS) -> None:
        """`latched`: topics whose QoS metadata says TRANSIENT_LOCAL (players re-send their
        last message on a seek, as they do for a latched publisher's)."""
        _require_rosbags()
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
        self._storage = self._writer.storage  # rosbags' McapWriter
        self.chunk_seconds, self._opened = chunk_seconds, 0.0  # when the chunk got its first
        _checksummed(self._storage)
        self._room = Headroom(self._storage.bio.fileno())
        self._room.renew(self._storage.bio.tell())

    @property
    def disk_full(self) -> str | None:
        """Why the headroom could not be renewed ('no space left on device'): the disk is
        full, what is in memory still fits (salvage); None while there is room."""
        return self._room.full

    def _check_open(self) -> None:
        if self._writer is None:
            raise BagError("write to a closed bag: its index and metadata are written already")

    def write(self, topic: str, stamp_ns: int, raw: bytes) -> None:
        self._check_open()
        cid = self._connections[topic].id
        record = MESSAGE.pack(OP_MESSAGE, MESSAGE_FIELDS + len(raw), cid, 0, stamp_ns, stamp_ns)
        self._append(cid, int(stamp_ns), record + raw, len(record) + len(raw))
        self.counts[topic] += 1

    def write_stamped(self, topic: str, raws: Sequence[bytes]) -> int | None:
        """write() of messages that start with a std_msgs/Header, each with its stamp as log
        time; the MCAP records built at once with numpy when they share one length (the
        per-sample topics). Returns the last message's stamp (ns), None for no message."""
        n = len(raws)
        if n < 8 or not same_length(raws):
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
        if n == 0:
            return
        cid = self._connections[topic].id
        records = np.empty(n, dtype=message_records(size))
        records["opcode"], records["length"], records["channel"], records["sequence"] = (
            OP_MESSAGE, MESSAGE_FIELDS + size, cid, 0)
        records["log_time"] = records["publish_time"] = log_ns
        records["data"] = np.ascontiguousarray(rows).view(f"V{size}").reshape(n)
        self._append(cid, np.asarray(log_ns, dtype=np.int64), records.view(np.uint8),
                     records.itemsize)  # its bytes, not a copy of them
        self.counts[topic] += n

    def _append(self, cid: int, stamps: np.ndarray | int, records: bytes | np.ndarray,
                size: int) -> None:
        """What rosbags' McapWriter.write and Writer.write do per message, for Message
        records of `size` bytes each stamped `stamps` (an int64 array, or one int): time
        ranges, channel statistics and counts, the pending chunk's message index (per
        channel, blocks of stamps and their first offset: no Python object per message);
        the chunk is closed once past CHUNK_BYTES."""
        if isinstance(stamps, int):
            n, lo, hi = 1, stamps, stamps
        else:
            n, lo, hi = len(stamps), int(stamps.min()), int(stamps.max())
        storage = self._storage
        chunk = storage.chunk
        storage.message_start_time = min(storage.message_start_time, lo)
        storage.message_end_time = max(storage.message_end_time, hi)
        chunk.message_start_time = min(chunk.message_start_time, lo)
        chunk.message_end_time = max(chunk.message_end_time, hi)
        storage.channel_stats[cid] += n
        writer = self._writer
        writer.counts[cid] += n
        writer.min_timestamp = min(writer.min_timestamp, lo)  # metadata.yaml's starting_time
        writer.max_timestamp = max(writer.max_timestamp, hi)  # and duration
        if not chunk.msgs:  # its first message (the first chunk also holds the schemas)
            self._opened = time.monotonic()
        chunk.msgs[cid].append((stamps, chunk.bio.tell(), size))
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
        if self._writer is None:
            return
        self._end_chunk()

    def salvage(self) -> None:
        """On a full disk (disk_full): what is in memory into the headroom, as whole chunks,
        and the rest of the headroom given back; the bag stays without summary (no room for
        it: BagSource reads such a bag) and takes no more writes."""
        writer, self._writer = self._writer, None
        if writer is None:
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
    records = chunk.bio.getbuffer()  # the chunk's bytes, not a copy (the chunk is replaced)
    data = storage.compressor(records)
    compression = storage.compression.encode()
    times = struct.pack("<QQ", chunk.message_start_time, chunk.message_end_time)
    head = (times + struct.pack("<QII", len(records), zlib.crc32(records), len(compression))
            + compression + struct.pack("<Q", len(data)))
    start = out.tell()
    out.write(RECORD.pack(OP_CHUNK, len(head) + len(data)) + head)
    out.write(data)
    end = out.tell()
    offsets = []
    for cid, msgs in chunk.msgs.items():
        offsets.append(struct.pack("<HQ", cid, out.tell()))
        pairs = _index_pairs(msgs).tobytes()  # (log time, offset) per message
        out.write(struct.pack("<BQHI", OP_MESSAGE_INDEX, 6 + len(pairs), cid, len(pairs)) + pairs)
    index = BytesIO()
    index.write(times + struct.pack("<QQI", start, end - start, 10 * len(offsets))
                + b"".join(offsets) + struct.pack("<QI", out.tell() - end, len(compression))
                + compression + struct.pack("<QQ", len(data), len(records)))
    storage.chunks.append(index)  # rosbags writes it as a ChunkIndex record at close
    # a new, empty PendingChunk, as rosbags' own close_chunk leaves it
    storage.chunk = type(chunk)(2**63 - 1, 0, BytesIO(), defaultdict(list))


def _index_pairs(blocks: list[tuple[np.ndarray | int, int, int]]) -> np.ndarray:
    """A chunk's MessageIndex entries of one channel, (log time, offset) per message as an
    (N, 2) uint64 array, from BagWriter._append's blocks (stamps, first offset, record
    size): the records of a block lie one after the other."""
    single = [(stamps, start) for stamps, start, _ in blocks if isinstance(stamps, int)]
    if len(single) == len(blocks):  # one message per block (wall time, batch topics)
        return np.array(single, dtype="<u8").reshape(-1, 2)
    parts = []
    for stamps, start, size in blocks:
        stamps = np.atleast_1d(stamps)
        offsets = start + size * np.arange(len(stamps), dtype=np.int64)
        parts.append(np.column_stack([stamps, offsets]))
    return np.concatenate(parts).astype("<u8")


def _seal(mcap: Path, data_pos: int, data_crc: int) -> None:
    """Set DataEnd.data_section_crc and Footer.summary_crc of a .mcap rosbags just closed:
    `data_crc` covers the file up to `data_pos`; only the rest of the data section (rosbags'
    Metadata record) and the summary are read back."""
    with mcap.open("r+b") as file:
        size = file.seek(0, 2)
        footer_at = size - 8 - FOOTER.size
        file.seek(footer_at)
        opcode, _, summary_start, _, _ = FOOTER.unpack(file.read(FOOTER.size))
        data_end = summary_start - 13  # DataEnd: opcode, length, data_section_crc
        file.seek(data_end)
        if (opcode != OP_FOOTER or file.read(9) != RECORD.pack(OP_DATA_END, 4)
                or data_pos > data_end):
            return  # not rosbags' layout: leave the CRCs unset (0), as rosbags writes them
        file.seek(data_pos)
        data_crc = zlib.crc32(file.read(data_end - data_pos), data_crc)
        file.seek(data_end + 9)
        file.write(struct.pack("<I", data_crc))
        file.seek(summary_start)
        summary_crc = zlib.crc32(file.read(footer_at + FOOTER.size - 4 - summary_start))
        file.seek(footer_at + FOOTER.size - 4)
        file.write(struct.pack("<I", summary_crc))
