"""The node graph as separate OS processes, started by `labtwin run` (the same executables
`ros2 run` starts), over real DDS, recorded into a real MCAP bag."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness import DATA, SCENARIOS
from labtwin import bag as bagio
from labtwin_cli.runner import executable, flat_out, run, validate_scenario

BLOCKS = ("bias", "scale_factor", "misalignment")
STREAMS = ("/imu/data", "/joint_states", "/lab/foundation_state", "/lab/ground_motion",
           "/turntable/true_joint_states", "/uut/true_motion")
LABTWIN = [sys.executable, "-m", "labtwin_cli.cli"]


def assert_recovered(doc: dict) -> None:
    """Estimate within 1e-9 relative of the injected truth (1e-12 absolute for zeros)."""
    for sensor in ("gyro", "accel"):
        for block in BLOCKS:
            got = np.array(doc[sensor][block])
            want = np.array(doc["truth"][sensor][block])
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12,
                                       err_msg=f"{sensor}.{block}")


def assert_no_sample_lost(doc: dict) -> None:
    samples, lost = doc["run"]["samples"], doc["run"]["lost_samples"]
    assert all(lost[s] == 0 for s in STREAMS), lost
    assert len({samples[s] for s in STREAMS}) == 1, samples  # every stage saw every sample
    # the clock ran to the last window's close plus the lockstep slack (sequencer)
    closed = round(doc["run"]["sim_time_s"] * 400)
    assert closed < samples["/imu/data"] <= closed + 1 + 4 + 1
    streams = doc["run"]["streams"]
    for s in ("/imu/data", "/joint_states"):  # the calibration's own view, from the stamps
        assert streams[s]["lost_samples"] == streams[s]["duplicates"] == 0, streams[s]
        assert streams[s]["period_s"] == 1 / 400 and streams[s]["jitter_p99_s"] < 1e-8


@pytest.mark.graph
def test_ideal_scenario_recovers_the_injected_errors(tmp_path):
    """The full ideal.yaml (six rates x 90 s, six positions x 10 s) across processes."""
    doc = run(SCENARIOS / "ideal.yaml", tmp_path / "run")
    assert_recovered(doc)
    assert_no_sample_lost(doc)
    on_disk = yaml.safe_load((tmp_path / "run" / "results.yaml").read_text())
    assert on_disk["error"]["gyro"]["bias"] == doc["error"]["gyro"]["bias"]
    reader = bagio.open_bag(tmp_path / "run" / "bag")
    topics = {c.topic for c in reader.connections}
    reader.close()
    assert {"/clock", "/imu/injected_errors", "/calibration/result", *STREAMS} <= topics
    for node in ("lab_env_node", "turntable_node", "imu_node", "calibration_node",
                 "recorder_node"):
        assert (tmp_path / "run" / "logs" / f"{node}.log").is_file()


@pytest.mark.graph
def test_paced_and_flat_out_give_the_same_estimates(tiny_run, tmp_path):
    flat = yaml.safe_load((tiny_run / "results.yaml").read_text())  # flat out, the default
    paced = run(DATA / "tiny.yaml", tmp_path / "paced",
                overrides={"lab_env_node": {"pace_rtf": "3.0"}})
    for sensor in ("gyro", "accel"):
        assert flat[sensor] == paced[sensor]  # bit for bit: lockstep, not machine speed
    assert flat["run"]["samples"] == paced["run"]["samples"]
    assert [p["start_time_s"] for p in flat["poses"]] == [p["start_time_s"] for p in paced["poses"]]
    for run_dir, policy in ((tiny_run, "batch"), (tmp_path / "paced", "other")):  # flat: BATCH
        for log in (run_dir / "logs").glob("*_node.log"):
            assert f"sched={policy}" in log.read_text(), log


def test_only_a_flat_out_sim_time_run_is_scheduled_as_a_batch_job():
    checked = validate_scenario(DATA / "tiny.yaml")
    assert flat_out(checked, {})
    assert not flat_out(checked, {"lab_env_node": {"pace_rtf": "1.0"}})
    assert flat_out(checked, {"lab_env_node": {"pace_rtf": "0"}})
    wall = {**checked, "lab_env_node": {**checked["lab_env_node"], "use_sim_time": False}}
    assert not flat_out(wall, {})


BAD = {
    "nan": ("calibration_node", "rate_deg_s: .nan", "calibration_node.rate_deg_s = nan"),
    "negative rate": ("calibration_node", "rate_deg_s: -40.0",
                      "calibration_node.rate_deg_s = -40.0 is out of range: expected float in "
                      "[0.001, 1000]"),
    "misspelt": ("turntable_node", "max_rate_deg: [1.0, 1.0, 1.0]",
                 "unknown parameter 'max_rate_deg' (did you mean 'max_rate_deg_s'?)"),
    "unknown schedule": ("calibration_node", "schedule: twelve_rate",
                         "calibration_node.schedule = 'twelve_rate'"),
}


def bad_scenario(tmp_path: Path, node: str, line: str) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(f"{node}:\n  ros__parameters:\n    {line}\n")
    return path


@pytest.mark.parametrize("case", sorted(BAD))
def test_invalid_scenarios_are_refused_before_anything_starts(tmp_path, case):
    node, line, message = BAD[case]
    out = tmp_path / "out"
    result = subprocess.run([*LABTWIN, "run", str(bad_scenario(tmp_path, node, line)), "--out",
                             str(out)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert message in result.stderr
    assert not out.exists()  # no partial output


def test_unknown_node_section_is_refused(tmp_path):
    path = bad_scenario(tmp_path, "turntable", "x: 1")
    result = subprocess.run([*LABTWIN, "run", str(path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 1 and "unknown node section(s) ['turntable']" in result.stderr


def test_a_node_started_like_ros2_run_refuses_a_bad_parameter(tmp_path):
    path = bad_scenario(tmp_path, "turntable_node", "lab.latitude_deg: 95.0")
    result = subprocess.run([str(executable("turntable_node", "turntable_node")), "--ros-args",
                             "--params-file", str(path)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    assert "turntable_node.lab.latitude_deg = 95.0 is out of range" in result.stderr


@pytest.mark.graph
def test_the_moving_lab_is_reported_and_stays_deterministic(tmp_path):
    """Ground waves, walking and unbalance loads through the processes: the environment block
    and its figure, no sample lost, and paced == flat out bit for bit (the environment steps
    whole aligned blocks, the unbalance waits for the true joint states)."""
    flat = run(DATA / "tiny_environment.yaml", tmp_path / "flat")
    paced = run(DATA / "tiny_environment.yaml", tmp_path / "paced",
                overrides={"lab_env_node": {"pace_rtf": "4.0"}})
    assert_no_sample_lost(flat)
    env = flat["environment"]
    assert env["peak_angular_rate_dph"] > 1.0  # walking and unbalance: deg/h, not 0.01 deg/h
    assert 0.0 < env["peak_acceleration_mg"] < 100.0
    assert (tmp_path / "flat" / env["figure"]).read_bytes()[:4] == b"\x89PNG"
    for sensor in ("gyro", "accel"):
        assert flat[sensor] == paced[sensor]
    assert flat["environment"] == paced["environment"]
    assert np.abs(np.array(flat["error"]["gyro"]["misalignment"])).max() > 1e-9  # it shows
    report = (tmp_path / "flat" / "report.md").read_text()  # the run's report and figures
    assert "| gyro bias x | deg/h |" in report and "![environment](environment.png)" in report
    for figure in ("residuals.png", "uut_motion.png"):
        assert f"({figure})" in report
        assert (tmp_path / "flat" / figure).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.graph
def test_runner_overrides_beat_the_scenarios_own_node_block(tmp_path):
    """tiny.yaml sets calibration_node.rate_turns: 1 (1 s at 360 deg/s); the override wins."""
    doc = run(DATA / "tiny.yaml", tmp_path / "run", seed=5,
              overrides={"calibration_node": {"rate_turns": "2"}})
    rate_poses = [p for p in doc["poses"] if p["kind"] == "rate"]
    # 2 turns x 1 s x 400 Hz: 800 intervals, both end samples (the trapezoid rule)
    assert [p["samples"] for p in rate_poses] == [801] * 6
    assert doc["run"]["seed"] == 5
    assert_recovered(doc)
