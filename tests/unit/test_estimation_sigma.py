"""The 1-sigma of estimate_triad is honest on the short schedules: the residual variance pooled
over the triad's three output axes, s^2 = sum r^2 / (3 (n - p)), on dof = 3 (n - p).

Against independent numbers, on hand-made designs (UUT axes up / down with g = 9.80665, rates
+/- 10 deg/s about each axis, the twelve cube edges, twelve rates with the g-sensitivity):
(1) Monte Carlo with a known white noise on the pose means, seeded: (estimate - truth) / sigma
is Student t with dof degrees of freedom, so its std is sqrt(dof / (dof - 2)) and
|error| < t_{0.8413, dof} sigma holds for 68.27% of the estimates; (2) s^2 dof / sigma^2 is
chi-square with dof degrees of freedom (mean, relative scatter, KS test); (3) a hand
calculation on the six-position design, where (D^T D)^-1 = diag(1/6, 1/(2 g^2) x 3): the
estimates, residuals, s^2, sigma_bias = s / sqrt(6) and sigma_coefficient = s / (sqrt(2) g)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from labtwin.estimation import estimate_triad, student_t_factor

G = 9.80665
RATE = math.radians(10.0)
EARTH = 7.292115e-5 * np.array([0.0, math.cos(0.8424), math.sin(0.8424)])  # rad/s, ~48 deg N
FACES = np.vstack([np.eye(3), -np.eye(3)])  # +x +y +z -x -y -z
EDGES = np.array([[a, b, 0.0] for a in (1, -1) for b in (1, -1)]
                 + [[a, 0.0, b] for a in (1, -1) for b in (1, -1)]
                 + [[0.0, a, b] for a in (1, -1) for b in (1, -1)]) / math.sqrt(2.0)
# (reference, force or None, noise of a pose mean per axis) of every design
DESIGNS = {
    "six_position": (G * FACES, None, 5e-4),  # m/s^2
    "six_rate": (RATE * FACES + EARTH, None, 1e-5),  # rad/s, Earth rate seen on every pose
    "twelve_position": (G * EDGES, None, 5e-4),
    "twelve_rate_g": (np.vstack([s * RATE * FACES for s in (1, -1)]), np.vstack([G * FACES] * 2),
                      1e-5),  # each face up, spun both ways about the vertical: 7 unknowns
}
BIAS = np.array([1e-3, -2e-3, 3e-3])
K = np.array([[2e-4, -1e-4, 2e-4], [1e-4, -1e-4, -3e-4], [-2e-4, 3e-4, 5e-5]])  # S + M
A = np.array([[1e-5, -2e-5, 0.0], [3e-5, 1e-5, -1e-5], [0.0, 2e-5, -3e-5]])  # s/m g-sens.
TRIALS = 3000
COVERAGE = 0.682689492137  # P(|z| < 1)
_CACHE: dict[str, dict[str, np.ndarray | int]] = {}


def truth_output(reference: np.ndarray, force: np.ndarray | None) -> np.ndarray:
    out = BIAS + reference @ (np.eye(3) + K).T
    return out if force is None else out + force @ A.T


def monte_carlo(name: str) -> dict[str, np.ndarray | int]:
    """errors, sigmas (trials x coefficients), s (trials), dof and coverage factor of TRIALS
    seeded runs."""
    if name in _CACHE:
        return _CACHE[name]
    reference, force, noise = DESIGNS[name]
    clean = truth_output(reference, force)
    rng = np.random.default_rng(20240 + list(DESIGNS).index(name))
    noises = rng.normal(0.0, noise, (TRIALS, *clean.shape))
    truth = np.concatenate([BIAS, K.ravel()] + ([A.ravel()] if force is not None else []))
    errors, sigmas, s = [], [], []
    for e in noises:
        est = estimate_triad(clean + e, reference, name, force)
        k = est.misalignment + np.diag(est.scale_factor)
        k_sigma = est.misalignment_sigma + np.diag(est.scale_factor_sigma)  # diagonal 0 + sf
        parts = [est.bias, k.ravel()] + ([est.g_sensitivity.ravel()] if force is not None else [])
        sigma_parts = [est.bias_sigma, k_sigma.ravel()] + (
            [est.g_sensitivity_sigma.ravel()] if force is not None else [])
        errors.append(np.concatenate(parts) - truth)
        sigmas.append(np.concatenate(sigma_parts))
        s.append(est.residual_sigma)
    _CACHE[name] = {"errors": np.array(errors), "sigmas": np.array(sigmas), "s": np.array(s),
                    "dof": est.dof, "noise": noise, "coverage_factor": est.coverage_factor()}
    return _CACHE[name]


@pytest.mark.parametrize("name, dof", [("six_position", 6), ("six_rate", 6),
                                       ("twelve_position", 24), ("twelve_rate_g", 15)])
def test_normalised_error_is_student_t_on_the_pooled_dof(name, dof):
    mc = monte_carlo(name)
    assert mc["dof"] == dof  # 3 (n - p): 3 (6 - 4), 3 (12 - 4), 3 (12 - 7)
    ratio = mc["errors"] / mc["sigmas"]
    # std of t_dof is sqrt(dof / (dof - 2)) (1.22 for 6): measured std / that within 4%
    # (standard error ~1% for dof 6: 3000 trials, the coefficients of a trial share one s)
    assert ratio.std() / math.sqrt(dof / (dof - 2)) == pytest.approx(1.0, abs=0.04)
    # the t quantile makes the 1-sigma interval hold 68.27% (standard error ~0.3%)
    k = stats.t.ppf(0.5 + 0.5 * COVERAGE, dof)
    assert math.isclose(k, mc["coverage_factor"], rel_tol=1e-12)
    assert np.mean(np.abs(ratio) < k) == pytest.approx(COVERAGE, abs=0.02)


@pytest.mark.parametrize("name", ["six_position", "six_rate", "twelve_position", "twelve_rate_g"])
def test_pooled_sigma_scatters_as_chi_square_on_the_pooled_dof(name):
    mc = monte_carlo(name)
    dof, noise = mc["dof"], mc["noise"]
    q = mc["s"] ** 2 * dof / noise**2  # chi-square with dof degrees of freedom
    assert q.mean() / dof == pytest.approx(1.0, abs=4 * math.sqrt(2 / dof / TRIALS))
    assert q.std() / dof / math.sqrt(2 / dof) == pytest.approx(1.0, abs=0.06)
    rel = mc["s"].std() / mc["s"].mean()  # chi: ~1 / sqrt(2 dof) (0.29 for 6 dof, not 0.52)
    want = stats.chi(dof).std() / stats.chi(dof).mean()
    assert rel == pytest.approx(want, rel=0.06)
    assert stats.kstest(q, stats.chi2(dof).cdf).pvalue > 1e-3
    # every sigma is s times the design's sqrt([(D^T D)^-1]_jj): fixed by the design and the
    # same for the three output axes (K[i, j] and A[i, j] only depend on the column j)
    per_s = mc["sigmas"] / mc["s"][:, None]
    assert np.all(per_s > 0.0)
    np.testing.assert_allclose(per_s, np.broadcast_to(per_s[0], per_s.shape), rtol=1e-9)
    np.testing.assert_allclose(per_s[0, :3], per_s[0, 0], rtol=1e-12)
    blocks = per_s[0, 3:].reshape(-1, 3, 3)  # K [, A], rows = output axes
    np.testing.assert_allclose(blocks, np.broadcast_to(blocks[:, :1], blocks.shape), rtol=1e-12)


def test_twelve_position_sigma_from_its_closed_form_covariance():
    # the 12 edges: each axis is +/- g/sqrt(2) on 8 poses, products cancel in pairs:
    # D^T D = diag(12, 4 g^2, 4 g^2, 4 g^2)
    mc = monte_carlo("twelve_position")
    per_s = mc["sigmas"][0] / mc["s"][0]
    np.testing.assert_allclose(per_s[:3], 1 / math.sqrt(12), rtol=1e-12)
    np.testing.assert_allclose(per_s[3:], 1 / (2 * G), rtol=1e-12)


def test_hand_computed_six_position_sigma():
    # Noise d x (poses +x +y +z -x -y -z) on each output axis. With the pair sums
    # a_k = e_k + e_{k+3}: bias shift = mean(e), K shift_k = (e_k - e_{k+3}) / (2 g), residual
    # r_k = r_{k+3} = (a_k - mean(a)) / 2.
    d = 1e-4
    noise = d * np.array([[3, 1, 3], [-1, 1, 1], [0, -1, 2], [1, 0, 1], [-1, 0, 1],
                          [-2, -1, 4]], dtype=float)
    # axis x: a = (4, -2, -2) d: r = (2, -1, -1, 2, -1, -1) d, sum r^2 = 12 d^2, shift b 0,
    #         K (1, 0, 1) d / g
    # axis y: a = (1, 1, -2) d: r = (.5, .5, -1, .5, .5, -1) d, sum r^2 = 3 d^2, shift b 0,
    #         K (.5, .5, 0) d / g
    # axis z: a = (4, 2, 6) d: r = (0, -1, 1, 0, -1, 1) d, sum r^2 = 4 d^2, shift b 2 d,
    #         K (1, 0, -1) d / g
    reference = G * FACES
    est = estimate_triad(truth_output(reference, None) + noise, reference, "accelerometer")
    residual = d * np.array([[2, .5, 0], [-1, .5, -1], [-1, -1, 1]] * 2)
    np.testing.assert_allclose(est.residuals, residual, atol=1e-15)
    np.testing.assert_allclose(est.bias - BIAS, [0.0, 0.0, 2 * d], atol=1e-15)
    k_shift = d / G * np.array([[1, 0, 1], [.5, .5, 0], [1, 0, -1]])
    np.testing.assert_allclose(est.scale_factor - np.diag(K), np.diag(k_shift), atol=1e-15)
    off = ~np.eye(3, dtype=bool)
    np.testing.assert_allclose((est.misalignment - K)[off], k_shift[off], atol=1e-15)
    # pooled: s^2 = (12 + 3 + 4) d^2 / (3 (6 - 4)) = 19/6 d^2 (per axis it would be 6, 1.5 and
    # 2 d^2 on 2 dof each)
    assert est.dof == 6
    # (rounding: the residuals of 1e-4 come from outputs of ~10, 1e-15 apart: rtol 1e-9)
    assert est.residual_sigma == pytest.approx(d * math.sqrt(19 / 6), rel=1e-9)
    np.testing.assert_allclose(est.bias_sigma, d * math.sqrt(19 / 6) / math.sqrt(6), rtol=1e-9)
    coef = d * math.sqrt(19 / 6) / (math.sqrt(2) * G)
    np.testing.assert_allclose(est.scale_factor_sigma, coef, rtol=1e-9)
    np.testing.assert_allclose(est.misalignment_sigma, np.where(off, coef, 0.0), rtol=1e-9)
    assert est.coverage_factor() == pytest.approx(1.0905690560914303, rel=1e-9)  # t_{.8413, 6}


def test_no_residual_dof_gives_nan_sigma_not_zero():
    # four poses (+x +y +z -x) determine the 4 unknowns per axis exactly: nothing is left to
    # measure the noise with, so the sigma is unknown (NaN), never zero
    reference = G * FACES[:4]
    est = estimate_triad(truth_output(reference, None) + 1e-4, reference, "accelerometer")
    np.testing.assert_allclose(est.bias, BIAS + 1e-4, rtol=1e-9)
    off = ~np.eye(3, dtype=bool)
    assert est.dof == 0 and math.isnan(est.residual_sigma) and math.isnan(est.coverage_factor())
    assert np.all(np.isnan(est.bias_sigma)) and np.all(np.isnan(est.scale_factor_sigma))
    assert np.all(np.isnan(est.misalignment_sigma[off]))
    assert np.all(est.misalignment_sigma[~off] == 0.0)  # the diagonal is not estimated
    # seven poses for the 7 unknowns of the g-sensitivity fit: likewise
    reference, force, _ = DESIGNS["twelve_rate_g"]
    picks = [0, 1, 2, 3, 6, 7, 8]  # +x +y +z -x spun one way, +x +y +z the other
    est = estimate_triad(truth_output(reference[picks], force[picks]), reference[picks],
                         "gyro", force[picks])
    assert est.dof == 0 and np.all(np.isnan(est.g_sensitivity_sigma))


@pytest.mark.parametrize(("dof", "probability", "table"), [
    (1, 0.95, 12.7062047),  # two-sided 95% points of a Student t table (e.g. NIST/SEMATECH
    (6, 0.95, 2.4469119),   # e-Handbook 1.3.6.7.2)
    (10, 0.99, 3.1692727),
    (6, 0.9973, 4.9040),    # the "3 sigma" of six poses' 6 dof (labtwin verify)
])
def test_the_student_t_factor_is_the_tables_quantile(dof, probability, table):
    assert student_t_factor(dof, probability) == pytest.approx(table, rel=2e-5)


def test_the_student_t_factor_of_no_dof_is_nan():
    assert math.isnan(student_t_factor(0, 0.95))


def test_a_node_preloads_the_results_scipy_in_a_thread():
    # a fresh interpreter: before the thread nothing has imported them, after it both are
    code = ("import sys; from labtwin import preload; "
            "loaded = lambda: all(m in sys.modules for m in preload.REPORT_MODULES); "
            "before = loaded(); t = preload.in_background(); t.join(); "
            "print(before, t.daemon, loaded())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False", "True"]
