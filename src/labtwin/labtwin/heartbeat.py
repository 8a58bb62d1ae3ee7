"""Liveness (issue 18): every node process beats a heartbeat from its executor, so a node that
stops making progress (SIGSTOP, a deadlocked or endless callback, a starved process) is seen
by the runner and named.

The beat is the mtime of `<LABTWIN_HEARTBEAT_DIR>/<node name>.beat`, touched once a second of
wall time by run_node's steady housekeeping timer: it moves only while the node's executor
runs its callbacks. A file and not a DDS liveliness lease, because the runner is deliberately
rclpy-free (on a real lab it would be one more participant on the lab's domain) and because a
node's DDS threads keep an AUTOMATIC lease alive while its executor is stuck. No rclpy here.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

ENV = "LABTWIN_HEARTBEAT_DIR"
PERIOD_S = 1.0  # wall time between two beats
SUFFIX = ".beat"


class Heartbeat:
    """Call it often (run_node: 10 Hz); it touches the beat file at most once per PERIOD_S.
    Without LABTWIN_HEARTBEAT_DIR (a node started by hand, in a test) it does nothing."""

    def __init__(self, node_name: str, directory: str | None = None) -> None:
        directory = directory if directory is not None else os.environ.get(ENV)
        self.path = Path(directory) / f"{node_name}{SUFFIX}" if directory else None
        self.last = -PERIOD_S

    def __call__(self) -> None:
        now = time.monotonic()
        if self.path is None or now - self.last < PERIOD_S:
            return
        self.last = now
        try:
            self.path.touch()  # an mtime update needs no free block: it works on a full disk
        except OSError:
            pass  # a missing directory must not stop the node: the runner sees no beat


def last_beat(directory: Path, node_name: str) -> float | None:
    """The wall time (time.time()) of a node's last beat, None before its first."""
    try:
        return (directory / f"{node_name}{SUFFIX}").stat().st_mtime
    except OSError:
        return None


PROCESS_STATES = {"R": "running", "S": "sleeping", "D": "in uninterruptible disk sleep",
                  "T": "stopped (SIGSTOP / SIGTSTP)", "t": "stopped by a debugger",
                  "Z": "a zombie", "X": "dead"}


def process_state(pid: int) -> str:
    """What /proc/<pid>/stat says the process is doing, in words ('gone' if it is not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return "gone"
    state = stat[stat.rfind(")") + 2:].split(" ", 1)[0]  # after the (comm) field
    return PROCESS_STATES.get(state, f"in state {state}")
