"""Supervising the node processes of a run (labtwin_cli.spawn started them): progress from the
calibration's log, any node's death, heartbeats (Liveness), the free disk (DiskWatch), the
timeout; then the stop, graceful or not, and what each node's exit says."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from labtwin import diskspace, early_signals, heartbeat, log_lines
from labtwin_cli.run_errors import RunError
from labtwin_cli.scenario_check import VIEWER, Scenario
from labtwin_cli.spawn import Launch, Proc

STUCK_EXIT_S = 8.0  # after a node's final RESOURCES line (its own exit guard: 5 s)
LEASE_MIN_S = 2.0  # two missed beats: below that a loaded host's timer jitter would count
_FINISHED: dict[Path, float] = {}  # log -> when the runner first saw its final line


@dataclass
class Run:
    launch: Launch  # what is started, and where its logs go
    on_progress: Callable[[dict], None] | None = None
    timeout_s: float = 3600.0
    procs: list[Proc] = field(default_factory=list)
    stuck: list[str] = field(default_factory=list)  # nodes killed after their work was done
    liveness: Liveness | None = None  # None: no heartbeat watch (a test's own graph)

    @property
    def out(self) -> Path:
        return self.launch.out

    def start(self, env: dict[str, str]) -> None:
        self.launch.start(env, self.procs)

    def proc(self, node: str) -> Proc:
        return next(p for p in self.procs if p.node == node)

    def watch(self) -> None:
        """Until the calibration node exits: progress, and any other node's death."""
        calibration = self.proc("calibration_node")
        deadline = time.monotonic() + self.timeout_s
        offset = 0
        disk = DiskWatch(self.out)
        while True:
            early_signals.raise_if_interrupted()  # one an import swallowed while starting
            offset = self._read_progress(calibration.log_path, offset)
            code = calibration.popen.poll()
            if code is not None:
                self._read_progress(calibration.log_path, offset)
                if code != 0 and disk.full():  # which node's write fails first is a race
                    raise RunError(self._death(calibration, disk_full=True))
                if code != 0:
                    raise RunError(f"calibration_node failed (exit {code}): "
                                   f"{self._last_error(calibration.log_path)}"
                                   + self._driver_report() + disk.note())
                return
            for p in self.procs:
                if p is not calibration and p.popen.poll() is not None:
                    raise RunError(self._death(p, disk.full()) + disk.note())
            if self.liveness is not None:
                self.liveness.check(self.procs)
            disk.check()
            if time.monotonic() > deadline:
                raise RunError(f"run timed out after {self.timeout_s} s")
            time.sleep(0.1)

    def _death(self, p: Proc, disk_full: bool = False) -> str:
        """One line on a node that ended during the run: a full disk (its exit code says so,
        or the disk is full now) first, as its log may be empty, being on that disk."""
        code = p.popen.returncode
        if code == diskspace.EXIT_DISK_FULL or (disk_full and code != 0):
            return (f"disk full: {p.node} could not write under {self.out} and stopped (exit "
                    f"{code}: {self._last_error(p.log_path)}); what it wrote before stays "
                    f"readable; see {p.log_path}")
        return (f"{p.node} died (exit {code}) during the run: {self._last_error(p.log_path)}; "
                f"see {p.log_path}")

    def _read_progress(self, path: Path, offset: int) -> int:
        with open(path) as fh:
            fh.seek(offset)
            text = fh.read()
        end = text.rfind("\n") + 1
        for line in text[:end].splitlines():
            progress = log_lines.parse_progress(line)
            if progress and self.on_progress:
                self.on_progress(progress)
        return offset + len(text[:end].encode())

    def _driver_report(self) -> str:
        """The table driver's last error, if it logged one: a calibration that fails for
        want of data often fails because the controller went away."""
        driver = [p for p in self.procs if p.node == "acutrol_driver"]
        if not driver:
            return ""
        lines = driver[0].log_path.read_text(errors="replace").splitlines()
        errors = [ln.strip() for ln in lines if "[ERROR]" in ln or "Traceback" in ln]
        return f"; acutrol_driver: {errors[-1]}" if errors else ""

    @staticmethod
    def _last_error(path: Path) -> str:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
        errors = [ln for ln in lines if "error" in ln.lower() or "Traceback" in ln]
        return (errors or lines or ["(no output)"])[-1].strip()

    def stop(self, graceful: bool) -> None:
        """Graceful: the sources end first and each node drains and exits: in sim time
        through the clock master's end of stream (a viewer by a SIGTERM), at wall time (no
        clock master) by a SIGTERM to each source, the recorder last. Otherwise SIGTERM to
        all. Whatever is still alive after the timeout is killed."""
        recorder = [p for p in self.procs if p.node == "recorder_node"]
        viewer = [p for p in self.procs if p.node == VIEWER[2]]  # drains nothing: ends at once
        if not graceful:
            self._end(self.procs, self.procs)
        elif any(p.node == "lab_env_node" for p in self.procs):
            self._end([self.proc("lab_env_node"), *viewer], self.procs)
        else:
            sources = [p for p in self.procs if p not in recorder]
            self._end(sources, sources)
            self._end(recorder, recorder)
        for p in self.procs:
            p.log.close()

    def _end(self, signalled: list[Proc], waited: list[Proc], timeout_s: float = 20.0) -> None:
        """SIGTERM to `signalled`, then wait for `waited` (SIGTERM again, then SIGKILL). A node
        whose log ends its work (`RESOURCES ... exit=0`, printed after its bag or results
        were closed) but whose process does not go is killed after STUCK_EXIT_S and noted
        in `stuck`: a teardown that hangs, not a failed node."""
        for p in signalled:
            _stop_signal(p)
        deadline = time.monotonic() + timeout_s
        for p in waited:
            while p.popen.poll() is None and time.monotonic() < deadline:
                finished = finished_at(p.log_path)
                if finished is not None and time.monotonic() - finished > STUCK_EXIT_S:
                    p.popen.kill()
                    p.popen.wait()
                    self.stuck.append(p.node)
                    break
                time.sleep(0.05)
            if p.popen.poll() is None:
                _stop_signal(p)
                try:
                    p.popen.wait(timeout=3.0)
                except subprocess.TimeoutExpired:
                    p.popen.kill()
                    p.popen.wait()

    def stop_failures(self) -> str:
        """After the stop: one line on each node that exited non-zero (a stuck one was killed
        after its work, not failed), '' when none did."""
        failed = [p for p in self.procs if p.popen.returncode != 0 and p.node not in self.stuck]
        if not failed:
            return ""
        return "; ".join(
            self._death(p) if p.popen.returncode == diskspace.EXIT_DISK_FULL  # the tail
            else f"{p.node} exited {p.popen.returncode} while stopping: "
                 f"{self._last_error(p.log_path)}" for p in failed) + f"; see {self.out / 'logs'}"

    def stuck_note(self) -> str:
        what = {"recorder_node": "its bag was closed"}
        return "; ".join(f"{node} did not exit after {what.get(node, 'its work was done')}: "
                         "killed" for node in self.stuck)


def _stop_signal(p: Proc) -> None:
    """SIGTERM, then SIGCONT: a node ends gracefully on either SIGINT or SIGTERM (run_node;
    from its package's import on, labtwin.early_signals holds it), and a process still in the
    interpreter's start-up has it pending (blocked since its fork: spawn._child_setup) until
    its package's import, which then ends it at once. SIGCONT wakes a stopped node so that it
    can end too."""
    if p.popen.poll() is None:
        p.popen.send_signal(signal.SIGTERM)
        p.popen.send_signal(signal.SIGCONT)


def finished_at(log_path: Path) -> float | None:
    """When (monotonic) the runner first saw `RESOURCES ... exit=0` in this node's log:
    the node finished its work cleanly; None while it has not."""
    if log_path in _FINISHED:
        return _FINISHED[log_path]
    try:
        with open(log_path, "rb") as fh:
            fh.seek(max(0, fh.seek(0, os.SEEK_END) - 4096))
            tail = fh.read().decode(errors="replace")
    except OSError:
        return None
    if log_lines.finished_cleanly(tail):
        _FINISHED[log_path] = time.monotonic()
        return _FINISHED[log_path]
    return None


class Liveness:
    """Every node's heartbeat (labtwin.heartbeat, once a second from its executor): a node
    whose last beat is older than `lease_s` (`startup_s` before its first) has stopped
    making progress, and the run fails naming it and its process state. A node that has
    printed its final line is ending (the stuck-exit rule of Run._end applies instead)."""

    def __init__(self, directory: Path, lease_s: float, startup_s: float) -> None:
        self.directory, self.lease_s, self.startup_s = directory, lease_s, startup_s
        self.stopped_since: dict[str, float] = {}  # node -> when its process was seen stopped

    @classmethod
    def of(cls, scenario: Scenario, out: Path) -> Liveness:
        """The calibration's own stall rule: a node is named within stall_timeout_s (the
        lease is half of it, at least LEASE_MIN_S), before the calibration's data watchdog
        (which names topics, not processes) fires."""
        calibration = scenario.sections["calibration_node"]
        lease = max(LEASE_MIN_S, 0.5 * calibration["stall_timeout_s"])
        return cls(out / "logs" / "heartbeat", lease,
                   max(lease, calibration["startup_timeout_s"]))

    def check(self, procs: list[Proc]) -> None:
        now = time.time()
        for p in procs:
            if p.popen.poll() is not None:
                continue
            silent, limit, what = self._silence(p, now)
            if silent > limit and finished_at(p.log_path) is None:  # not ending: stuck
                raise RunError(f"{p.node} stopped making progress: {what} for {silent:.1f} s "
                               f"(limit {limit:g} s, from calibration_node.stall_timeout_s / "
                               f"startup_timeout_s); process {p.popen.pid} is "
                               f"{heartbeat.process_state(p.popen.pid)}; see {p.log_path}")

    def _silence(self, p: Proc, now: float) -> tuple[float, float, str]:
        """(seconds without progress, their limit, what is missing). A stopped process
        (SIGSTOP) counts from when it was first seen stopped, even before its first beat."""
        if heartbeat.process_state(p.popen.pid).startswith("stopped"):
            return now - self.stopped_since.setdefault(p.node, now), self.lease_s, "stopped"
        self.stopped_since.pop(p.node, None)
        beat = heartbeat.last_beat(self.directory, p.node)
        if beat is None:
            return now - p.started, self.startup_s, "no first heartbeat"
        return now - beat, self.lease_s, "no heartbeat"


class DiskWatch:
    """The free space under --out, once a second: the run stops while
    diskspace.RESERVE_BYTES are still free, so the recorder can close its bag whole."""

    def __init__(self, out: Path, period_s: float = 1.0) -> None:
        self.out, self.period_s, self.next = out, period_s, 0.0

    def check(self) -> None:
        if time.monotonic() < self.next:
            return
        self.next = time.monotonic() + self.period_s
        free = diskspace.free_bytes(self.out)
        if free < diskspace.RESERVE_BYTES:
            raise RunError(f"disk full: {diskspace.mib(free)} left under {self.out} (the run "
                           f"stops below {diskspace.mib(diskspace.RESERVE_BYTES)}, so that the "
                           "bag closes whole)")

    def full(self) -> bool:
        """Below the reserve now (a node's failed write is then the full disk's doing)."""
        return diskspace.free_bytes(self.out) < diskspace.RESERVE_BYTES

    def note(self) -> str:
        """A word on the disk for a node's death: its log may say nothing, being on it."""
        free = diskspace.free_bytes(self.out)
        if free >= diskspace.RESERVE_BYTES:
            return ""
        return f"; the disk is full ({diskspace.mib(free)} left under {self.out})"
