"""Three-axis motion-simulator kinematics: eq (3) and (4) of the paper, vectorised.

The UUT's motion through the gimbal chain: its inputs are labtwin.lab_motion's (Lab, Mount,
JointMotion, BaseMotion) and labtwin.axis_errors' (Wobble, AxisErrors, Gimbals, AxisTilts),
its rotations labtwin.rotations' (each axis rotation applied by components, with the
entries of rotations.rot_x/rot_y/rot_z).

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
from labtwin.rotations import rot_vec, rows_times

CHUNK = 8192  # samples per internal block: keeps the temporaries in cache (same arithmetic)
Planes = tuple[np.ndarray, np.ndarray, np.ndarray]  # a vector per sample by component:
# x, y, z, each (N,) or a scalar. The chain rotates components elementwise instead of
# building (N, 3, 3) matrices and their products: ~3x faster, the same bits for any N.


def _planes(v: np.ndarray) -> Planes:
    """The components of (3,) or (N, 3) `v`."""
    return v[..., 0], v[..., 1], v[..., 2]


def _rows(p: Planes, n: int) -> np.ndarray:
    """(n, 3) rows of planes (a scalar component is broadcast)."""
    out = np.empty((n, 3), dtype=np.result_type(*p))
    out[:, 0], out[:, 1], out[:, 2] = p
    return out


def _turn(i: int, c: np.ndarray, s: np.ndarray, v: Planes) -> Planes:
    """rotations._axis_rotation(angle, i) @ v with c, s = cos, sin(angle): the matrix's own
    entries (1 on axis i, c on the diagonal, +s above it in the cyclic order)."""
    j, k = (i + 1) % 3, (i + 2) % 3
    out = [v[0], v[1], v[2]]
    out[j] = c * v[j] + s * v[k]
    out[k] = c * v[k] - s * v[j]
    return out[0], out[1], out[2]


def _times(m: np.ndarray, v: Planes) -> Planes:
    """m @ v for a (3, 3) or (N, 3, 3) matrix m, rows summed in order (as rows_times)."""
    return tuple(v[0] * m[..., i, 0] + v[1] * m[..., i, 1] + v[2] * m[..., i, 2]
                 for i in range(3))  # type: ignore[return-value]


def _cross(a: Planes, b: Planes) -> Planes:
    """a x b, by components (np.cross's formula)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _plus(a: Planes, b: Planes) -> Planes:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


Op = tuple  # one rotation of the chain: ("turn", i, c, s) or ("matrix", m)


def _apply_op(op: Op, v: Planes) -> Planes:
    return _turn(op[1], op[2], op[3], v) if op[0] == "turn" else _times(op[1], v)


def _through(ops: list[Op], v: Planes) -> Planes:
    """R_t1_l @ v: the chain's rotations applied in order."""
    for op in ops:
        v = _apply_op(op, v)
    return v


def _step(op: Op, i: int, rate: np.ndarray, acc: np.ndarray, w: Planes,
          w_dot: Planes | None) -> tuple[Planes, Planes]:
    """One passive rotation about axis i of eq (3): w' = q_dot e + R w, and its derivative
    w'_dot = q_ddot e + R w_dot - q_dot e x (R w) (from dR/dt = -q_dot [e x] R)."""
    j, k = (i + 1) % 3, (i + 2) % 3
    w_r = _apply_op(op, w)
    w_new = list(w_r)
    w_new[i] = rate + w_r[i]
    d = [acc, acc, acc]  # q_ddot e - q_dot e x w_r: e_i x v = (0, -v_k, v_j) at (i, j, k)
    d[j], d[k] = rate * w_r[k], -(rate * w_r[j])
    if w_dot is not None:
        w_dot_r = _apply_op(op, w_dot)
        d[i], d[j], d[k] = acc + w_dot_r[i], w_dot_r[j] + d[j], w_dot_r[k] + d[k]
    return (w_new[0], w_new[1], w_new[2]), (d[0], d[1], d[2])


def _turn_op(i: int, angle: np.ndarray) -> Op:
    return ("turn", i, np.cos(angle), np.sin(angle))


def _apply(r: np.ndarray | None, v: np.ndarray) -> np.ndarray:
    """r @ v for r None/(3,3)/(N,3,3) and v (3,)/(N,3)."""
    if r is None:
        return v
    if r.ndim == 2:
        return r @ v if v.ndim == 1 else rows_times(v, r)
    return r @ v if v.ndim == 1 else np.einsum("nij,nj->ni", r, v)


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
           ) -> tuple[Planes, Planes, list[Op]]:
    """w_it1, d/dt w_it1 (in t1) and the rotations of R_t1_l, in the order they apply to a
    vector, for the samples `sl` (one block)."""
    pos, vel, acc = joints.position[sl], joints.velocity[sl], joints.acceleration[sl]
    r_base, w0, w0_dot = _base(lab, base, sl)
    w, w_dot = _planes(w0), None if w0_dot is None else _planes(w0_dot)
    ops: list[Op] = [] if r_base is None else [("matrix", r_base)]
    for k in range(3):
        theta, theta_d, theta_dd = pos[:, k], vel[:, k], acc[:, k]
        errors = None if gimbals is None else gimbals.axes[k]
        if errors is not None and errors.non_orthogonality != (0.0, 0.0, 0.0):
            ops.append(("matrix", rot_vec(np.array(errors.non_orthogonality))))
            w = _apply_op(ops[-1], w)
            w_dot = None if w_dot is None else _apply_op(ops[-1], w_dot)
        if errors is not None and not errors.wobble.is_ideal:
            tau, d_tau, dd_tau = errors.wobble.tilt(theta)
            for j, i in enumerate(TILT_AXES[k]):
                q_d = d_tau[:, j] * theta_d
                q_dd = dd_tau[:, j] * theta_d * theta_d + d_tau[:, j] * theta_dd
                ops.append(_turn_op(i, tau[:, j]))
                w, w_dot = _step(ops[-1], i, q_d, q_dd, w, w_dot)
        if tilts is not None:
            for j, i in enumerate(TILT_AXES[k]):
                ops.append(_turn_op(i, tilts.tilt[sl, k, j]))
                w, w_dot = _step(ops[-1], i, tilts.rate[sl, k, j], tilts.acceleration[sl, k, j],
                                 w, w_dot)
        ops.append(_turn_op(AXIS_INDEX[k], theta))
        w, w_dot = _step(ops[-1], AXIS_INDEX[k], theta_d, theta_dd, w, w_dot)
    return w, w_dot, ops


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
    parts = [_rates_and_attitude(joints, lab, base, gimbals, sl, tilts) for sl in _blocks(n)]
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate(p) for p in zip(*parts))  # type: ignore[return-value]


def _rates_and_attitude(joints: JointMotion, lab: Lab, base: BaseMotion | None,
                        gimbals: Gimbals | None, sl: slice, tilts: AxisTilts | None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """gimbal_rates of one block: R_t1_l's columns are the chain applied to e_x, e_y, e_z."""
    w, w_dot, ops = _chain(joints, lab, base, gimbals, sl, tilts)
    n = sl.stop - sl.start
    columns = [_rows(_through(ops, _planes(e)), n) for e in np.eye(3)]
    return _rows(w, n), _rows(w_dot, n), np.stack(columns, axis=-1)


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
    w1, w1_dot, ops = _chain(joints, lab, base, gimbals, sl, tilts)
    minus_gravity = tuple(-g for g in _through(ops, _planes(lab.gravity_enu)))
    if np.any(mount.lever_arm_t1):  # W W r + W_dot r (both zero at the centre of rotation)
        r = _planes(mount.lever_arm_t1)
        f_t1 = _plus(_plus(_cross(w1, _cross(w1, r)), _cross(w1_dot, r)), minus_gravity)
    else:
        f_t1 = minus_gravity
    accel = None if base is None else _centre_acceleration(base, sl)
    if accel is not None:
        f_t1 = _plus(f_t1, _through(ops, _planes(accel)))
    n = sl.stop - sl.start
    return _rows(_times(mount.r_b_t1, w1), n), _rows(_times(mount.r_b_t1, f_t1), n)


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
