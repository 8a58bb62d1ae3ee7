"""Disk full (issue 18): the free space under a run directory, the write errors that mean
"no room", and the exit code a node that stopped for want of room exits with. No rclpy: the
runner and the recorder share it.

ENOSPC (no space left), EDQUOT (quota) and EFBIG (file size limit, RLIMIT_FSIZE: CPython
ignores SIGXFSZ, so the write fails instead of killing the process) all end a recording the
same way: the bag keeps its whole chunks (labtwin.bag_source.BagSource reads such a bag).

`Headroom`: blocks a writer holds ahead of its file's end, so that what it still has in memory
lands when another writer takes every free byte (the runner's once-a-second check is too
slow for that one)."""

from __future__ import annotations

import ctypes
import errno
import os
import shutil
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

EXIT_DISK_FULL = 28  # a node that could not write (errno ENOSPC is 28): the runner says why
DISK_ERRNOS = {errno.ENOSPC: "no space left on device", errno.EDQUOT: "disk quota exceeded",
               errno.EFBIG: "file size limit exceeded"}
# The runner stops a run while this much is still free: room for the recorder's pending chunk
# and the bag's summary, the logs, status.yaml and results.yaml (a few MiB at most).
RESERVE_BYTES = 16 * 1024 * 1024


def free_bytes(path: Path) -> int:
    """Bytes an unprivileged writer may still use on the filesystem of `path` (or of its
    nearest existing parent)."""
    path = Path(path)
    while not path.exists() and path != path.parent:
        path = path.parent
    return shutil.disk_usage(path).free


def disk_error(exc: BaseException) -> str | None:
    """Why a write failed for want of room ('no space left on device', ...), None for any
    other failure."""
    return DISK_ERRNOS.get(getattr(exc, "errno", None)) if isinstance(exc, OSError) else None


def mib(n: float) -> str:
    return f"{n / 2**20:.1f} MiB"


HEADROOM_BYTES = 4 * 1024 * 1024  # a bag's blocks ahead of its end: what it holds in memory
# (a chunk of labtwin.mcap_writer.CHUNK_BYTES, the recorder's held messages) fits in half of it
FALLOC_FL_KEEP_SIZE = 0x01


class Headroom:
    """`size` bytes allocated past the end of the file open as `fd` (fallocate with
    FALLOC_FL_KEEP_SIZE: the file's size, so what readers see, is unchanged), renewed as the
    file grows. When the disk is full the renewal fails first (`full` says why) while at
    least half of it is still held, so the writer can flush what it has in memory into it.
    Where the filesystem cannot preallocate, nothing is held (writes fail as they would)."""

    def __init__(self, fd: int, size: int = HEADROOM_BYTES) -> None:
        self.fd, self.size = fd, size
        self.until = 0  # the file offset up to which blocks are held
        self.full: str | None = None  # why the last renewal failed for want of room
        self.supported = True

    def renew(self, end: int) -> None:
        """Hold `size` bytes past `end` (the file's end) again once less than half is left."""
        if self.full is not None or not self.supported or end + self.size // 2 <= self.until:
            return
        try:
            _fallocate(self.fd, end, self.size)
        except OSError as exc:
            if disk_error(exc) is None:  # EOPNOTSUPP, ENOSYS: none held from now on
                self.supported = False
            self.full = disk_error(exc)
            return
        self.until = end + self.size

    def give_back(self) -> None:
        """Free the blocks past the file's end (truncating to its own size)."""
        os.ftruncate(self.fd, os.fstat(self.fd).st_size)
        self.until = 0


def give_back(path: Path) -> None:
    """Headroom.give_back for a closed file."""
    os.truncate(path, os.path.getsize(path))


@lru_cache(maxsize=1)
def _libc_fallocate() -> Callable[..., int] | None:
    call = getattr(ctypes.CDLL(None, use_errno=True), "fallocate", None)
    if call is not None:
        call.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
    return call


def _fallocate(fd: int, offset: int, length: int) -> None:
    call = _libc_fallocate()
    if call is None:  # not glibc: as a filesystem that cannot preallocate
        raise OSError(errno.EOPNOTSUPP, "fallocate is not available")
    if call(fd, FALLOC_FL_KEEP_SIZE, offset, length) != 0:
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code))
