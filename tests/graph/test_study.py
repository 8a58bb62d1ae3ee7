"""`labtwin study influence` (issue 7, Figure 11) through the node graph, short schedules."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness import DATA, SCENARIOS
from labtwin_cli import runner
from labtwin_cli.cli import main
from labtwin_cli.commands.study import CASES, run_case
from labtwin_cli.scenario_check import validate_scenario

ARCSEC = np.pi / 180 / 3600
TABLE_CASES = ["controller_resolver", "wobble", "non_orthogonality", "non_orthogonality_wobble"]


def derived(folder: Path, case: str, **calibration: object) -> Path:
    """The case's scenario (scenarios/, as the study names it) with a shorter schedule:
    `calibration` replaces calibration_node parameters, the lab and the sensor stay."""
    doc = yaml.safe_load((SCENARIOS / CASES[case]).read_text())
    doc["calibration_node"]["ros__parameters"].update(calibration)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / CASES[case]
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.graph
def test_an_ideal_lab_has_no_influence(tiny_run, tmp_path, monkeypatch):
    """run_case over an ideal lab: tests/data/tiny.yaml, its own schedule (quick=False: no
    overrides). The graph run is the shared session run of that same scenario (conftest
    `tiny_run`, `labtwin run tests/data/tiny.yaml` with no overrides), copied into the
    case's directory: run_case computes, writes and reports its influence there."""
    asked = []

    def shared_run(scenario, out, overrides=None, augment=None):
        asked.append((scenario, overrides))
        shutil.copytree(tiny_run, out)
        doc = yaml.safe_load((out / "results.yaml").read_text())
        augment(doc)  # what runner.run does before it writes the results
        runner.write_results(out, doc, validate_scenario(Path(scenario)))
        return doc

    monkeypatch.setattr(runner, "run", shared_run)
    out = tmp_path / "ideal"
    doc = run_case("ideal", DATA / "tiny.yaml", out, quick=False)
    assert asked == [(DATA / "tiny.yaml", None)]  # the run tiny_run is
    for sensor in ("gyro", "accel"):
        for block, value in doc["influence"][sensor].items():
            assert np.abs(value).max() < 1e-11, (sensor, block, value)
    assert yaml.safe_load((out / "results.yaml").read_text())["influence"] == doc["influence"]
    assert "## Influence of the lab errors" in (out / "report.md").read_text()


# The table's errors act on the gyro's rate poses geometrically: an axis tilt, a cone of the
# axis or a resolver error, each over one whole turn, whatever the rate. So one turn at
# 360 deg/s (1 s) instead of the scenarios' 40 deg/s (9 s): a 30 s schedule for 71 s with
# --quick, and the same influences (measured: non-orthogonality peak 5.0026213" both, the
# superposition residual 1.2215e-5" both, scale factors 0.0018 / 0.0004 / 0.0051 / 0.0049
# ppm both). controller_resolver at 120 deg/s: its settle tolerance (0.01 deg/s) lies above
# its rate ripple (up to 63 ppm of the rate) only below ~160 deg/s.
FAST_RATE_DEG_S = {"controller_resolver": 120.0, "wobble": 360.0, "non_orthogonality": 360.0,
                   "non_orthogonality_wobble": 360.0}


@pytest.mark.graph
def test_the_table_cases_have_the_shape_of_figure_11(tmp_path, capsys):
    out, scenarios = tmp_path / "study", tmp_path / "scenarios"
    for case in TABLE_CASES:
        derived(scenarios, case, rate_deg_s=FAST_RATE_DEG_S[case])
    assert main(["study", "influence", "--quick", "--scenarios", str(scenarios), "--out",
                 str(out), "--cases", *TABLE_CASES]) == 0
    influence = {case: yaml.safe_load((out / case / "results.yaml").read_text())["influence"]
                 for case in TABLE_CASES}
    for case, block in influence.items():  # scale factor far below navigation grade (1 ppm)
        assert np.abs(block["gyro"]["scale_factor"]).max() < 0.1e-6, case
    mis = {case: np.array(block["gyro"]["misalignment"]) for case, block in influence.items()}
    peak = np.abs(mis["non_orthogonality"]).max() / ARCSEC
    assert 2.5 < peak < 10.0  # of the order of the 5" non-orthogonality
    # Figure 11 plots absolute values: the combined case is not the sum of the single ones...
    single = {case: np.abs(m).max() / ARCSEC for case, m in mis.items()}
    together = single["non_orthogonality"] + single["wobble"]
    assert abs(single["non_orthogonality_wobble"] - together) > 0.05
    # ...because the small axis errors superpose as vectors (first order), signs and all
    summed = mis["non_orthogonality"] + mis["wobble"]
    assert np.abs(mis["non_orthogonality_wobble"] - summed).max() < 1e-3 * ARCSEC
    rows = list(csv.DictReader((out / "influence.csv").open()))
    assert {r["case"] for r in rows} == set(TABLE_CASES) and len(rows) == 4 * 2 * 12
    assert (out / "influence.png").read_bytes()[:4] == b"\x89PNG"
    assert "non_orthogonality" in (out / "influence.md").read_text()


@pytest.mark.graph
def test_the_survey_case_shows_the_gravity_survey_error_in_the_accel_scale_factors(tmp_path):
    """survey_errors.yaml surveys gravity 1e-4 m/s^2 low (9.80735 for 9.80745): the static
    poses then read g_true / g_surveyed - 1 = 10.196 ppm too much scale factor on every
    axis (hand value); the 1" levelling error enters the scale factors only at second order
    (1 - cos 1" ~ 1e-11), and the latitude and north errors not at all.
    All of it is the accelerometer's: the case's six static positions alone (schedule
    six_position, 13 s with --quick for 71 s with the six rate poses; measured the same
    influence to 1e-14)."""
    scenario = derived(tmp_path / "scenarios", "survey_errors", schedule="six_position")
    doc = run_case("survey_errors", scenario, tmp_path / "case", quick=True)
    expected = 9.80745 / 9.80735 - 1.0  # 1.01963e-5
    np.testing.assert_allclose(doc["influence"]["accel"]["scale_factor"], [expected] * 3,
                               rtol=1e-3)
    # the true-motion calibration sees the true gravity: it recovers the injected factors
    np.testing.assert_allclose(np.array(doc["accel"]["scale_factor"])
                               - np.array(doc["influence"]["accel"]["scale_factor"]),
                               doc["truth"]["accel"]["scale_factor"], atol=1e-9)


ENVIRONMENT_CASES = ["truck", "walking", "subway", "centrifugal"]


@pytest.mark.graph
def test_the_environment_cases_are_bounded_by_their_disturbance_and_ordered_as_the_paper(
        tmp_path):
    """The environment cases of the study (paper section 3, Figures 5-7), quick schedules.

    - A window mean cannot exceed the disturbance's peak at the UUT: |bias influence| <=
      the run's peak angular rate / acceleration (results.environment).
    - The subway's lines (40, 45, ..., 60 Hz) complete whole periods in every 1 s static
      window, so their mean is zero: its accel bias influence vanishes to rounding, while the
      truck's (a passing, non-stationary source) does not.
    - Paper: walking excites the foundation two orders of magnitude more than the truck,
      and the centrifugal case is of the same order as walking."""
    out = tmp_path / "study"
    assert main(["study", "influence", "--quick", "--scenarios", str(SCENARIOS), "--out",
                 str(out), "--cases", *ENVIRONMENT_CASES]) == 0
    docs = {case: yaml.safe_load((out / case / "results.yaml").read_text())
            for case in ENVIRONMENT_CASES}
    deg_h, mg = np.pi / 180 / 3600, 9.80665e-3
    gyro, accel = {}, {}
    for case, doc in docs.items():
        gyro[case] = np.abs(doc["influence"]["gyro"]["bias"]).max() / deg_h
        accel[case] = np.abs(doc["influence"]["accel"]["bias"]).max() / mg
        assert 0 < gyro[case] <= doc["environment"]["peak_angular_rate_dph"], case
        assert 0 < accel[case] <= doc["environment"]["peak_acceleration_mg"], case
    subway_peak = docs["subway"]["environment"]["peak_acceleration_mg"]
    truck_peak = docs["truck"]["environment"]["peak_acceleration_mg"]
    assert accel["subway"] < 1e-8 * subway_peak
    assert accel["truck"] > 1e-5 * truck_peak
    for influence in (gyro, accel):
        assert influence["walking"] > 100 * influence["truck"]
    assert 0.1 < gyro["centrifugal"] / gyro["walking"] < 10
    # the accel bias influence of the centrifugal case depends on where the 1 s static windows
    # fall in the foundation's decay after the 400 deg/s poses (0.13 ug with time-based
    # windows, 0.8 ug with index windows): the paper's "same order" is the excitation's
    peaks = {case: docs[case]["environment"]["peak_acceleration_mg"]
             for case in ("walking", "centrifugal")}
    assert 0.1 < peaks["centrifugal"] / peaks["walking"] < 10
