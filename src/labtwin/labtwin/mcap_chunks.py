"""Reading an indexed .mcap file by chunks, each chunk's CRC checked (MCAP spec:
Chunk.uncompressed_crc, a zlib CRC-32; 0 = not computed, read as before).

The chunks come in file order (mcap's summary: ChunkIndex) and the mcap package decompresses
them; a chunk's messages are located through its MessageIndex records (one per channel after
each chunk, (log_time, offset) pairs) with numpy instead of one Python object per message,
and given as bag_batches.MessageBatch. A chunk that fails its CRC or cannot be parsed is
skipped with one line (`damage_line`: the file, the chunk's byte offset, its log-time range,
the messages lost) given to a Report (default: a BagWarning), and reading goes on; a chunk
whose MessageIndex records do not match its records is read by scanning them. A summary
whose Footer.summary_crc fails is named by `summary_damage` (its index cannot be trusted).
"""

from __future__ import annotations

import heapq
import struct
import warnings
import zlib
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from io import BytesIO
from pathlib import Path

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream
from mcap.stream_reader import lz4 as _lz4
from mcap.stream_reader import zstandard as _zstandard
from mcap.summary import Summary

from labtwin.bag_batches import MessageBatch
from labtwin.bag_types import BagError, BagWarning
from labtwin.mcap_records import (
    DAMAGE,
    FOOTER,
    MESSAGE_DATA,
    MESSAGE_FIELDS,
    OP_FOOTER,
    OP_MESSAGE,
    channel_offsets,
    scan_offsets,
)

Report = Callable[[tuple, str], None]  # (what was damaged, the line saying so)


def warn_damage(_key: tuple, line: str) -> None:
    """The default Report: a BagWarning."""
    warnings.warn(line, BagWarning, stacklevel=3)


def damage_line(mcap: Path, offset: int, start_ns: int, end_ns: int, lost: int | None,
                exc: BaseException) -> str:
    """The one line naming a skipped chunk (BagWarning, BagSource.damaged)."""
    why = " ".join(str(exc).split()) or "cannot be parsed"
    lost_text = "its messages are" if lost is None else f"its {lost} messages are"
    return (f"{mcap}: chunk at byte {offset} (log time {start_ns / 1e9:.3f} s to "
            f"{end_ns / 1e9:.3f} s) is damaged ({type(exc).__name__}: {why}): skipped, "
            f"{lost_text} missing")


def _chunk_reader_refusal(summary) -> str | None:
    """Why mcap's summary does not allow reading by chunks, or None."""
    if summary is None or not summary.chunk_indexes:
        return "no chunk index in the summary"
    decompressors = {"": True, "zstd": _zstandard is not None, "lz4": _lz4 is not None}
    for index in summary.chunk_indexes:
        if not decompressors.get(index.compression, False):
            return f"chunk compression {index.compression!r} (not in the mcap package here)"
    return None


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


def summary_damage(mcap: Path) -> str | None:
    """Why the summary of a .mcap cannot be trusted (its Footer.summary_crc fails), or None:
    it matches, or there is no summary CRC (not BagWriter's file, or no footer)."""
    with mcap.open("rb") as file:
        size = file.seek(0, 2)
        if size < 16 + FOOTER.size + 8:
            return None
        file.seek(size - 8 - FOOTER.size)
        opcode, length, start, _, crc = FOOTER.unpack(file.read(FOOTER.size))
        if opcode != OP_FOOTER or length != 20 or not crc:
            return None
        if 8 <= start < size - 12:
            file.seek(start)
            if zlib.crc32(file.read(size - 12 - start)) == crc:
                return None
    return f"{mcap}: its summary (the chunk index) is damaged (Footer.summary_crc mismatch)"


def _indexed_count(index_bytes: bytes) -> int | None:
    """Messages listed by the MessageIndex records after a chunk (None: unreadable)."""
    try:
        return sum(len(at) for at in channel_offsets(index_bytes).values())
    except DAMAGE:
        return None


def _index_agrees(data: bytes, offsets: Mapping[int, np.ndarray]) -> bool:
    """Every offset of the (unchecksummed) MessageIndex records is a Message record of its
    channel in the (checksummed) chunk."""
    u8 = np.frombuffer(data, dtype=np.uint8)
    for channel, at in offsets.items():
        if len(at) and (at.min() < 0 or at.max() + MESSAGE_DATA > len(data)
                        or (u8[at] != OP_MESSAGE).any()
                        or ((u8[at + 9] | (u8[at + 10].astype(np.int64) << 8)) != channel).any()):
            return False
    return True


def _read_chunk(stream, index) -> tuple[bytes, dict[int, np.ndarray], bool]:
    """(uncompressed records, channel -> Message record offsets, whether its MessageIndex
    records were usable) of an indexed chunk, its CRC checked; one of DAMAGE for a chunk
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
        return data, scan_offsets(data), True
    try:
        offsets = channel_offsets(index_bytes)
    except DAMAGE:
        offsets = None
    if offsets is None or not _index_agrees(data, offsets):
        return data, scan_offsets(data), False  # a damaged index: the records themselves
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
    except DAMAGE as exc:
        stream.seek(index.chunk_start_offset + index.chunk_length)
        lost = _indexed_count(stream.read(index.message_index_length))
        report((str(mcap), index.chunk_start_offset), damage_line(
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
    (before any batch) if the file cannot be read by chunks (chunk_summary says why);
    `summary`: its chunk_summary, when already read. A damaged chunk is skipped and given to
    `report` (default: a BagWarning)."""
    topics = set(topics)
    summary = summary or chunk_summary(mcap)
    wanted = {cid: c.topic for cid, c in summary.channels.items() if c.topic in topics}
    with mcap.open("rb") as stream:
        for index in _wanted_chunks(summary, wanted):
            chunk = _usable_chunk(stream, index, mcap, report or warn_damage)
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
        chunks = [_log_ordered(stream, index, mcap, wanted, report or warn_damage)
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
        if at.max() + MESSAGE_DATA > len(data):
            raise BagError(f"chunk message index points past the chunk ({at.max()} of "
                           f"{len(data)} bytes)")
        length = u8[at[:, None] + np.arange(1, 9)].copy().view("<u8").ravel().astype(np.int64)
        starts = at + MESSAGE_DATA
        log_ns = u8[at[:, None] + np.arange(15, 23)].copy().view("<u8").ravel().astype(np.int64)
        yield MessageBatch(wanted[channel], data, starts, starts + length - MESSAGE_FIELDS,
                           log_ns)
