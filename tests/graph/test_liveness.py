"""Issue 18 items 6 and 7 through real `labtwin run` processes: a SIGSTOPped node is named
by the runner within stall_timeout_s (heartbeats), Ctrl-C ends a run in at most 3 s in every
phase without a traceback, and a full disk (a small tmpfs in a mount namespace of its own,
where permitted; else RLIMIT_FSIZE) is reported as such in the output and status.yaml, with
the bag written so far readable."""

from __future__ import annotations

import errno
import os
import re
import resource
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from harness import wait_for
from labtwin.bag_source import BagSource
from labtwin.sampling import sample_index
from labtwin.topics import IMU_DATA
from labtwin_cli import run_errors, scenario_check, supervise

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]
LABTWIN = str(ROOT / ".venv" / "bin" / "labtwin")  # the console script, as a user starts it
TINY = ROOT / "tests" / "data" / "tiny.yaml"
RATE_HZ = 400.0  # tiny.yaml's sample_rate_hz
STALL_S = 6.0  # calibration_node.stall_timeout_s of these runs: the heartbeat lease is 3 s
SLOWNESS = float(os.environ.get("LABTWIN_HOST_SLOWNESS", "1.0"))  # wall-clock bounds scale


def tiny_with_stall(tmp_path: Path) -> Path:
    doc = yaml.safe_load(TINY.read_text())
    doc["calibration_node"]["ros__parameters"]["stall_timeout_s"] = STALL_S
    path = tmp_path / "tiny_stall.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def start(scenario: Path, out: Path, **popen: object) -> subprocess.Popen:
    return subprocess.Popen([LABTWIN, "run", str(scenario), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen)


def progressing(out: Path) -> bool:
    log = out / "logs" / "calibration_node.log"
    return log.exists() and "PROGRESS" in log.read_text(errors="replace")


def node_pid(node: str, out: Path) -> int | None:
    """The pid of the run's `node` process (its executable, with this run's files)."""
    for entry in Path("/proc").iterdir():
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        script = any(arg.endswith(f"/{node}".encode()) for arg in argv[:2])  # python <script>
        if script and str(out).encode() in b" ".join(argv):
            return int(entry.name)
    return None


def tracebacks(out: Path) -> list[str]:
    return [p.name for p in (out / "logs").glob("*.log") if "Traceback" in p.read_text()]


def assert_ended_starting(code: int, output: str, out: Path, signum: int) -> None:
    """`labtwin run` got `signum` while starting and ended, never carrying on: exit 130 (a
    shell's 130 too: killed by the signal, before python's handlers; or CPython's own exit
    after a KeyboardInterrupt) with at most one line, no traceback, and a run directory, if
    any, that says interrupted with no node left. Only within the launcher's interpreter
    start-up, nothing made yet, is it CPython's KeyboardInterrupt instead."""
    if interpreter_start_up(output):
        assert code in (1, 130, -signal.SIGINT) and not out.exists(), output
        return
    assert code in (130, -signum), output
    assert "Traceback" not in output and len(output.splitlines()) <= 1, output
    assert output == "" or "interrupted" in output.lower(), output
    assert not (out / "results.yaml").exists(), output
    if (out / "status.yaml").exists():
        assert yaml.safe_load((out / "status.yaml").read_text())["status"] == "interrupted"
    if (out / "logs").exists():
        assert tracebacks(out) == []
        for node in ("recorder_node", "calibration_node", "imu_node", "turntable_node"):
            assert node_pid(node, out) is None


def interpreter_start_up(output: str) -> bool:
    """The output of a Ctrl-C CPython itself took in the launcher's own start-up, before
    its first line (scripts/labtwin): a KeyboardInterrupt whose frames are all the
    interpreter's (`<frozen ...>`, line 0 of the script). Such a run still ends."""
    frames = re.findall(r'File "([^"]+)", line (\d+)', output)
    return "KeyboardInterrupt" in output and all(
        name.startswith("<frozen") or line == "0" for name, line in frames)


def test_a_sigstopped_calibration_node_is_named_within_stall_timeout_and_the_bag_closes(tmp_path):
    """The case the runner never noticed before (it polled exit codes only): SIGSTOP of the
    calibration node while the schedule runs. The run fails within stall_timeout_s naming the
    node, its pid and its stopped state; status.yaml says so; every node is gone; the bag was
    closed whole (metadata.yaml, indexed)."""
    out = tmp_path / "run"
    process = start(tiny_with_stall(tmp_path), out)
    assert wait_for(lambda: progressing(out), 30.0)
    pid = node_pid("calibration_node", out)
    os.kill(pid, signal.SIGSTOP)
    stopped = time.monotonic()
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 1, output
    # named and every node stopped within stall_timeout_s (on a slower host, scaled)
    assert time.monotonic() - stopped < STALL_S * SLOWNESS, output
    assert "calibration_node stopped making progress: stopped for" in output, output
    assert f"process {pid} is stopped (SIGSTOP / SIGTSTP)" in output, output
    status = yaml.safe_load((out / "status.yaml").read_text())
    assert status["status"] == "failed" and "calibration_node stopped" in status["reason"]
    assert node_pid("calibration_node", out) is None and node_pid("recorder_node", out) is None
    assert BagSource(out / "bag").problem is None  # closed: metadata and summary written


@pytest.mark.parametrize("when", ["importing", "validating", "nodes starting", "running"])
def test_ctrl_c_ends_a_run_within_3_s_in_every_phase_without_a_traceback(tmp_path, when):
    """SIGINT (Ctrl-C) to `labtwin run` while the command imports, while it validates (nodes
    not started), while the node processes import and build their nodes, and while the
    schedule runs: exit 130 within 3 s, one line, no traceback in the output or any node log,
    no node left, and status.yaml (once written) says interrupted. Only within the
    interpreter's own start-up, before labtwin's first line runs, is it Python's
    KeyboardInterrupt, as fast, with nothing started."""
    out = tmp_path / "run"
    process = start(TINY, out)
    if when == "importing":
        time.sleep(0.05)
    elif when == "validating":
        assert wait_for(lambda: out.exists() or process.poll() is not None, 20.0)
    elif when == "nodes starting":
        assert wait_for(lambda: (out / "logs" / "lab_env_node.log").exists(), 20.0)
        time.sleep(0.3)
    else:
        assert wait_for(lambda: progressing(out), 30.0)
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    output, _ = process.communicate(timeout=30)
    took = time.monotonic() - sent
    assert took <= 3.0 * SLOWNESS, (took, output)
    if when == "importing":
        assert_ended_starting(process.returncode, output, out, signal.SIGINT)
        return
    assert process.returncode == 130, output
    assert "Traceback" not in output and "interrupted" in output.lower(), output
    if (out / "logs").exists():
        assert tracebacks(out) == []
        for node in ("recorder_node", "calibration_node", "imu_node", "turntable_node"):
            assert node_pid(node, out) is None
    if (out / "status.yaml").exists():
        assert yaml.safe_load((out / "status.yaml").read_text())["status"] == "interrupted"


def test_a_ctrl_c_that_a_library_swallowed_while_starting_still_ends_the_run(
        tmp_path, monkeypatch, capsys, own_signal_handlers):
    """A Ctrl-C taken inside an extension's import can come out as an ImportError that the
    library itself catches (numpy's C import of datetime, under a fallback import): the run
    must not carry on. Here the start of the node processes swallows it so; the runner's
    watch, which knows the signal came, ends the run as interrupted."""
    from labtwin_cli import cli

    start_nodes = supervise.Run.start

    def start_swallowing(self, env):  # noqa: ANN001
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5.0)  # the handler raises within the sleep
        except KeyboardInterrupt:
            pass  # what a library's `except ImportError` did to it
        start_nodes(self, env)

    monkeypatch.setattr(supervise.Run, "start", start_swallowing)
    out = tmp_path / "run"
    assert cli.main(["run", str(TINY), "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "INTERRUPTED" in err and "Traceback" not in err, err
    assert yaml.safe_load((out / "status.yaml").read_text())["status"] == "interrupted"
    assert not (out / "results.yaml").exists()
    for node in ("recorder_node", "calibration_node", "imu_node", "turntable_node"):
        assert node_pid(node, out) is None


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_at_any_moment_of_the_start_up_ends_the_command(tmp_path, signum):
    """Ctrl-C or SIGTERM 0 to 0.2 s after `labtwin run` starts (the launcher's and the
    interpreters' start-up, the ROS wheels' re-exec, the imports, maybe validation): the
    command ends every time, within 3 s, one line at most (assert_ended_starting); a signal
    lost there would let the run go on and complete (exit 0, results.yaml)."""
    for offset in (0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2):
        out = tmp_path / f"run-{offset}"
        process = start(TINY, out)
        deadline = time.monotonic() + offset
        while time.monotonic() < deadline:  # the offset is the point: no event to wait for
            pass
        sent = time.monotonic()
        process.send_signal(signum)
        output, _ = process.communicate(timeout=60)
        took = time.monotonic() - sent
        assert took <= 3.0 * SLOWNESS, (offset, took, output)
        assert_ended_starting(process.returncode, output, out, signum)


def tmpfs_permitted() -> bool:
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=1m tmpfs /mnt"],
                           capture_output=True)
    return probe.returncode == 0


FILL = """
set -u
mount -t tmpfs -o size={size} tmpfs {mount}
{labtwin} run {scenario} --out {mount}/run > {mount}/output.txt 2>&1
echo "exit=$?" >> {mount}/output.txt
rm -f {mount}/filler
cp -r {mount}/output.txt {mount}/run {copy}/
"""


def run_on_small_disk(tmp_path: Path, size: str,
                      during: Callable[[Path, subprocess.Popen], None] | None = None,
                      scenario: Path = TINY) -> tuple[str, Path]:
    """`labtwin run tiny.yaml` on a tmpfs of `size` of its own; `during(disk, process)` runs
    meanwhile, `disk` being the tmpfs as this process sees it (/proc/PID/root: the mount
    namespace's view); the output and the run directory copied out before it goes."""
    disk = tmp_path / "disk"
    script = FILL.format(size=size, mount=disk, labtwin=LABTWIN, scenario=scenario,
                         copy=tmp_path)
    disk.mkdir()
    process = subprocess.Popen(["unshare", "-m", "sh", "-c", script])
    try:
        if during is not None:
            during(Path(f"/proc/{process.pid}/root{disk}"), process)
        assert process.wait(timeout=120) == 0
    finally:
        if process.poll() is None:
            process.kill()
    return (tmp_path / "output.txt").read_text(), tmp_path / "run"


class Filler:
    """Another writer that takes every free byte of the disk once /imu/data has flowed for
    FLOWING_S: `before` is then the newest sim time the calibration had reached (its
    PROGRESS lines, timed as this test first saw them) at least FLOWING_S before the fill."""

    FLOWING_S = 1.0

    def __init__(self) -> None:
        self.seen: list[tuple[float, float]] = []  # (monotonic, sim_time) per PROGRESS line
        self.before = 0.0

    def __call__(self, disk: Path, process: subprocess.Popen) -> None:
        log = disk / "run" / "logs" / "calibration_node.log"

        def flowing() -> bool:
            text = log.read_text(errors="replace") if log.exists() else ""
            for sim in re.findall(r"PROGRESS .*sim_time=([\d.]+)", text)[len(self.seen):]:
                self.seen.append((time.monotonic(), float(sim)))
            first = next((t for t, sim in self.seen if sim > 0), None)
            return process.poll() is not None or (
                first is not None and time.monotonic() - first >= self.FLOWING_S)

        assert wait_for(flowing, 60 * SLOWNESS) and process.poll() is None, self.seen
        filled = time.monotonic()
        self.before = max(sim for t, sim in self.seen if t <= filled - self.FLOWING_S)
        fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
        try:
            while os.write(fd, bytes(2**20)):
                pass
        except OSError as exc:
            assert exc.errno == errno.ENOSPC, exc
        finally:
            os.close(fd)


def run_with_file_size_limit(tmp_path: Path, limit: int) -> tuple[str, Path]:
    """Where no tmpfs can be mounted: every file of the run limited to `limit` bytes
    (RLIMIT_FSIZE: the recorder's write fails with EFBIG, CPython ignoring SIGXFSZ)."""
    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    process = start(TINY, tmp_path / "run", preexec_fn=limited)
    output, _ = process.communicate(timeout=120)
    return output + f"exit={process.returncode}\n", tmp_path / "run"


def test_a_disk_that_fills_during_the_run_is_reported_and_the_bag_so_far_reads(tmp_path):
    """The disk fills under the running schedule (another writer takes every free byte):
    the runner says 'disk full' (the recorder's own log may be empty, being on that disk),
    status.yaml says so (rewritten in its own blocks), and the bag reads back with every
    /imu/data message from the first one on, none missing, at least up to where the graph
    was a second before the fill (chunks closed at least once a second; what the recorder
    held in memory went into the bag's headroom)."""
    if tmpfs_permitted():
        filler = Filler()
        # 5 s static windows: the schedule outlasts the fill (after 1 s of data) at any
        # speed, rather than ending while the filler writes (tiny.yaml: 2-3 s flat out)
        doc = yaml.safe_load(TINY.read_text())
        doc["calibration_node"]["ros__parameters"]["static_window_s"] = 5.0
        longer = tmp_path / "longer.yaml"
        longer.write_text(yaml.safe_dump(doc))
        output, out = run_on_small_disk(tmp_path, "48m", filler, longer)
        indices = [sample_index(stamp, RATE_HZ)
                   for _, stamp, _ in BagSource(out / "bag").messages([IMU_DATA])]
        assert indices == list(range(len(indices))), "a gap in /imu/data"
        assert len(indices) > filler.before * RATE_HZ, (len(indices), filler.before)
        expected = "disk full"
    else:
        output, out = run_with_file_size_limit(tmp_path, 3 * 2**20)
        expected = "file size limit exceeded"
    assert "exit=1" in output, output
    assert "labtwin run: FAILED: disk full" in output and "Traceback" not in output, output
    status = yaml.safe_load((out / "status.yaml").read_text())
    assert status["status"] == "failed" and "disk full" in status["reason"], status
    assert expected in output, output
    source = BagSource(out / "bag")
    assert sum(1 for _ in source.messages([IMU_DATA])) > 0


def test_a_disk_too_small_for_the_schedule_is_refused_before_anything_starts(tmp_path):
    """8 MiB free and a schedule whose averaging windows alone need 7.5 s x 400 Hz x 1300
    bytes (3.72 MiB) plus the 16 MiB reserve = 19.7 MiB: refused at once, naming both
    figures, no node started. (Without a tmpfs, the same rule on an 8 MiB figure.)"""
    if tmpfs_permitted():
        output, out = run_on_small_disk(tmp_path, "8m")
        assert "exit=1" in output and not (out / "logs").exists(), output
    else:
        with pytest.raises(run_errors.RunError) as refused:
            scenario_check.check_disk_before(tmp_path, scenario_check.validate_scenario(TINY),
                                             free=8 * 2**20)
        output = str(refused.value)
    assert "disk full: 8.0 MiB free" in output and "needs at least 19.7 MiB" in output, output
