"""calibration_node at WALL TIME with its shipped defaults against tests/wall_lab.py, a lab
that is not the twin: its own process, each stream from its own OS-timer thread, stamps
from the host clock when a sample is read (late wake-ups followed by a catch-up), service
answers after 0-200 ms. Jitter is not loss: every pose is averaged and the noise-free
estimate is within 0.01 deg/h, 1 ug, 1 ppm and 0.5 arcsec; a lab that really drops
samples (1 in 500, and a 50 ms burst inside a static window) still completes, with the
losses and retries in results.yaml."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibration_node.node import CalibrationNode
from calibration_node.schema import SCHEMA
from harness import WALL_LAB, overrides, start_lab, stop_lab
from lab_interfaces.msg import CalibrationProgress, CalibrationResult, RecorderStatus
from lab_recorder.node import RecorderNode
from labtwin.bag_source import BagSource
from labtwin.ros_common import control_qos, latched_qos
from labtwin.streams import CATCHUP_S
from labtwin.topics import (
    CALIBRATION_PROGRESS,
    CALIBRATION_RESULT,
    IMU_DATA,
    JOINT_STATES,
    RECORDER_STATUS,
)
from labtwin_cli.cli import main as labtwin

DEG_H = math.radians(1 / 3600)
UG = 9.80665e-6
ARCSEC = math.radians(1 / 3600)
# fast table rates, one turn, 1 s windows; every stream rule at its default
SCHEDULE = {"rate_deg_s": 360.0, "rate_turns": 1, "static_window_s": 1.0,
            "settle_hold_s": 0.2, "settle_timeout_s": 20.0}
LABELS = ["+x rate", "-x rate", "+y rate", "-y rate", "+z rate", "-z rate",
          "+z up", "-z up", "+x up", "-x up", "+y up", "-y up"]


def calibrate(ros, tmp_path, *lab_args: str) -> tuple[dict, dict, CalibrationNode]:
    lab = start_lab(ros, *lab_args)
    try:
        results = tmp_path / "results.yaml"
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            "use_sim_time": False, "results_path": str(results), **SCHEDULE})))
        # bounded by the node's own watchdogs (stall, settle, service timeouts), not here
        assert ros.spin_until(calib.done.done, timeout=600.0), calib.phase
        assert calib.done.result() == 0, calib.failure
        return yaml.safe_load(results.read_text()), stop_lab(lab), calib
    finally:
        if lab.poll() is None:
            lab.kill()
            lab.wait()


def errors(doc: dict) -> list[str]:
    """Estimates off the injected errors (tests/wall_lab.IMU_ERRORS) beyond the tolerances."""
    sys.path.insert(0, str(WALL_LAB.parent))
    from wall_lab import IMU_ERRORS

    out = []
    for sensor, bias_tol in (("gyro", 0.01 * DEG_H), ("accel", 1 * UG)):
        truth = IMU_ERRORS[sensor]
        for key, tol, want in (("bias", bias_tol, truth.bias),
                               ("scale_factor", 1e-6, truth.scale_factor),
                               ("misalignment", 0.5 * ARCSEC, truth.misalignment)):
            err = np.ravel(doc[sensor][key]) - np.ravel(want)
            if np.abs(err).max() > tol:
                out.append(f"{sensor} {key}: {err} (tolerance {tol:g})")
    return out


@pytest.mark.graph
def test_a_lab_that_drops_samples_completes_with_losses_and_retries_reported(ros, tmp_path):
    """1 in 500 samples of each stream dropped, and 50 ms of /imu/data in the first static
    window (20 samples of 400: shift 0.74 of a 1-sigma, refused and retried): every pose is
    averaged, the losses are counted, and (noise-free) the estimate is as exact as without
    drops: the IMU's values and the reference are taken at the same stamps. (The burst is a
    span of read stamps: a lab whose timer a loaded host starves reads, and so drops, fewer
    than 20 in it and catches up after it; the count to meet is the one the lab reports.)"""
    doc, lab, _ = calibrate(ros, tmp_path, "--imu-rate", "400", "--joint-rate", "100",
                            "--drop-every", "500", "--burst-s", "0.05")
    run = doc["run"]
    assert [p["label"] for p in doc["poses"]] == LABELS, run.get("warnings")
    assert lab["dropped_burst"] >= 1 and run["window_retries"] >= 1, lab
    burst = [line for line in run["refusals"] if "could move its mean" in line]
    assert burst, run["refusals"]
    assert sum(p["retries"] for p in doc["poses"]) == run["window_retries"]
    # every sample of the burst is counted lost, and nothing the lab sent is
    lost = run["streams"]["/imu/data"]["lost_samples"]
    assert lab["dropped_burst"] <= lost <= lab["dropped_imu"], (lost, lab)
    assert sum(p["lost_samples"]["/imu/data"] for p in doc["poses"]) >= 1  # averaged anyway
    assert errors(doc) == []


def record_and_calibrate(ros, tmp_path, lab_args: tuple[str, ...], recorder_late: bool
                         ) -> tuple[dict, dict, dict]:
    """The online calibration with a recorder beside it (from the start, or joining once the
    first window is open), then `labtwin calibrate` of its bag: (online, offline, lab)."""
    lab = start_lab(ros, *lab_args)
    try:
        results = tmp_path / "results.yaml"
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            "use_sim_time": False, "results_path": str(results), **SCHEDULE})))
        recorder_params = overrides({"use_sim_time": False, "bag_path": str(tmp_path / "bag"),
                                     "discovery_timeout_s": 10.0})
        recorder = None
        if not recorder_late:
            recorder = ros.add(RecorderNode(context=ros.context, **recorder_params))
        else:  # the event it means: the first window is open
            assert ros.spin_until(lambda: calib.phase == "window", timeout=120.0), calib.phase
            recorder = ros.add(RecorderNode(context=ros.context, **recorder_params))
        assert ros.spin_until(calib.done.done, timeout=600.0), calib.phase
        assert calib.done.result() == 0, calib.failure
        recorder.on_signal(2)  # a flag: the bag closes at its next housekeeping
        assert ros.spin_until(recorder.done.done, timeout=60.0)
        stats = stop_lab(lab)
    finally:
        if lab.poll() is None:
            lab.kill()
            lab.wait()
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump({"calibration_node": {"ros__parameters": {
        "use_sim_time": False, **SCHEDULE}}}))
    assert labtwin(["calibrate", str(tmp_path / "bag"), "--scenario", str(scenario),
                    "--out", str(tmp_path / "offline")]) == 0
    offline = yaml.safe_load((tmp_path / "offline" / "results.yaml").read_text())
    return yaml.safe_load(results.read_text()), offline, stats


def same_windows(online: dict, offline: dict) -> bool:
    """Every pose averaged over the same span with the same samples, losses and retries
    (start times count from each side's first stamp: compared after that offset)."""
    if [p["label"] for p in online["poses"]] != [p["label"] for p in offline["poses"]]:
        return False
    shift = offline["poses"][0]["start_time_s"] - online["poses"][0]["start_time_s"]
    keys = ("samples", "retries", "lost_samples", "duration_s")
    return all(abs(b["start_time_s"] - shift - a["start_time_s"]) < 1e-6
               and [a[k] for k in keys] == [b[k] for k in keys]
               for a, b in zip(online["poses"], offline["poses"]))


def assert_jitter_is_not_loss(doc: dict, lab: dict) -> bool:
    """Every pose averaged, nothing refused, the noise-free estimate within the issue's
    tolerances, nothing counted lost, the jitter reported. Unless the lab's own timers fell
    more than CATCHUP_S behind, or read every sample half a period late or more for
    CATCHUP_S (a loaded host: a stream judged by its stamps cannot tell that from a loss,
    docs/streams.md): then samples really were not taken in time, and a window that held
    a hole longer than a window may have (lab_fell_behind_a_gap) is rightly refused.
    Whether every pose was averaged."""
    assert lab["dropped_imu"] == lab["dropped_joints"] == 0
    for topic, stream in doc["run"]["streams"].items():
        assert (stream["lost_samples"] == 0 or lab["max_late_s"] > CATCHUP_S
                # the samples of CATCHUP_S after a long interval span a little less
                or lab["late_run_s"] >= 0.9 * CATCHUP_S), (topic, stream, lab)
        assert stream["jitter_max_s"] > 0.0  # host-timer stamps: not on a grid
    if [p["label"] for p in doc["poses"]] != LABELS:  # a window refused for its holes:
        assert lab_fell_behind_a_gap(lab), (doc["run"]["warnings"], lab)  # real ones
        return False
    assert doc["run"]["status"] == "ok" and doc["run"]["refusals"] == []
    assert errors(doc) == []
    return True


LABS = {"reliable, imu 400 Hz, joints 100 Hz": ("--imu-rate", "400", "--joint-rate", "100"),
        "best effort, imu and joints 200 Hz from one tick": (
            "--imu-rate", "200", "--joint-rate", "200", "--best-effort")}


@pytest.mark.graph
@pytest.mark.parametrize("lab_name", list(LABS))
def test_host_timer_streams_calibrate_fully_and_replay_to_the_online_result(
        ros_events, tmp_path, lab_name):
    """Jitter is not loss, online with the shipped defaults; and with the recorder from the
    start, its bag holds both streams before the first command and the replay averages the
    windows the node averaged (placed by the node's /calibration/progress), so the estimate
    is the online one to the last bit. A BEST_EFFORT stream may lose a sample on one side
    only: then the windows differ by it and the estimates agree within the tolerances."""
    args = (*LABS[lab_name], "--answer-delay", "0.2")
    # the nodes on the EventsExecutor their processes spin: the SingleThreadedExecutor
    # could not take ~1000 messages/s beside two busy loops (13% lost in its queues)
    online, offline, lab = record_and_calibrate(ros_events, tmp_path, args, False)
    if not assert_jitter_is_not_loss(online, lab):  # the lab's timers starved (a loaded
        # host): the replay judges the bag's holes, which need not be the node's to the
        # sample, so its windows may differ; every pose it left out it names
        left_out = set(LABELS) - {p["label"] for p in offline["poses"]}
        assert all(any(f"'{label}'" in w for w in offline["run"]["warnings"])
                   for label in left_out), (left_out, offline["run"])
        return
    assert [p["label"] for p in offline["poses"]] == LABELS, offline["run"]["warnings"]
    assert errors(offline) == []
    if "best effort" not in lab_name or same_windows(online, offline):
        assert same_windows(online, offline)
        for sensor in ("gyro", "accel"):
            for key in ("bias", "scale_factor", "misalignment"):
                assert offline[sensor][key] == online[sensor][key], (sensor, key)


@pytest.mark.graph
def test_a_bag_whose_recorder_joined_late_is_replayed_or_named(ros_events, tmp_path):
    """The recorder joins once the first window ('+x rate') is open: the bag starts in the
    middle of that pose. The replay still places every later command where the node did
    (the same windows as online), and the first pose is either averaged or named in one
    line; never 'no pose was averaged'."""
    online, offline, lab = record_and_calibrate(  # EventsExecutor: as the jitter test
        ros_events, tmp_path, ("--imu-rate", "400", "--joint-rate", "100"), True)
    if [p["label"] for p in online["poses"]] != LABELS:  # a window refused for its holes:
        assert lab_fell_behind_a_gap(lab), (online["run"]["refusals"], lab)  # real ones
    later = {p["label"]: p["start_time_s"] for p in online["poses"] if p["label"] != LABELS[0]}
    labels = [p["label"] for p in offline["poses"]]
    assert len(later) >= 10 and labels[-len(later):] == list(later)
    last = list(later)[-1]
    shift = offline["poses"][-1]["start_time_s"] - later[last]  # the bag's later origin
    for pose in offline["poses"][-len(later):]:  # on failure: what each side said of its poses
        assert pose["start_time_s"] - shift == pytest.approx(later[pose["label"]], abs=1e-6), (
            pose["label"], {side: {k: doc["run"].get(k) for k in ("refusals", "warnings")}
                            for side, doc in (("online", online), ("offline", offline))})
    if labels[0] != LABELS[0]:
        assert offline["run"]["status"] == "partial"
        assert any("'+x rate'" in w for w in offline["run"]["warnings"]), offline["run"]


def lab_fell_behind_a_gap(lab: dict) -> bool:
    """Whether the lab's own timers were once later than the largest hole a window may
    have (max_gap_fraction of SCHEDULE's 1 s window): a starved host, whose driver really
    took no samples for that long (a stream judged by its stamps rightly refuses it)."""
    max_gap_s = SCHEMA["max_gap_fraction"].default * SCHEDULE["static_window_s"]
    return lab["max_late_s"] > max_gap_s


def first_log_times(bag: Path) -> dict[str, int]:
    """The log time of each topic's first message in a bag."""
    first: dict[str, int] = {}
    for topic, log_ns, _ in BagSource(bag).messages(
            [IMU_DATA, JOINT_STATES, CALIBRATION_PROGRESS]):
        first.setdefault(topic, log_ns)
    return first


@pytest.mark.graph
def test_the_first_command_waits_until_the_recorder_has_both_streams(ros, tmp_path):
    """wait_for_recorder (labtwin run sets it): the node holds its first command while no
    recorder has written the streams, and once one has, the bag's first /imu/data and
    /joint_states precede the first /calibration/progress (the first command)."""
    lab = start_lab(ros, "--imu-rate", "200", "--joint-rate", "100", "--best-effort")
    try:
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            "use_sim_time": False, "wait_for_recorder": True, **SCHEDULE,
            "schedule": "six_position", "static_window_s": 0.5})))
        # the event it means: the drivers are there and the node waits for a recorder
        assert ros.spin_until(lambda: calib.recorder_since is not None, timeout=60.0)
        assert calib.phase == "startup" and not calib.table_requests  # nothing commanded
        recorder = ros.add(RecorderNode(context=ros.context, **overrides({
            "use_sim_time": False, "bag_path": str(tmp_path / "bag")})))
        assert ros.spin_until(calib.done.done, timeout=600.0), calib.phase
        assert calib.done.result() == 0, calib.failure  # the positive control: it went on
        recorder.on_signal(2)
        assert ros.spin_until(recorder.done.done, timeout=60.0)
    finally:
        stop_lab(lab)
    first = first_log_times(tmp_path / "bag")
    assert first[IMU_DATA] < first[CALIBRATION_PROGRESS], first
    assert first[JOINT_STATES] < first[CALIBRATION_PROGRESS], first


@pytest.mark.graph
def test_without_a_recorder_the_calibration_fails_naming_what_the_bag_would_miss(ros):
    lab = start_lab(ros, "--imu-rate", "200", "--joint-rate", "100")
    try:
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            "use_sim_time": False, "wait_for_recorder": True, "recorder_timeout_s": 1.0,
            **SCHEDULE})))
        assert ros.spin_until(calib.done.done, timeout=120.0)
    finally:
        stop_lab(lab)
    assert calib.done.result() == 1 and not calib.table_requests
    assert calib.failure == (
        "timed out after 1.0 s waiting for the recorder to write /imu/data, /joint_states "
        "(/recorder/status: no status from a recorder): the bag would miss the start")


@pytest.mark.graph
def test_a_recorder_that_has_not_subscribed_to_the_result_holds_the_first_command(ros):
    """A recorder status listing both streams, but the recorder not subscribed to
    /calibration/progress and /calibration/result (discovery not yet done), while other
    nodes are (the lab subscribes to the progress, a viewer-like probe to both): the node
    commands nothing and names what the bag would miss. The positive control is the test
    above: a real recorder."""
    lab = start_lab(ros, "--imu-rate", "200", "--joint-rate", "100")
    try:
        probe = ros.node("status_only")
        status = probe.create_publisher(RecorderStatus, RECORDER_STATUS, latched_qos())
        status.publish(RecorderStatus(streams=[IMU_DATA, JOINT_STATES]))
        for topic, kind, qos in ((CALIBRATION_PROGRESS, CalibrationProgress, control_qos()),
                                 (CALIBRATION_RESULT, CalibrationResult, latched_qos())):
            probe.create_subscription(kind, topic, lambda _m: None, qos)
        calib = ros.add(CalibrationNode(context=ros.context, **overrides({
            "use_sim_time": False, "wait_for_recorder": True, "recorder_timeout_s": 1.0,
            **SCHEDULE})))
        assert ros.spin_until(calib.done.done, timeout=120.0)
        heard = [calib.pub_progress.get_subscription_count(),
                 calib.pub_result.get_subscription_count()]
    finally:
        stop_lab(lab)
    assert min(heard) >= 1  # subscribers there were, none of them the recorder
    assert calib.recorder_streams == [IMU_DATA, JOINT_STATES]  # the status did arrive
    assert calib.done.result() == 1 and not calib.table_requests
    assert calib.failure == (
        "timed out after 1.0 s waiting for the recorder to subscribe to "
        "/calibration/progress, /calibration/result: the bag would miss the calibration's "
        "progress and result")


@pytest.mark.graph
def test_the_twins_bag_holds_both_streams_from_before_the_first_command(tiny_run):
    """In lockstep the clock produces nothing before every consumer's first credit, the
    recorder's included: the twin's bag starts with both streams at the first sample."""
    first = first_log_times(tiny_run / "bag")
    assert first[IMU_DATA] <= first[CALIBRATION_PROGRESS]
    assert first[JOINT_STATES] <= first[CALIBRATION_PROGRESS]
