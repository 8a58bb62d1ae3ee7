"""The axis-compensating calibration through the node graph (issue 17, item 3): the 5"
non-orthogonality lab, short schedule (one turn per rate pose, 1 s static windows)."""

from __future__ import annotations

import numpy as np
import pytest

from calibration_node.offline import calibrate_bag, calibration_params
from harness import SCENARIOS
from labtwin.bag import open_bag, typestore
from labtwin.topics import CALIBRATION_RESULT
from labtwin_cli.commands.study import QUICK, run_case

ARCSEC = np.pi / 180 / 3600
INJECTED = [5.0, 5.0, 5.0]  # scenarios/non_orthogonality*.yaml: turntable_node gimbals


@pytest.mark.graph
def test_the_compensating_profile_estimates_the_axes_and_clears_the_misalignment(tmp_path):
    scenario = SCENARIOS / "non_orthogonality_compensated.yaml"
    doc = run_case("non_orthogonality_compensated", scenario, tmp_path / "case", quick=True)
    assert doc["run"]["schedule"] == "axis_compensating" and doc["run"]["status"] == "ok"
    np.testing.assert_allclose(doc["table"]["non_orthogonality_arcsec"], INJECTED, atol=0.1)
    for sensor in ("gyro", "accel"):  # six-rate-six-position: 5" in both (test_study)
        assert np.abs(doc["influence"][sensor]["misalignment"]).max() < 0.1 * ARCSEC, sensor
        assert np.abs(doc["error"][sensor]["misalignment"]).max() < 0.1 * ARCSEC, sensor
    # the offline replay of the bag gives the same table block (same procedure code)
    quick = scenario.read_text().replace("rate_turns: 10", f"rate_turns: {QUICK['rate_turns']}")
    quick = quick.replace("static_window_s: 10.0", f"static_window_s: {QUICK['static_window_s']}"
                          f"\n    settle_hold_s: {QUICK['settle_hold_s']}")
    (tmp_path / "quick.yaml").write_text(quick)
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
