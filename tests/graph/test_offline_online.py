"""Offline == online: `labtwin calibrate` on the bag of a real `labtwin run` (separate
processes, real DDS, real MCAP) averages exactly the online windows, so its estimates are
the run's results.yaml to 1e-9 (in fact bit for bit)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from calibration_node import offline
from harness import DATA
from labtwin_cli.cli import main

BLOCKS = ("bias", "scale_factor", "misalignment")


@pytest.fixture(scope="module")
def online(tiny_run):
    """One tiny.yaml run through the node graph: (its results.yaml, the run directory)."""
    return yaml.safe_load((tiny_run / "results.yaml").read_text()), tiny_run


def parameters_of(doc: dict) -> np.ndarray:
    """The 24 estimated parameters (gyro and accel: 3 bias, 3 scale factor, 6 off-diagonal)."""
    values = []
    for sensor in ("gyro", "accel"):
        m = np.array(doc[sensor]["misalignment"])
        values += [*doc[sensor]["bias"], *doc[sensor]["scale_factor"],
                   *m[~np.eye(3, dtype=bool)]]
    return np.array(values)


@pytest.mark.graph
def test_offline_equals_online(online, tmp_path, capsys):
    doc, run_dir = online
    code = main(["calibrate", str(run_dir / "bag"), "--scenario", str(DATA / "tiny.yaml"),
                 "--out", str(tmp_path / "offline")])
    assert code == 0, capsys.readouterr().err
    got = yaml.safe_load((tmp_path / "offline" / "results.yaml").read_text())
    want, have = parameters_of(doc), parameters_of(got)
    assert want.shape == (24,)
    np.testing.assert_array_less(np.abs(have - want), 1e-9 + 1e-300)
    assert have.tolist() == want.tolist()  # the same samples averaged: bit for bit
    assert got["sigma"] == doc["sigma"]
    assert got["poses"] == doc["poses"]  # same windows: labels, samples, start times
    assert got["error"] == doc["error"]
    assert got["run"]["sim_time_s"] == doc["run"]["sim_time_s"]
    assert got["run"]["status"] == "ok" and got["run"]["warnings"] == []
    for topic in ("/imu/data", "/joint_states"):
        assert got["run"]["samples"][topic] == doc["run"]["samples"][topic]


@pytest.mark.graph
def test_other_parameters_give_other_windows(online):
    """The replay really follows the parameters (a test that can fail): a longer settle
    hold moves every window later, so the estimate is not the online one."""
    doc, run_dir = online
    params = offline.calibration_params(DATA / "tiny.yaml")
    params["settle_hold_s"] = 0.2
    got, _, _ = offline.calibrate_bag(run_dir / "bag", params)
    assert [p["start_time_s"] for p in got["poses"]] != [p["start_time_s"] for p in doc["poses"]]
