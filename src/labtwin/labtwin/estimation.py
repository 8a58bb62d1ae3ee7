"""Least-squares calibration of one triad from pose averages (paper section 6/7).

Model (eq (7)/(8), errors on the true side, see imu_node.error_model):
    y_p = b + (I + S + M) x_p [+ A f_p]      for every pose p,
with y_p the mean measured output, x_p the mean reference motion of the pose and, for a
gyro with g-sensitivity (eq (5), imu_node.ieee647), f_p the mean reference specific force.
Each output axis i is one linear problem  y_pi - x_pi = b_i + K_i . x_p [+ A_i . f_p]  in
4 [7] unknowns (b_i, row i of K = S + M [, row i of A]) against the regressors
[1, x_p [, f_p]]; every output axis shares that design, so 12 [21] unknowns per triad. The
design must have full column rank: at least four [seven] poses whose regressors span it.

Rank is judged on the design with the reference columns scaled by their largest magnitude
(motion and force differ by ~10x, the bias column is 1), relative tolerance RANK_TOL: a
column only excited at rounding level counts as not excited.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RANK_TOL = 1e-6


class UnderdeterminedError(ValueError):
    """The poses do not determine all unknowns of a triad."""


@dataclass(frozen=True)
class TriadEstimate:
    """Estimated bias (3), scale factor (3), misalignment (3x3, zero diagonal), optionally the
    g-sensitivity A (3x3, A[i, j] couples specific force j into output i), each with its
    1-sigma from the residuals (zero when the fit has no redundancy or is exact), and the
    residual of every pose (poses x 3)."""

    bias: np.ndarray
    scale_factor: np.ndarray
    misalignment: np.ndarray
    bias_sigma: np.ndarray
    scale_factor_sigma: np.ndarray
    misalignment_sigma: np.ndarray
    residuals: np.ndarray
    g_sensitivity: np.ndarray | None = None
    g_sensitivity_sigma: np.ndarray | None = None

    def residual_rms(self) -> np.ndarray:
        """RMS over the three axes of each pose's residual (poses,)."""
        return np.sqrt((self.residuals**2).mean(axis=1))


def regressor_names(with_force: bool) -> list[str]:
    """Names of the design columns and the unknowns each one carries."""
    names = ["1 (bias)"] + [f"reference {a} (scale_factor {a}, misalignment column {a})"
                            for a in "xyz"]
    if with_force:
        names += [f"specific force {a} (g_sensitivity column {a})" for a in "xyz"]
    return names


def design_matrix(reference: np.ndarray, force: np.ndarray | None = None) -> np.ndarray:
    """[1, x_p (, f_p)] per pose."""
    columns = [np.ones((len(reference), 1)), np.asarray(reference, dtype=float)]
    if force is not None:
        columns.append(np.asarray(force, dtype=float))
    return np.hstack(columns)


def check_design(reference: np.ndarray, force: np.ndarray | None = None,
                 sensor: str = "triad") -> None:
    """UnderdeterminedError naming the unknowns the poses cannot separate, if any."""
    reference = np.asarray(reference, dtype=float)
    design = design_matrix(reference, force)
    scaled = design.copy()
    for lo, hi in ((1, 4), (4, design.shape[1])):
        peak = np.abs(scaled[:, lo:hi]).max() if hi > lo and len(scaled) else 0.0
        scaled[:, lo:hi] /= peak if peak > 0.0 else 1.0
    n = design.shape[1]
    if len(design) == 0:
        raise UnderdeterminedError(f"{sensor}: no poses: expected at least {n}")
    _, sv, vt = np.linalg.svd(scaled)
    rank = int((sv > RANK_TOL * sv[0]).sum())
    if rank == n:
        return
    names = regressor_names(force is not None)
    groups = []
    for vector in vt[rank:]:
        involved = [names[j] for j in np.flatnonzero(np.abs(vector) > 1e-3)]
        groups.append(" and ".join(involved) if len(involved) > 1 else
                      f"{involved[0]} (never excited)")
    raise UnderdeterminedError(
        f"{sensor}: {len(design)} poses give the design rank {rank} < {n}: cannot separate "
        + "; ".join(dict.fromkeys(groups)) + ": the schedule needs poses that excite each "
        "axis in both directions (e.g. the six-rate / six-position schedules"
        + (", twelve_rate_g for the g-sensitivity)" if force is not None else ")"))


def estimate_triad(measured: np.ndarray, reference: np.ndarray, sensor: str = "triad",
                   force: np.ndarray | None = None) -> TriadEstimate:
    """Fit b, S, M (and A with `force`, poses x 3) to pose means `measured` and `reference`
    (both poses x 3)."""
    measured = np.asarray(measured, dtype=float)
    reference = np.asarray(reference, dtype=float)
    check_design(reference, force, sensor)
    design = design_matrix(reference, force)
    target = measured - reference
    coef, *_ = np.linalg.lstsq(design, target, rcond=None)  # column i = output axis i
    residuals = target - design @ coef
    dof = len(reference) - design.shape[1]
    if dof > 0:
        sigma2 = (residuals**2).sum(axis=0) / dof
        cov_diag = np.diag(np.linalg.inv(design.T @ design))
        coef_sigma = np.sqrt(np.outer(cov_diag, sigma2))
    else:
        coef_sigma = np.zeros_like(coef)
    k, k_sigma = coef[1:4].T, coef_sigma[1:4].T  # K[i, j] couples reference axis j into i
    off = ~np.eye(3, dtype=bool)
    extra = {}
    if force is not None:
        extra = {"g_sensitivity": coef[4:7].T.copy(),
                 "g_sensitivity_sigma": coef_sigma[4:7].T.copy()}
    return TriadEstimate(
        bias=coef[0], scale_factor=np.diag(k).copy(), misalignment=np.where(off, k, 0.0),
        bias_sigma=coef_sigma[0], scale_factor_sigma=np.diag(k_sigma).copy(),
        misalignment_sigma=np.where(off, k_sigma, 0.0), residuals=residuals, **extra)
