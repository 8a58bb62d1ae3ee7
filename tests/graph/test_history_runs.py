"""`labtwin history` of twin calibrations of one unit turned on again and again: N seeded
tiny tactical runs (labtwin_cli.montecarlo, each seed a new turn-on bias draw of
imu_node.grades' turn_on_bias_sigma) give a bias repeatability that matches the model's
sqrt(turn_on^2 + in-run sigma^2) within the chi-square interval of N runs."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.stats import chi2

from harness import DATA
from imu_node.grades import preset
from labtwin_cli.cli import main
from labtwin_cli.montecarlo import run_all

RUNS = 6
CONFIDENCE = 0.99


@pytest.mark.graph
def test_the_bias_repeatability_matches_the_turn_on_sigma(tmp_path, capsys):
    run_all(DATA / "tiny_tactical.yaml", tmp_path / "mc", RUNS, first_seed=0,
            lab_errors=False, workers=2, scheduler=None)
    dirs = sorted(str(d) for d in (tmp_path / "mc").glob("run_*"))
    assert len(dirs) == RUNS
    assert main(["history", *dirs, "--out", str(tmp_path / "h")]) == 0
    doc = yaml.safe_load((tmp_path / "h" / "history.yaml").read_text())
    assert (tmp_path / "h" / "history.png").read_bytes()[:4] == b"\x89PNG"
    assert "| accel.bias x | ug |" in (tmp_path / "h" / "history.md").read_text()
    assert 'src="data:image/png;base64,' in (tmp_path / "h" / "history.html").read_text()
    model = preset("tactical")
    for sensor in ("gyro", "accel"):
        terms = [t for t in doc["terms"] if t["term"] == f"{sensor}.bias"]
        assert len(terms) == 3
        # pooled over the three axes: 3 (N - 1) degrees of freedom
        dof = 3 * (RUNS - 1)
        pooled = np.mean([t["repeatability"] ** 2 for t in terms])
        expected = getattr(model, sensor).turn_on_bias_sigma ** 2 + np.mean(
            [t["mean_sigma"] ** 2 for t in terms])
        lo, hi = chi2.ppf([(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2], dof) / dof
        assert lo <= pooled / expected <= hi, (sensor, pooled, expected, lo, hi)
    # the sigma of one twin run is far below the turn-on spread of the accelerometer bias:
    # consecutive turn-ons move it beyond U_c (flagged) in most of the pairs
    accel = [t for t in doc["terms"] if t["term"] == "accel.bias"]
    assert sum(len(t["moved"]) for t in accel) >= (RUNS - 1)
    assert "moved by more than U_c" in capsys.readouterr().out
