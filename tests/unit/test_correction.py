"""labtwin.correction (applying a calibration, the inverse of eq (7)/(8)) against hand cases."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from labtwin.correction import (
    CorrectionError,
    from_results,
    load_results,
    residual_errors,
)

# A hand case with exact binary fractions: I + S + M = [[1.5, 0.5, 0], [0, 2, 0], [0.25, 0, 4]]
GYRO = {"bias": [0.1, 0.2, 0.3], "scale_factor": [0.5, 1.0, 3.0],
        "misalignment": [[0.0, 0.5, 0.0], [0.0, 0.0, 0.0], [0.25, 0.0, 0.0]]}
# I + S + M = [[0.75, 0, 0.125], [0, 1.25, 0], [0, -0.5, 1]]
ACCEL = {"bias": [-1.0, 0.5, 9.0], "scale_factor": [-0.25, 0.25, 0.0],
         "misalignment": [0.0, 0.0, 0.125, 0.0, 0.0, 0.0, 0.0, -0.5, 0.0]}  # 9 values row-major


def test_the_hand_case_recovers_the_true_motion():
    w = [1.0, 2.0, 3.0]
    f = [-2.0, 4.0, 8.0]
    # measured = b + (I + S + M) true, row by row by hand
    w_m = [0.1 + 1.5 * 1.0 + 0.5 * 2.0, 0.2 + 2.0 * 2.0, 0.3 + 0.25 * 1.0 + 4.0 * 3.0]
    f_m = [-1.0 + 0.75 * -2.0 + 0.125 * 8.0, 0.5 + 1.25 * 4.0, 9.0 - 0.5 * 4.0 + 8.0]
    assert w_m == pytest.approx([2.6, 4.2, 12.55]) and f_m == [-1.5, 5.5, 15.0]
    corr = from_results({"gyro": GYRO, "accel": ACCEL})
    omega, force = corr.apply(np.array([w_m, w_m]), np.array([f_m, f_m]))  # (N, 3)
    np.testing.assert_allclose(omega, [w, w], rtol=0, atol=1e-12)
    np.testing.assert_allclose(force, [f, f], rtol=0, atol=1e-12)
    omega1, force1 = corr.apply(np.array(w_m), np.array(f_m))  # one sample, (3,)
    assert omega1.shape == (3,) and np.allclose(omega1, w, atol=1e-12)
    assert np.allclose(force1, f, atol=1e-12)


def test_small_realistic_errors_are_inverted_to_rounding():
    rng = np.random.default_rng(5)
    bias = [1e-5, -2e-5, 3e-5]
    scale = [1e-4, -2e-4, 3e-4]
    mis = [[0.0, 1e-4, -2e-4], [3e-4, 0.0, -1e-4], [2e-4, -3e-4, 0.0]]
    true = rng.normal(0.0, 5.0, (1000, 3))
    measured = np.empty_like(true)
    for k in range(len(true)):  # eq (7)/(8) written out, not the code under test
        for i in range(3):
            measured[k, i] = bias[i] + (1.0 + scale[i]) * true[k, i] + sum(
                mis[i][j] * true[k, j] for j in range(3) if j != i)
    block = {"bias": bias, "scale_factor": scale, "misalignment": mis}
    omega, force = from_results({"gyro": block, "accel": block}).apply(measured, measured)
    np.testing.assert_allclose(omega, true, rtol=0, atol=1e-12)
    np.testing.assert_allclose(force, true, rtol=0, atol=1e-12)


def test_the_gyro_g_sensitivity_acts_on_the_corrected_specific_force():
    a = [[0.5, 0.0, 0.0], [0.0, 0.0, 0.25], [0.0, 0.0, 0.0]]  # rad/s per m/s^2
    gyro = {**GYRO, "g_sensitivity": a}
    w, f = [1.0, 2.0, 3.0], [-2.0, 4.0, 8.0]
    # measured gyro = b + (I + S + M) w + A f, with the true f
    w_m = [2.6 + 0.5 * -2.0, 4.2 + 0.25 * 8.0, 12.55]
    f_m = [-1.5, 5.5, 15.0]
    omega, force = from_results({"gyro": gyro, "accel": ACCEL}).apply(np.array(w_m),
                                                                       np.array(f_m))
    np.testing.assert_allclose(omega, w, atol=1e-12)
    np.testing.assert_allclose(force, f, atol=1e-12)


def test_a_triad_the_results_lack_passes_unchanged(tmp_path):
    path = tmp_path / "results.yaml"
    path.write_text(yaml.safe_dump({"gyro": GYRO, "sigma": {}}))
    corr = load_results(path)
    assert corr.accel is None
    omega, force = corr.apply(np.array([2.6, 4.2, 12.55]), np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(omega, [1.0, 2.0, 3.0], atol=1e-12)
    assert force.tolist() == [1.0, 2.0, 3.0]


def test_the_residual_of_a_correction_in_closed_form():
    # truth K = diag(1.2, 1, 1), b = (0.3, 0, 0); applied K = diag(1.1, 1, 1), b = (0.1, 0, 0)
    zero = [[0.0] * 3 for _ in range(3)]
    truth = {s: {"bias": [0.3, 0.0, 0.0], "scale_factor": [0.2, 0.0, 0.0], "misalignment": zero}
             for s in ("gyro", "accel")}
    applied = from_results({s: {"bias": [0.1, 0.0, 0.0], "scale_factor": [0.1, 0.0, 0.0],
                                "misalignment": zero} for s in ("gyro", "accel")})
    res = residual_errors(truth, applied)
    for s in ("gyro", "accel"):  # corrected = (1.2 w + 0.2) / 1.1 on x
        assert res[s]["scale_factor"] == pytest.approx([1.2 / 1.1 - 1.0, 0.0, 0.0], abs=1e-15)
        assert res[s]["bias"] == pytest.approx([0.2 / 1.1, 0.0, 0.0], abs=1e-15)
        assert np.all(np.array(res[s]["misalignment"]) == 0.0)
    assert "g_sensitivity" not in res["gyro"]  # the truth does not state it
    exact = residual_errors({"gyro": GYRO, "accel": ACCEL},
                            from_results({"gyro": GYRO, "accel": ACCEL}))
    for s in ("gyro", "accel"):  # the exact calibration leaves nothing
        for block in ("bias", "scale_factor", "misalignment"):
            assert np.allclose(exact[s][block], 0.0, atol=1e-15), (s, block)


def test_the_g_sensitivity_residual_composes_with_the_accel_residual():
    a = [[0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    zero = [[0.0] * 3 for _ in range(3)]
    ident = {"bias": [0.0] * 3, "scale_factor": [0.0] * 3, "misalignment": zero}
    truth = {"gyro": {**ident, "g_sensitivity": a},
             "accel": {"bias": [0.2, 0.0, 0.0], "scale_factor": [0.0] * 3, "misalignment": zero}}
    # applied: the right A, but an accel that ignores its bias: f_c = f + 0.2 on x, so the
    # gyro sees 0.5 * 0.2 = 0.1 of spurious bias subtracted on x
    applied = from_results({"gyro": {**ident, "g_sensitivity": a}, "accel": ident})
    res = residual_errors(truth, applied)
    assert res["gyro"]["bias"] == pytest.approx([-0.1, 0.0, 0.0], abs=1e-15)
    assert res["accel"]["bias"] == pytest.approx([0.2, 0.0, 0.0], abs=1e-15)
    assert np.allclose(res["gyro"]["g_sensitivity"], 0.0, atol=1e-15)


@pytest.mark.parametrize("doc, message", [
    ({"sigma": {}}, "has no 'gyro' or 'accel' block"),
    ({"gyro": {**GYRO, "bias": [0.0, 1.0]}}, "gyro.bias = [0.0, 1.0]: expected 3 finite"),
    ({"gyro": {**GYRO, "misalignment": [[1e-3, 0, 0], [0, 0, 0], [0, 0, 0]]}},
     "gyro.misalignment has diagonal [0.001, 0.0, 0.0]: expected zeros"),
    ({"accel": {**ACCEL, "scale_factor": [-1.0, 0.0, 0.0]}}, "accel: I + S + M = "),
    ({"gyro": {k: v for k, v in GYRO.items() if k != "bias"}}, "gyro has no 'bias'"),
    ({"accel": {**ACCEL, "bias": [float("nan"), 0.0, 0.0]}}, "accel.bias = [nan"),
])
def test_bad_results_are_refused_naming_the_key(doc, message):
    with pytest.raises(CorrectionError) as info:
        from_results(doc)
    assert message in str(info.value)


def test_a_missing_results_file_is_named(tmp_path):
    with pytest.raises(CorrectionError, match="missing.yaml does not exist"):
        load_results(tmp_path / "missing.yaml")
