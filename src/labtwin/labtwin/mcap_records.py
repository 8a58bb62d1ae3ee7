"""MCAP records (MCAP spec) at the byte level: the opcodes and layouts of the records labtwin
writes and reads itself, and their parsing from raw bytes (a data section record by record,
a chunk's Message records, the MessageIndex records after a chunk)."""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from functools import lru_cache
from io import BytesIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.stream_reader import zstandard as _zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER = 0x02
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_DATA_END = 0x0F

RECORD = struct.Struct("<BQ")  # every record's head: opcode, length of the rest
MESSAGE = struct.Struct("<BQHIQQ")  # Message record: opcode, length, channel, seq, 2 times
MESSAGE_DATA = MESSAGE.size  # where a Message record's data starts
MESSAGE_FIELDS = MESSAGE.size - RECORD.size  # its length less the data: channel to times
FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc

DAMAGE = (McapError, ValueError, struct.error, RuntimeError, EOFError, OverflowError) + (
    (_zstandard.ZstdError,) if _zstandard is not None else ())  # a chunk that cannot be used


@lru_cache(maxsize=8)
def message_records(size: int) -> np.dtype:
    """MCAP Message records (MESSAGE's fields, packed) with `size` bytes of data each."""
    return np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"),
                     ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8"),
                     ("data", f"V{size}")])


def data_records(stream) -> Iterator[tuple[int, int, bytes]]:
    """(byte offset, opcode, body) of the records of an MCAP data section, up to its DataEnd;
    EndOfFile / McapError where the file ends before it (inside a record or between)."""
    magic = stream.read(8)
    if magic != MAGIC:
        raise InvalidMagic(tuple(magic))
    size = stream.seek(0, 2)
    at = stream.seek(8)
    while True:
        head = stream.read(9)
        if len(head) < 9:
            raise EndOfFile()
        opcode, length = RECORD.unpack(head)
        if at + 9 + length > size:
            raise McapError(f"the record at byte {at} ({length} bytes) runs past the end "
                            f"of the file ({size} bytes)")
        if opcode == OP_DATA_END:
            return
        yield at, opcode, stream.read(length)
        at += 9 + length


def parsed_records(opcode: int, body: bytes) -> Sequence:
    """The Channel and Message records of one data-section record (a chunk's: its CRC
    checked); one of DAMAGE for a record that cannot be parsed."""
    stream = ReadDataStream(BytesIO(body))
    if opcode == OP_CHUNK:
        return breakup_chunk(Chunk.read(stream), validate_crc=True)
    if opcode == OP_CHANNEL:
        return [Channel.read(stream)]
    if opcode == OP_MESSAGE:
        return [Message.read(stream, len(body))]
    return ()


def channel_offsets(index_bytes: bytes) -> dict[int, np.ndarray]:
    """channel id -> record offsets in the chunk, from the MessageIndex records after it."""
    out, pos = {}, 0
    view = memoryview(index_bytes)
    while pos + 15 <= len(view):
        opcode, length, channel, size = struct.unpack_from("<BQHI", view, pos)
        if opcode != OP_MESSAGE_INDEX:  # not a MessageIndex (the spec allows others here)
            pos += 9 + length
            continue
        pairs = np.frombuffer(view, dtype="<u8", count=size // 8, offset=pos + 15)
        out[channel] = np.sort(pairs[1::2].astype(np.int64))
        pos += 9 + length
    return out


def scan_offsets(data: bytes) -> dict[int, np.ndarray]:
    """channel id -> Message record offsets of a chunk without MessageIndex records."""
    out: dict[int, list[int]] = {}
    pos, end = 0, len(data)
    while pos + 9 <= end:
        opcode, length = RECORD.unpack_from(data, pos)
        if opcode == OP_MESSAGE:
            (channel,) = struct.unpack_from("<H", data, pos + 9)
            out.setdefault(channel, []).append(pos)
        pos += 9 + length
    return {c: np.array(o, dtype=np.int64) for c, o in out.items()}
