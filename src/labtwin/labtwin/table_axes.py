"""The table's axis non-orthogonality estimated with the gyro's errors (issue 17, item 3).

The calibration's reference motion assumes an ideal table (eq (3)/(4)); the table's three
pairwise non-orthogonality angles nu = (outer-middle, middle-inner, inner-outer)
(`axis_errors.Gimbals.pairwise`, Figure 9a) then enter the estimate. Pose means of a gyro
with bias b and K = S + M (eq (7)):

    y_p = b + (I + K) (x_p + d_p(nu)) [+ A f_p],    d_p(nu) = m_p(nu) - m_p(0),

with x_p the pose's reference mean and m_p(nu) the pose's mean rate on a table with those
angles (labtwin.kinematics over the pose's nominal joint motion: the commanded angles, one
whole turn of the spinning axis). d_p is linear in nu to first order (5" gives a second-order
term of ~1e-4"), so the 12 (21) + 3 unknowns are found by Gauss-Newton: the linear least
squares in (b, K [, A], delta nu) with the Jacobian (I + K) dd_p/dnu at the current nu,
repeated until delta nu is below 1e-15 rad (two or three passes).

Why it separates (the rank, `joint_design_rank`): a UUT misalignment is fixed in the inner
gimbal frame t1; a tilt of an axis is fixed in the frame of the gimbal that carries it and
reaches the UUT through the inner angle alpha (middle-inner, inner-outer) and the middle
angle beta (outer-middle). Spinning the middle axis at alpha = 0 and 180 deg gives reference
rates +/- x with the same true z component (the tilt toward x_t2 does not turn with alpha):
no constant K explains both. Spinning the outer axis at beta = 0 gives the same reference
rate +z at every alpha while the tilts of the middle and inner axes show in t1 turned by
alpha. Schedules that keep alpha at one value while the middle or outer axis spins (the
six-rate schedule) cannot separate them: there every table tilt is an affine function of the
reference rate and goes 1:1 into the misalignment.

The not-separable directions of a general axis error (the rotation vectors of all three
bearing frames, 9 angles; tested): a rotation of the inner bearing frame about the inner axis
(the same as a UUT mounting rotation about z_t1, absorbed by the misalignment), the split of
a rotation about the middle axis between the middle and inner bearing frames (only the sum,
a middle-angle offset, shows), and the same for the outer axis between the base and the
middle bearing frame. The pairwise angles lie outside that null space, but `inner_outer`
(the inner axis tilted toward y_t2, i.e. about the middle axis) is, to first order, the
middle axis' zero offset: a middle resolver zero error is estimated as part of it.

The accelerometer is then estimated (estimation.estimate_triad) against its reference
corrected by d_p(nu) of each static pose at the estimated nu; only the rate poses determine
nu, so a levelling error (which the static poses take 1:1 into the accelerometer
misalignment) does not leak through nu into the gyro. The accelerometer's sigma includes
nu's uncertainty (estimate_accel: it goes ~1:1 into the accelerometer misalignment).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from labtwin.axis_errors import Gimbals
from labtwin.estimation import (
    RANK_TOL,
    TriadEstimate,
    UnderdeterminedError,
    design_matrix,
    estimate_triad,
    regressor_names,
)
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount

ANGLES = ("outer_middle", "middle_inner", "inner_outer")  # Gimbals.pairwise order
STEP = 1e-5  # rad: central-difference step of the Jacobian (exact to ~1e-10 relative)
MAX_ITERATIONS = 8
TOLERANCE = 1e-15  # rad: Gauss-Newton stops when every delta nu is below it


@dataclass(frozen=True)
class AxesEstimate:
    """The non-orthogonality (rad, ANGLES order) with its covariance from the gyro's joint fit,
    the gyro and accelerometer estimates of that fit, and the Gauss-Newton passes."""

    non_orthogonality: np.ndarray
    non_orthogonality_cov: np.ndarray  # 3x3, rad^2
    gyro: TriadEstimate
    accel: TriadEstimate | None
    iterations: int

    @property
    def non_orthogonality_sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.non_orthogonality_cov))


def pose_means(joints: JointMotion, lab: Lab, mount: Mount, nu: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Mean UUT rate and specific force of a pose on a table with pairwise angles nu (rad)."""
    gimbals = Gimbals.pairwise(*(float(a) for a in nu)) if np.any(nu) else None
    omega, force = uut_motion(joints, lab, mount, gimbals=gimbals)
    return omega.mean(0), force.mean(0)


def pose_effect(joints: JointMotion, lab: Lab, mount: Mount, nu: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """d_p(nu) for the rate and the specific force (3 each) and their Jacobians d/dnu (3x3
    each, column j = angle j), by central differences about nu."""
    nu = np.asarray(nu, dtype=float)
    ideal = pose_means(joints, lab, mount, np.zeros(3))
    here = pose_means(joints, lab, mount, nu)
    jac = np.zeros((2, 3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = STEP
        plus, minus = pose_means(joints, lab, mount, nu + e), pose_means(joints, lab, mount,
                                                                          nu - e)
        for k in range(2):
            jac[k][:, j] = (plus[k] - minus[k]) / (2.0 * STEP)
    return here[0] - ideal[0], here[1] - ideal[1], jac[0], jac[1]


def joint_design(regressors: np.ndarray, jacobians: np.ndarray, gain: np.ndarray
                 ) -> np.ndarray:
    """Rows (pose p, output i) of the stacked problem; columns: the p regressor coefficients
    of output 0, 1, 2 (estimate_triad's unknowns per output axis), then the 3 angles:
    row = [e_i (x) regressors_p, ((I + K) J_p)[i]]."""
    n, p = regressors.shape
    rows = np.zeros((n, 3, 3 * p + 3))
    for i in range(3):
        rows[:, i, i * p:(i + 1) * p] = regressors
    rows[:, :, 3 * p:] = np.einsum("ij,njk->nik", gain, jacobians)
    return rows.reshape(3 * n, 3 * p + 3)


def check_joint_design(design: np.ndarray, with_force: bool) -> None:
    """UnderdeterminedError naming what the rate poses cannot separate (scaled columns)."""
    peak = np.abs(design).max(0)
    scaled = design / np.where(peak > 0.0, peak, 1.0)
    _, sv, vt = np.linalg.svd(scaled)
    rank = int((sv > RANK_TOL * sv[0]).sum()) if len(sv) else 0
    if rank == design.shape[1]:
        return
    names = [f"{name} of output {'xyz'[i]}" for i in range(3)
             for name in regressor_names(with_force)] + [f"non-orthogonality {a}"
                                                         for a in ANGLES]
    groups = []
    for vector in vt[rank:]:
        groups.append(" and ".join(names[j] for j in np.flatnonzero(np.abs(vector) > 1e-3)))
    raise UnderdeterminedError(
        f"gyro with the table's axes: {len(design) // 3} rate poses give the design rank "
        f"{rank} < {design.shape[1]}: cannot separate " + "; ".join(dict.fromkeys(groups))
        + ": the schedule needs the middle and the outer axis spun at several inner angles "
        "(e.g. the axis_compensating schedule)")


def check_axes_design(reference: np.ndarray, joints: Sequence[JointMotion], lab: Lab,
                      mount: Mount, force: np.ndarray | None = None) -> None:
    """UnderdeterminedError unless rate poses with these reference means (poses x 3) and
    nominal joint motions determine the gyro's errors and the three angles (at nu = 0)."""
    if len(joints) == 0:
        raise UnderdeterminedError("gyro with the table's axes: no rate pose: the schedule "
                                   "needs the middle and the outer axis spun at several inner "
                                   "angles (e.g. the axis_compensating schedule)")
    jacobians = np.array([pose_effect(j, lab, mount, np.zeros(3))[2] for j in joints])
    regressors = design_matrix(np.asarray(reference, dtype=float), force)
    check_joint_design(joint_design(regressors, jacobians.reshape(-1, 3, 3), np.eye(3)),
                       force is not None)


def _gyro_fit(measured: np.ndarray, reference: np.ndarray, force: np.ndarray | None,
              effects: list, k_gain: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One Gauss-Newton pass: (coefficients (p, 3), delta nu, design, residual vector)."""
    d_rate = np.array([e[0] for e in effects])
    x = reference + d_rate
    f = None if force is None else force + np.array([e[1] for e in effects])
    regressors = design_matrix(x, f)
    p = regressors.shape[1]
    design = joint_design(regressors, np.array([e[2] for e in effects]), k_gain)
    check_joint_design(design, force is not None)
    target = (measured - x).reshape(-1)
    solution, *_ = np.linalg.lstsq(design, target, rcond=None)
    residual = target - design @ solution
    return solution[:3 * p].reshape(3, p).T, solution[3 * p:], design, residual


def _triad(coef: np.ndarray, sigma: np.ndarray, residuals: np.ndarray, dof: int, s: float,
           with_force: bool) -> TriadEstimate:
    """TriadEstimate from the joint fit's coefficients and sigmas (both (p, 3))."""
    k, k_sigma = coef[1:4].T, sigma[1:4].T
    off = ~np.eye(3, dtype=bool)
    extra = {}
    if with_force:
        extra = {"g_sensitivity": coef[4:7].T.copy(), "g_sensitivity_sigma": sigma[4:7].T.copy()}
    return TriadEstimate(
        bias=coef[0].copy(), scale_factor=np.diag(k).copy(), misalignment=np.where(off, k, 0.0),
        bias_sigma=sigma[0].copy(), scale_factor_sigma=np.diag(k_sigma).copy(),
        misalignment_sigma=np.where(off, k_sigma, 0.0), residuals=residuals, dof=dof,
        residual_sigma=s, **extra)


def estimate_with_axes(rate_measured: np.ndarray, rate_reference: np.ndarray,
                       rate_joints: Sequence[JointMotion], lab: Lab, mount: Mount,
                       static_measured: np.ndarray | None = None,
                       static_reference: np.ndarray | None = None,
                       static_joints: Sequence[JointMotion] = (),
                       rate_force: np.ndarray | None = None) -> AxesEstimate:
    """Gyro errors and the three angles from the rate poses (pose means poses x 3, with each
    pose's nominal joint motion), then the accelerometer from the static poses against the
    reference corrected at the estimated angles (module docstring). `rate_force`: the rate
    poses' reference specific force, to fit the gyro g-sensitivity too."""
    measured = np.asarray(rate_measured, dtype=float)
    reference = np.asarray(rate_reference, dtype=float)
    force = None if rate_force is None else np.asarray(rate_force, dtype=float)
    nu, k_gain, iterations, delta = np.zeros(3), np.eye(3), 0, np.full(3, np.inf)
    while iterations < MAX_ITERATIONS and np.abs(delta).max() >= TOLERANCE:
        effects = [pose_effect(j, lab, mount, nu) for j in rate_joints]
        coef, delta, design, residual = _gyro_fit(measured, reference, force, effects, k_gain)
        nu, k_gain, iterations = nu + delta, np.eye(3) + coef[1:4].T, iterations + 1
    p = coef.shape[0]
    dof = len(residual) - design.shape[1]
    s = math.sqrt(float(residual @ residual) / dof) if dof > 0 else math.nan
    cov = s * s * np.linalg.inv(design.T @ design)
    sigma = np.sqrt(np.diag(cov))
    gyro = _triad(coef, sigma[:3 * p].reshape(3, p).T, residual.reshape(-1, 3), dof, s,
                  force is not None)
    nu_cov = cov[3 * p:, 3 * p:]
    accel = None
    if static_measured is not None and len(static_measured):
        accel = estimate_accel(static_measured, static_reference, static_joints, lab, mount, nu,
                               nu_cov)
    return AxesEstimate(nu, nu_cov, gyro, accel, iterations)


SIGMA_FIELDS = {"bias": "bias_sigma", "scale_factor": "scale_factor_sigma",
                "misalignment": "misalignment_sigma"}


def estimate_accel(measured: np.ndarray, reference: np.ndarray, joints: Sequence[JointMotion],
                   lab: Lab, mount: Mount, nu: np.ndarray, nu_cov: np.ndarray) -> TriadEstimate:
    """The accelerometer against its reference corrected at the estimated angles nu, its
    1-sigma including nu's own uncertainty (first-order propagation, GUM (JCGM 100:2008)
    eq (13); two independent inputs, the accelerometer's pose means and the gyro's nu):

        var = (s_own^2 / s^2) var_cond + J cov_nu J^T   per parameter,

    J = d estimate / d nu (central differences). var_cond = s^2 [(D^T D)^-1] uses the residual
    variance s^2, which an error of nu inflates too (a wrong reference leaves a misfit that K
    cannot absorb), so the accelerometer's own share s_own^2 is s^2 less the expected misfit,
    sum_i tr(P G_i cov_nu G_i^T P) / dof (P: the residual projector, G_i: the reference's
    axis-i slopes per pose and angle); else nu would count twice."""
    def reference_at(at: np.ndarray) -> np.ndarray:
        return corrected_force(reference, joints, lab, mount, at)

    at_nu = reference_at(nu)
    accel = estimate_triad(measured, at_nu, "accelerometer")
    slopes: dict[str, list] = {name: [] for name in SIGMA_FIELDS}
    reference_slopes = []
    for j in range(3):
        e = np.zeros(3)
        e[j] = STEP
        plus, minus = reference_at(nu + e), reference_at(nu - e)
        reference_slopes.append((plus - minus) / (2.0 * STEP))
        fits = [estimate_triad(measured, ref, "accelerometer") for ref in (plus, minus)]
        for name in SIGMA_FIELDS:
            slopes[name].append((getattr(fits[0], name) - getattr(fits[1], name))
                                / (2.0 * STEP))
    own = _own_variance_share(accel, at_nu, np.array(reference_slopes), nu_cov)
    total = {}
    for name, sigma_name in SIGMA_FIELDS.items():
        jac = np.array(slopes[name])  # (3 angles, *shape)
        extra = np.einsum("j...,jk,k...->...", jac, nu_cov, jac)
        total[sigma_name] = np.sqrt(own * getattr(accel, sigma_name) ** 2 + extra)
    return dataclasses.replace(accel, **total)


def _own_variance_share(accel: TriadEstimate, reference: np.ndarray, slopes: np.ndarray,
                        nu_cov: np.ndarray) -> float:
    """s_own^2 / s^2 of estimate_accel (0..1): the residual sum of squares less the misfit
    nu's uncertainty is expected to leave; slopes: (3 angles, poses, 3 axes)."""
    rss = accel.residual_sigma ** 2 * accel.dof
    if not rss > 0.0:
        return 0.0
    design = design_matrix(reference)
    projector = np.eye(len(design)) - design @ np.linalg.pinv(design)
    misfit = sum(float(np.trace(projector @ slopes[:, :, i].T @ nu_cov @ slopes[:, :, i]
                                @ projector)) for i in range(3))
    return max(0.0, rss - misfit) / rss


def corrected_force(reference: np.ndarray, joints: Sequence[JointMotion], lab: Lab,
                    mount: Mount, nu: np.ndarray) -> np.ndarray:
    """Static poses' reference specific force (poses x 3) + d_p(nu) of each pose."""
    shift = [pose_means(j, lab, mount, nu)[1] - pose_means(j, lab, mount, np.zeros(3))[1]
             for j in joints]
    return np.asarray(reference, dtype=float) + np.array(shift).reshape(-1, 3)
