"""SIGINT / SIGTERM that arrive while a node process is still starting (1-2 s of rclpy, numpy
and rosbags imports, then building its node): no KeyboardInterrupt traceback, and no wait.
While the process only imports, nothing exists to clean up, so it ends at once (one line, exit
128 + signal); once labtwin.ros_common.run_node begins building the node (`hold()`), a signal
is held and handed to the node when its handlers are in place (a recorder then closes its
bag). No imports beyond the standard library: a package's __init__ installs it before the
heavy imports begin."""

from __future__ import annotations

import os
import signal
import sys

PENDING: list[int] = []  # signal numbers received before run_node took over
INSTALLED: list[str] = []  # the executable whose process this is, once install() matched


def _hold(signum: int, _frame: object) -> None:
    PENDING.append(signum)


def _end_now(message: str, code: int) -> None:
    """One line and the exit, nothing to clean up (no interpreter teardown either)."""
    sys.stderr.write(message + "\n")
    sys.stderr.flush()
    os._exit(code)


def _leave(signum: int, _frame: object) -> None:
    _end_now(f"{INSTALLED[0]}: {signal.Signals(signum).name} while starting: ended before "
             "anything was started", 128 + signum)


def _process_of(executable: str) -> bool:
    """This process runs `executable` (sys.argv[0] ends with it): importing the package
    elsewhere (pytest) must not take Ctrl-C away."""
    return bool(sys.argv) and sys.argv[0].endswith(executable)


def install(executable: str) -> None:
    """End at once on SIGINT / SIGTERM from now on, only in the process of `executable`."""
    if _process_of(executable) and not INSTALLED:
        INSTALLED.append(executable)
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _leave)


def hold() -> None:
    """From now on (the node is being built: it may open files) hold the signals for
    run_node instead of ending; nothing where install() did not match."""
    if INSTALLED:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _hold)


def take() -> list[int]:
    """The held signals, in order of arrival (cleared)."""
    held = PENDING[:]
    PENDING.clear()
    return held


def exit_quietly(executable: str, message: str) -> None:
    """For a command (not a node): a Ctrl-C while it is still importing prints `message` and
    exits 130 at once, nothing having started yet; the command's main restores Python's own
    handler (KeyboardInterrupt) once it can clean up after itself."""
    if _process_of(executable):
        signal.signal(signal.SIGINT, lambda _signum, _frame: _end_now(message, 130))
