"""labtwin.bag.BagWriter: its fast write path gives a bag rosbags and mcap read back exactly,
and a flushed bag survives its writer's death (issue 6)."""

from __future__ import annotations

import shutil

import numpy as np

from imu_node.node import imu_serializer
from labtwin import bag as bagio
from labtwin import ros_common as rc
from labtwin.topics import IMU_DATA, RECORDED_TOPICS

TOPICS = [(t, m) for t, m, _ in RECORDED_TOPICS]


def imu_messages(first: int, n: int) -> list[tuple[int, bytes]]:
    stamps = rc.sample_stamp_ns(first + np.arange(n), 400.0)
    rng = np.random.default_rng(first)
    bufs = imu_serializer("uut").build(stamps, {"angular_velocity": rng.normal(size=(n, 3)),
                                                "linear_acceleration": rng.normal(size=(n, 3))})
    return [(int(s), bytes(b)) for s, b in zip(stamps, bufs)]


def test_the_fast_path_writes_a_bag_that_reads_back_exactly(tmp_path):
    messages = imu_messages(0, 3000)  # ~1.1 MB: several chunks of CHUNK_BYTES
    writer = bagio.BagWriter(tmp_path / "bag", TOPICS)
    assert writer._storage is not None  # the fast path is in use with the pinned rosbags
    for stamp, raw in messages:
        writer.write(IMU_DATA, stamp, raw)
    writer.close()
    reader = bagio.open_bag(tmp_path / "bag")
    try:
        assert {c.topic: c.msgcount for c in reader.connections}[IMU_DATA] == len(messages)
        got = [(t, bytes(raw)) for _, t, raw in bagio.iter_raw(reader, [IMU_DATA])]
    finally:
        reader.close()
    assert got == messages
    streamed = bagio.BagSource(tmp_path / "bag")
    assert streamed.complete
    stream = [(t, bytes(r)) for _, t, r in streamed._stream(tmp_path / "bag" / "bag.mcap",
                                                            {IMU_DATA})]
    assert stream == messages and streamed.truncation is None  # the mcap package agrees


def test_what_was_flushed_survives_the_writer_being_killed(tmp_path):
    writer = bagio.BagWriter(tmp_path / "bag", TOPICS)
    flushed, pending = imu_messages(0, 500), imu_messages(500, 40)
    for stamp, raw in flushed:
        writer.write(IMU_DATA, stamp, raw)
    writer.flush()
    for stamp, raw in pending:
        writer.write(IMU_DATA, stamp, raw)
    # what a SIGKILL leaves: the file as the OS has it, no index, no metadata.yaml
    shutil.copytree(tmp_path / "bag", tmp_path / "killed")
    writer.close()
    source = bagio.BagSource(tmp_path / "killed")
    assert not source.complete
    got = [(t, bytes(raw)) for _, t, raw in source.messages([IMU_DATA])]
    assert got == flushed  # every flushed message, nothing half-written
