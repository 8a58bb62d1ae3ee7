"""The hardware graph end to end at WALL time, as separate processes over real DDS and real
TCP: the twin's table serves ACL (turntable_node acl_server mode), acutrol_driver drives it
as it would a real ACUTROL3000 and publishes the joint states it polls, imu_node sends like a
real IMU driver, calibration_node and the recorder run unchanged (issue 15).

1. `labtwin run scenarios/hardware/twin_acl.yaml`: completes, recovers the injected errors
   within the hardware-stream issue's wall-time accuracy, every table command crossed TCP
   (counted by the emulator), and `labtwin calibrate` of its bag gives the same estimate.
2. `scenarios/hardware/ac3350.yaml` (graph real_lab) against a "lab" started here as its own
   processes on the user's domain, its IMU on another topic: the runner starts only driver,
   calibration and recorder; the emulator is killed mid-run: the driver reports it, the run
   fails naming the reason, the bag up to then reads back.
"""

from __future__ import annotations

import json
import math
import re
import signal
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness import SCENARIOS
from labtwin.bag_source import BagSource
from labtwin.topics import CALIBRATION_PROGRESS, IMU_DATA, JOINT_STATES
from labtwin_cli.cli import main as labtwin
from labtwin_cli.run_errors import RunError
from labtwin_cli.runner import run
from labtwin_cli.spawn import DomainLease, executable, graph_env

DEG_H = math.radians(1 / 3600)
UG = 9.80665e-6
ARCSEC = math.radians(1 / 3600)
TOLERANCE = {"bias": {"gyro": 0.01 * DEG_H, "accel": 1 * UG}, "scale_factor": 1e-6,
             "misalignment": 0.5 * ARCSEC}
FAST = {"rate_deg_s": "360.0", "rate_turns": "1", "static_window_s": "0.5",
        "settle_hold_s": "0.2", "settle_timeout_s": "20.0", "stall_timeout_s": "5.0"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def resource(port: int) -> str:
    return f"TCPIP0::127.0.0.1::{port}::SOCKET"


def assert_within_wall_time_accuracy(doc: dict) -> None:
    for sensor in ("gyro", "accel"):
        for block, tol in TOLERANCE.items():
            atol = tol[sensor] if isinstance(tol, dict) else tol
            np.testing.assert_allclose(np.ravel(doc[sensor][block]),
                                       np.ravel(doc["truth"][sensor][block]), rtol=0,
                                       atol=atol, err_msg=f"{sensor}.{block}")


def assert_the_recording_started_first(bag: Path) -> None:
    """The bag's first /imu/data and /joint_states precede the calibration's first command
    (its first /calibration/progress): wait_for_recorder, which the runner sets."""
    first: dict[str, int] = {}
    for topic, log_ns, _ in BagSource(bag).messages(
            [IMU_DATA, JOINT_STATES, CALIBRATION_PROGRESS]):
        first.setdefault(topic, log_ns)
    assert max(first[IMU_DATA], first[JOINT_STATES]) < first[CALIBRATION_PROGRESS], first


def acl_stats(log: Path) -> dict:
    """The emulator's command counts, printed when turntable_node exits."""
    match = re.search(r"ACL_STATS (\{.*\})", log.read_text())
    assert match, f"no ACL_STATS line in {log}"
    return json.loads(match.group(1))


@pytest.mark.graph
def test_the_twin_behind_its_controller_calibrates_over_acl(tmp_path, host_slowness):
    port = free_port()
    out = tmp_path / "run"
    doc = run(SCENARIOS / "hardware" / "twin_acl.yaml", out, overrides={
        "turntable_node": {"acl_server.port": str(port)},
        "acutrol_driver": {"resource": resource(port)}})
    assert doc["run"]["status"] == "ok", doc["run"].get("warnings")
    assert_within_wall_time_accuracy(doc)
    assert sorted(p.name for p in (out / "logs").glob("*.log")) == [
        "acutrol_driver.log", "calibration_node.log", "imu_node.log", "recorder_node.log",
        "turntable_node.log"]  # no clock master at wall time
    # The joint states are the driver's polls (100 Hz, host stamps), not the twin's 400 Hz
    # grid; a round trip over TCP per poll, so a slow host polls more slowly (a CI run: 95 Hz).
    joints = doc["run"]["streams"][JOINT_STATES]
    assert 100.0 * 0.95 / host_slowness <= joints["rate_hz"] <= 105.0, joints
    assert joints["jitter_p99_s"] > 1e-6
    # Every table command went over TCP (the twin serves no ROS services in ACL mode): one
    # ACL demand per axis spun, one to three per move (a rate step moves two gimbals).
    requests = doc["run"]["table_requests"]
    counts = acl_stats(out / "logs" / "turntable_node.log")
    assert requests["move"] >= 6 and requests["spin"] >= 6, requests
    assert requests["move"] <= counts["DEMAND:POSITION"] <= 3 * requests["move"], counts
    assert counts["DEMAND:RATE"] == counts["MODE:RATE"] == requests["spin"], counts
    assert_the_recording_started_first(out / "bag")
    # Offline from the bag: the same estimate.
    assert labtwin(["calibrate", str(out / "bag"), "--out", str(tmp_path / "offline")]) == 0
    offline = yaml.safe_load((tmp_path / "offline" / "results.yaml").read_text())
    for sensor in ("gyro", "accel"):
        for block, tol in TOLERANCE.items():
            atol = 0.01 * (tol[sensor] if isinstance(tol, dict) else tol)
            np.testing.assert_allclose(np.ravel(offline[sensor][block]),
                                       np.ravel(doc[sensor][block]), rtol=0, atol=atol,
                                       err_msg=f"offline {sensor}.{block}")


def start_lab(tmp_path: Path, port: int, domain: int, imu_topic: str) -> list[subprocess.Popen]:
    """The lab of a real-lab run: the table (the twin behind ACL) and the user's IMU driver
    (the twin's IMU, hardware-like, on its own topic), as processes of their own."""
    scenario = yaml.safe_load((SCENARIOS / "hardware" / "twin_acl.yaml").read_text())
    lab = {"/**": scenario["/**"], "imu_node": scenario["imu_node"],
           "turntable_node": scenario["turntable_node"]}
    lab["turntable_node"]["ros__parameters"]["acl_server"]["port"] = port
    params = tmp_path / "lab.yaml"
    params.write_text(yaml.safe_dump(lab))
    env = graph_env(domain, tmp_path / "lab_logs")
    procs = []
    imu_remap = ["-r", f"{IMU_DATA}:={imu_topic}"]
    for package, remap in (("turntable_node", []), ("imu_node", imu_remap)):
        log = open(tmp_path / f"{package}.log", "w")  # noqa: SIM115
        procs.append(subprocess.Popen(
            [str(executable(package, package)), "--ros-args", "--params-file", str(params),
             *remap], stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True))
    return procs


@pytest.mark.graph
def test_a_real_lab_run_fails_loudly_when_the_controller_goes_away(tmp_path, monkeypatch):
    port, lease = free_port(), DomainLease(first=120, last=220)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(lease.domain))  # the user's own domain
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    table, imu = start_lab(tmp_path, port, lease.domain, "/uut_imu/data")
    scenario = tmp_path / "ac3350.yaml"
    doc = yaml.safe_load((SCENARIOS / "hardware" / "ac3350.yaml").read_text())
    doc["labtwin_run"]["ros__parameters"]["imu_topic"] = "/uut_imu/data"
    scenario.write_text(yaml.safe_dump(doc))
    done_steps = []

    def kill_the_controller_after_three_poses(progress: dict) -> None:
        done_steps.append(progress["step"])
        if progress["step"] >= 3 and table.poll() is None:
            table.send_signal(signal.SIGKILL)

    out = tmp_path / "run"
    try:
        with pytest.raises(RunError) as failure:
            run(scenario, out, on_progress=kill_the_controller_after_three_poses, overrides={
                "acutrol_driver": {"resource": resource(port)}, "calibration_node": FAST})
    finally:
        for proc in (table, imu):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            proc.wait(timeout=20)
        lease.release()
    message = str(failure.value)
    assert table.returncode == -signal.SIGKILL, "the controller was not killed mid-run"
    assert "calibration_node failed" in message and "acutrol_driver" in message, message
    assert "lost" in message.lower() and str(port) in message, message
    assert yaml.safe_load((out / "status.yaml").read_text())["status"] == "failed"
    assert sorted(p.name for p in (out / "logs").glob("*.log")) == [
        "acutrol_driver.log", "calibration_node.log", "recorder_node.log"]  # real-lab nodes
    # The bag up to the kill reads back: the driver's joint states and the remapped IMU.
    source = BagSource(out / "bag")
    try:
        counts = {t: sum(1 for _ in source.messages([t])) for t in (IMU_DATA, JOINT_STATES)}
    finally:
        source.close()
    assert counts[JOINT_STATES] > 100 * 3 and counts[IMU_DATA] > 250 * 3, counts
    assert max(done_steps) >= 3
    assert_the_recording_started_first(out / "bag")  # the real-lab graph too
