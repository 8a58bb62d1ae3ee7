"""Leftover Fast DDS shared-memory files of killed processes (issue 6).

Fast DDS keeps every SHM segment and port in /dev/shm with an `_el` lock file that its owner
holds an flock on while alive (the rule `fastdds shm clean` applies; that tool is not in the
pip wheels). A segment whose lock nobody holds belongs to a dead process: its files are
removed. Files younger than `min_age_s` are left alone, as a process may be between creating
a segment and locking it.
"""

from __future__ import annotations

import fcntl
import os
import re
import time
from pathlib import Path

SHM_DIR = Path("/dev/shm")
LOCK = re.compile(r"^(fastrtps|fastdds)_(port\d{1,5}|[0-9a-z]{16})_el$")


def _locked(path: Path) -> bool:
    """True if a live process holds the lock (or it cannot be checked)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def zombies(shm_dir: Path = SHM_DIR, min_age_s: float = 1.0) -> list[Path]:
    """Lock files of segments and ports whose owner is gone."""
    if not shm_dir.is_dir():
        return []
    now = time.time()
    found = []
    for path in sorted(shm_dir.iterdir()):
        if not LOCK.match(path.name):
            continue
        try:
            age = now - path.stat().st_mtime
        except OSError:
            continue
        if age >= min_age_s and not _locked(path):
            found.append(path)
    return found


def clean(shm_dir: Path = SHM_DIR, min_age_s: float = 1.0, wait_young: bool = False) -> int:
    """Remove the files of every zombie segment / port; the number of them removed. With
    `wait_young`, unlocked files still younger than `min_age_s` are looked at again once
    they are that old (a run that ended within a second of starting its nodes)."""
    if wait_young:
        young = zombies(shm_dir, 0.0)
        if young:
            now = time.time()
            ages = [now - path.stat().st_mtime for path in young if path.exists()]
            time.sleep(max(0.0, min_age_s - min(ages, default=min_age_s)))
    removed = 0
    for lock in zombies(shm_dir, min_age_s):
        base = lock.name[:-len("_el")]
        for name in (base, lock.name, f"sem.{base}_mutex"):
            try:
                (shm_dir / name).unlink()
            except FileNotFoundError:
                pass
        removed += 1
    return removed
