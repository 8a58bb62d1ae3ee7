"""calibration_node at wall time never ends with a run under way before every axis is
stopped (a real table at a rate keeps turning once its client has gone), against
tests/wall_lab.py, a table in a process of its own that turns until it is told otherwise:
a SIGTERM to a calibration_node process in a rate pose (it exits 143, the table comes to
rest, its failure line names the signal); a calibration that fails while the table spins
up; a signal while a table command is in flight (the stop is sent again once it is
answered); a SIGTERM during a goal's rate pose (the goal fails once the table is at rest,
then the node ends)."""

from __future__ import annotations

import signal

import pytest
from action_msgs.msg import GoalStatus
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

import slowness
from calibration_node.node import CalibrationNode
from harness import (
    Goal,
    action_client,
    node_processes,
    overrides,
    start_lab,
    stop_lab,
)
from lab_interfaces.msg import CalibrationResult
from labtwin.ros_common import latched_qos
from labtwin.topics import CALIBRATION_RESULT, JOINT_STATES

pytestmark = pytest.mark.graph
# fast table rates, one turn, 1 s windows (as test_wall_lab)
SCHEDULE = {"use_sim_time": False, "rate_deg_s": 360.0, "rate_turns": 1,
            "static_window_s": 1.0, "settle_hold_s": 0.2, "settle_timeout_s": 20.0}
TURNING_RAD_S = 1.0  # a joint faster than this: the table turns (the rate poses: 6.3 rad/s)


def joint_states(ros) -> list[JointState]:
    """Every /joint_states message of the wall lab (VOLATILE) that a probe receives."""
    got: list[JointState] = []
    ros.node("probe").create_subscription(JointState, JOINT_STATES, got.append,
                                          QoSProfile(depth=1000))
    return got


def turning(joints: list[JointState]) -> bool:
    return bool(joints) and max(map(abs, joints[-1].velocity)) > TURNING_RAD_S


def at_rest(joints: list[JointState]) -> bool:
    """The newest joint state has every axis at rest (the wall lab's axes stop exactly)."""
    return bool(joints) and all(v == 0.0 for v in joints[-1].velocity)


def test_a_sigterm_in_a_rate_pose_stops_the_table_before_the_process_ends(ros, tmp_path):
    lab = start_lab(ros)
    joints = joint_states(ros)
    try:
        with node_processes(ros, tmp_path, {"calibration_node": SCHEDULE}) as procs:
            calib = procs["calibration_node"]
            assert ros.spin_until(lambda: turning(joints), timeout=slowness.scaled(60.0))
            calib.send_signal(signal.SIGTERM)
            assert ros.spin_until(lambda: calib.poll() is not None,
                                  timeout=slowness.scaled(30.0))
            assert calib.returncode == 128 + signal.SIGTERM
            # nothing else stops the wall lab's table: without the node's stop it turns on
            assert ros.spin_until(lambda: at_rest(joints), timeout=slowness.scaled(10.0)), \
                joints[-1].velocity
        # (its /calibration/result says the same, but a probe that matched the process'
        # publisher late would not hear it: a node that ends waits only for matched readers)
        log = (tmp_path / "calibration_node.log").read_text()
        assert "SIGTERM: every axis is stopped before the node ends" in log, log
        assert "CALIBRATION FAILED interrupted by SIGTERM" in log, log
    finally:
        stop_lab(lab)


def test_a_calibration_that_fails_while_the_table_spins_up_stops_it(ros, tmp_path):
    """A settle timeout of 1 s against a table that takes 3.6 s to reach 360 deg/s."""
    lab = start_lab(ros, "--accel", "100")
    try:
        joints = joint_states(ros)
        results: list[CalibrationResult] = []  # in-process: matched before the node ends
        ros.nodes[-1].create_subscription(CalibrationResult, CALIBRATION_RESULT,
                                          results.append, latched_qos())
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            **SCHEDULE, "settle_timeout_s": 1.0})))
        assert ros.spin_until(calib.done.done, timeout=slowness.scaled(60.0)), calib.phase
        assert calib.done.result() == 1 and "settle" in calib.failure, calib.failure
        assert results and not results[-1].success and results[-1].reason == calib.failure
        assert turning(joints)  # it failed in the spin-up
        assert ros.spin_until(lambda: at_rest(joints), timeout=slowness.scaled(10.0)), \
            joints[-1].velocity
    finally:
        stop_lab(lab)


def test_a_sigterm_in_a_goals_rate_pose_fails_the_goal_at_rest_then_ends_the_node(ros,
                                                                                 tmp_path):
    lab = start_lab(ros)
    try:
        joints = joint_states(ros)
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            **SCHEDULE, "autostart": False})))
        goal = Goal(ros, action_client(ros, calib), calib, schedule="six_rate_six_position",
                    rate_deg_s=360.0, rate_turns=1, static_window_s=1.0)
        goal.wait_for(1, "window")
        assert turning(joints)
        calib.on_signal(signal.SIGTERM)  # what run_node's handler calls
        status, result = goal.result()
        assert status == GoalStatus.STATUS_ABORTED
        assert (result.status, result.reason) == ("failed", "interrupted by SIGTERM")
        # (RunEnd sends the result once its own joint states show rest: the probe's may lag)
        assert ros.spin_until(lambda: at_rest(joints), timeout=slowness.scaled(10.0)), \
            joints[-1].velocity
        assert ros.spin_until(calib.done.done, timeout=10.0)
        assert calib.done.result() == 128 + signal.SIGTERM
    finally:
        stop_lab(lab)


def test_a_signal_while_a_command_is_in_flight_stops_again_once_it_is_answered(ros, tmp_path):
    """The table's services are not ordered among each other: a spin answered after the
    stop could set the table turning again, so the stop goes out at once and again once
    the command is answered (the wall lab answers after 0-1 s, one request at a time)."""
    lab = start_lab(ros, "--answer-delay", "1.0")
    try:
        joints = joint_states(ros)
        calib = ros.add(CalibrationNode(context=ros.context, **overrides(SCHEDULE)))
        assert ros.spin_until(lambda: calib.started_schedule and calib.commands_in_flight,
                              timeout=slowness.scaled(60.0)), calib.phase
        calib.on_signal(signal.SIGTERM)
        assert ros.spin_until(calib.done.done, timeout=slowness.scaled(30.0))
        assert calib.done.result() == 128 + signal.SIGTERM
        assert ros.spin_until(lambda: at_rest(joints), timeout=slowness.scaled(10.0)), \
            joints[-1].velocity
    finally:
        stats = stop_lab(lab)
    assert stats["stops"] == 2, stats
