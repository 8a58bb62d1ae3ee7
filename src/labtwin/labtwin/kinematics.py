"""Three-axis motion-simulator kinematics: eq (3) and (4) of the paper, vectorised.

The UUT's motion through the gimbal chain: its inputs are labtwin.lab_motion's (Lab, Mount,
JointMotion, BaseMotion) and labtwin.axis_errors' (Wobble, AxisErrors, Gimbals, AxisTilts),
its rotation matrices labtwin.rotations'.

Frames (Figure 8): l = local level ENU, t3 = outer gimbal (rotates about the vertical z_l),
t2 = middle gimbal (about x_t3, horizontal), t1 = inner gimbal (about z_t2), b = UUT.
All rotation matrices are passive (they transform vector components): R_t3_l(g) = Rz(g)^T.
Angles: gamma = outer, beta = middle, alpha = inner, as in the paper.

One implementation serves both sides of the twin: the turntable node feeds it the true joint
states and the true lab, the calibration node the measured joint states and the surveyed lab.

Extended chain (all extensions optional; their defaults reproduce eq (3)/(4) bit for bit):

    l --[foundation attitude d(t)]--> . --[Lab.base_misalignment]--> t0 (table base)
      --[N3][W3(gamma)][Rz(gamma)]--> t3 --[N2][W2(beta)][Rx(beta)]--> t2
      --[N1][W1(alpha)][Rz(alpha)]--> t1 --[R_b_t1]--> b

* l is the ellipsoidal ENU frame at the geodetic latitude (Earth rate [0, W cos, W sin]);
  `Lab.deflection` (xi, eta) tilts the plumb line, i.e. gravity, in l (section 4).
* `Lab.base_misalignment`: constant small rotation l -> t0 (deflection of the vertical followed
  by levelling error and north error; `labtwin.earth.lab` builds it from a survey).
* `BaseMotion`: per-sample foundation attitude, angular rate, angular acceleration and linear
  acceleration (section 2/3, Figures 5-7), all in l.
* `AxisErrors.non_orthogonality` N_k: constant small rotation of a gimbal's bearing frame
  relative to its parent (Figure 9a).
* `AxisErrors.wobble` W_k(theta): angle-dependent tilt of the rotation axis, a harmonic series in
  the axis angle (Figure 9b); its rate d tau/d theta * theta_dot enters w_it1 and its derivative.
* `AxisTilts` T_k(t): per-sample tilt of each bearing (e.g. elastic, under the UUT's unbalance
  moment), given with its rate and acceleration; enters like the wobble, after it.

Every rotation is exact (no small-angle truncation), and w_it1, d/dt w_it1 and R_t1_l are
propagated through the same chain, so rate, angular acceleration and attitude stay consistent.
"""

from __future__ import annotations

import numpy as np

from labtwin.axis_errors import AxisTilts, Gimbals
from labtwin.gimbals import AXIS_INDEX, TILT_AXES
from labtwin.lab_motion import BaseMotion, JointMotion, Lab, Mount
from labtwin.rotations import rot_vec, rot_x, rot_y, rot_z, rows_times

E_X = np.array([1.0, 0.0, 0.0])
E_Y = np.array([0.0, 1.0, 0.0])
E_Z = np.array([0.0, 0.0, 1.0])
CHUNK = 8192  # samples per internal block: keeps the temporaries in cache (same arithmetic)
_ROT = (rot_x, rot_y, rot_z)
_AXIS = (E_X, E_Y, E_Z)


def _cross(axis: np.ndarray, rate: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """(rate * axis) x vec for per-sample rates (N,) and vectors (N, 3)."""
    return rate[:, None] * np.cross(axis, vec)



def _apply(r: np.ndarray | None, v: np.ndarray) -> np.ndarray:
    """r @ v for r None/(3,3)/(N,3,3) and v (3,)/(N,3)."""
    if r is None:
        return v
    if r.ndim == 2:
        return r @ v if v.ndim == 1 else rows_times(v, r)
    return r @ v if v.ndim == 1 else np.einsum("nij,nj->ni", r, v)


def _along(i: int, rate: np.ndarray, zeros: np.ndarray) -> np.ndarray:
    """Per-sample vector rate * e_i, shape (N, 3)."""
    out = np.zeros((len(zeros), 3), dtype=np.result_type(zeros, rate))
    out[:, i] = rate
    return out


def _step(r: np.ndarray, i: int, rate: np.ndarray, acc: np.ndarray, w: np.ndarray,
          w_dot: np.ndarray | None, zeros: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One passive axis rotation of eq (3): w' = q_dot e + R w, and its derivative
    w'_dot = q_ddot e + R w_dot - q_dot e x (R w) (from dR/dt = -q_dot [e x] R)."""
    w_r = r @ w if w.ndim == 1 else np.einsum("nij,nj->ni", r, w)
    w_new = _along(i, rate, zeros) + w_r
    if w_dot is None:
        w_dot_new = _along(i, acc, zeros) - _cross(_AXIS[i], rate, w_r)
    else:
        w_dot_new = (_along(i, acc, zeros) + np.einsum("nij,nj->ni", r, w_dot)
                     - _cross(_AXIS[i], rate, w_r))
    return w_new, w_dot_new


def _nonzero(a: np.ndarray | None) -> np.ndarray | None:
    """a if it has a non-zero entry, else None (a zero input is skipped: exact ideal path)."""
    return a if a is not None and np.any(a) else None


def _base(lab: Lab, base: BaseMotion | None, sl: slice
          ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray | None]:
    """R_t0_l, w_it0 and d/dt w_it0 (in t0) of the base for the samples `sl`."""
    r_t0_l = lab.r_base_l
    earth = lab.earth_rate
    if base is None:
        return r_t0_l, _apply(r_t0_l, earth), None
    att, rate, ang_acc = (None if a is None else _nonzero(a[sl])
                          for a in (base.attitude, base.rate, base.angular_acceleration))
    if att is not None:
        r_f = rot_vec(att)
        r_t0_l = r_f if r_t0_l is None else r_t0_l @ r_f
    w_l = earth if rate is None else earth + rate
    w_dot_l = None if rate is None else -np.cross(rate, earth)
    if ang_acc is not None:
        w_dot_l = ang_acc if w_dot_l is None else ang_acc + w_dot_l
    w0 = _apply(r_t0_l, w_l)
    w0_dot = None if w_dot_l is None else _apply(r_t0_l, w_dot_l)
    if w0_dot is not None and w0_dot.ndim == 1:
        w0_dot = np.broadcast_to(w0_dot, (sl.stop - sl.start, 3))
    return r_t0_l, w0, w0_dot



def _chain(joints: JointMotion, lab: Lab, base: BaseMotion | None, gimbals: Gimbals | None,
           sl: slice, tilts: AxisTilts | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """w_it1, d/dt w_it1 (in t1) and R_t1_l for the samples `sl` (one block)."""
    pos, vel, acc = joints.position[sl], joints.velocity[sl], joints.acceleration[sl]
    n = len(pos)
    zeros = np.zeros(n)
    r_base, w, w_dot = _base(lab, base, sl)
    mats = []
    for k in range(3):
        theta, theta_d, theta_dd = pos[:, k], vel[:, k], acc[:, k]
        r_k = None
        errors = None if gimbals is None else gimbals.axes[k]
        if errors is not None and errors.non_orthogonality != (0.0, 0.0, 0.0):
            r_k = rot_vec(np.array(errors.non_orthogonality))
            w = _apply(r_k, w)
            w_dot = None if w_dot is None else _apply(r_k, w_dot)
        if errors is not None and not errors.wobble.is_ideal:
            tau, d_tau, dd_tau = errors.wobble.tilt(theta)
            for j, i in enumerate(TILT_AXES[k]):
                q_d = d_tau[:, j] * theta_d
                q_dd = dd_tau[:, j] * theta_d * theta_d + d_tau[:, j] * theta_dd
                r_e = _ROT[i](tau[:, j])
                w, w_dot = _step(r_e, i, q_d, q_dd, w, w_dot, zeros)
                r_k = r_e if r_k is None else r_e @ r_k
        if tilts is not None:
            for j, i in enumerate(TILT_AXES[k]):
                r_e = _ROT[i](tilts.tilt[sl, k, j])
                w, w_dot = _step(r_e, i, tilts.rate[sl, k, j], tilts.acceleration[sl, k, j], w,
                                 w_dot, zeros)
                r_k = r_e if r_k is None else r_e @ r_k
        i = AXIS_INDEX[k]
        r_axis = _ROT[i](theta)
        w, w_dot = _step(r_axis, i, theta_d, theta_dd, w, w_dot, zeros)
        mats.append(r_axis if r_k is None else r_axis @ r_k)
    r_t1_l = mats[2] @ mats[1] @ mats[0]
    if r_base is not None:
        r_t1_l = r_t1_l @ r_base
    return w, w_dot, r_t1_l


def _check(joints: JointMotion, base: BaseMotion | None, tilts: AxisTilts | None = None
           ) -> int:
    n = len(joints.position)
    if base is not None and base.samples is not None and base.samples != n:
        raise ValueError(f"BaseMotion has {base.samples} samples, joints have {n}")
    if tilts is not None and len(tilts.tilt) != n:
        raise ValueError(f"AxisTilts has {len(tilts.tilt)} samples, joints have {n}")
    return n


def _blocks(n: int) -> list[slice]:
    return [slice(i, min(i + CHUNK, n)) for i in range(0, n, CHUNK)] or [slice(0, 0)]


def gimbal_rates(joints: JointMotion, lab: Lab, *, base: BaseMotion | None = None,
                 gimbals: Gimbals | None = None, tilts: AxisTilts | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inner-gimbal inertial rate w_it1 and its derivative (both in t1), and R_t1_l.

    eq (3) without the final R_b_t1; the derivative uses dR/dt = -theta_dot [e x] R for each
    passive axis rotation, so it is exact for the given joint accelerations. Optional `base`
    (foundation motion), `gimbals` (non-orthogonality, wobble) and `tilts` (per-sample bearing
    tilts) extend the chain (module doc).
    """
    n = _check(joints, base, tilts)
    parts = [_chain(joints, lab, base, gimbals, sl, tilts) for sl in _blocks(n)]
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate(p) for p in zip(*parts))  # type: ignore[return-value]


def _centre_acceleration(base: BaseMotion, sl: slice) -> np.ndarray | None:
    """a_c = a + alpha x rho + w x (w x rho) of the table centre (None when zero)."""
    accel = None if base.acceleration is None else _nonzero(base.acceleration[sl])
    rho = base.lever_arm
    if rho is None or not np.any(rho):
        return accel
    terms = [accel]
    if base.angular_acceleration is not None:
        terms.append(np.cross(base.angular_acceleration[sl], rho))
    if base.rate is not None:
        rate = base.rate[sl]
        terms.append(np.cross(rate, np.cross(rate, rho)))
    terms = [t for t in terms if t is not None]
    return _nonzero(sum(terms[1:], terms[0])) if terms else None


def _uut_block(joints: JointMotion, lab: Lab, mount: Mount, base: BaseMotion | None,
               gimbals: Gimbals | None, sl: slice, tilts: AxisTilts | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    w1, w1_dot, r_t1_l = _chain(joints, lab, base, gimbals, sl, tilts)
    r = np.broadcast_to(mount.lever_arm_t1, w1.shape)
    centripetal = np.cross(w1, np.cross(w1, r))
    tangential = np.cross(w1_dot, r)
    gravity_t1 = r_t1_l @ lab.gravity_enu
    f_t1 = centripetal + tangential - gravity_t1
    accel = None if base is None else _centre_acceleration(base, sl)
    if accel is not None:
        f_t1 = f_t1 + np.einsum("nij,nj->ni", r_t1_l, accel)
    return rows_times(w1, mount.r_b_t1), rows_times(f_t1, mount.r_b_t1)


def uut_motion(joints: JointMotion, lab: Lab, mount: Mount, *, base: BaseMotion | None = None,
               gimbals: Gimbals | None = None, tilts: AxisTilts | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """True (or estimated) UUT angular rate w_ib (rad/s) and specific force f_b (m/s^2).

    eq (3): w_ib = R_b_t1 w_it1.
    eq (4): f_b = R_b_t1 (W W r + W_dot r - R_t1_l gamma_l [+ R_t1_l a_base]), W = [w_it1 x].
    Optional `base` (foundation motion, a_base its linear acceleration) and `gimbals`
    (non-orthogonality, wobble), `tilts` (per-sample bearing tilts, AxisTilts); None or zero
    inputs reproduce eq (3)/(4) bit for bit.
    """
    n = _check(joints, base, tilts)
    parts = [_uut_block(joints, lab, mount, base, gimbals, sl, tilts) for sl in _blocks(n)]
    if len(parts) == 1:
        return parts[0]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
