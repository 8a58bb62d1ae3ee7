"""Bag integrity (issue 18 item 9): BagWriter writes every MCAP chunk with its CRC-32 and the
data-section and summary CRCs (MCAP spec; rosbags writes 0), the files stay readable by
rosbags, mcap (its own CRC validation) and mcap_ros2; a bit flipped inside one chunk is
named (file, byte offset, log-time range, messages lost) and skipped by every reader in
labtwin.bag_source, the other chunks read back exactly; an old bag without CRCs reads as before.

The CRCs are checked here against zlib.crc32 of the bytes as the mcap package's record
reader (StreamReader) or a plain slice of the file gives them, never through labtwin's readers."""

from __future__ import annotations

import re
import shutil
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from bag_inputs import ALL_TOPICS, imu_messages
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, DataEnd, Footer
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer

from labtwin.bag_source import BagSource
from labtwin.bag_types import BagError, BagWarning, typestore
from labtwin.mcap_chunks import iter_chunk_batches
from labtwin.mcap_writer import BagWriter
from labtwin.topics import IMU_DATA, JOINT_STATES

GROUPS, PER_GROUP = 5, 120  # one chunk per group (flushed), ~44 KB each
CHUNK_HEAD = 9 + 8 + 8 + 8 + 4 + 4  # opcode, length, times, uncompressed size, crc, compression


def groups() -> list[list[tuple[int, bytes]]]:
    """Known IMU messages (400 Hz stamps, random rates): group g starts at sample 1000 g."""
    return [imu_messages(1000 * g, PER_GROUP) for g in range(GROUPS)]


def record(path: Path) -> list[list[tuple[int, bytes]]]:
    """A bag of GROUPS chunks of /imu/data, one per group (BagWriter.flush between);
    returns the groups."""
    written = groups()
    writer = BagWriter(path, ALL_TOPICS)
    assert writer._storage is not None  # the checksummed fast path
    for group in written:
        for stamp, raw in group:
            writer.write(IMU_DATA, stamp, raw)
        writer.flush()
    writer.close()
    return written


def chunk_records(mcap: Path) -> list[tuple[int, Chunk]]:
    """(byte offset, Chunk) of every chunk, by mcap's record reader."""
    out, data = [], mcap.read_bytes()
    with mcap.open("rb") as stream:
        for rec in StreamReader(stream, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                out.append((data.index(struct.pack("<QQQI", rec.message_start_time,
                                                   rec.message_end_time, rec.uncompressed_size,
                                                   rec.uncompressed_crc)) - 9, rec))
    return out


def test_every_chunk_and_the_file_carry_their_crcs(tmp_path):
    written = record(tmp_path / "bag")
    mcap = tmp_path / "bag" / "bag.mcap"
    data = mcap.read_bytes()
    chunks = chunk_records(mcap)
    assert len(chunks) == GROUPS  # the first also holds the schemas and channels
    for _, chunk in chunks:
        assert chunk.compression == ""  # rosbags' default: the records themselves
        assert chunk.uncompressed_crc == zlib.crc32(chunk.data) != 0
    with mcap.open("rb") as stream:
        footer = next(r for r in StreamReader(stream).records if isinstance(r, Footer))
    with mcap.open("rb") as stream:
        data_end = next(r for r in StreamReader(stream).records if isinstance(r, DataEnd))
    # MCAP spec: the data section is every byte before the DataEnd record (13 bytes, right
    # before rosbags' summary); the summary CRC covers the summary and the footer up to it
    assert data[footer.summary_start - 13] == 0x0F
    assert data_end.data_section_crc == zlib.crc32(data[:footer.summary_start - 13]) != 0
    assert footer.summary_crc == zlib.crc32(data[footer.summary_start:len(data) - 12]) != 0

    expected = [(IMU_DATA, stamp, raw) for group in written for stamp, raw in group]
    with mcap.open("rb") as stream:  # the mcap package, validating every CRC it knows
        seeking = make_reader(stream, validate_crcs=True)
        assert [(c.topic, m.log_time, m.data) for _, c, m in seeking.iter_messages()] == expected
    with mcap.open("rb") as stream:  # also the data-section CRC
        streamed = NonSeekingReader(stream, validate_crcs=True).iter_messages()
        assert [(c.topic, m.log_time, m.data) for _, c, m in streamed] == expected
    with mcap.open("rb") as stream:  # mcap_ros2's decoder
        decoded = list(make_reader(stream, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())
    assert [(c.topic, m.log_time) for _, c, m, _ in decoded] == [e[:2] for e in expected]
    assert decoded[7][3].header.stamp.nanosec == written[0][7][0] % 10**9
    with Reader(tmp_path / "bag") as reader:  # rosbags checks the chunk CRCs too
        got = [(c.topic, t, bytes(r)) for c, t, r in reader.messages()]
    assert got == expected


def test_the_file_is_rosbags_own_but_for_the_crcs(tmp_path):
    """The same messages through rosbags' own Writer (its write, its close_chunk at the same
    points) give the same bytes once the CRC fields are zeroed: the layout is rosbags'."""
    written = record(tmp_path / "ours" / "bag")
    with Writer(tmp_path / "theirs" / "bag", version=9,
                storage_plugin=StoragePlugin.MCAP) as writer:
        store = typestore()
        connections = {t: writer.add_connection(t, m, typestore=store) for t, m in ALL_TOPICS}
        for group in written:
            for stamp, raw in group:
                writer.write(connections[IMU_DATA], stamp, raw)
            writer.storage.close_chunk()
    ours = bytearray((tmp_path / "ours" / "bag" / "bag.mcap").read_bytes())
    theirs = (tmp_path / "theirs" / "bag" / "bag.mcap").read_bytes()
    for at, _ in chunk_records(tmp_path / "ours" / "bag" / "bag.mcap"):
        ours[at + 9 + 24:at + 9 + 28] = bytes(4)
    (summary_start,) = struct.unpack_from("<Q", ours, len(ours) - 8 - 20)
    ours[summary_start - 4:summary_start] = bytes(4)  # DataEnd.data_section_crc
    ours[len(ours) - 12:len(ours) - 8] = bytes(4)  # Footer.summary_crc
    assert bytes(ours) == theirs


def flip_bit(mcap: Path, chunk: int, fraction: float = 0.5) -> int:
    """Flip one bit inside chunk `chunk` (file order, located through the summary's
    ChunkIndex) of the records it holds; returns the chunk's byte offset."""
    with mcap.open("rb") as stream:
        index = sorted(make_reader(stream).get_summary().chunk_indexes,
                       key=lambda c: c.chunk_start_offset)[chunk]
    data = bytearray(mcap.read_bytes())
    first = index.chunk_start_offset + CHUNK_HEAD + len(index.compression) + 8
    at = first + int(fraction * index.compressed_size)
    data[at] ^= 0x10
    mcap.write_bytes(bytes(data))
    return index.chunk_start_offset


def time_range(group: list[tuple[int, bytes]]) -> str:
    return f"log time {group[0][0] / 1e9:.3f} s to {group[-1][0] / 1e9:.3f} s"


def by_batches(source: BagSource) -> list[tuple[int, bytes]]:
    return [(int(t), raw) for b in source.batches([IMU_DATA])
            for t, raw in zip(b.log_ns.tolist(), b.raws())]


@pytest.fixture
def damaged(tmp_path) -> tuple[Path, int, list, list]:
    """A recorded bag with a bit flipped in the chunk of group 2: (bag, that chunk's byte
    offset, the messages of the other groups, those of group 2)."""
    written = record(tmp_path / "bag")
    offset = flip_bit(tmp_path / "bag" / "bag.mcap", 2)
    kept = [m for g, group in enumerate(written) if g != 2 for m in group]
    return tmp_path / "bag", offset, kept, written[2]


def test_a_flipped_bit_is_caught_by_the_mcap_package_and_rosbags(damaged):
    """The CRC is real: readers that are not labtwin's refuse the damaged chunk too."""
    bag, _, _, _ = damaged
    with (bag / "bag.mcap").open("rb") as stream, pytest.raises(CRCValidationError):
        list(make_reader(stream, validate_crcs=True).iter_messages())
    with Reader(bag) as reader, pytest.raises(ReaderError, match="checksum"):
        list(reader.messages())


def test_a_damaged_chunk_is_named_and_skipped_by_every_reader(damaged):
    bag, offset, kept, lost = damaged
    line = (f"chunk at byte {offset} ({time_range(lost)}) is damaged (CRCValidationError: "
            f"crc validation failed in Chunk")
    source = BagSource(bag)
    assert source.complete
    with pytest.warns(BagWarning) as caught:
        got = by_batches(source)
    assert got == kept  # every other chunk exactly, nothing of the bad one
    assert [str(w.message) for w in caught] == source.damaged
    assert len(source.damaged) == 1 and line in source.damaged[0]
    assert source.damaged[0].startswith(f"{bag / 'bag.mcap'}: ")
    assert source.damaged[0].endswith(f"skipped, its {len(lost)} messages are missing")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # named once per chunk, however often it is read
        logged = [(t, bytes(raw)) for _, t, raw in source.messages([IMU_DATA])]
    assert logged == kept and len(source.damaged) == 1
    source.close()

    fresh = BagSource(bag)  # messages() on its own: log-time order from the chunks
    with pytest.warns(BagWarning, match=f"chunk at byte {offset} "):
        assert [(t, bytes(r)) for _, t, r in fresh.messages([IMU_DATA])] == kept
    fresh.close()
    with pytest.warns(BagWarning, match=f"chunk at byte {offset} "):
        direct = [raw for b in iter_chunk_batches(bag / "bag.mcap", [IMU_DATA])
                  for raw in b.raws()]
    assert direct == [raw for _, raw in kept]


def test_a_damaged_chunk_of_a_truncated_recording_is_skipped(damaged):
    """The streamed path (no index: a SIGKILLed recorder's file) counts the lost messages
    from the MessageIndex records after the chunk."""
    bag, offset, kept, lost = damaged
    (bag / "metadata.yaml").unlink()
    mcap = bag / "bag.mcap"
    data = mcap.read_bytes()
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)
    mcap.write_bytes(data[:summary_start - 13 - 100])  # no DataEnd, summary: a killed file
    source = BagSource(bag, warn=False)
    assert not source.complete
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warn=False: the caller reports source.damaged
        got = [(t, bytes(raw)) for _, t, raw in source.messages([IMU_DATA])]
    assert got == kept
    assert source.recovered == len(kept) and "ends inside a record" in source.truncation
    assert len(source.damaged) == 1
    assert (f"chunk at byte {offset} ({time_range(lost)}) is damaged" in source.damaged[0]
            and source.damaged[0].endswith(f"its {len(lost)} messages are missing"))


def by_batches_of(source: BagSource, topic: str) -> list[bytes]:
    return [raw for b in source.batches([topic]) for raw in b.raws()]


def test_a_damaged_chunk_of_another_topic_is_not_read_nor_named(damaged):
    bag, _, _, _ = damaged
    source = BagSource(bag)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert by_batches_of(source, JOINT_STATES) == []
    assert source.damaged == []
    source.close()


def test_a_bag_without_crcs_reads_as_before(tmp_path):
    """rosbags' own files (every CRC 0): nothing to check, no warning, every message."""
    written = groups()
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(IMU_DATA, "sensor_msgs/msg/Imu",
                                           typestore=typestore())
        for group in written:
            for stamp, raw in group:
                writer.write(connection, stamp, raw)
    assert {c.uncompressed_crc for _, c in chunk_records(tmp_path / "bag" / "bag.mcap")} == {0}
    expected = [m for group in written for m in group]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        source = BagSource(tmp_path / "bag")
        assert by_batches(source) == expected
        assert [(t, bytes(r)) for _, t, r in source.messages([IMU_DATA])] == expected
        shutil.copytree(tmp_path / "bag", tmp_path / "killed")
        (tmp_path / "killed" / "metadata.yaml").unlink()
        streamed = BagSource(tmp_path / "killed")
        assert [(t, bytes(r)) for _, t, r in streamed.messages([IMU_DATA])] == expected
    assert source.damaged == streamed.damaged == []
    source.close()


def test_allan_reads_a_damaged_bag_with_a_warning_note(damaged):
    from labtwin.imu_recording import read_bag

    bag, offset, kept, _ = damaged
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rec = read_bag(str(bag))
    assert len(rec.stamps) == len(kept)
    expected_stamps = np.array([t for t, _ in kept])  # the test's IMU stamps are its log times
    assert np.array_equal(rec.stamps, expected_stamps)
    assert any(n.startswith("warning: ") and f"chunk at byte {offset} " in n for n in rec.notes)


def test_labtwin_calibrate_names_the_damaged_chunk_and_the_pose_it_empties(tmp_path, capsys):
    """test_offline's six-position bag (BagWriter: checksummed) with one chunk damaged in
    the middle: no traceback; the chunk is named first, the pose whose window it falls in is
    refused by the existing missing-data rule (a gap of exactly the chunk's time range),
    results.yaml says partial and lists it."""
    import yaml
    from bag_inputs import RATE, scenario_next_to, write_bag
    from mcap.records import Message
    from mcap.stream_reader import breakup_chunk

    from labtwin_cli.cli import main

    window = 2000
    write_bag(tmp_path / "bag", window=window)
    scenario_next_to(tmp_path / "bag", window)
    mcap = tmp_path / "bag" / "bag.mcap"
    chunks = chunk_records(mcap)
    victim = len(chunks) // 2
    at, chunk = chunks[victim]
    lost = sum(isinstance(r, Message) for r in breakup_chunk(chunk))  # by the mcap package
    assert flip_bit(mcap, victim) == at
    t0, t1 = chunk.message_start_time / 1e9, chunk.message_end_time / 1e9

    code = main(["calibrate", str(tmp_path / "bag"), "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 0, err
    lines = err.splitlines()
    first = (f"labtwin calibrate: warning: {mcap}: chunk at byte {at} (log time "
             f"{chunk.message_start_time / 1e9:.3f} s to {chunk.message_end_time / 1e9:.3f} s)"
             " is damaged (CRCValidationError: ")
    assert lines[0].startswith(first), err
    assert lines[0].endswith(f"skipped, its {lost} messages are missing")
    gaps = re.findall(r"warning: pose '[^']+': /imu/data has no samples for [0-9.]+ ms inside "
                      r"the averaging window \(t = ([0-9.]+) \.\. ([0-9.]+) s", err)
    assert len(gaps) == 1, err  # the gap is the chunk: from the sample before to the one after
    a, b = map(float, gaps[0])
    assert t0 - 1 / RATE - 1e-4 <= a <= t0 and t1 <= b + 1e-4 <= t1 + 1 / RATE + 2e-4
    assert "Traceback" not in err
    doc = yaml.safe_load((tmp_path / "out" / "results.yaml").read_text())
    assert doc["run"]["status"] == "partial" and "status partial" in out
    assert doc["run"]["damaged_chunks"] == [lines[0].removeprefix("labtwin calibrate: warning: ")]


def test_a_damaged_message_index_is_named_and_read_around(tmp_path):
    """The MessageIndex records after a chunk have no CRC: one that disagrees with the
    (checksummed) chunk is named and the chunk's records scanned instead: nothing lost."""
    written = record(tmp_path / "bag")
    mcap = tmp_path / "bag" / "bag.mcap"
    with mcap.open("rb") as stream:
        index = sorted(make_reader(stream).get_summary().chunk_indexes,
                       key=lambda c: c.chunk_start_offset)[3]
    (at,) = index.message_index_offsets.values()
    data = bytearray(mcap.read_bytes())
    data[at + 15 + 16 * 5 + 8] ^= 0x04  # message 5's record offset (opcode, length, ...)
    mcap.write_bytes(bytes(data))
    source = BagSource(tmp_path / "bag", warn=False)
    assert by_batches(source) == [m for group in written for m in group]
    assert source.damaged == [f"{mcap}: the MessageIndex records of the chunk at byte "
                              f"{index.chunk_start_offset} are damaged (they do not match its "
                              "records): read by scanning the chunk instead"]
    source.close()


def test_a_damaged_summary_is_named_and_the_file_streamed(tmp_path):
    """A bit flipped in a ChunkIndex (the summary's Footer.summary_crc catches it): the
    index is not used, every chunk is streamed (each CRC still checked)."""
    written = record(tmp_path / "bag")
    mcap = tmp_path / "bag" / "bag.mcap"
    data = bytearray(mcap.read_bytes())
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)
    with mcap.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    at = data.index(struct.pack("<QQQ", first.message_start_time, first.message_end_time,
                                first.chunk_start_offset), summary_start)
    data[at + 16] ^= 0x01  # ChunkIndex.chunk_start_offset: now one byte off
    mcap.write_bytes(bytes(data))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        source = BagSource(tmp_path / "bag")
        assert by_batches(source) == [m for group in written for m in group]
    assert not source.complete and source.damaged == []
    assert source.problem == (f"{mcap}: its summary (the chunk index) is damaged "
                              "(Footer.summary_crc mismatch)")


def test_random_bit_flips_never_give_a_wrong_message_nor_a_silent_loss(tmp_path):
    """60 single-bit flips anywhere in a recorded file (fixed seed): every reader returns
    written messages only, in order, and whatever it misses is named (damaged or problem);
    nothing but BagError is raised."""
    import random

    written = record(tmp_path / "clean")
    expected = [m for group in written for m in group]
    mcap_name = next((tmp_path / "clean").glob("*.mcap")).name  # rosbags: <dir name>.mcap
    clean = (tmp_path / "clean" / mcap_name).read_bytes()
    rng = random.Random(918)
    outcomes = {"exact": 0, "named": 0, "refused": 0}
    for n in range(60):
        bag = tmp_path / f"f{n}"
        shutil.copytree(tmp_path / "clean", bag)
        data = bytearray(clean)
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        (bag / mcap_name).write_bytes(bytes(data))
        for read in ("batches", "messages"):
            try:
                source = BagSource(bag, warn=False)
                got = (by_batches(source) if read == "batches" else
                       [(t, bytes(r)) for _, t, r in source.messages([IMU_DATA])])
                source.close()
            except BagError:
                outcomes["refused"] += 1
                continue
            it = iter(expected)
            assert all(m in it for m in got), (n, read)  # a subsequence of what was written
            if got == expected:
                outcomes["exact"] += 1
            else:
                assert source.damaged or source.problem, (n, read)
                outcomes["named"] += 1
    assert outcomes["named"] >= 80 and outcomes["exact"] >= 4, outcomes  # most bytes: chunks


def test_messages_come_in_rosbags_order(tmp_path):
    """BagSource.messages of a closed bag reads by chunks now (a damaged chunk skipped, not
    the end of the bag): the same order as rosbags' Reader.messages, ties and chunks that
    overlap in time included."""
    imu, other = imu_messages(0, 1500), imu_messages(3, 700)
    writer = BagWriter(tmp_path / "bag", ALL_TOPICS)
    for k, (stamp, raw) in enumerate(imu):
        writer.write(IMU_DATA, stamp if k % 500 else stamp + 2_000_000_000, raw)  # late ones
        if k < len(other):
            writer.write(JOINT_STATES, imu[k][0], other[k][1])  # same log time as the IMU's
        if k % 400 == 399:
            writer.flush()
    writer.close()
    with Reader(tmp_path / "bag") as reader:
        theirs = [(c.topic, t, bytes(r)) for c, t, r in reader.messages()]
    source = BagSource(tmp_path / "bag")
    ours = [(topic, t, bytes(r)) for topic, t, r in source.messages([IMU_DATA, JOINT_STATES])]
    source.close()
    assert len(theirs) == len(imu) + len(other) and ours == theirs
