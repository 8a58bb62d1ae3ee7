"""`labtwin verify` on real bags of the graph (labtwin run): calibrate, apply, calibrate again."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from harness import DATA
from labtwin_cli.cli import main

BLOCKS = ("bias", "scale_factor", "misalignment")
SENSORS = ("gyro", "accel")


def verify(capsys, *argv: str) -> dict:
    assert main(["verify", *argv]) == 0
    out = capsys.readouterr().out
    assert "residual errors after correction" in out
    path = argv[argv.index("--out") + 1]
    return yaml.safe_load(open(f"{path}/verify.yaml").read())


def max_abs(values) -> float:
    return float(np.abs(np.asarray(values, dtype=float)).max())


@pytest.mark.graph
def test_an_ideal_calibration_leaves_float_precision_and_a_wrong_one_shows(tiny_run, tmp_path,
                                                                          capsys):
    injected = yaml.safe_load((DATA / "tiny.yaml").read_text())["imu_node"]["ros__parameters"]
    v = verify(capsys, str(tiny_run / "bag"), "--out", str(tmp_path / "v"))
    assert v["applied"] == str(tiny_run / "results.yaml")  # found next to the bag
    assert v["run"]["status"] == "ok"
    for sensor in SENSORS:
        for block in BLOCKS:
            scale = max_abs(injected[sensor][block])  # the scenario's own numbers
            assert max_abs(v["residual"][sensor][block]) < 1e-9 * scale, (sensor, block)
            assert max_abs(v["truth_residual"][sensor][block]) < 1e-9 * scale, (sensor, block)
    # a calibration off by known amounts: the re-calibration must find them again
    wrong = yaml.safe_load((tiny_run / "results.yaml").read_text())
    wrong["gyro"]["bias"][0] += 2e-5  # rad/s
    wrong["accel"]["scale_factor"][1] += 1e-4
    (tmp_path / "wrong.yaml").write_text(yaml.safe_dump(wrong))
    w = verify(capsys, str(tiny_run / "bag"), "--results", str(tmp_path / "wrong.yaml"),
               "--out", str(tmp_path / "w"))
    # corrected = K^-1 (m - b - db): a residual bias of -db, to the ~3e-4 of K's errors
    np.testing.assert_allclose(w["residual"]["gyro"]["bias"], [-2e-5, 0.0, 0.0], atol=2e-8)
    np.testing.assert_allclose(w["residual"]["accel"]["scale_factor"], [0.0, -1e-4, 0.0],
                               atol=1e-7)
    for sensor in SENSORS:  # the replay of corrected data agrees with the closed form
        for block in BLOCKS:
            np.testing.assert_allclose(w["residual"][sensor][block],
                                       w["truth_residual"][sensor][block], rtol=0,
                                       atol=1e-9 * max_abs(injected[sensor][block]))
    assert main(["verify", str(tiny_run / "bag"), "--results",
                 str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "m")]) == 2
    assert "missing.yaml does not exist" in capsys.readouterr().err


@pytest.mark.graph
def test_a_noisy_calibration_leaves_its_error_within_a_few_sigma(tactical_run, tmp_path, capsys):
    doc = yaml.safe_load((tactical_run / "results.yaml").read_text())
    v = verify(capsys, str(tactical_run / "bag"), "--results",
               str(tactical_run / "results.yaml"), "--out", str(tmp_path / "v"))
    for sensor in SENSORS:
        # six poses, 4 unknowns per axis, pooled over 3 axes; Student t at 99.73% for 6 dof
        assert v["statistics"][sensor]["dof"] == 6
        assert v["statistics"][sensor]["coverage_factor_3_sigma"] == pytest.approx(4.904,
                                                                                   abs=1e-3)
        for block in BLOCKS:
            row = v["summary"][sensor][block]
            assert row["max_abs_truth_residual_over_sigma"] < 4.904, (sensor, block, row)
            # on its own bag the re-calibration sees nothing left (least-squares residuals
            # are orthogonal to the design) although the true residual is noise-sized
            sigma = max_abs(v["sigma"][sensor][block])
            assert max_abs(v["residual"][sensor][block]) < 1e-8 * sigma
            # what really remains is minus the first calibration's error (the runner's
            # error block), to first order in the errors (~1e-3)
            error = np.asarray(doc["error"][sensor][block])
            np.testing.assert_allclose(v["truth_residual"][sensor][block], -error, rtol=0,
                                       atol=2e-3 * max_abs(error) + 1e-18)
            assert row["max_abs_truth_residual"] > 0.1 * sigma  # noise-sized, not zero
