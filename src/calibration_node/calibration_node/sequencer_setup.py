"""The sequencer of calibration_node parameters (pure): one construction for the node and
the offline replay. Above both `plan` (the schedule, the lab and the mount) and `sequencer`,
which `procedure` and `plan` sit below."""

from __future__ import annotations

from collections.abc import Mapping

from calibration_node.loss_rule import LossRule
from calibration_node.plan import checked_steps, lab_and_mount
from calibration_node.sequencer import Sequencer
from calibration_node.settle import SettleRule
from labtwin.topics import IMU_DATA, JOINT_STATES


def sequencer_from_params(p: Mapping) -> Sequencer:
    """The schedule (checked: plan.checked_steps), settle rule, surveyed lab / assumed mount
    and stream periods of calibration_node parameters (validated against schema.SCHEMA):
    one construction for node and replay."""
    lab, mount = lab_and_mount(p)
    periods = {IMU_DATA: 1.0 / p["imu_rate_hz"] if p["imu_rate_hz"] > 0 else 0.0,
               JOINT_STATES: (1.0 / p["joint_states_rate_hz"] if p["joint_states_rate_hz"] > 0
                              else 0.0)}
    gaps = {IMU_DATA: p["gap_periods"],
            JOINT_STATES: p.get("joint_states_gap_periods") or p["gap_periods"]}
    seq = Sequencer(checked_steps(p), SettleRule.from_params(p), lab, mount, periods, gaps,
                    LossRule.from_params(p), p["window_retries"])
    seq.await_judgement = not p["use_sim_time"]
    return seq
