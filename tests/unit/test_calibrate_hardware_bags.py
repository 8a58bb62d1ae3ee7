"""Offline calibration of bags that look like a real lab's recording (tests/hardware_bags.py):
/imu/data and /joint_states at their own rates on their own clocks, host stamps with jitter,
receive-time log times, a drifting or offset IMU clock, dropped, repeated and reordered
messages, BEST_EFFORT QoS. Every case is noise-free, so a calibration that picks its windows
by time from the recorded joint states and estimates against the reference motion at the
IMU's stamps must recover the injected errors to far below a navigation-grade requirement:
gyro bias 0.01 deg/h, accel bias 1 ug, scale factors 1 ppm, misalignments 0.5 arcsec.

The table holds each pose for settle_hold + 1.3 x window + 0.5 s (a real run does not know
when the calibration closes its window), so each window must start settle_hold_s after the
table arrived and end before it moves on; a hole in a window must be named and never
averaged over.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from hardware_bags import (
    IMU_TOPIC,
    JOINT_TOPIC,
    BagRecord,
    Drop,
    HardwareConfig,
    Lateness,
    SensorErrors,
    TableProfile,
    plan_motion,
    qos,
    write_hardware_bag,
)

from calibration_node import offline
from calibration_node.schema import SCHEMA
from labtwin.params import validate
from labtwin.schedule import builtin
from labtwin.streams import CATCHUP_S
from labtwin_cli.cli import main

DEG_H = math.radians(1.0) / 3600.0  # rad/s per deg/h
UG = 9.80665e-6  # m/s^2 per micro standard gravity
PPM = 1e-6
ARCSEC = math.radians(1.0) / 3600.0
TOLERANCE = {"gyro": {"bias": (0.01 * DEG_H, "deg/h", DEG_H)},
             "accel": {"bias": (1.0 * UG, "ug", UG)}}
for _block in TOLERANCE.values():
    _block.update(scale_factor=(1.0 * PPM, "ppm", PPM),
                  misalignment=(0.5 * ARCSEC, "arcsec", ARCSEC))

RATE_DEG_S, STATIC_S, SETTLE_HOLD_S = 90.0, 1.0, 0.3  # one turn = 4 s per rate pose
GIVEN = {"schedule": "six_rate_six_position", "rate_deg_s": RATE_DEG_S, "rate_turns": 1,
         "static_window_s": STATIC_S, "settle_hold_s": SETTLE_HOLD_S,
         "settle_timeout_s": 30.0, "use_sim_time": False}
STEPS = builtin("six_rate_six_position", math.radians(RATE_DEG_S), 1, STATIC_S)
LABELS = [s.label for s in STEPS]
TABLE = TableProfile(accel_deg_s2=100.0, move_rate_deg_s=90.0, settle_hold_s=SETTLE_HOLD_S)
MOTION = plan_motion(STEPS, TABLE)  # < 80 s of emulated time

GYRO = SensorErrors(
    bias=tuple(b * DEG_H for b in (1.5, -2.0, 0.8)),
    scale_factor=tuple(s * PPM for s in (120.0, -80.0, 45.0)),
    misalignment=tuple(tuple(a * ARCSEC for a in row)
                       for row in ((0, 20, -15), (10, 0, 25), (-30, 5, 0))))
ACCEL = SensorErrors(
    bias=tuple(b * UG for b in (250.0, -400.0, 150.0)),
    scale_factor=tuple(s * PPM for s in (300.0, -150.0, 90.0)),
    misalignment=tuple(tuple(a * ARCSEC for a in row)
                       for row in ((0, -12, 18), (22, 0, -8), (6, -25, 0))))


def params() -> dict:
    """The offline defaults, updated with this schedule through the schema."""
    values = offline.calibration_params(None)
    values.update(validate("calibration_node", SCHEMA, GIVEN))
    return values


def mid_move(label: str) -> float:
    hold = MOTION.hold(label)
    return 0.5 * (hold.command_s + hold.arrive_s)


def mid_window(label: str) -> float:
    return 0.5 * sum(MOTION.hold(label).window)


def after_window(label: str) -> float:
    """In the hold's margin, well after any window the calibration may have used."""
    hold = MOTION.hold(label)
    return 0.5 * (hold.window[1] + 0.05 + hold.end_s)


DROPS_OUTSIDE = (
    Drop(IMU_TOPIC, mid_move("-x rate"), mid_move("-x rate") + 0.05),
    Drop(IMU_TOPIC, mid_move("-z up"), mid_move("-z up") + 0.03),
    Drop(IMU_TOPIC, after_window("+y rate")),
    Drop(IMU_TOPIC, after_window("+x up")),
    Drop(JOINT_TOPIC, mid_move("+z rate")),
    Drop(JOINT_TOPIC, mid_move("-x up"), mid_move("-x up") + 0.05),
    Drop(JOINT_TOPIC, after_window("-y up")),
    Drop(JOINT_TOPIC, 0.5),  # before the first command
)
FAULTS = {  # (topic, true time) of duplicated / reordered messages, inside windows and moves
    "duplicates": ((IMU_TOPIC, mid_window("+y rate")), (JOINT_TOPIC, mid_window("+y rate")),
                   (IMU_TOPIC, mid_window("-z up")), (JOINT_TOPIC, mid_window("+x up")),
                   (IMU_TOPIC, mid_move("-x rate")), (JOINT_TOPIC, mid_move("+y up"))),
    "reorders": ((IMU_TOPIC, mid_window("+y rate") + 0.1),
                 (JOINT_TOPIC, mid_window("+y rate") + 0.1),
                 (IMU_TOPIC, mid_window("-z up") + 0.1), (JOINT_TOPIC, mid_window("+x up") + 0.1),
                 (IMU_TOPIC, mid_move("-y rate")), (JOINT_TOPIC, mid_move("-z rate"))),
}
BEST_EFFORT = {IMU_TOPIC: qos("best_effort", "volatile", depth=5),
               JOINT_TOPIC: qos("best_effort", "volatile", depth=5)}

CASES = {
    "imu 200 Hz, joints 100 Hz": {},
    "imu 1000 Hz, joints 100 Hz": {"imu_rate_hz": 1000.0},
    "imu off the grid by half a period": {"imu_phase": 0.5},
    "imu clock drift 50 ppm": {"imu_drift_ppm": 50.0},
    "imu clock offset 3 ms": {"imu_offset_s": 3e-3},
    "stamp jitter 50 us": {"imu_jitter_s": 50e-6, "joint_jitter_s": 50e-6},
    "drops outside the windows": {"drops": DROPS_OUTSIDE},
    "best effort, volatile": {"qos": BEST_EFFORT},
    "duplicates and out of order": FAULTS,
}
CLEAN = set(CASES) - {"duplicates and out of order"}  # nothing to warn about


def emulate(path: Path, table: TableProfile = TABLE, **overrides) -> BagRecord:
    cfg = HardwareConfig(**{"gyro": GYRO, "accel": ACCEL, **overrides})
    rec = write_hardware_bag(path, STEPS, cfg, table)
    assert rec.duration_s < 80.0
    return rec


def errors_of(doc: dict, rec: BagRecord) -> list[str]:
    """Every estimate off its injected value by more than the tolerance, in its unit."""
    out = []
    for name, truth in (("gyro", rec.gyro), ("accel", rec.accel)):
        if name not in doc:
            out.append(f"no {name} estimate")
            continue
        for key, (tol, unit, scale) in TOLERANCE[name].items():
            est = np.asarray(doc[name][key], dtype=float)
            true = np.asarray(getattr(truth, key), dtype=float)
            err = est - true
            if np.abs(err).max() > tol:
                out.append(f"{name} {key} error {np.array2string(err / scale, precision=4)} "
                           f"{unit} (tolerance {tol / scale:g} {unit})")
    return out


def judged_drops(rec: BagRecord, topic: str) -> list[float]:
    """The drops with CATCHUP_S of the stream after them: the others, in the bag's last
    CATCHUP_S, cannot be told from a late read (run.streams.<topic>.unjudged_gaps)."""
    return [t for t in rec.dropped[topic] if t < rec.duration_s - CATCHUP_S]


def lost(rec: BagRecord) -> dict[str, int]:
    """results.yaml run.lost_samples of the bag: the messages missing plus the repeats (a
    reordered message loses nothing)."""
    return {t: len(judged_drops(rec, t)) + len(rec.duplicated[t])
            for t in (IMU_TOPIC, JOINT_TOPIC)}


def check_windows(doc: dict, rec: BagRecord) -> None:
    """Each pose averaged a whole window at the IMU's rate, starting settle_hold_s after its
    pose was reached and ending before the table moved on. start_time_s is a duration from
    the run's first stamp (never epoch seconds): here the first joint sample, taken at true
    time 0, so it is the emulator's time up to the stamp jitter and the IMU's clock error."""
    imu_rate = rec.config.imu_rate_hz
    for pose in doc["poses"]:
        hold = rec.motion.hold(pose["label"])
        start = pose["start_time_s"]
        duration = pose["samples"] / imu_rate
        assert abs(duration - hold.window_s) <= 2.0 / imu_rate + 1e-9, (pose, hold)
        assert hold.window[0] - 0.02 <= start <= hold.window[0] + 0.05, (pose, hold)
        assert start + duration < hold.end_s, (pose, hold)


@pytest.mark.parametrize("case", list(CASES))
def test_hardware_bag_recovers_the_injected_errors(tmp_path, case):
    rec = emulate(tmp_path / "bag", **CASES[case])
    doc, warnings, _ = offline.calibrate_bag(rec.path, params())
    assert [p["label"] for p in doc["poses"]] == LABELS, warnings
    assert errors_of(doc, rec) == []
    check_windows(doc, rec)
    assert doc["run"]["lost_samples"] == lost(rec)
    for topic in (IMU_TOPIC, JOINT_TOPIC):  # each drop here is one sample, apart
        tail = len(rec.dropped[topic]) - len(judged_drops(rec, topic))
        assert doc["run"]["streams"][topic]["unjudged_gaps"] == tail, topic
    if case in CLEAN:
        assert warnings == [] and doc["run"]["status"] == "ok"


def test_a_hole_that_could_move_the_mean_is_refused_and_the_retry_given_up_when_the_table_left(
        tmp_path):
    """50 ms of /imu/data (10 of 200 samples) in a 1 s static window could move its mean by
    sqrt(10 x 12 / 400) = 0.55 of its 1-sigma (loss_rule), over the 0.5 allowed: refused.
    The retry needs 0.3 + 1 s more, but this table holds the pose only 2.1 s: it leaves
    during the retry's window, which is given up, never averaged over the move."""
    label = "+x up"
    hole = (mid_window(label) - 0.025, mid_window(label) + 0.025)
    rec = emulate(tmp_path / "bag", drops=(Drop(IMU_TOPIC, *hole),))
    assert len(rec.dropped[IMU_TOPIC]) == 10
    doc, warnings, _ = offline.calibrate_bag(rec.path, params())
    refusals = doc["run"]["refusals"]
    assert refusals[0] == (f"pose '{label}': /imu/data lost 10 of 200 samples in 1 hole(s) "
                           "inside the averaging window: they could move its mean by 0.55 of "
                           "its 1-sigma, more than max_loss_shift_sigma = 0.5: not averaged")
    assert refusals[1].startswith(f"pose '{label}': the table left the pose after 0.")
    assert warnings == [refusals[0], f"pose '{label}': retry 1 of 2: a new window at the same "
                        "pose", refusals[1]]  # given up: every reason stays a warning
    assert doc["run"]["window_retries"] == 1
    assert doc["run"]["status"] == "partial"
    assert [p["label"] for p in doc["poses"]] == [x for x in LABELS if x != label]
    assert errors_of(doc, rec) == []  # five static poses still determine the accelerometer


def test_a_refused_window_is_retried_where_the_table_holds_the_pose(tmp_path):
    """The same hole, a table that holds 3 windows: the retry's window is averaged, clear of
    the hole, and results.yaml says the pose needed one retry."""
    label = "+x up"
    table = replace(TABLE, window_factor=3.0)
    motion = plan_motion(STEPS, table)
    middle = 0.5 * sum(motion.hold(label).window)
    hole = (middle - 0.025, middle + 0.025)
    rec = write_hardware_bag(tmp_path / "bag", STEPS, HardwareConfig(
        gyro=GYRO, accel=ACCEL, drops=(Drop(IMU_TOPIC, *hole),)), table)
    doc, warnings, _ = offline.calibrate_bag(rec.path, params())
    assert warnings == [] and doc["run"]["status"] == "ok"
    assert [p["label"] for p in doc["poses"]] == LABELS
    pose = next(p for p in doc["poses"] if p["label"] == label)
    assert pose["retries"] == 1 and doc["run"]["window_retries"] == 1
    assert pose["lost_samples"] == {IMU_TOPIC: 0, JOINT_TOPIC: 0}
    hold = motion.hold(label)
    assert pose["start_time_s"] >= hole[1] and pose["start_time_s"] + 1.0 < hold.end_s
    assert errors_of(doc, rec) == []


def test_a_few_lost_samples_are_averaged_and_counted(tmp_path):
    """One /imu/data sample lost in each of three windows and a 70 ms pause of /joint_states
    in a rate and a static window (a table driver's poll that stalled): under both limits
    (shift sqrt(3 / 400) of a 1-sigma, under 0.5; 70 ms < 0.1 of a 4 s turn and of a 1 s window), so
    every pose is averaged, the losses are in results.yaml, and the estimate is exact: the
    IMU's values and the reference are taken at the same stamps, and the reference motion
    of a held or constant-rate pose interpolates exactly across the pause."""
    singles = tuple(Drop(IMU_TOPIC, mid_window(label)) for label in ("+y rate", "-z up",
                                                                       "+x up"))
    pauses = tuple(Drop(JOINT_TOPIC, mid_window(label) - 0.035, mid_window(label) + 0.035)
                   for label in ("+y rate", "-z up"))
    rec = emulate(tmp_path / "bag", drops=singles + pauses)
    doc, warnings, _ = offline.calibrate_bag(rec.path, params())
    assert warnings == [] and doc["run"]["status"] == "ok", warnings
    assert [p["label"] for p in doc["poses"]] == LABELS
    lost = {p["label"]: p["lost_samples"] for p in doc["poses"]}
    assert lost["+y rate"] == {IMU_TOPIC: 1, JOINT_TOPIC: 7}
    assert lost["-z up"] == {IMU_TOPIC: 1, JOINT_TOPIC: 7}
    assert lost["+x up"] == {IMU_TOPIC: 1, JOINT_TOPIC: 0}
    assert doc["run"]["lost_samples"] == {IMU_TOPIC: 3, JOINT_TOPIC: 14}
    assert errors_of(doc, rec) == []


TIMER_CASES = {  # host-timer stamps (late wake-ups, catch-up), nothing lost
    "imu 400 Hz, joints 100 Hz": {"imu_rate_hz": 400.0},
    "imu 200 Hz, joints 100 Hz": {},
    "imu and joints 400 Hz": {"imu_rate_hz": 400.0, "joint_rate_hz": 400.0},
}


@pytest.mark.parametrize("case", list(TIMER_CASES))
def test_host_timer_jitter_is_not_loss(tmp_path, case):
    """The issue's host: wake-ups late by 0.11 ms on average, one in 100 by 3.5-7 ms
    (here more often than it saw, 1 in 1000), each followed by a catch-up: every pose
    averaged with the defaults, nothing counted as lost, the lateness in jitter_max_s."""
    late = Lateness(spike_probability=1e-2)
    rec = emulate(tmp_path / "bag", timer_lateness=late, **TIMER_CASES[case])
    doc, warnings, _ = offline.calibrate_bag(rec.path, params())
    assert warnings == [] and doc["run"]["status"] == "ok", warnings
    assert [p["label"] for p in doc["poses"]] == LABELS
    assert errors_of(doc, rec) == []
    for topic, stream in doc["run"]["streams"].items():
        assert stream["lost_samples"] == 0 and stream["gaps"] == 0, (topic, stream)
        assert 3.5e-3 < stream["jitter_max_s"] < 7.1e-3, (topic, stream)
    assert doc["run"]["refusals"] == [] and doc["run"]["window_retries"] == 0


def test_labtwin_calibrate_on_a_realistic_bag(tmp_path, capsys):
    """The CLI with the run's scenario next to the bag: every imperfection at once."""
    run = tmp_path / "run"
    rec = emulate(run / "bag", imu_rate_hz=400.0, imu_phase=0.3, imu_drift_ppm=20.0,
                  imu_offset_s=1e-3, imu_jitter_s=50e-6, joint_jitter_s=50e-6,
                  drops=DROPS_OUTSIDE[:2], qos=BEST_EFFORT, seed=3)
    scenario = {"/**": {"ros__parameters": {"use_sim_time": False}},
                "calibration_node": {"ros__parameters": {
                    k: v for k, v in GIVEN.items() if k != "use_sim_time"}}}
    (run / "scenario.yaml").write_text(yaml.safe_dump(scenario))
    out = tmp_path / "out"
    code = main(["calibrate", str(rec.path), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "warning" not in captured.err, captured.err
    doc = yaml.safe_load((out / "results.yaml").read_text())
    assert [p["label"] for p in doc["poses"]] == LABELS
    assert errors_of(doc, rec) == []
    check_windows(doc, rec)
    assert doc["run"]["status"] == "ok"
    assert doc["run"]["lost_samples"] == lost(rec)


def test_with_white_noise_the_errors_follow_the_reported_sigma(tmp_path):
    """Hardware-like streams (IMU 200 Hz with 50 us stamp jitter, joints 100 Hz) with white
    noise on every sample, 16 seeds: (estimate - truth) / sigma over every estimated
    coefficient is Student t with the pooled 3 (n - 4) = 6 dof (estimation.py), so its
    standard deviation is sqrt(6 / 4) = 1.22 and 68.3% of it lies within t_0.84,6 = 1.09.
    The table moves at 500 deg/s^2 and 360 deg/s (TABLE: 100 and 90): the same poses, rates
    and windows in 58 s of recording instead of 74 s (the statistic does not depend on how
    the table gets from one pose to the next)."""
    from scipy import stats

    table = replace(TABLE, accel_deg_s2=500.0, move_rate_deg_s=360.0)

    z = []
    for seed in range(16):
        rec = emulate(tmp_path / f"bag{seed}", table, seed=seed, imu_jitter_s=50e-6,
                      gyro=replace(GYRO, noise_std=2e-5), accel=replace(ACCEL, noise_std=2e-4))
        doc, warnings, _ = offline.calibrate_bag(tmp_path / f"bag{seed}", params())
        assert warnings == []
        for name, truth in (("gyro", rec.gyro), ("accel", rec.accel)):
            for key in ("bias", "scale_factor", "misalignment"):
                err = np.ravel(doc[name][key]) - np.ravel(getattr(truth, key))
                sigma = np.ravel(doc["sigma"][name][key])
                estimated = sigma > 0  # the misalignment diagonal is not estimated
                z.extend((err[estimated] / sigma[estimated]).tolist())
    z = np.array(z)
    assert len(z) == 16 * 2 * 12
    assert 0.85 < z.std() / math.sqrt(6 / 4) < 1.2, z.std()
    inside = np.mean(np.abs(z) < stats.t.ppf(0.5 + 0.6827 / 2, 6))
    assert 0.58 < inside < 0.78, inside
