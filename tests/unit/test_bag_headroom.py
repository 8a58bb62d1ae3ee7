"""BagWriter on a disk that fills (issue 24): chunks closed by size and by time, blocks held
past the .mcap's end (diskspace.Headroom) and given back at close, and on a real full disk
(a small tmpfs in a mount namespace of its own) every message written before the fill reads
back, those still in memory included (disk_full, salvage)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from bag_inputs import ALL_TOPICS, imu_messages

from labtwin.bag_source import BagSource
from labtwin.diskspace import HEADROOM_BYTES
from labtwin.mcap_writer import CHUNK_BYTES, BagWriter
from labtwin.topics import IMU_DATA


def allocated(path) -> int:
    return path.stat().st_blocks * 512


def test_a_chunk_is_closed_after_chunk_seconds_even_below_chunk_bytes(tmp_path):
    """chunk_seconds 0: every write closes its chunk (a second's wall time, at the default),
    so each message is in the file at once, far below CHUNK_BYTES."""
    writer = BagWriter(tmp_path / "bag", ALL_TOPICS, chunk_seconds=0.0)
    mcap = tmp_path / "bag" / "bag.mcap"
    sizes = []
    for stamp, raw in imu_messages(0, 3):
        writer.write(IMU_DATA, stamp, raw)
        sizes.append(mcap.stat().st_size)
    assert sizes[0] < sizes[1] < sizes[2] < CHUNK_BYTES
    writer.close()
    assert [s for _, s, _ in BagSource(tmp_path / "bag").messages([IMU_DATA])] == [
        stamp for stamp, _ in imu_messages(0, 3)]


def test_the_bag_holds_headroom_past_its_end_while_written_and_gives_it_back(tmp_path):
    writer = BagWriter(tmp_path / "bag", ALL_TOPICS)
    mcap = tmp_path / "bag" / "bag.mcap"
    if writer._room is None or not writer._room.supported:
        pytest.fail("no fast path or no fallocate here: the headroom is not exercised")
    for start in range(0, 6000, 1000):  # ~2.2 MB: past the first renewal
        for stamp, raw in imu_messages(start, 1000):
            writer.write(IMU_DATA, stamp, raw)
        writer.flush()
        assert allocated(mcap) >= mcap.stat().st_size + HEADROOM_BYTES // 2
    assert writer.disk_full is None
    writer.close()
    assert allocated(mcap) < mcap.stat().st_size + 64 * 1024  # given back (blocks, metadata)
    assert BagSource(tmp_path / "bag").problem is None


FULL_DISK = """
import os, sys
from pathlib import Path
sys.path[:0] = [{tests!r}]
from bag_inputs import ALL_TOPICS, imu_messages
from labtwin.bag_source import BagSource
from labtwin.mcap_writer import BagWriter
from labtwin.topics import IMU_DATA
disk = Path({disk!r})
writer = BagWriter(disk / "bag", ALL_TOPICS, chunk_seconds=3600.0)
written, start = 0, 0
fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
try:  # another writer takes every free byte while the bag's chunk is still in memory
    while os.write(fd, bytes(2**16)):
        pass
except OSError:
    pass
while writer.disk_full is None:  # the writer notices at its next renewal
    for stamp, raw in imu_messages(start, 100):
        writer.write(IMU_DATA, stamp, raw)
    written, start = written + 100, start + 100
    assert written < 100000, "the disk never looked full"
for stamp, raw in imu_messages(start, 50):  # still arriving: held, then salvaged
    writer.write(IMU_DATA, stamp, raw)
written += 50
writer.salvage()
os.remove(disk / "filler")
read = [s for _, s, _ in BagSource(disk / "bag").messages([IMU_DATA])]
assert read == [s for s, _ in imu_messages(0, written)], (len(read), written)
print(f"disk_full={{writer.disk_full}} written={{written}} read={{len(read)}}")
"""


def test_on_a_full_disk_every_message_written_reads_back_from_the_headroom(tmp_path):
    """A 16 MiB tmpfs filled by another writer while the bag's pending chunk (never closed by
    time here) is in memory: the writer says disk_full at its next headroom renewal, takes
    50 more messages, and salvage() writes them all into the headroom: the bag reads back
    every message, in order, with no summary."""
    disk = tmp_path / "disk"
    disk.mkdir()
    code = FULL_DISK.format(tests=str(Path(__file__).parent), disk=str(disk))
    script = f"mount -t tmpfs -o size=16m tmpfs {disk} && exec {sys.executable} -c \"$0\""
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs tmpfs /mnt"],
                           capture_output=True)
    if probe.returncode != 0:
        pytest.skip("no tmpfs can be mounted here (unshare -m): the full disk cannot be made")
    done = subprocess.run(["unshare", "-m", "sh", "-c", script, textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "disk_full=no space left on device" in done.stdout, done.stdout
