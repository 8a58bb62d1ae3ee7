"""labtwin.mcap_writer.BagWriter: its fast write path gives a bag rosbags and mcap read back
exactly, and a flushed bag survives its writer's death (issue 6)."""

from __future__ import annotations

import shutil
import struct

from bag_inputs import ALL_TOPICS, imu_messages

from labtwin.bag_source import BagSource, iter_raw, open_bag
from labtwin.mcap_chunks import iter_chunk_batches
from labtwin.mcap_writer import BagWriter
from labtwin.topics import IMU_DATA


def test_the_fast_path_writes_a_bag_that_reads_back_exactly(tmp_path):
    messages = imu_messages(0, 3000)  # ~1.1 MB: several chunks of CHUNK_BYTES
    writer = BagWriter(tmp_path / "bag", ALL_TOPICS)
    assert writer._storage is not None  # the fast path is in use with the pinned rosbags
    for stamp, raw in messages:
        writer.write(IMU_DATA, stamp, raw)
    writer.close()
    reader = open_bag(tmp_path / "bag")
    try:
        assert {c.topic: c.msgcount for c in reader.connections}[IMU_DATA] == len(messages)
        got = [(t, bytes(raw)) for _, t, raw in iter_raw(reader, [IMU_DATA])]
    finally:
        reader.close()
    assert got == messages
    streamed = BagSource(tmp_path / "bag")
    assert streamed.complete
    stream = [(t, bytes(r)) for _, t, r in streamed._stream(tmp_path / "bag" / "bag.mcap",
                                                            {IMU_DATA})]
    assert stream == messages and streamed.truncation is None  # the mcap package agrees


def test_what_was_flushed_survives_the_writer_being_killed(tmp_path):
    writer = BagWriter(tmp_path / "bag", ALL_TOPICS)
    flushed, pending = imu_messages(0, 500), imu_messages(500, 40)
    for stamp, raw in flushed:
        writer.write(IMU_DATA, stamp, raw)
    writer.flush()
    for stamp, raw in pending:
        writer.write(IMU_DATA, stamp, raw)
    # what a SIGKILL leaves: the file as the OS has it, no index, no metadata.yaml
    shutil.copytree(tmp_path / "bag", tmp_path / "killed")
    writer.close()
    source = BagSource(tmp_path / "killed")
    assert not source.complete
    got = [(t, bytes(raw)) for _, t, raw in source.messages([IMU_DATA])]
    assert got == flushed  # every flushed message, nothing half-written


def _topic_messages(source: BagSource, topics: list[str], batches: bool
                    ) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {t: [] for t in topics}
    if batches:
        for batch in source.batches(topics):
            out[batch.topic] += batch.raws()
    else:
        for topic, _, raw in source.messages(topics):
            out[topic].append(bytes(raw))
    return out


def test_reading_by_chunks_gives_each_topic_the_messages_rosbags_reads(tmp_path):
    imu, other = imu_messages(0, 2500), imu_messages(7, 1200)  # several chunks, interleaved
    writer = BagWriter(tmp_path / "bag", ALL_TOPICS)
    for k, (stamp, raw) in enumerate(imu):
        writer.write(IMU_DATA, stamp, raw)
        if k < len(other):
            writer.write("/uut/true_motion", other[k][0], other[k][1][:40 + k % 17])
    writer.close()
    source = BagSource(tmp_path / "bag")
    assert [path for path, _ in source._chunk_readable_files()] == [tmp_path / "bag" / "bag.mcap"]
    topics = [IMU_DATA, "/uut/true_motion"]
    by_chunks = _topic_messages(source, topics, batches=True)
    assert by_chunks == _topic_messages(source, topics, batches=False)
    assert by_chunks[IMU_DATA] == [raw for _, raw in imu]
    assert len(by_chunks["/uut/true_motion"]) == len(other)


def test_chunks_without_message_indexes_and_compressed_chunks_are_read(tmp_path):
    """An MCAP file of another writer (the mcap package's): lz4 chunks, chunk index but no
    MessageIndex records, so each chunk's records are scanned."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, IndexType, Writer

    messages = imu_messages(0, 900)
    path = tmp_path / "other.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream, chunk_size=64 * 1024, compression=CompressionType.LZ4,
                        index_types=IndexType.CHUNK)
        writer.start()
        schema = writer.register_schema("sensor_msgs/msg/Imu", "ros2msg", b"")
        imu = writer.register_channel(IMU_DATA, "cdr", schema)
        clock = writer.register_channel("/clock", "cdr", schema)
        for k, (stamp, raw) in enumerate(messages):
            writer.add_message(imu, stamp, raw, stamp, sequence=k)
            writer.add_message(clock, stamp, b"\0\1\0\0" + raw[4:12], stamp)
        writer.finish()
    with path.open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert {c.compression for c in chunks} == {"lz4"}
    assert not any(c.message_index_offsets for c in chunks)
    batches = list(iter_chunk_batches(path, [IMU_DATA]))
    assert len(batches) > 3 and {b.topic for b in batches} == {IMU_DATA}
    assert [raw for b in batches for raw in b.raws()] == [raw for _, raw in messages]


def test_write_stamped_writes_what_write_writes(tmp_path):
    messages = imu_messages(0, 1500)  # several chunks
    one = BagWriter(tmp_path / "one", ALL_TOPICS)
    many = BagWriter(tmp_path / "many", ALL_TOPICS)
    for stamp, raw in messages:
        one.write(IMU_DATA, stamp, raw)
    for lo in range(0, len(messages), 256):
        last = many.write_stamped(IMU_DATA, [raw for _, raw in messages[lo:lo + 256]])
        assert last == messages[min(lo + 256, len(messages)) - 1][0]
    odd = [b"\0\1\0\0" + struct.pack("<iI", 99, k) + bytes(k) for k in range(10)]  # one by one
    one_odd = [(99 * 10**9 + k, raw) for k, raw in enumerate(odd)]
    for stamp, raw in one_odd:
        one.write("/uut/true_motion", stamp, raw)
    many.write_stamped("/uut/true_motion", odd)
    one.close()
    many.close()
    read = {}
    for name in ("one", "many"):
        source = BagSource(tmp_path / name)
        read[name] = [(t, ts, bytes(r)) for t, ts, r in
                      source.messages([IMU_DATA, "/uut/true_motion"])]
        source.close()
    assert read["one"] == read["many"]
    assert [(ts, r) for t, ts, r in read["many"] if t == IMU_DATA] == messages
