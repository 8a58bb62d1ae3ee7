"""SIGINT / SIGTERM that arrive while a node process is still importing or building its node
(1-2 s of rclpy, numpy and rosbags imports): held here and handed to the node once
labtwin.ros_common.run_node has installed its handlers, so an early Ctrl-C ends the node
cleanly (exit code, no KeyboardInterrupt traceback). No imports beyond the standard library:
a package's __init__ installs it before the heavy imports begin."""

from __future__ import annotations

import signal
import sys

PENDING: list[int] = []  # signal numbers received before run_node took over


def _hold(signum: int, _frame: object) -> None:
    PENDING.append(signum)


def install(executable: str) -> None:
    """Hold SIGINT / SIGTERM from now on, only in the process of `executable` (sys.argv[0]
    ends with it): importing the package elsewhere (pytest) must not take Ctrl-C away."""
    if sys.argv and sys.argv[0].endswith(executable):
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _hold)


def take() -> list[int]:
    """The held signals, in order of arrival (cleared)."""
    held = PENDING[:]
    PENDING.clear()
    return held
