"""labtwin study influence's tables (commands/study.write_tables) from influence blocks."""

from __future__ import annotations

import csv
import math

from labtwin_cli.commands.study import write_tables

ARCSEC = math.pi / (180.0 * 3600.0)


def test_a_case_whose_schedule_fits_the_accelerometer_only_is_tabled_with_gaps(tmp_path):
    """A six-position schedule has no rate poses: its influence block holds the accel only.
    The tables show it, with '-' for the gyro, and the full case beside it in its units."""
    accel = {"bias": [1e-5, 0.0, 0.0], "scale_factor": [2e-6, 0.0, 0.0],
             "misalignment": [[0.0, ARCSEC, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]}
    gyro = {"bias": [math.radians(0.01) / 3600.0, 0.0, 0.0], "scale_factor": [0.0] * 3,
            "misalignment": [[0.0] * 3] * 3}
    write_tables({"survey": {"accel": accel}, "both": {"gyro": gyro, "accel": accel}}, tmp_path)
    table = (tmp_path / "influence.md").read_text().splitlines()
    survey = [c.strip() for c in table[4].split("|")[1:-1]]
    assert survey[0] == "survey" and survey[1:4] == ["-", "-", "-"]
    # 1e-5 m/s^2 = 1.02 ug, 2 ppm, 1 arcsec (hand values)
    assert [float(v) for v in survey[4:]] == [1.02, 2.0, 1.0]
    both = [c.strip() for c in table[5].split("|")[1:-1]]
    assert float(both[1]) == 0.01  # deg/h
    rows = list(csv.DictReader((tmp_path / "influence.csv").open()))
    assert {r["case"] for r in rows if r["sensor"] == "gyro"} == {"both"}
