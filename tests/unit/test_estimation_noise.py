"""The estimator's reported 1-sigma is honest: with white noise of known sigma on the pose
means, over 400 seeds |error| < 3 sigma holds for >= 99% of the estimates and the mean of
(error / sigma)^2 is the Student value dof / (dof - 2) ~ 1; the reported sigma itself agrees
with the hand-computed covariance sigma^2 (D^T D)^-1 of the 24-position design."""

from __future__ import annotations

import math

import numpy as np

from imu_node.error_model import apply_simplified
from labtwin.estimation import estimate_triad

G = 9.80745
FACES = G * np.vstack([np.eye(3), -np.eye(3)])
REFERENCE = np.vstack([FACES] * 8)  # 48 poses: dof 44 per axis, 132 pooled
BIAS = np.array([1e-3, -2e-3, 3e-3])
SCALE = np.array([2e-4, -1e-4, 5e-5])
MIS = np.array([[0, -1e-4, 2e-4], [1e-4, 0, -3e-4], [-2e-4, 3e-4, 0]])
NOISE = 5e-4  # m/s^2 per pose mean and axis
SEEDS = 400


def run_seeds():
    off = ~np.eye(3, dtype=bool)
    errors, sigmas = [], []
    for seed in range(SEEDS):
        rng = np.random.default_rng(seed)
        measured = apply_simplified(REFERENCE, BIAS, SCALE, MIS)
        measured = measured + rng.normal(0.0, NOISE, measured.shape)
        est = estimate_triad(measured, REFERENCE, "accelerometer")
        errors.append(np.concatenate([est.bias - BIAS, est.scale_factor - SCALE,
                                      (est.misalignment - MIS)[off]]))
        sigmas.append(np.concatenate([est.bias_sigma, est.scale_factor_sigma,
                                      est.misalignment_sigma[off]]))
    return np.array(errors), np.array(sigmas)


def test_three_sigma_covers_the_error_and_the_normalised_error_is_one():
    errors, sigmas = run_seeds()
    ratio = errors / sigmas
    assert errors.shape == (SEEDS, 12) and np.all(sigmas > 0)
    assert np.mean(np.abs(ratio) < 3.0) >= 0.99
    dof = 3 * (len(REFERENCE) - 4)  # the residual variance pooled over the 3 axes: 132
    # (error/sigma)^2 is F(1, dof) with mean dof/(dof-2) = 1.015 for 132; 4800 draws (400
    # seeds, 12 parameters correlated within a seed): a 15% band is > 5 standard errors
    assert abs(np.mean(ratio**2) - dof / (dof - 2)) < 0.15


def test_reported_sigma_matches_the_hand_computed_covariance():
    _, sigmas = run_seeds()
    # D^T D = diag(48, 16 g^2, 16 g^2, 16 g^2) for 48 poses of +/- g on each axis:
    want_bias = NOISE / math.sqrt(48)
    want_coef = NOISE / (G * math.sqrt(16))
    mean_sq = (sigmas**2).mean(axis=0)  # E[sigma_hat^2] = sigma^2 exactly
    np.testing.assert_allclose(np.sqrt(mean_sq[:3]), want_bias, rtol=0.03)
    np.testing.assert_allclose(np.sqrt(mean_sq[3:]), want_coef, rtol=0.03)
    errors, _ = run_seeds()
    np.testing.assert_allclose(errors.std(axis=0)[:3], want_bias, rtol=0.12)
