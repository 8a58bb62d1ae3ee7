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

1-sigma (pooled over the triad): with n poses, p = 4 [7] unknowns per output axis, D the
n x p design and r_pi the residual of pose p on output axis i,
    s^2 = sum_{p,i} r_pi^2 / (3 (n - p)),    sigma(c_ji) = s sqrt([(D^T D)^-1]_jj),
the same for every output axis i, on dof = 3 (n - p) degrees of freedom; (c - c_true) /
sigma(c) is then Student t with dof degrees of freedom, so a k-sigma interval holds its
normal coverage only with the t quantile (TriadEstimate.coverage_factor). Why pooled: a
per-axis s_i^2 = sum_p r_pi^2 / (n - p) rests on n - p dof only, 2 for the six-rate /
six-position schedules, and a chi-square with 2 dof scatters wildly (s_i^2 < sigma^2 / 3 for
28% of runs, s_i < sigma / 3 for 10%); pooling triples the dof (6 for six-position: 8% and
0.5%). The assumption: one common white-noise level on the pose means of the three output
axes, independent between axes: they are sensors of one kind and grade in one triad, averaged
over the same windows at the same poses (the same design). If the levels differ, s^2 is their
mean: sigma is too large for the quieter axes and too small for the noisier ones; noise
correlated between axes leaves s^2 unbiased but carries fewer than 3 (n - p) dof.
With n == p (no residual dof) the sigma is unknown: NaN, dof 0 (never zero: zero residuals of
an exactly determined fit say nothing about the noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RANK_TOL = 1e-6
SENSORS = ("gyro", "accel")  # the two triads a calibration estimates
BLOCKS = ("bias", "scale_factor", "misalignment")  # each triad's estimated blocks


class UnderdeterminedError(ValueError):
    """The poses do not determine all unknowns of a triad."""


@dataclass(frozen=True)
class TriadEstimate:
    """Estimated bias (3), scale factor (3), misalignment (3x3, zero diagonal), optionally the
    g-sensitivity A (3x3, A[i, j] couples specific force j into output i), each with its
    1-sigma s sqrt([(D^T D)^-1]_jj) from the residual variance s^2 pooled over the triad's
    three output axes (module docstring; NaN when n == p, zero when the fit is exact with
    dof > 0; the misalignment's diagonal is zero by definition, its sigma zero), the residual of
    every pose (poses x 3), `dof` = 3 (n - p) the degrees of freedom of s^2 and
    `residual_sigma` = s (the sensor's unit)."""

    bias: np.ndarray
    scale_factor: np.ndarray
    misalignment: np.ndarray
    bias_sigma: np.ndarray
    scale_factor_sigma: np.ndarray
    misalignment_sigma: np.ndarray
    residuals: np.ndarray
    g_sensitivity: np.ndarray | None = None
    g_sensitivity_sigma: np.ndarray | None = None
    dof: int = 0
    residual_sigma: float = math.nan

    def coverage_factor(self, probability: float = 0.682689492137) -> float:
        """k with P(|estimate - truth| < k sigma) = probability: the Student t quantile
        t_{(1 + probability) / 2, dof} (1.0 for a normal at 68.27%, 1.09 for dof 6); NaN with
        dof 0."""
        return student_t_factor(self.dof, probability)

    def residual_rms(self) -> np.ndarray:
        """RMS over the three axes of each pose's residual (poses,)."""
        return np.sqrt((self.residuals**2).mean(axis=1))


def student_t_factor(dof: int, probability: float) -> float:
    """k with P(|t_dof| < k) = probability: the Student t quantile t_{(1 + probability) / 2,
    dof} (Cephes stdtrit, what scipy.stats.t.ppf calls, without scipy.stats' 0.5 s import);
    NaN with dof 0."""
    if dof <= 0:
        return math.nan
    from scipy.special import stdtrit  # labtwin.preload imports it while a node starts

    return float(stdtrit(dof, 0.5 + 0.5 * probability))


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
    (both poses x 3); 1-sigma s sqrt([(D^T D)^-1]_jj) with s^2 = sum r^2 / (3 (n - p)) pooled
    over the three output axes (module docstring), NaN when n == p."""
    measured = np.asarray(measured, dtype=float)
    reference = np.asarray(reference, dtype=float)
    check_design(reference, force, sensor)
    design = design_matrix(reference, force)
    target = measured - reference
    coef, *_ = np.linalg.lstsq(design, target, rcond=None)  # column i = output axis i
    residuals = target - design @ coef
    dof = 3 * (len(reference) - design.shape[1])  # n - p per axis, pooled over 3 axes
    residual_sigma = math.sqrt((residuals**2).sum() / dof) if dof > 0 else math.nan
    cov_diag = np.diag(np.linalg.inv(design.T @ design))  # (D^T D)^-1 in units of s^2
    coef_sigma = np.repeat((residual_sigma * np.sqrt(cov_diag))[:, None], 3, axis=1)
    k, k_sigma = coef[1:4].T, coef_sigma[1:4].T  # K[i, j] couples reference axis j into i
    off = ~np.eye(3, dtype=bool)
    extra = {}
    if force is not None:
        extra = {"g_sensitivity": coef[4:7].T.copy(),
                 "g_sensitivity_sigma": coef_sigma[4:7].T.copy()}
    return TriadEstimate(
        bias=coef[0], scale_factor=np.diag(k).copy(), misalignment=np.where(off, k, 0.0),
        bias_sigma=coef_sigma[0].copy(), scale_factor_sigma=np.diag(k_sigma).copy(),
        misalignment_sigma=np.where(off, k_sigma, 0.0), residuals=residuals, dof=dof,
        residual_sigma=residual_sigma, **extra)
