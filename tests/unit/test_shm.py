"""Zombie Fast DDS shared-memory files are removed, live ones kept (issue 6)."""

from __future__ import annotations

import fcntl
import os
import time

from labtwin_cli import shm


def segment(directory, name: str) -> None:
    (directory / name).write_bytes(b"\0" * 64)
    (directory / f"{name}_el").write_bytes(b"")


def test_unlocked_segments_and_ports_are_removed_locked_ones_kept(tmp_path):
    segment(tmp_path, "fastrtps_00ca7e80b0b89880")  # owner dead: nobody holds the lock
    segment(tmp_path, "fastrtps_port7411")
    (tmp_path / "sem.fastrtps_port7411_mutex").write_bytes(b"")
    segment(tmp_path, "fastrtps_3830c6b6175e9006")  # owner alive: we hold its lock
    (tmp_path / "someone_elses_file_el").write_bytes(b"")
    live = os.open(tmp_path / "fastrtps_3830c6b6175e9006_el", os.O_RDONLY)
    fcntl.flock(live, fcntl.LOCK_EX)
    try:
        assert shm.clean(tmp_path, min_age_s=0.0) == 2
    finally:
        os.close(live)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fastrtps_3830c6b6175e9006", "fastrtps_3830c6b6175e9006_el", "someone_elses_file_el"]


def test_young_files_are_left_alone(tmp_path):
    segment(tmp_path, "fastrtps_00ca7e80b0b89880")
    assert shm.clean(tmp_path, min_age_s=60.0) == 0
    assert len(list(tmp_path.iterdir())) == 2


def test_young_zombies_are_removed_once_old_enough_when_asked_to_wait(tmp_path):
    segment(tmp_path, "fastrtps_00ca7e80b0b89880")  # made now, owner dead
    start = time.monotonic()
    assert shm.clean(tmp_path, min_age_s=0.3, wait_young=True) == 1
    assert time.monotonic() - start >= 0.25  # waited for the guard, not removed at once
    assert list(tmp_path.iterdir()) == []
