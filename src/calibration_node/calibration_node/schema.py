"""Parameters of calibration_node (pure: the runner validates scenarios with it too).

The `survey.*` and `uut.*` values are the lab and the mount AS THE CALIBRATION ASSUMES THEM
(the surveyed lab), not the twin's truth: survey errors show up in the result.
"""

from typing import Any

from labtwin import schema_entries as entries
from labtwin.params import (
    SUBSCRIPTION_QOS,
    Param,
    ParameterError,
    check_window_fits_queue,
    credit_window,
)
from labtwin.schedule import BUILTIN_SCHEDULES

SCHEMA = {
    "schedule": Param("str", "six_rate_six_position", "built-in pose schedule",
                      choices=BUILTIN_SCHEDULES),
    "schedule_file": Param("str", "", "pose schedule YAML file ('' = the built-in `schedule`)"),
    "autostart": Param("bool", True, "run the schedule once at start-up and exit (false: "
                       "wait for goals on the /calibration/run action, one at a time; "
                       "docs/calibration-action.md)"),
    "estimate_g_sensitivity": Param("bool", False, "also estimate the gyro g-sensitivity "
                                    "(9 more unknowns; the schedule must excite it)"),
    "estimate_table_axes": Param("bool", False, "also estimate the table's three "
                                 "non-orthogonality angles with the gyro (labtwin.table_axes; "
                                 "the schedule must excite them, e.g. axis_compensating)"),
    "rate_deg_s": Param("float", 40.0, "table rate of the gyro poses (deg/s)", 1e-3, 1000.0),
    "rate_turns": Param("int", 10, "whole turns averaged per rate pose (10 at 40 deg/s = 90 s)",
                        1, 100000),
    "static_window_s": Param("float", 10.0, "averaging window of a static pose (s)", 1e-3, 1e5),
    "settle_hold_s": Param("float", 0.5, "time the table must hold the command before "
                           "averaging (s)", 0.0, 600.0),
    "settle_timeout_s": Param("float", 120.0, "sim time a pose may take to settle (s)", 0.1, 1e5),
    "settle_rate_tol_deg_s": Param("float", 1e-3, "rate tolerance of 'settled' (deg/s)", 0.0, 10.0),
    "settle_position_tol_deg": Param("float", 1e-3, "position tolerance of 'settled' (deg)",
                                     0.0, 10.0),
    "credit_window_s": entries.credit_window_s("this node"),
    "wait_for_recorder": Param("bool", False, "the first command waits until the recorder "
                               "(node recorder_node; other subscribers do not count) has "
                               "subscribed to /calibration/progress and /calibration/result "
                               "and, at wall time, has written both streams (/recorder/status; "
                               "labtwin run sets it; in lockstep the flow credit does that)"),
    "recorder_timeout_s": Param("float", 30.0, "wall time to wait for the recorder "
                                "(wait_for_recorder) (s)", 0.1, 3600.0),
    "startup_timeout_s": Param("float", 30.0, "wall time to wait for the table and the IMU (s)",
                               0.1, 3600.0,
                               runtime="at once, while waiting for the table and the IMU"),
    "stall_timeout_s": Param("float", 30.0, "wall time without new samples before giving up (s)",
                             0.1, 86400.0, runtime="at the next watchdog check (1 s)"),
    "imu_rate_hz": Param("float", 0.0, "nominal /imu/data rate (Hz; 0 = estimate it from the "
                         "stamps)", 0.0, 100000.0),
    "joint_states_rate_hz": Param("float", 0.0, "nominal /joint_states rate (Hz; 0 = estimate "
                                  "it from the stamps)", 0.0, 100000.0),
    "gap_periods": Param("float", 1.5, "an interval over this many nominal periods of a stream "
                         "is examined for lost samples: it lost what the stream does not "
                         "catch up within the next 64 samples (labtwin.streams)", 1.01, 1000.0),
    "joint_states_gap_periods": Param("float", 0.0, "gap_periods of /joint_states alone "
                                      "(periods; 0 = gap_periods)", 0.0, 1000.0),
    "max_loss_shift_sigma": Param("float", 0.5, "a window is refused when the IMU samples it "
                                  "lost could move its mean by more than this fraction of its "
                                  "1-sigma (loss_rule)", 0.0, 1000.0),
    "max_gap_fraction": Param("float", 0.1, "a window is refused when a stream has a hole "
                              "longer than this fraction of it (of one turn in a rate pose)",
                              0.0, 1.0),
    "window_retries": Param("int", 2, "new windows at the same pose after a refused one, "
                            "before the pose is given up", 0, 100),
    "stream_qos": Param("str", "auto", "QoS of the /imu/data and /joint_states subscriptions: "
                        "auto (match the discovered publishers, as rosbag2 does) or a profile",
                        choices=SUBSCRIPTION_QOS),
    "service_timeout_s": Param("float", 5.0, "wall time to wait for the table's answer before "
                               "its status is read (s)", 0.05, 3600.0,
                               runtime="from the next table command on"),
    "service_retries": Param("int", 5, "status reads (and, where the command did not take "
                             "effect, resends) before giving up on a table command", 0, 1000,
                             runtime="at the next service timeout"),
    "sample_topic_depth": entries.sample_topic_depth("/imu/data and /joint_states"),
    "results_path": Param("str", "", "results.yaml to write ('' = publish only)"),
    "survey.latitude_deg": Param("float", 48.26675, "surveyed geodetic latitude (deg)",
                                 -90.0, 90.0),
    "survey.gravity": Param("float", 9.80745, "surveyed local gravity (m/s^2)", 9.7, 9.9),
    "uut.mount_rpy_deg": Param("float[]", [0.0, 0.0, 0.0],
                               "assumed UUT orientation in the inner gimbal frame (deg)",
                               -360.0, 360.0, length=3),
    "uut.lever_arm_m": Param("float[]", [0.0, 0.0, 0.0], "assumed UUT lever arm r_t1 (m)",
                             -1.0, 1.0, length=3),
    # the identity a calibration certificate names (results.yaml `uut`, `lab`)
    "uut.model": Param("str", "", "the UUT's model as its data sheet names it ('' = not "
                       "stated; the certificate says so)"),
    "uut.serial": Param("str", "", "the UUT's serial number ('' = not stated; labtwin "
                        "history groups calibrations by it)"),
    "lab.table": Param("str", "ACUTRONIC AC3350", "the motion simulator's make and model"),
    "lab.controller": Param("str", "ACUTROL3000", "the table controller's make and model"),
}


def credit_window_samples(values: dict[str, Any], steps: list) -> int:
    """The credit window in samples: `credit_window_s` (labtwin.params.credit_window), but
    at most the shortest averaging window (a command must never be due at a sample already
    produced)."""
    rate = values["sample_rate_hz"]
    shortest = min(step.window_samples(rate) for step in steps)
    return min(credit_window(values["credit_window_s"], rate), shortest)


def validate_extra(values: dict[str, Any], lockstep: bool | None = None) -> None:
    """The schedule (built-in or file) loads and determines every unknown it calibrates:
    refused before any process starts (plan.checked_steps; ScheduleError names the step,
    key and value, or the unknowns that cannot be separated). The credit window must fit
    the queues only in the twin's lockstep (`lockstep`, default use_sim_time): an offline
    replay and a wall-time graph have no credit window."""
    from calibration_node.plan import checked_steps

    steps = checked_steps(values)
    if values["use_sim_time"] if lockstep is None else lockstep:
        check_window_fits_queue("calibration_node", credit_window_samples(values, steps),
                                values["sample_topic_depth"])
    gap = values["joint_states_gap_periods"]
    if 0.0 < gap < SCHEMA["gap_periods"].low:
        raise ParameterError(f"calibration_node.joint_states_gap_periods = {gap}: expected 0 "
                             f"(= gap_periods) or at least {SCHEMA['gap_periods'].low}")
