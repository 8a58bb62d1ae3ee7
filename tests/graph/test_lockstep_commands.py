"""The twin's lockstep promise for table commands: each acts at the sample the calibration
node announces (its 'settle' progress stamp: the hold), however late the table steps through
the clock's batches. Launch-free: the nodes in-process, real messages and service calls."""

from __future__ import annotations

import pytest
import yaml

from calibration_node.node import CalibrationNode
from harness import FAST_TABLE, IMU_ERRORS, RATE, assert_recovers_truth, overrides
from imu_node.node import ImuNode
from lab_env_node.node import LabEnvNode
from lab_interfaces.msg import CalibrationProgress
from labtwin import ros_common as rc
from labtwin.sampling import sample_index
from labtwin.topics import CALIBRATION_PROGRESS, FOUNDATION_STATE
from turntable_node.node import TurntableNode

FAST = {"rate_deg_s": 720.0, "rate_turns": 1, "static_window_s": 0.25, "settle_hold_s": 0.1,
        "credit_window_s": 0.025}  # a fine credit grid: batch ends between a window and its hold
LATE_S = 0.005  # the table steps through the foundation batches that came, this often


def defer_foundation(ros, turntable: TurntableNode) -> None:
    """The table steps through the /lab/foundation_state batches that came every LATE_S (as
    a loaded host may run it, late), while it answers commands at once."""
    sub = next(s for s in turntable.subscriptions if s.topic_name == FOUNDATION_STATE)
    step, waiting = sub.callback, []
    sub.callback = waiting.append
    timer_node = ros.node("late_table")

    def take() -> None:
        while waiting:
            step(waiting.pop(0))
    timer_node.create_timer(LATE_S, take)


@pytest.mark.graph
def test_every_command_acts_at_the_announced_hold_when_the_table_steps_late(ros, tmp_path):
    """A command sent as soon as a window closed overtook the clock's last batch below the
    hold and acted 1-2 samples early (this test at 2ca8629: at 1430 for 1431); the node now
    sends it once every sample below the hold is in (CalibrationNode.command_at_hold)."""
    sim = {"use_sim_time": True}
    calib = CalibrationNode(context=ros.context, **overrides(
        {**sim, **FAST, "results_path": str(tmp_path / "results.yaml")}))
    turntable = TurntableNode(context=ros.context, **overrides({**sim, **FAST_TABLE}))
    imu = ImuNode(context=ros.context, **overrides({**sim, **IMU_ERRORS}))
    env = LabEnvNode(context=ros.context, **overrides({"consumers": ["calibration_node"]}))
    acted: list[int] = []  # the sample each command acts at, as the table applies it
    table_command_s = turntable.mode.command_s

    def command_s() -> float:
        seconds = table_command_s()
        acted.append(round(seconds * RATE))
        return seconds
    turntable.mode.command_s = command_s
    for node in (calib, turntable, imu, env):
        ros.add(node)
    defer_foundation(ros, turntable)
    progress: list[CalibrationProgress] = []
    ros.node("progress_probe").create_subscription(
        CalibrationProgress, CALIBRATION_PROGRESS, progress.append, rc.control_qos())
    assert ros.spin_until(calib.done.done, timeout=120.0)
    assert calib.done.result() == 0, calib.failure
    # where the node says each step's command acts: its 'settle' stamp, the hold's sample
    # (the first command's, at sample 0, may come before the probe has matched)
    announced = {sample_index(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                              RATE) for m in progress if m.phase == "settle"} - {0}
    assert len(announced) == len(calib.steps) - 1, sorted(announced)
    commands = sorted(set(acted) - {0})[:len(announced)]  # (after them: the final stop)
    assert commands == sorted(announced), (sorted(set(acted)), sorted(announced))
    assert_recovers_truth(yaml.safe_load((tmp_path / "results.yaml").read_text()))
