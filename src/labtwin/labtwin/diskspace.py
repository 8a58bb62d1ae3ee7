"""Disk full (issue 18): the free space under a run directory, the write errors that mean
"no room", and the exit code a node that stopped for want of room exits with. No rclpy: the
runner and the recorder share it.

ENOSPC (no space left), EDQUOT (quota) and EFBIG (file size limit, RLIMIT_FSIZE: CPython
ignores SIGXFSZ, so the write fails instead of killing the process) all end a recording the
same way: the bag keeps its whole chunks (labtwin.bag.BagSource reads such a bag)."""

from __future__ import annotations

import errno
import shutil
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
