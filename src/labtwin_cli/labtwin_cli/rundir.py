"""A run directory's ownership and its runner's liveness (issue 18).

`labtwin run` takes its --out directory with an flock on DIR/.labtwin.lock before any process
starts, held until it ends (the kernel drops it when the runner dies, even by SIGKILL), so
two runs into one directory never both start. status.yaml carries the runner's pid and its
process start time (/proc/<pid>/stat field 22, so a reused pid is not mistaken for the
runner); a `running` / `stopping` status whose runner is gone is a run that was interrupted
by its runner's death, and the next `labtwin run` or `labtwin calibrate` there says so and
rewrites status.yaml as `interrupted`.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path
from typing import IO

import yaml

LOCK_NAME = ".labtwin.lock"
LIVE = ("running", "stopping")  # statuses a live runner writes


class DirectoryBusy(RuntimeError):
    """Another runner holds the directory."""


def process_start(pid: int) -> int | None:
    """Start time of `pid` in clock ticks since boot (/proc/<pid>/stat field 22); None when
    there is no such process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat[stat.rindex(")") + 2:].split()[19])  # fields after "(comm)": 3..


def me() -> dict[str, int]:
    """This process' identity as status.yaml records it."""
    pid = os.getpid()
    return {"pid": pid, "pid_start": process_start(pid) or 0}


def alive(pid: int, start: int | None) -> bool:
    """The process `pid` exists and is the one that started at `start` (None: any)."""
    now = process_start(pid)
    return now is not None and (start is None or now == start)


ORPHAN_WAIT_S = 5.0  # a dead runner's nodes (SIGTERM on its death) end within this


def take(out: Path) -> IO[str]:
    """Hold DIR/.labtwin.lock (exclusive, non-blocking) and write this pid into it; the open
    file is the lock (close it, or die, to release; the runner's nodes inherit it). Held by
    a runner that is gone (its nodes still ending): waits up to ORPHAN_WAIT_S. Raises
    DirectoryBusy naming the holder's pid."""
    handle = open(out / LOCK_NAME, "a+")  # noqa: SIM115  (held for the run)
    deadline = time.monotonic() + ORPHAN_WAIT_S
    while True:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip()
            # empty: the holder took the lock and has not yet written its pid; dead: its
            # nodes still hold the lock while they end
            waiting = not holder or (holder.isdigit() and not alive(int(holder), None))
            if waiting and time.monotonic() < deadline:
                time.sleep(0.1)
                continue
            handle.close()
            gone = " (exited; its nodes still hold it)" if holder.isdigit() and not alive(
                int(holder), None) else ""
            raise DirectoryBusy(f"{out} is in use by another labtwin run (pid "
                                f"{holder or 'unknown'}){gone}: choose another --out "
                                "directory") from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


def dead_run(out: Path) -> str | None:
    """If DIR/status.yaml says running/stopping but its runner is gone: rewrite it as
    `interrupted` and return one line saying so; else None."""
    path = out / "status.yaml"
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None
    if not isinstance(doc, dict) or doc.get("status") not in LIVE:
        return None
    pid, start = doc.get("pid"), doc.get("pid_start")
    if isinstance(pid, int) and alive(pid, start if isinstance(start, int) else None):
        return None
    who = f"runner pid {pid}" if isinstance(pid, int) else "its runner (pid not recorded)"
    reason = (f"interrupted: {who} died while the run was {doc['status']} "
              f"(since {doc.get('time', '?')}); the bag holds what was flushed before")
    new = {"status": "interrupted", "reason": reason,
           "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    write_status_file(out, new)
    return f"the previous run in {out} was {reason}"


STATUS_BYTES = 4096  # status.yaml keeps this many bytes allocated: rewritable on a full disk


def write_status_file(out: Path, doc: dict) -> None:
    """DIR/status.yaml, overwritten within the blocks it already has (padded to STATUS_BYTES
    with a comment), so a status still lands when the disk filled during the run."""
    data = yaml.safe_dump(doc, sort_keys=False).encode()
    if len(data) < STATUS_BYTES:
        pad = b"# padding: the file keeps its blocks, so it can be rewritten on a full disk"
        data += pad + b" " * max(0, STATUS_BYTES - len(data) - len(pad) - 1) + b"\n"
    fd = os.open(out / "status.yaml", os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        os.write(fd, data)
        os.ftruncate(fd, len(data))
    finally:
        os.close(fd)
