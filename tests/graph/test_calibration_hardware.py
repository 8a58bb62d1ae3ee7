"""calibration_node at WALL TIME against the twin in its hardware-like mode, as it would run
against a real table driver and a real IMU driver: /joint_states at 100 Hz from the table's
own timer with host-clock stamps, /imu/data at its own rate from the IMU's drifting device
clock half a period off the epoch's grid, BEST_EFFORT / VOLATILE publishers (the calibration
adapts its QoS), a few dropped messages, and a table that answers after 1.5 s. Real rclpy,
real messages, the table and the IMU in processes of their own; nothing here is on a k / rate
grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

import slowness
from calibration_node.node import CalibrationNode
from harness import IMU_ERRORS, assert_timer_rate, node_processes, overrides

DEG_H = math.radians(1 / 3600)  # rad/s per deg/h
UG = 9.80665e-6
ARCSEC = math.radians(1 / 3600)
FAST = {"rate_deg_s": 360.0, "rate_turns": 1, "static_window_s": 0.5, "settle_hold_s": 0.2,
        "settle_timeout_s": 20.0}


def run_hardware(ros, tmp_path, table: dict, imu: dict, calibration: dict,
                 timeout: float) -> tuple[dict, CalibrationNode]:
    """The calibration in this process; the table and the IMU in their hardware-like modes,
    each in a process of its own (the product's node executables), as real drivers are: a
    slow host delays each of them, not all three in one executor."""
    results = tmp_path / "results.yaml"
    calib = ros.add(CalibrationNode(context=ros.context, **overrides({
        "use_sim_time": False, "results_path": str(results), **FAST, **calibration})))
    with node_processes(ros, tmp_path, {
            "turntable_node": {"use_sim_time": False, "hardware.enabled": True, **table},
            "imu_node": {"use_sim_time": False, "hardware.enabled": True, **IMU_ERRORS,
                         **imu}}):
        # a safety net (the node's own watchdogs end a stuck run)
        assert ros.spin_until(calib.done.done, timeout=slowness.scaled(timeout)), calib.phase
    assert calib.done.result() == 0, calib.failure
    return yaml.safe_load(results.read_text()), calib


def assert_within_the_issues_tolerances(doc: dict) -> None:
    """0.01 deg/h, 1 ug, 1 ppm, 0.5 arcsec of the injected (noise-free) errors."""
    for sensor, bias_unit in (("gyro", 0.01 * DEG_H), ("accel", 1 * UG)):
        np.testing.assert_allclose(doc[sensor]["bias"], IMU_ERRORS[f"{sensor}.bias"],
                                   rtol=0, atol=bias_unit, err_msg=f"{sensor} bias")
        np.testing.assert_allclose(doc[sensor]["scale_factor"],
                                   IMU_ERRORS[f"{sensor}.scale_factor"], rtol=0, atol=1e-6)
        np.testing.assert_allclose(np.ravel(doc[sensor]["misalignment"]),
                                   IMU_ERRORS[f"{sensor}.misalignment"], rtol=0,
                                   atol=0.5 * ARCSEC, err_msg=f"{sensor} misalignment")


@pytest.mark.graph
def test_wall_time_calibration_of_hardware_like_streams(ros, tmp_path):
    doc, calib = run_hardware(
        ros, tmp_path,
        table={"hardware.joint_rate_hz": 100.0, "hardware.qos": "best_effort",
               "wall_batch_size": 4,  # the true motion every 10 ms: the IMU sends promptly
               "hardware.drop_probability": 0.002, "hardware.seed": 3},
        imu={"hardware.rate_hz": 250.0, "hardware.phase": 0.5, "hardware.clock_drift_ppm": 50.0,
             "hardware.stamp_jitter_s": 50e-6, "hardware.qos": "reliable_volatile"},
        calibration={}, timeout=90.0)  # the defaults: single drops and timer slips
    # under load are counted, averaged or retried (nothing tuned for them)
    assert_within_the_issues_tolerances(doc)
    run = doc["run"]
    imu, joints = run["streams"]["/imu/data"], run["streams"]["/joint_states"]
    assert imu["rate_hz"] == pytest.approx(250.0, rel=2e-3)  # each stream at its own rate
    # the table's 100 Hz rclpy timer skips the periods it misses: never faster than 100 Hz,
    # slower on a loaded host (97 Hz seen at normal speed, 94 Hz beside a flat-out run in the
    # other xdist worker). The point: the joint stream is measured at its own rate, not
    # taken for the IMU's 250 Hz.
    assert_timer_rate(joints["rate_hz"], 100.0, over=1e-3)
    assert joints["jitter_p99_s"] > 1e-6  # host-timer stamps: not on a grid
    assert imu["jitter_p99_s"] > 1e-5  # the 50 us stamp noise
    assert 0 < run["duration_s"] < 300  # a duration, not epoch seconds
    assert all(0.0 <= p["start_time_s"] < run["duration_s"] for p in doc["poses"])
    # 25 s of an IMU sending in bursts resolve the 50 ppm only roughly (165 and 250 ppm seen
    # on 2026-12-21 with a least-squares line; -291 once on a loaded host). The estimate is
    # now the upper envelope of the least receive delays (labtwin.streams, Moon et al.
    # 1999), which a loaded stretch lowers but does not tilt; but a host whose least delay
    # differs between the start and the end of so short a run tilts it still (372 ppm seen
    # on 2026-12-24 at slowness 1.16: ~8 ms over 25 s). Its precision is tested apart
    # (tests/unit/test_streams.py). Here: reported and of the right order, on any host.
    drift = run["imu_clock_drift_ppm"]
    assert isinstance(drift, float), drift
    assert drift == pytest.approx(50.0, abs=400.0 * max(1.0, slowness.factor())), drift
    assert calib.stream_qos["/joint_states"].reliability.name == "BEST_EFFORT"
    assert calib.stream_qos["/imu/data"].durability.name == "VOLATILE"


@pytest.mark.graph
def test_a_table_that_answers_after_1_5_s_executes_each_command_once(ros, tmp_path):
    """service_timeout_s 0.5 s < the 1.5 s answer: the node reads the status (twice per
    command) instead of sending the command again, and waits for the late answer."""
    doc, calib = run_hardware(
        ros, tmp_path, table={"hardware.answer_delay_s": 1.5},
        imu={"hardware.rate_hz": 200.0},
        # holes up to half a window are averaged over: the point here is the late answers,
        # and beside busy loops the table's 100 Hz timer left 55-112 ms holes, over the
        # default tenth of the 0.5 s window, in all three windows of a pose
        calibration={"schedule": "six_position", "service_timeout_s": 0.5,
                     "service_retries": 10, "max_gap_fraction": 0.5},
        timeout=90.0)
    assert [p["label"] for p in doc["poses"]] == ["+z up", "-z up", "+x up", "-x up", "+y up",
                                                  "-y up"], doc["run"].get("refusals")
    assert calib.table_requests == {"move": 6}  # one request per step: nothing twice
    np.testing.assert_allclose(doc["accel"]["bias"], IMU_ERRORS["accel.bias"], atol=1 * UG)
