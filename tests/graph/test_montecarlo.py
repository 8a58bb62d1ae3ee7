"""`labtwin study montecarlo` (issue 7): runs spread by dask.distributed through the graph."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from harness import DATA
from labtwin_cli.cli import main
from labtwin_cli.montecarlo import LAB_ERRORS, draw_lab_errors


def test_lab_errors_are_a_function_of_the_seed_within_their_bounds():
    assert draw_lab_errors(3) == draw_lab_errors(3) != draw_lab_errors(4)
    for seed in range(50):
        for name, value in draw_lab_errors(seed).items():
            bound = LAB_ERRORS[name][1]
            assert np.all(np.abs(value) <= bound), (name, value)


@pytest.mark.graph
def test_the_statistics_do_not_depend_on_the_number_of_workers(tmp_path, capsys):
    docs = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        assert main(["study", "montecarlo", str(DATA / "tiny_tactical.yaml"), "--runs", "2",
                     "--workers", workers, "--out", str(out)]) == 0
        docs.append(yaml.safe_load((out / "montecarlo.yaml").read_text()))
        assert (out / "montecarlo.png").read_bytes()[:4] == b"\x89PNG"
        assert "max 95% of abs(error)" in (out / "report.md").read_text()
        run_report = (out / "run_0000" / "report.md").read_text()  # a graded sensor's run
        for figure in ("allan_gyro.png", "allan_accel.png"):  # has its Allan deviation
            assert f"({figure})" in run_report and (out / "run_0000" / figure).is_file()
    assert docs[0] == docs[1]  # same seeds, same numbers, 1 or 2 workers
    stats = docs[0]["statistics"]
    assert np.all(np.array(stats["gyro"]["bias"]["std"]) > 0.0)  # noise and lab errors vary
    assert docs[0]["lab_errors"] == [draw_lab_errors(0), draw_lab_errors(1)]
    assert main(["study", "montecarlo", str(tmp_path / "missing.yaml")]) == 2
