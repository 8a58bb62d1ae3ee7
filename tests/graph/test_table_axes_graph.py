"""The axis-compensating calibration through the node graph (issue 17, item 3): the 5"
non-orthogonality lab, short schedule (the study's --quick: one turn per rate pose, 1 s static
windows) on a fast table (one turn at 720 deg/s, test_nodes.FAST_TABLE)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from calibration_node.offline import calibrate_bag, calibration_params
from harness import FAST_TABLE, SCENARIOS
from labtwin.bag_source import open_bag
from labtwin.bag_types import typestore
from labtwin.topics import CALIBRATION_RESULT
from labtwin_cli.commands.study import QUICK, run_case

ARCSEC = np.pi / 180 / 3600
INJECTED = [5.0, 5.0, 5.0]  # scenarios/non_orthogonality*.yaml: turntable_node gimbals


@pytest.mark.graph
def test_the_compensating_profile_estimates_the_axes_and_clears_the_misalignment(tmp_path):
    # non_orthogonality_compensated.yaml with its 16 rate poses at 720 deg/s instead of 40 (a
    # turn in 0.5 s instead of 9 s) on a table with short ramps and moves: 22 s of sim time
    # instead of ~170 s. The angles' effect on the gyro grows with the rate (d x rate), the
    # noise-free estimate stays exact to rounding, so the 0.1" checks keep their point.
    fast = yaml.safe_load((SCENARIOS / "non_orthogonality_compensated.yaml").read_text())
    fast["calibration_node"]["ros__parameters"]["rate_deg_s"] = 720.0
    fast["turntable_node"]["ros__parameters"].update(FAST_TABLE)
    scenario = tmp_path / "non_orthogonality_compensated.yaml"
    scenario.write_text(yaml.safe_dump(fast, sort_keys=False))
    doc = run_case("non_orthogonality_compensated", scenario, tmp_path / "case", quick=True)
    assert doc["run"]["schedule"] == "axis_compensating" and doc["run"]["status"] == "ok"
    np.testing.assert_allclose(doc["table"]["non_orthogonality_arcsec"], INJECTED, atol=0.1)
    for sensor in ("gyro", "accel"):  # six-rate-six-position: 5" in both (test_study)
        assert np.abs(doc["influence"][sensor]["misalignment"]).max() < 0.1 * ARCSEC, sensor
        assert np.abs(doc["error"][sensor]["misalignment"]).max() < 0.1 * ARCSEC, sensor
    # the offline replay of the bag gives the same table block (same procedure code)
    fast["calibration_node"]["ros__parameters"].update(
        {name: yaml.safe_load(value) for name, value in QUICK.items()})
    (tmp_path / "quick.yaml").write_text(yaml.safe_dump(fast, sort_keys=False))
    replay, warnings, _ = calibrate_bag(tmp_path / "case" / "bag",
                                        calibration_params(tmp_path / "quick.yaml"))
    assert not warnings
    np.testing.assert_allclose(replay["table"]["non_orthogonality_arcsec"],
                               doc["table"]["non_orthogonality_arcsec"], rtol=0, atol=1e-9)
    # report.md sets the estimated angles beside the scenario's true ones (5" each)
    report = (tmp_path / "case" / "report.md").read_text()
    for pair in ("outer-middle", "middle-inner", "inner-outer"):
        assert f"| {pair} non-orthogonality | arcsec | 5 | 5 | " in report, report
    # /calibration/result carries them too, in rad (decoded from the bag with rosbags)
    reader = open_bag(tmp_path / "case" / "bag")
    try:
        [(connection, _, raw)] = list(reader.messages(
            [c for c in reader.connections if c.topic == CALIBRATION_RESULT]))
        result = typestore().deserialize_cdr(raw, connection.msgtype)
    finally:
        reader.close()
    np.testing.assert_allclose(np.array(result.table_non_orthogonality) / ARCSEC, INJECTED,
                               atol=0.1)
    np.testing.assert_allclose(np.array(result.table_non_orthogonality_sigma) / ARCSEC,
                               doc["table"]["non_orthogonality_sigma_arcsec"], rtol=1e-12)
