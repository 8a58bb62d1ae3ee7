"""Offline calibration from real MCAP bags written with labtwin.mcap_writer.BagWriter: windows
by the lockstep rule, bad input (missing path, empty dir, not a bag, missing topic, gap in a window)
and truncated recordings (bytes cut off the end of a real .mcap, metadata.yaml gone)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_inputs import (
    BIAS,
    HOLD,
    RATE,
    SIX_POSITION_TOPICS,
    WINDOW,
    params,
    scenario_next_to,
    write_bag,
)

from calibration_node import offline
from labtwin.bag_source import BagSource
from labtwin.topics import IMU_DATA, IMU_INJECTED_ERRORS, JOINT_STATES
from labtwin_cli.cli import main

SLACK = 4  # lockstep.lockstep_slack of these short windows


def expected_windows(window: int = WINDOW, steps: int = 6, lockstep: bool = False
                     ) -> list[tuple[int, int]]:
    """First and last sample of each window for write_bag's table (pose i from sample
    i * (HOLD + window) on): settled HOLD samples after the first sample that shows the
    command and the pose, a window of `window` intervals; the next command shows in the
    samples after the window's last one (wall-time rule) or from the lockstep hold, the
    window's end + SLACK."""
    out, after = [], -1
    for i in range(steps):
        lo = max(after + 1, i * (HOLD + window)) + HOLD
        out.append((lo, lo + window))
        after = lo + window + (SLACK - 1 if lockstep else 0)
    return out


def starts(doc: dict) -> list[int]:
    return [round(p["start_time_s"] * RATE) for p in doc["poses"]]


@pytest.mark.parametrize("lockstep", [False, True])
def test_windows_follow_the_command_rule_and_recover_the_bias(tmp_path, lockstep):
    write_bag(tmp_path / "bag", tail=60)
    doc, warnings, source = offline.calibrate_bag(tmp_path / "bag",
                                                  params(use_sim_time=lockstep))
    assert warnings == [] and source.complete
    assert starts(doc) == [lo for lo, _ in expected_windows(lockstep=lockstep)]
    assert [p["samples"] for p in doc["poses"]] == [WINDOW + 1] * 6  # both end samples
    assert [p["duration_s"] for p in doc["poses"]] == [WINDOW / RATE] * 6
    np.testing.assert_allclose(doc["accel"]["bias"], BIAS, rtol=1e-9)
    np.testing.assert_allclose(doc["accel"]["scale_factor"], 0.0, atol=1e-12)
    assert doc["truth"]["accel"]["bias"] == BIAS.tolist()
    assert doc["run"]["status"] == "ok"
    assert doc["run"]["lost_samples"] == {IMU_DATA: 0, JOINT_STATES: 0}


def test_reading_by_chunks_gives_what_reading_one_by_one_gives(tmp_path, monkeypatch):
    lo, _ = expected_windows()[3]
    write_bag(tmp_path / "bag", drop={(IMU_DATA, lo + 7), (JOINT_STATES, 3)})
    by_chunks = []
    monkeypatch.setattr(offline.BagSource, "batches", _spy(offline.BagSource.batches,
                                                           by_chunks))
    doc, warnings, _ = offline.calibrate_bag(tmp_path / "bag", params())
    assert by_chunks == [True] and warnings == [] and len(doc["poses"]) == 6
    assert doc["run"]["lost_samples"] == {IMU_DATA: 1, JOINT_STATES: 1}
    monkeypatch.setattr(offline.BagSource, "_chunk_readable_files", lambda self: None)
    again, warnings_again, _ = offline.calibrate_bag(tmp_path / "bag", params())
    # run.date of a sim-time bag is when it was replayed (results_schema.calibration_date):
    # two replays may straddle a second, so it is compared by its form only
    dates = [d["run"].pop("date") for d in (doc, again)]
    assert all(len(date) == 25 and date.endswith("+00:00") for date in dates), dates
    assert (again, warnings_again) == (doc, warnings)
    assert by_chunks == [True, False]


def _spy(batches, log: list[bool]):
    """BagSource.batches that logs whether it read by chunks."""
    def spy(self, topics):
        log.append(self._chunk_readable_files() is not None)
        return batches(self, topics)
    return spy


def test_a_stream_logged_after_the_other_is_merged_by_its_stamps(tmp_path):
    write_bag(tmp_path / "in order")
    write_bag(tmp_path / "late", joints_late=True)
    expected, _, _ = offline.calibrate_bag(tmp_path / "in order", params())
    doc, warnings, _ = offline.calibrate_bag(tmp_path / "late", params())
    assert warnings == [] and starts(doc) == [lo for lo, _ in expected_windows()]
    assert doc["accel"] == expected["accel"] and doc["poses"] == expected["poses"]


def test_one_lost_sample_in_a_window_is_averaged_and_counted(tmp_path):
    """One /imu/data sample of a 400-sample window: it could move the mean by
    sqrt(3 / 800) = 0.06 of its 1-sigma (loss_rule), so the pose is averaged and the loss
    counted; the static IMU values are constant, so the estimate is exact."""
    lo, hi = expected_windows()[2]  # '+x up'
    write_bag(tmp_path / "bag", drop={(IMU_DATA, lo + 10)})
    doc, warnings, _ = offline.calibrate_bag(tmp_path / "bag", params())
    assert warnings == [] and doc["run"]["status"] == "ok"
    assert [p["label"] for p in doc["poses"]] == ["+z up", "-z up", "+x up", "-x up", "+y up",
                                                  "-y up"]
    assert doc["poses"][2]["lost_samples"] == {IMU_DATA: 1, JOINT_STATES: 0}
    assert doc["poses"][2]["retries"] == 0
    assert doc["run"]["lost_samples"][IMU_DATA] == 1
    np.testing.assert_allclose(doc["accel"]["bias"], BIAS, rtol=1e-9)


def test_gap_outside_every_window_is_harmless(tmp_path):
    lo, _ = expected_windows()[1]
    write_bag(tmp_path / "bag", drop={(IMU_DATA, lo - HOLD + 5)})  # while settling
    doc, warnings, _ = offline.calibrate_bag(tmp_path / "bag", params())
    assert warnings == [] and len(doc["poses"]) == 6


@pytest.mark.parametrize("case", ["missing", "file", "empty", "not a bag", "bad mcap",
                                  "bad metadata"])
def test_bad_bag_paths_give_one_clear_line(tmp_path, capsys, case):
    path = tmp_path / "bag"
    if case == "file":
        path.write_text("x")
    elif case != "missing":
        path.mkdir()
    if case == "not a bag":
        (path / "notes.txt").write_text("x")
    if case == "bad mcap":
        (path / "bag.mcap").write_bytes(b"not an mcap file at all")
    if case == "bad metadata":
        (path / "metadata.yaml").write_text("just: text")
    code = main(["calibrate", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    expected = {"missing": "does not exist: expected a rosbag2 directory",
                "file": "is a file: expected a rosbag2 directory",
                "empty": "is empty: expected a rosbag2 bag",
                "not a bag": "has no metadata.yaml and no .mcap file: expected a rosbag2 bag",
                "bad mcap": "is not an MCAP file",
                "bad metadata": "cannot be read as a rosbag2 bag"}[case]
    assert code == 2 and len(err) == 1 and expected in err[0], err
    assert not (tmp_path / "out").exists()  # no partial output


@pytest.mark.parametrize("missing", [IMU_DATA, JOINT_STATES])
def test_bag_without_a_stream_is_refused(tmp_path, missing):
    write_bag(tmp_path / "bag", topics=[t for t in SIX_POSITION_TOPICS if t[0] != missing])
    with pytest.raises(offline.OfflineError, match=f"has no {missing} topic: expected"):
        offline.calibrate_bag(tmp_path / "bag", params())


def test_bag_of_another_robot_names_the_joints(tmp_path):
    write_bag(tmp_path / "bag", names=("a", "b", "c"))
    with pytest.raises(offline.OfflineError, match=r"names \['a', 'b', 'c'\], expected"):
        offline.calibrate_bag(tmp_path / "bag", params())


def test_a_wrong_nominal_rate_is_named(tmp_path):
    write_bag(tmp_path / "bag")
    with pytest.raises(offline.OfflineError, match=r"imu_rate_hz = 200 Hz, but the /imu/data "
                       r"stamps come at 400 Hz: expected the stream's nominal rate"):
        offline.calibrate_bag(tmp_path / "bag", params(imu_rate_hz=200.0))


def test_the_twins_sample_rate_does_not_matter_at_wall_time(tmp_path):
    """Only the lockstep rule knows the twin's clock rate: a wall-time replay takes each
    stream's period from its stamps."""
    write_bag(tmp_path / "bag")
    doc, warnings, _ = offline.calibrate_bag(tmp_path / "bag", params())
    other, _, _ = offline.calibrate_bag(tmp_path / "bag", params(sample_rate_hz=200.0))
    assert warnings == [] and other["accel"] == doc["accel"] and other["poses"] == doc["poses"]
    assert doc["run"]["streams"][IMU_DATA]["period_s"] == 1 / RATE


def truncate(bag: Path, keep: float) -> int:
    """Cut the .mcap to `keep` of its bytes and remove metadata.yaml, as a SIGKILLed
    recorder leaves it (rosbags writes both only on close). Returns the full size."""
    mcap = bag / "bag.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    (bag / "metadata.yaml").unlink()
    return len(data)


def test_truncated_file_recovers_the_whole_chunks_in_order(tmp_path):
    written = write_bag(tmp_path / "bag", window=2000)  # ~6 MB: several 1 MiB chunks
    truncate(tmp_path / "bag", 0.6)
    source = BagSource(tmp_path / "bag")
    assert not source.complete and "no metadata.yaml" in source.problem
    got = list(source.messages([IMU_DATA, JOINT_STATES, IMU_INJECTED_ERRORS]))
    assert got == written[:len(got)]  # a prefix, nothing reordered or corrupted
    assert 0.3 * len(written) < len(got) < 0.6 * len(written)  # loses < one 1 MiB chunk
    assert source.recovered == len(got) and "ends inside a record" in source.truncation


def test_truncated_bag_is_calibrated_from_what_was_recovered(tmp_path, capsys):
    written = write_bag(tmp_path / "bag", window=2000)
    scenario_next_to(tmp_path / "bag", 2000)
    truncate(tmp_path / "bag", 0.9999)  # only the summary and footer lost
    code = main(["calibrate", str(tmp_path / "bag"), "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert f"recovered {len(written)} messages" in out
    assert "read as a truncated recording" in err
    doc = yaml.safe_load((tmp_path / "out" / "results.yaml").read_text())
    assert doc["run"]["status"] == "partial" and doc["run"]["recovered_messages"] == len(written)
    assert len(doc["poses"]) == 6


def test_truncated_bag_missing_poses_fails_with_what_it_recovered(tmp_path, capsys):
    write_bag(tmp_path / "bag", window=2000)
    scenario_next_to(tmp_path / "bag", 2000)
    truncate(tmp_path / "bag", 0.6)  # about 3.5 of 6 poses
    code = main(["calibrate", str(tmp_path / "bag"), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1
    assert "recovered" in err and "the remaining poses are missing" in err
    assert "FAILED: no calibration from this bag: accelerometer" in err
    assert not (tmp_path / "out").exists()


def test_unknown_schedule_name_is_refused(tmp_path, capsys):
    write_bag(tmp_path / "bag")
    code = main(["calibrate", str(tmp_path / "bag"), "--schedule", "twelve_position.yaml",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "expected a built-in schedule, one of six_rate_six_position" in err


def test_schedule_file_replays_like_the_builtin(tmp_path, capsys):
    """`labtwin calibrate --schedule FILE` with the six-position schedule written as YAML
    averages the same windows as `--schedule six_position` (same estimate, bit for bit)."""
    write_bag(tmp_path / "bag")
    scenario_next_to(tmp_path / "bag", WINDOW)
    schedule = tmp_path / "six.yaml"
    faces = [("+z up", 0, 0), ("-z up", 180, 0), ("+x up", 90, 90), ("-x up", 90, -90),
             ("+y up", 90, 0), ("-y up", 90, 180)]
    schedule.write_text("steps:\n" + "".join(
        f"  - {{label: '{label}', move: {{outer: 0, middle: {m}, inner: {i}}}, "
        f"average: {{seconds: {WINDOW / RATE}}}}}\n" for label, m, i in faces))
    docs = []
    for name, arg in (("file", str(schedule)), ("builtin", "six_position")):
        assert main(["calibrate", str(tmp_path / "bag"), "--schedule", arg,
                     "--out", str(tmp_path / name)]) == 0, capsys.readouterr().err
        docs.append(yaml.safe_load((tmp_path / name / "results.yaml").read_text()))
    assert docs[0]["accel"] == docs[1]["accel"] and docs[0]["poses"] == docs[1]["poses"]
    assert docs[0]["run"]["schedule"] == str(schedule)
    assert all("residual_rms" in p for p in docs[0]["poses"])


def test_bad_schedule_file_is_one_line_and_no_output(tmp_path, capsys):
    write_bag(tmp_path / "bag")
    schedule = tmp_path / "bad.yaml"
    schedule.write_text("steps:\n  - {label: p, move: {outer: 0, middle: 0}}\n")
    code = main(["calibrate", str(tmp_path / "bag"), "--schedule", str(schedule),
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "step 1 ('p'): move = {'outer': 0, 'middle': 0}: expected a position (deg) for " \
           "'inner'" in err[0]
    assert not (tmp_path / "out").exists()


def test_the_replays_vectorised_stamp_to_index_is_sampling_sample_index():
    from labtwin.cdr import STAMP, header_stamp_ns, header_stamps_ns
    from labtwin.sampling import sample_index, sample_indices

    stamps = (0, 2_500_000, 1_250_000, 3_750_000, 1_000_000_001, 7_999_999_999, 10**12 + 3,
              1797196691 * 10**9, 1797196691 * 10**9 + 1_250_000)  # halves: to even
    raws = [b"\x00\x01\x00\x00" + STAMP.pack(*divmod(stamp, 1_000_000_000)) + b"\x00" * k
            for k, stamp in enumerate(stamps)]
    ends = np.cumsum([len(r) for r in raws])
    starts = ends - [len(r) for r in raws]
    batch = header_stamps_ns(b"".join(raws), starts, ends)
    assert batch.tolist() == [header_stamp_ns(raw) for raw in raws] == list(stamps)
    for rate in (400.0, 200.0, 333.0, 1000.0):
        assert sample_indices(batch, rate).tolist() == [sample_index(s, rate) for s in stamps]
