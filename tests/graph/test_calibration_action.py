"""/calibration/run from an ActionClient in the test, against the twin in-process (real
turntable, IMU and clock-master nodes, lockstep, a fast table, short windows) with
calibration_node at `autostart: false`: a goal runs to `complete` with feedback for every
step; a cancel during a rate pose stops the table (its joint velocities reach zero), writes a
`cancelled` results.yaml with the poses done, and the node completes the next goal; a
second goal while one runs is rejected (the reason logged), a bad schedule fails with its
reason."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading

import pytest
import yaml
from action_msgs.msg import GoalStatus
from sensor_msgs.msg import JointState

import slowness
from calibration_node.node import CalibrationNode
from harness import (
    EXAMPLES,
    FAST_TABLE,
    IMU_ERRORS,
    Goal,
    action_client,
    assert_recovers_truth,
    collect,
    overrides,
    process_env,
    table_client,
)
from imu_node.node import ImuNode
from lab_env_node.node import LabEnvNode
from labtwin.table_client import at_rest
from labtwin.topics import JOINT_STATES
from turntable_node.node import TurntableNode

pytestmark = pytest.mark.graph
EXAMPLE = EXAMPLES / "run_calibration_client.py"

# the fewest poses that determine both sensors: four rate poses, four static ones
SCHEDULE = """steps:
  - {label: '+x rate', move: {outer: 0, inner: 0}, spin: {middle: 720}, average: {turns: 1}}
  - {label: '-x rate', move: {outer: 0, inner: 0}, spin: {middle: -720}, average: {turns: 1}}
  - {label: '+y rate', move: {middle: 90, inner: 0}, spin: {outer: 720}, average: {turns: 1}}
  - {label: '+z rate', move: {outer: 0, middle: 0}, spin: {inner: 720}, average: {turns: 1}}
  - {label: '+z up', move: {outer: 0, middle: 0, inner: 0}}
  - {label: '-z up', move: {outer: 0, middle: 180, inner: 0}}
  - {label: '+x up', move: {outer: 0, middle: 90, inner: 90}}
  - {label: '+y up', move: {outer: 0, middle: 90, inner: 0}}
"""
LABELS = ["+x rate", "-x rate", "+y rate", "+z rate", "+z up", "-z up", "+x up", "+y up"]
# SCHEDULE with a static pose first, then a long rate pose (30 turns: 60 s of sim time) to
# cancel in
_Z_UP = "  - {label: '+z up', move: {outer: 0, middle: 0, inner: 0}}\n"
LONG = "steps:\n" + _Z_UP + SCHEDULE.removeprefix("steps:\n").replace(_Z_UP, "").replace(
    "spin: {middle: 720}, average: {turns: 1}", "spin: {middle: 180}, average: {turns: 30}")


def twin(ros, tmp_path) -> CalibrationNode:
    """The twin's graph with a calibration node that waits for goals."""
    calib = CalibrationNode(context=ros.context, **overrides({
        "use_sim_time": True, "autostart": False, "settle_hold_s": 0.1,
        "credit_window_s": 0.25, "results_path": str(tmp_path / "results.yaml")}))
    for node in (calib, TurntableNode(context=ros.context, **overrides({"use_sim_time": True,
                                                                        **FAST_TABLE})),
                 ImuNode(context=ros.context, **overrides({"use_sim_time": True,
                                                           **IMU_ERRORS})),
                 LabEnvNode(context=ros.context, **overrides({
                     "consumers": ["calibration_node"]}))):
        ros.add(node)
    return calib


def assert_complete(goal: Goal, tmp_path) -> dict:
    """The goal ran SCHEDULE to `complete` with feedback for every step: results.yaml."""
    status, result = goal.result()
    assert status == GoalStatus.STATUS_SUCCEEDED
    assert (result.status, result.reason) == ("complete", "")
    assert result.poses_done == result.steps == len(LABELS)
    assert result.results_path == str(tmp_path / "results.yaml")
    wanted = {(i, p) for i in range(1, len(LABELS) + 1) for p in ("command", "settle", "window")}
    assert goal.ros.spin_until(lambda: wanted <= goal.phases(), timeout=5.0), goal.phases()
    assert {f.label for f in goal.feedback} == set(LABELS)
    assert all(f.steps == len(LABELS) and f.remaining_s >= 0.0 for f in goal.feedback)
    doc = yaml.safe_load((tmp_path / "results.yaml").read_text())
    assert doc["run"]["status"] == "ok"
    assert [p["label"] for p in doc["poses"]] == LABELS
    assert doc["run"]["schedule"] == str(tmp_path / "goal_schedule.yaml")
    assert_recovers_truth(doc)
    assert result.gyro_bias_max_abs == pytest.approx(max(map(abs, IMU_ERRORS["gyro.bias"])))
    assert result.accel_bias_max_abs == pytest.approx(max(map(abs, IMU_ERRORS["accel.bias"])))
    return doc


def test_a_goal_runs_a_schedule_to_complete_with_feedback_for_every_step(ros, tmp_path):
    calib = twin(ros, tmp_path)
    goal = Goal(ros, action_client(ros, calib), calib, schedule=SCHEDULE)
    assert goal.handle.accepted
    assert_complete(goal, tmp_path)
    window = [f for f in goal.feedback if f.phase == "window"]
    assert window[-1].remaining_s < window[0].remaining_s  # the estimate counts down
    assert window[-1].elapsed_s > window[0].elapsed_s


def test_a_cancel_in_a_rate_pose_stops_the_table_and_the_next_goal_completes(ros, tmp_path):
    calib = twin(ros, tmp_path)
    joints = collect(ros.nodes[1], JOINT_STATES, JointState)
    client = action_client(ros, calib)
    goal = Goal(ros, client, calib, schedule=LONG)
    goal.wait_for(2, "window")
    assert ros.spin_until(lambda: joints and abs(joints[-1].velocity[1]) > 3.0, timeout=10.0)
    cancel = goal.handle.cancel_goal_async()
    assert ros.spin_until(cancel.done, timeout=10.0)
    status, result = goal.result()
    assert status == GoalStatus.STATUS_CANCELED
    assert (result.status, result.poses_done, result.steps) == ("cancelled", 1, len(LABELS))
    assert result.reason.startswith("cancelled by the client at step 2/8 '+x rate', window")
    # the result comes once the table is at rest: every joint velocity has reached zero
    assert ros.spin_until(lambda: all(v == 0.0 for v in joints[-1].velocity), timeout=10.0)
    assert at_rest(table_client(ros.nodes[-1]).status(), math.radians(1e-3))
    assert "stopping" in {f.phase for f in goal.feedback}
    doc = yaml.safe_load((tmp_path / "results.yaml").read_text())
    assert doc["run"]["status"] == "cancelled"
    assert "; ".join(doc["run"]["warnings"]) == result.reason  # the cancel, then why no estimate
    assert [p["label"] for p in doc["poses"]] == ["+z up"]  # the pose done, averaged
    assert doc["run"]["table_requests"]["stop"] == 1
    assert calib.phase == "idle"
    # the node takes the next goal and completes it
    assert_complete(Goal(ros, client, calib, schedule=SCHEDULE), tmp_path)


def test_a_second_goal_is_rejected_while_one_runs_and_a_bad_one_fails(ros, tmp_path):
    calib = twin(ros, tmp_path)
    client = action_client(ros, calib)
    first = Goal(ros, client, calib, schedule=LONG)
    assert first.handle.accepted
    second = Goal(ros, client, calib, schedule=SCHEDULE)
    assert not second.handle.accepted
    assert calib.serving.last_rejection.startswith("goal rejected: a calibration is running "
                                                   "(step ")
    assert "one goal at a time" in calib.serving.last_rejection
    first.wait_for(1, "window")
    assert ros.spin_until(first.handle.cancel_goal_async().done, timeout=10.0)
    assert first.result()[1].status == "cancelled"
    status, result = Goal(ros, client, calib, schedule="six_positon").result()
    assert status == GoalStatus.STATUS_ABORTED
    assert result.status == "failed" and result.poses_done == 0
    assert "did you mean 'six_position'" in result.reason, result.reason
    status, result = Goal(ros, client, calib, schedule="six_position", rate_turns=-1).result()
    assert result.status == "failed" and "rate_turns = -1" in result.reason, result.reason


def test_the_example_client_prints_feedback_and_ctrl_c_cancels_the_goal(ros, tmp_path):
    """examples/run_calibration_client.py as a user runs it, in a process of its own: a
    feedback line per phase; Ctrl-C in the long rate pose cancels the goal (exit 130)."""
    calib = twin(ros, tmp_path)
    action_client(ros, calib)  # the node is ready
    schedule = tmp_path / "long.yaml"
    schedule.write_text(LONG)
    client = subprocess.Popen(
        [sys.executable, str(EXAMPLE), str(schedule), "--static-window-s", "0.25"],
        env=process_env(ros), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(client.stdout), daemon=True)
    reader.start()
    try:
        assert ros.spin_until(lambda: client.poll() is not None or any(
            "window" in ln and "+x rate" in ln for ln in lines), timeout=slowness.scaled(60.0))
        assert client.poll() is None, lines
        client.send_signal(signal.SIGINT)
        assert ros.spin_until(lambda: client.poll() is not None, timeout=30.0), lines
    finally:
        if client.poll() is None:
            client.kill()
        client.wait()
        reader.join(timeout=5.0)
    assert client.returncode == 130, lines
    assert any(ln.startswith("step   1/8  command") for ln in lines), lines
    assert "result: cancelled (1 of 8 poses)\n" in lines, lines
    doc = yaml.safe_load((tmp_path / "results.yaml").read_text())
    assert doc["run"]["status"] == "cancelled" and len(doc["poses"]) == 1
