"""SIGINT / SIGTERM that arrive while a process is still starting (1-2 s of rclpy, numpy and
rosbags imports, then building its node): no KeyboardInterrupt traceback, no wait, and never
lost. While the process only imports, nothing exists to clean up, so it ends at once (one
line); once labtwin.ros_common.run_node begins building the node (`hold()`), a signal is
held and handed to the node when its handlers are in place (a recorder then closes its bag).

Before labtwin's first line runs, CPython's own start-up can lose a signal: its check of a
script path (pymain_get_importer, `python <script>`) prints a KeyboardInterrupt ("Failed
checking if argv[0] is an import path entry") and carries on, and the ROS wheels' bootstrap
re-executes python (a signal taken just before the exec is gone). So whoever starts a
labtwin process holds both signals blocked across that start-up (the `labtwin` launcher,
the runner for its nodes); `release()` unblocks them once the handlers here are installed,
and a signal that came meanwhile is delivered then. A Ctrl-C CPython took and printed anyway
(`python <script>` started by anything else) is found in sys.last_value (`swallowed()`).
No imports beyond the standard library: a package's __init__ installs it before the heavy
imports begin."""

from __future__ import annotations

import os
import signal
import sys

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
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


def _run_as_module(module: str) -> bool:
    args = getattr(sys, "orig_argv", [])
    return any(a == "-m" and b == module for a, b in zip(args, args[1:]))


def _process_of(executable: str, module: str | None = None) -> bool:
    """This process runs `executable` (sys.argv[0] ends with it) or `python -m module`:
    importing the package elsewhere (pytest) must not take Ctrl-C away."""
    script = bool(sys.argv) and sys.argv[0].endswith(executable)
    return script or (module is not None and _run_as_module(module))


def swallowed() -> bool:
    """CPython's start-up already took a Ctrl-C, printed it and carried on (module
    docstring): the KeyboardInterrupt is left in sys.last_value by PyErr_Print."""
    last = getattr(sys, "last_exc", None) or getattr(sys, "last_value", None)
    return isinstance(last, KeyboardInterrupt)


def release() -> None:
    """Unblock SIGINT / SIGTERM (blocked by whoever started this process, through the
    interpreter's start-up): one that arrived meanwhile goes to the handlers now in place."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def install(executable: str) -> None:
    """End at once on SIGINT / SIGTERM from now on, only in the process of `executable`,
    including for a signal that came before (held blocked, or taken by CPython)."""
    if _process_of(executable) and not INSTALLED:
        INSTALLED.append(executable)
        for signum in STOP_SIGNALS:
            signal.signal(signum, _leave)
        if swallowed():
            _leave(signal.SIGINT, None)
        release()


def hold() -> None:
    """From now on (the node is being built: it may open files) hold the signals for
    run_node instead of ending; nothing where install() did not match."""
    if INSTALLED:
        for signum in STOP_SIGNALS:
            signal.signal(signum, _hold)


def take() -> list[int]:
    """The held signals, in order of arrival (cleared)."""
    held = PENDING[:]
    PENDING.clear()
    return held


INTERRUPTS: list[int] = []  # the stop signals a command's interrupt() took


def interrupt(signum: int, _frame: object) -> None:
    """A command's SIGINT / SIGTERM handler: the KeyboardInterrupt of a Ctrl-C, remembered.
    Raised inside an extension module's import it can come out as another exception (numpy:
    ImportError "could not import module datetime"), which a library's `except ImportError`
    may even swallow: `interrupted()` and `raise_if_interrupted()` still know."""
    INTERRUPTS.append(signum)
    raise KeyboardInterrupt


def interrupted() -> bool:
    """interrupt() was called in this process."""
    return bool(INTERRUPTS)


def raise_if_interrupted() -> None:
    """For a command's long-running loop: a stop that an import swallowed takes effect here."""
    if INTERRUPTS:
        raise KeyboardInterrupt


def exit_quietly(executable: str, module: str, command: str) -> None:
    """For a command (not a node), started as `executable` or `python -m module`: a Ctrl-C
    or SIGTERM while it is still importing (or before: held, or taken by CPython) prints
    `<command>: interrupted (...) before anything started` and exits 130 at once, nothing
    having started yet; the command's main sets its own handlers (KeyboardInterrupt) once
    it can clean up after itself."""
    if not _process_of(executable, module):
        return

    def end(signum: int, _frame: object) -> None:
        what = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
        _end_now(f"{command}: interrupted ({what}) before anything started", 130)

    for signum in STOP_SIGNALS:
        signal.signal(signum, end)
    if swallowed():
        end(signal.SIGINT, None)
    release()
