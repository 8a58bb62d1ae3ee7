"""The node graph as separate OS processes, started by `labtwin run` (the same executables
`ros2 run` starts), over real DDS, recorded into a real MCAP bag."""

from __future__ import annotations

import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness import DATA, SCENARIOS
from labtwin.bag_source import open_bag
from labtwin.params import CREDIT_WINDOW_SAMPLES, credit_step
from labtwin.results_schema import undocumented
from labtwin_cli.runner import run
from labtwin_cli.scenario_check import flat_out, validate_scenario
from labtwin_cli.spawn import executable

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


# ideal.yaml's schedule shortened by runner overrides: one turn per rate pose (9 s at its
# 40 deg/s) and 4 s static windows instead of 10 turns (90 s) and 10 s, 93 s of sim time
# instead of 620 s; with a seed of 5 over its /** seed 0. The same run shows the overrides
# beating the scenario's own node block (test_runner_overrides_beat_...). 4 s windows hold
# the default credit window of 1600 samples, so both consumers grant on the same grid.
IDEAL_SHORT = {"calibration_node": {"rate_turns": "1", "static_window_s": "4.0"}}


@pytest.fixture(scope="module")
def ideal_run(tmp_path_factory) -> tuple[dict, Path]:
    """`run(ideal.yaml, seed=5, overrides=IDEAL_SHORT)` once for this module: its results
    document as run() returned it, and its directory (readers must not write into it)."""
    out = tmp_path_factory.mktemp("ideal") / "run"
    return run(SCENARIOS / "ideal.yaml", out, seed=5, overrides=IDEAL_SHORT), out


@pytest.mark.graph
def test_ideal_scenario_recovers_the_injected_errors(ideal_run):
    """ideal.yaml across processes (its lab, table, IMU errors, survey and 1 s truth batches)
    on a shortened schedule: the six rates at its 40 deg/s for one turn instead of ten, the
    six positions for 4 s instead of 10 s (IDEAL_SHORT). On the noise-free ideal lab the
    estimates are exact whatever the windows' length, so the point holds: the injected
    errors recovered within 1e-9, no sample lost, results.yaml, the bag and every node's log."""
    doc, out = ideal_run
    assert_recovered(doc)
    assert_no_sample_lost(doc)
    on_disk = yaml.safe_load((out / "results.yaml").read_text())
    assert on_disk["error"]["gyro"]["bias"] == doc["error"]["gyro"]["bias"]
    assert undocumented(on_disk) == []  # every key in docs/results.md (results_schema.KEYS)
    reader = open_bag(out / "bag")
    topics = {c.topic for c in reader.connections}
    reader.close()
    assert {"/clock", "/imu/injected_errors", "/calibration/result", *STREAMS} <= topics
    for node in ("lab_env_node", "turntable_node", "imu_node", "calibration_node",
                 "recorder_node"):
        assert (out / "logs" / f"{node}.log").is_file()


@pytest.mark.graph
def test_the_two_consumers_credits_make_whole_truth_batches(ideal_run):
    """Both consumers grant on the same grid (labtwin.params.stepped_credit: half of
    ideal.yaml's 1600-sample credit window, 800 samples, two of ideal.yaml's batch_size), so
    the clock master cuts its truth batches at whole 400-sample blocks, and only at a pose's
    clock hold besides. Credits granted at each consumer's own pace would cut most blocks
    in two, wherever the slower consumer's credit happened to fall (~2 batches per block)."""
    doc, out = ideal_run
    batch_size = validate_scenario(SCENARIOS / "ideal.yaml").sections["lab_env_node"][
        "batch_size"]
    assert credit_step(CREDIT_WINDOW_SAMPLES) % batch_size == 0  # whole blocks on the grid
    samples = doc["run"]["samples"]["/lab/foundation_state"]
    reader = open_bag(out / "bag")
    batches = {c.topic: c.msgcount for c in reader.connections}["/lab/foundation_state"]
    reader.close()
    blocks, poses = -(-samples // batch_size), len(doc["poses"])
    assert poses == 12 and blocks <= batches <= blocks + 3 * poses, (batches, blocks)


@pytest.fixture(scope="module")
def environment_runs(tmp_path_factory) -> tuple[dict, dict, Path]:
    """tiny_environment.yaml flat out and paced at 4x real time, once for this module: both
    results documents and the directory holding flat/ and paced/. The paced run, mostly
    waiting for its pace, is its own `labtwin run` (of a copy with lab_env_node.pace_rtf:
    4.0) started first; the flat one runs in this process meanwhile, each graph on a ROS
    domain leased for it alone, as parallel runs are."""
    base = tmp_path_factory.mktemp("environment")
    scenario = yaml.safe_load((DATA / "tiny_environment.yaml").read_text())
    scenario["lab_env_node"]["ros__parameters"]["pace_rtf"] = 4.0
    (base / "paced.yaml").write_text(yaml.safe_dump(scenario, sort_keys=False))
    paced_run = subprocess.Popen([*LABTWIN, "run", str(base / "paced.yaml"), "--out",
                                  str(base / "paced")], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
    try:
        flat = run(DATA / "tiny_environment.yaml", base / "flat")
    finally:
        if paced_run.poll() is None and not (base / "flat" / "results.yaml").exists():
            paced_run.send_signal(signal.SIGINT)  # the flat run failed: stop the other
        _, err = paced_run.communicate(timeout=600)
    assert paced_run.returncode == 0, err
    paced = yaml.safe_load((base / "paced" / "results.yaml").read_text())
    return flat, paced, base


@pytest.mark.graph
def test_paced_and_flat_out_give_the_same_estimates(environment_runs):
    """On the moving lab's pair of runs (test_the_moving_lab_...), the harder case of the two
    this test was run on (the tiny ideal lab had its own paced run): the environment steps
    whole aligned blocks and the unbalance load waits for the true joint states, whatever
    the pace. Flat out is scheduled as a batch job, paced not."""
    flat, paced, base = environment_runs
    for sensor in ("gyro", "accel"):
        assert flat[sensor] == paced[sensor]  # bit for bit: lockstep, not machine speed
    assert flat["run"]["samples"] == paced["run"]["samples"]
    assert [p["start_time_s"] for p in flat["poses"]] == [p["start_time_s"] for p in paced["poses"]]
    for run_dir, policy in ((base / "flat", "batch"), (base / "paced", "other")):
        for log in (run_dir / "logs").glob("*_node.log"):
            assert f"sched={policy}" in log.read_text(), log


def test_only_a_flat_out_sim_time_run_is_scheduled_as_a_batch_job():
    checked = validate_scenario(DATA / "tiny.yaml")
    assert flat_out(checked, {})
    assert not flat_out(checked, {"lab_env_node": {"pace_rtf": "1.0"}})
    assert flat_out(checked, {"lab_env_node": {"pace_rtf": "0"}})
    sections = checked.sections
    wall = replace(checked, sections={**sections, "lab_env_node": {**sections["lab_env_node"],
                                                                   "use_sim_time": False}})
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
def test_the_moving_lab_is_reported_and_stays_deterministic(environment_runs):
    """Ground waves, walking and unbalance loads through the processes: the environment block
    and its figure, no sample lost, and paced == flat out bit for bit (the environment steps
    whole aligned blocks, the unbalance waits for the true joint states)."""
    flat, paced, base = environment_runs
    assert_no_sample_lost(flat)
    env = flat["environment"]
    assert env["peak_angular_rate_dph"] > 1.0  # walking and unbalance: deg/h, not 0.01 deg/h
    assert 0.0 < env["peak_acceleration_mg"] < 100.0
    assert (base / "flat" / env["figure"]).read_bytes()[:4] == b"\x89PNG"
    for sensor in ("gyro", "accel"):
        assert flat[sensor] == paced[sensor]
    assert flat["environment"] == paced["environment"]
    assert np.abs(np.array(flat["error"]["gyro"]["misalignment"])).max() > 1e-9  # it shows
    report = (base / "flat" / "report.md").read_text()  # the run's report and figures
    assert "| gyro bias x | deg/h |" in report and "![environment](environment.png)" in report
    for figure in ("residuals.png", "uut_motion.png"):
        assert f"({figure})" in report
        assert (base / "flat" / figure).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.graph
def test_runner_overrides_beat_the_scenarios_own_node_block(ideal_run):
    """ideal.yaml sets calibration_node.rate_turns: 10 and static_window_s: 10.0 in its node
    block and seed: 0 under /**; the runner's overrides (1, 4.0) and seed (5) win."""
    doc, _ = ideal_run
    rate_poses = [p for p in doc["poses"] if p["kind"] == "rate"]
    static_poses = [p for p in doc["poses"] if p["kind"] == "static"]
    # 1 turn x 9 s (40 deg/s) x 400 Hz: 3600 intervals, both end samples (the trapezoid
    # rule); 4 s static: 1600 intervals
    assert [p["samples"] for p in rate_poses] == [3601] * 6
    assert [p["samples"] for p in static_poses] == [1601] * 6
    assert doc["run"]["seed"] == 5
    assert_recovered(doc)


@pytest.mark.graph
def test_a_run_at_2000_hz_needs_only_the_sample_rate(tmp_path):
    """ideal_short.yaml with only its `/**` sample_rate_hz raised to 2000 Hz (the auto
    credit windows stay 1600 samples and the queues hold them: labtwin.params.credit_window,
    sample_queue_depth), on IDEAL_SHORT's schedule: the injected errors recovered, no
    sample lost, both streams at the new rate."""
    text = (SCENARIOS / "ideal_short.yaml").read_text()
    assert text.count("sample_rate_hz: 400.0") == 1
    path = tmp_path / "ideal_short_2000.yaml"
    path.write_text(text.replace("sample_rate_hz: 400.0", "sample_rate_hz: 2000.0"))
    doc = run(path, tmp_path / "run", seed=3, overrides=IDEAL_SHORT)
    assert_recovered(doc)
    assert all(doc["run"]["lost_samples"][s] == 0 for s in STREAMS), doc["run"]
    for topic in ("/imu/data", "/joint_states"):
        assert doc["run"]["streams"][topic]["period_s"] == pytest.approx(1 / 2000, rel=1e-9)
