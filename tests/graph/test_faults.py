"""Faults across the node graph (issue 6): a node killed mid-run, Ctrl-C on the runner.
Real processes started by `labtwin run`, real signals, the real bag."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import slowness
from harness import SCENARIOS
from labtwin.bag_source import BagSource, iter_raw, open_bag
from labtwin.sampling import sample_index
from labtwin_cli import shm

LABTWIN = [sys.executable, "-m", "labtwin_cli.cli"]
NODES = ("lab_env_node", "turntable_node", "imu_node", "calibration_node", "recorder_node")


def children(pid: int) -> dict[str, int]:
    """Node name -> pid of the runner's child processes (from /proc)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        names = [Path(arg.decode()).name for arg in cmdline[:2]]  # python, then the script
        node = next((n for n in names if n.endswith("_node")), None)
        if ppid == pid and node:
            found[node] = int(entry.name)
    return found


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def shm_segments(pid: int) -> set[Path]:
    """The Fast DDS shared-memory segments and ports process `pid` has mapped (this run's
    own: the ports are its leased domain's, the segments its participants')."""
    maps = Path(f"/proc/{pid}/maps").read_text().splitlines()
    return {Path(line.split()[-1]) for line in maps
            if "/dev/shm/fastrtps_" in line or "/dev/shm/fastdds_" in line}


def status(out: Path) -> dict:
    path = out / "status.yaml"
    return yaml.safe_load(path.read_text()) if path.is_file() else {}


def short_ideal(tmp_path: Path, turns: int, extra: str = "") -> Path:
    """ideal.yaml with `turns` turns per rate pose (9 s each at its 40 deg/s) instead of 10
    (90 s), plus `extra` node blocks: a run that reaches its second pose in seconds and still
    has minutes of sim time left (the static poses keep their 10 s) when it is stopped."""
    text = (SCENARIOS / "ideal.yaml").read_text()
    assert "    rate_turns: 10\n" in text
    path = tmp_path / "ideal_short.yaml"
    path.write_text(text.replace("    rate_turns: 10\n", f"    rate_turns: {turns}\n") + extra)
    return path


# The first pose of short_ideal(turns=2): 18 s. The runs are stopped once the calibration has
# closed it, but the recorder may be ideal.yaml's default 4 s of sim time behind (its credit
# window), so a third of the pose is asked of the bag, as 30 s were of ideal.yaml's 90 s.
FIRST_POSE_S = 18.0


def start_run(out: Path, scenario: Path, step: int = 2
              ) -> tuple[subprocess.Popen, dict[str, int]]:
    """`labtwin run SCENARIO` until its calibration reaches `step`; its node pids."""
    runner = subprocess.Popen([*LABTWIN, "run", str(scenario), "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        log = out / "logs" / "calibration_node.log"
        if log.is_file() and f"PROGRESS step={step}" in log.read_text():
            pids = children(runner.pid)
            assert set(NODES) <= set(pids), pids
            return runner, pids
        time.sleep(0.05)
    runner.kill()
    pytest.fail("the calibration never reached its second pose")


@pytest.mark.graph
def test_a_killed_node_is_named_the_run_fails_and_the_bag_stays_readable(tmp_path):
    out = tmp_path / "run"
    runner, pids = start_run(out, short_ideal(tmp_path, turns=2))
    segments = shm_segments(pids["imu_node"])
    assert segments, "the IMU node maps no shared-memory segment"
    os.kill(pids["imu_node"], signal.SIGKILL)
    killed = time.monotonic()
    bound = slowness.scaled(2.0)  # 2 s on the reference machine
    while "imu_node" not in status(out).get("reason", ""):
        assert time.monotonic() - killed < bound, f"not noticed within {bound:.1f} s: " \
            f"{status(out)}"
        time.sleep(0.02)
    _, err = runner.communicate(timeout=60)
    assert runner.returncode == 1
    assert "FAILED" in err and "imu_node died" in err
    assert status(out)["status"] == "failed" and "imu_node" in status(out)["reason"]
    assert not (out / "results.yaml").exists()  # never a results.yaml that looks valid
    assert not any(alive(pid) for pid in pids.values())
    # the killed node's segments were removed (no lock of theirs left unheld); only this
    # run's are looked at: a test in another process (pytest-xdist) may be between a kill and
    # its cleaning
    locks = {p.with_name(p.name + "_el") for p in segments}
    assert [lock for lock in shm.zombies(min_age_s=0.0) if lock in locks] == []
    reader = open_bag(out / "bag")  # closed with its index by the recorder
    try:
        imu = sum(1 for _ in iter_raw(reader, ["/imu/data"]))
    finally:
        reader.close()
    assert imu > 400 * FIRST_POSE_S / 3  # the pose done before the kill is in the bag


@pytest.mark.graph
def test_ctrl_c_stops_every_node_closes_the_bag_and_reports_interrupted(tmp_path):
    out = tmp_path / "run"
    runner, pids = start_run(out, short_ideal(tmp_path, turns=2))
    runner.send_signal(signal.SIGINT)
    _, err = runner.communicate(timeout=60)
    assert runner.returncode == 130, err
    assert "INTERRUPTED" in err
    assert status(out)["status"] == "interrupted"
    assert not (out / "results.yaml").exists()
    assert not any(alive(pid) for pid in pids.values())
    reader = open_bag(out / "bag")
    try:
        # the pose done before the stop is in the bag
        assert sum(1 for _ in iter_raw(reader, ["/joint_states"])) > 400 * FIRST_POSE_S / 3
    finally:
        reader.close()


@pytest.mark.graph
def test_a_killed_recorder_leaves_a_bag_that_recovers_what_it_recorded(tmp_path):
    # The recorder may run 0.1 s of sim time behind the clock (credit window) and lose what
    # came after its last flush (every 10 ms of wall time), so the samples the graph
    # produced bound what it can have recorded from above, and it records nearly all of
    # them: killed after four rate poses of two turns (~80 s of sim, ~32000 samples), 1 %
    # is ~300 samples; it lost 45-70 in trials (the 0.1 s window: 40 samples, plus a flush).
    scenario = short_ideal(tmp_path, turns=2, extra="recorder_node:\n  ros__parameters:\n"
                           "    credit_window_s: 0.1\n    flush_period_s: 0.01\n")
    out = tmp_path / "run"
    runner, pids = start_run(out, scenario, step=5)
    os.kill(pids["recorder_node"], signal.SIGKILL)
    _, err = runner.communicate(timeout=60)
    assert runner.returncode == 1 and "recorder_node died" in err
    assert status(out)["status"] == "failed" and not (out / "results.yaml").exists()
    produced = int(re.search(r"end of stream after (\d+) samples",
                             (out / "logs" / "lab_env_node.log").read_text()).group(1))
    source = BagSource(out / "bag")
    assert not source.complete  # no index: the recorder never closed it
    stamps = [stamp for _, stamp, _ in source.messages(["/imu/data"])]
    indices = [sample_index(stamp, 400.0) for stamp in stamps]
    assert indices == list(range(len(indices)))  # a gap-free prefix
    assert len(indices) >= 0.99 * produced, (len(indices), produced)
