"""/calibration/run through the driver behind the ACL emulator, at wall time, as on a real
lab: the twin's table serves ACL (turntable_node acl_server mode) and the twin's IMU sends
like a real driver, each its own process; acutrol_driver drives the table over TCP as it
would a real ACUTROL3000; calibration_node (autostart: false) serves the action; a client
runs an eight-pose goal to `complete`."""

from __future__ import annotations

import math
import socket

import pytest
import yaml
from action_msgs.msg import GoalStatus

from calibration_node.node import CalibrationNode
from harness import FAST_TABLE, IMU_ERRORS, Goal, action_client, node_processes, overrides

pytestmark = pytest.mark.graph
# the fewest poses that determine both sensors, at the fast table's rate
SCHEDULE = """steps:
  - {label: '+x rate', move: {outer: 0, inner: 0}, spin: {middle: 360}, average: {turns: 1}}
  - {label: '-x rate', move: {outer: 0, inner: 0}, spin: {middle: -360}, average: {turns: 1}}
  - {label: '+y rate', move: {middle: 90, inner: 0}, spin: {outer: 360}, average: {turns: 1}}
  - {label: '+z rate', move: {outer: 0, middle: 0}, spin: {inner: 360}, average: {turns: 1}}
  - {label: '+z up', move: {outer: 0, middle: 0, inner: 0}}
  - {label: '-z up', move: {outer: 0, middle: 180, inner: 0}}
  - {label: '+x up', move: {outer: 0, middle: 90, inner: 90}}
  - {label: '+y up', move: {outer: 0, middle: 90, inner: 0}}
"""
DEG_H, UG, ARCSEC = math.radians(1 / 3600), 9.80665e-6, math.radians(1 / 3600)
# wall time: the driver stamps a joint state at its poll's reply, so a window's end moves by
# a host latency (1 ms at 360 deg/s and one turn: ~0.015 deg/h of the Earth rate)
TOLERANCE = {"gyro": {"bias": 0.2 * DEG_H, "scale_factor": 2e-5, "misalignment": 5 * ARCSEC},
             "accel": {"bias": 2 * UG, "scale_factor": 1e-6, "misalignment": 0.5 * ARCSEC}}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def doc_refusals(tmp_path) -> list[str]:
    """The run's refused windows, for a failure's message."""
    path = tmp_path / "results.yaml"
    return yaml.safe_load(path.read_text())["run"]["refusals"] if path.is_file() else []


def test_a_goal_completes_through_the_driver_behind_the_acl_emulator(ros, tmp_path):
    port = free_port()
    lab = {"turntable_node": {"use_sim_time": False, "wall_batch_size": 4,
                              "acl_server.enabled": True, "acl_server.port": port,
                              **FAST_TABLE},
           "imu_node": {"use_sim_time": False, "hardware.enabled": True,
                        "hardware.rate_hz": 250.0, **IMU_ERRORS},
           "acutrol_driver": {"use_sim_time": False, "poll_rate_hz": 100.0,
                              "resource": f"TCPIP0::127.0.0.1::{port}::SOCKET"}}
    with node_processes(ros, tmp_path, lab) as procs:
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            "use_sim_time": False, "autostart": False, "settle_hold_s": 0.2,
            "settle_timeout_s": 20.0, "stall_timeout_s": 5.0,
            # the driver stamps each poll's reply: a loaded host's polls come up to 250 ms
            # apart (a clean-clone suite at slowness 1.6 refused 3 windows of '+z rate' for
            # holes of 130-250 ms in a 1 s window); the hole rule has tests of its own
            # (test_wall_lab, test_loss_rule), this one is about the goal through the driver
            "max_gap_fraction": 0.5,
            "results_path": str(tmp_path / "results.yaml")})))
        goal = Goal(ros, action_client(ros, calib), calib, schedule=SCHEDULE,
                    static_window_s=1.0)
        assert goal.handle.accepted
        status, result = goal.result()
        assert all(p.poll() is None for p in procs.values()), {n: p.poll()
                                                                 for n, p in procs.items()}
    assert status == GoalStatus.STATUS_SUCCEEDED, (result.reason, doc_refusals(tmp_path))
    assert (result.status, result.poses_done, result.steps) == ("complete", 8, 8)
    doc = yaml.safe_load((tmp_path / "results.yaml").read_text())
    assert doc["run"]["status"] == "ok", doc["run"].get("warnings")
    assert doc["run"]["table_requests"]["spin"] >= 4  # every command went to the driver
    for sensor, blocks in TOLERANCE.items():
        for block, tol in blocks.items():
            want = IMU_ERRORS[f"{sensor}.{block}"]
            got = sum(doc[sensor][block], []) if block == "misalignment" else doc[sensor][block]
            assert max(abs(g - w) for g, w in zip(got, want)) < tol, (sensor, block, got)
