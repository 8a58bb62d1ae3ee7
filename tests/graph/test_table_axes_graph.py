"""The axis-compensating calibration through the node graph (issue 17, item 3): the 5"
non-orthogonality lab, short schedule (one turn per rate pose, 1 s static windows)."""

from __future__ import annotations

import numpy as np
import pytest

from calibration_node.offline import calibrate_bag, calibration_params
from harness import SCENARIOS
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
