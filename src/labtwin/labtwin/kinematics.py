"""Three-axis motion-simulator kinematics: eq (3) and (4) of the paper, vectorised.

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

from dataclasses import dataclass, field

import numpy as np

from labtwin.gimbals import AXIS_INDEX, TILT_AXES
from labtwin.units import EARTH_RATE

E_X = np.array([1.0, 0.0, 0.0])
E_Y = np.array([0.0, 1.0, 0.0])
E_Z = np.array([0.0, 0.0, 1.0])
SMALL_ANGLE_LIMIT = 0.01  # rad (~34'): bound for parameters documented as small angles
CHUNK = 8192  # samples per internal block: keeps the temporaries in cache (same arithmetic)


def _axis_rotation(angle: np.ndarray, i: int) -> np.ndarray:
    """Passive rotation about axis i by `angle`: cos on the diagonal, +sin above it in the
    cyclic order (x -> y -> z), exactly the entries of the stacked form."""
    c, s = np.cos(angle), np.sin(angle)
    j, k = (i + 1) % 3, (i + 2) % 3
    out = np.zeros(np.shape(c) + (3, 3), dtype=np.result_type(c))
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = s
    out[..., k, j] = -s
    return out


def rot_x(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about x by `angle` (rad): shape (..., 3, 3)."""
    return _axis_rotation(angle, 0)


def rot_y(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about y by `angle` (rad): shape (..., 3, 3)."""
    return _axis_rotation(angle, 1)


def rot_z(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about z by `angle` (rad): shape (..., 3, 3)."""
    return _axis_rotation(angle, 2)


_ROT = (rot_x, rot_y, rot_z)
_AXIS = (E_X, E_Y, E_Z)


def rot_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Passive rotation b <- t1 from Tait-Bryan z-y-x angles (rad) of the UUT mount."""
    cy, sy, cp, sp, cr, sr = (np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch),
                              np.cos(roll), np.sin(roll))
    active = np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
    return active.T


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v x] of (..., 3) vectors: shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1),
                     np.stack([-y, x, o], -1)], -2)


def rot_vec(phi: np.ndarray) -> np.ndarray:
    """Passive matrix of a frame rotated by the rotation vector `phi` (rad, (..., 3)).

    Rodrigues: R = exp(-[phi x]) = cos(t) I - sinc(t) [phi x] + (1 - cos t)/t^2 phi phi^T with
    t = |phi| and (1 - cos t)/t^2 = sinc^2(t/2)/2 (no cancellation for tiny angles). For
    phi = [0, 0, a] it equals rot_z(a); a zero vector gives the identity exactly.
    """
    phi = np.asarray(phi, dtype=float)
    t = np.linalg.norm(phi, axis=-1)
    a = np.sinc(t / np.pi)[..., None, None]
    b = (0.5 * np.sinc(t / (2.0 * np.pi)) ** 2)[..., None, None]
    eye = np.cos(t)[..., None, None] * np.eye(3)
    return eye - a * skew(phi) + b * (phi[..., :, None] * phi[..., None, :])


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """Inverse of `rot_vec` for a passive matrix (3, 3): rotation vector (rad), |phi| < pi."""
    r = np.asarray(r, dtype=float)
    v = 0.5 * np.array([r[1, 2] - r[2, 1], r[2, 0] - r[0, 2], r[0, 1] - r[1, 0]])
    s = np.linalg.norm(v)
    t = np.arctan2(s, 0.5 * (np.trace(r) - 1.0))
    return v / np.sinc(t / np.pi)


def earth_rate_enu(latitude: float) -> np.ndarray:
    """Earth rate in ENU at geodetic latitude (rad): R_le(phi) @ omega_ie = W [0, cos, sin]."""
    return EARTH_RATE * np.array([0.0, np.cos(latitude), np.sin(latitude)])


def _small_angles(name: str, value: object, size: int, limit: float = SMALL_ANGLE_LIMIT
                  ) -> tuple[float, ...]:
    """Validate a tuple of `size` finite angles with |angle| <= limit (rad)."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"{name} = {value!r}: expected {size} angles in rad")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > limit):
        raise ValueError(f"{name} = {value!r} rad is outside [-{limit}, {limit}] rad "
                         "(small angles in radians; 1 arcsec = 4.848e-6 rad)")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class Lab:
    """What the kinematics needs of a lab: latitude (rad) and gravity magnitude (m/s^2).

    Optional (defaults reproduce the ideal eq (3)/(4) lab bit for bit):
    deflection: (xi, eta) deflection of the vertical (rad): meridional xi = Phi - phi and
        prime-vertical eta = (Lambda - lambda) cos(phi) (section 4); gravity then points along
        the plumb line -[eta, xi, 1] (first order) instead of -U of the ellipsoidal ENU frame l.
    base_misalignment: rotation vector (rad, components along E, N, U) of the table base t0
        relative to l: R_t0_l = rot_vec(base_misalignment). A base levelled to gravity has
        (-xi, eta, 0) here; labtwin.earth.lab() adds levelling and north errors.
    """

    latitude: float
    gravity: float
    deflection: tuple[float, float] = (0.0, 0.0)
    base_misalignment: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "deflection", _small_angles("deflection", self.deflection, 2))
        mis = _small_angles("base_misalignment", self.base_misalignment, 3, np.pi)
        object.__setattr__(self, "base_misalignment", mis)

    @property
    def earth_rate(self) -> np.ndarray:
        return earth_rate_enu(self.latitude)

    @property
    def gravity_enu(self) -> np.ndarray:
        """gamma_l of eq (4): gravity points down in ENU (along the plumb line if deflected)."""
        if self.deflection == (0.0, 0.0):
            return np.array([0.0, 0.0, -self.gravity])
        xi, eta = self.deflection
        return -self.gravity * rot_vec(np.array([-xi, eta, 0.0]))[2]

    @property
    def r_base_l(self) -> np.ndarray | None:
        """Constant R_t0_l of the base misalignment, or None when the base is ideal."""
        if self.base_misalignment == (0.0, 0.0, 0.0):
            return None
        return rot_vec(np.array(self.base_misalignment))


@dataclass(frozen=True)
class Mount:
    """The UUT's constant pose in the inner gimbal frame: R_b_t1 and r_t1(G_UUT) in metres."""

    r_b_t1: np.ndarray = field(default_factory=lambda: np.eye(3))
    lever_arm_t1: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class JointMotion:
    """Angles (rad), rates (rad/s), accelerations (rad/s^2) per sample; columns outer, middle,
    inner; shape (N, 3) each."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True, eq=False)
class BaseMotion:
    """Foundation motion of the table base relative to the Earth, per sample, all in l.

    attitude: small rotation vector d(t) of the base (rad), (N, 3):
        R_t0_l = rot_vec(Lab.base_misalignment) @ rot_vec(d);
    rate: angular rate of the base relative to l (rad/s), (N, 3), ~ d attitude/dt;
    angular_acceleration: d rate/dt (rad/s^2), (N, 3);
    acceleration: linear acceleration relative to the Earth (m/s^2), (N, 3), of the point the
        foundation model reports (e.g. lab_env_node's motion-simulator mount point);
    lever_arm: (3,) position (m, in l) of the table's centre of rotation (the origin of t1,
        where r_t1(G_UUT) starts) relative to that point: the centre accelerates with
        a_c = acceleration + angular_acceleration x rho + rate x (rate x rho).
    Any field may be None (= zero). The caller keeps rate/acceleration consistent with attitude,
    as for JointMotion. Enters w_it0 = R_t0_l (w_ie + rate), d/dt w_it0 = R_t0_l
    (angular_acceleration - rate x w_ie) and f_b += R_b_l a_c (eq (4) extended).
    """

    attitude: np.ndarray | None = None
    rate: np.ndarray | None = None
    angular_acceleration: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    lever_arm: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.lever_arm is not None:
            rho = np.asarray(self.lever_arm, dtype=float)
            if rho.shape != (3,) or not np.all(np.isfinite(rho)) or np.abs(rho).max() > 100.0:
                raise ValueError(f"BaseMotion.lever_arm = {self.lever_arm!r}: expected 3 finite "
                                 "values in [-100, 100] m")
            object.__setattr__(self, "lever_arm", rho)
        n = None
        for name in ("attitude", "rate", "angular_acceleration", "acceleration"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=float)
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise ValueError(f"BaseMotion.{name} has shape {arr.shape}, expected (N, 3)")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"BaseMotion.{name} contains non-finite values")
            if n is not None and arr.shape[0] != n:
                raise ValueError(f"BaseMotion.{name} has {arr.shape[0]} samples, others {n}")
            n = arr.shape[0]
            if name == "attitude" and np.any(np.abs(arr) > SMALL_ANGLE_LIMIT):
                raise ValueError(f"BaseMotion.attitude max |value| {np.abs(arr).max():.3g} rad "
                                 f"is outside [-{SMALL_ANGLE_LIMIT}, {SMALL_ANGLE_LIMIT}] rad")
            object.__setattr__(self, name, arr)

    @property
    def samples(self) -> int | None:
        """Number of samples, or None if every field is None."""
        for name in ("attitude", "rate", "angular_acceleration", "acceleration"):
            value = getattr(self, name)
            if value is not None:
                return value.shape[0]
        return None


@dataclass(frozen=True)
class Wobble:
    """Angle-dependent tilt of one gimbal axis (Figure 9b), a harmonic series in its angle:

        tau_u(theta) = sum_h a_u[h] cos(n[h] theta + p_u[h]),  tau_v likewise (rad),

    with (u, v) the two bearing axes normal to the rotation axis: (x, y) for the outer and inner
    (z) axes, (y, z) for the middle (x) axis. The gimbal frame is R_axis(theta) R_v(tau_v)
    R_u(tau_u) N: the axis sweeps a (distorted) cone in its parent frame. orders: integer
    harmonic numbers n >= 0; amplitude, phase: one (u, v) pair per order (rad).
    """

    orders: tuple[int, ...] = ()
    amplitude: tuple[tuple[float, float], ...] = ()
    phase: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        orders = np.asarray(self.orders).reshape(-1)
        amp = np.asarray(self.amplitude, dtype=float).reshape(-1, 2) if len(orders) else \
            np.zeros((0, 2))
        ph = np.asarray(self.phase, dtype=float).reshape(-1, 2) if len(orders) else \
            np.zeros((0, 2))
        if len(self.amplitude) != len(orders) or len(self.phase) != len(orders):
            raise ValueError(f"Wobble: orders {self.orders!r}, amplitude {self.amplitude!r} and "
                             f"phase {self.phase!r} need one (u, v) pair per order")
        if len(orders) and (not np.all(orders == np.round(orders)) or np.any(orders < 0)):
            raise ValueError(f"Wobble.orders = {self.orders!r}: integers >= 0 (one turn periodic)")
        if not np.all(np.isfinite(amp)) or np.any(np.abs(amp) > SMALL_ANGLE_LIMIT):
            raise ValueError(f"Wobble.amplitude = {self.amplitude!r} rad is outside "
                             f"[-{SMALL_ANGLE_LIMIT}, {SMALL_ANGLE_LIMIT}] rad")
        if not np.all(np.isfinite(ph)):
            raise ValueError(f"Wobble.phase = {self.phase!r} must be finite (rad)")
        object.__setattr__(self, "orders", tuple(int(o) for o in orders))
        object.__setattr__(self, "amplitude", tuple((float(a), float(b)) for a, b in amp))
        object.__setattr__(self, "phase", tuple((float(a), float(b)) for a, b in ph))

    @classmethod
    def coning(cls, tilt: float, order: int = 1, phase: float = 0.0) -> Wobble:
        """Circular cone of constant tilt (rad): tau = tilt [cos(n th + p), sin(n th + p)]."""
        return cls((order,), ((tilt, tilt),), ((phase, phase - np.pi / 2),))

    @property
    def is_ideal(self) -> bool:
        """True if every amplitude is zero (no tilt at any angle)."""
        return all(a == 0.0 and b == 0.0 for a, b in self.amplitude)

    def tilt(self, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """tau(theta), d tau/d theta, d^2 tau/d theta^2, each (N, 2) (rad, rad/rad, rad/rad^2)."""
        angle = np.asarray(angle, dtype=float)
        if not self.orders:
            z = np.zeros(angle.shape + (2,))
            return z, z, z
        n = np.array(self.orders, dtype=float)[:, None]  # (H, 1)
        amp, ph = np.array(self.amplitude), np.array(self.phase)  # (H, 2)
        arg = angle[:, None, None] * n + ph  # (N, H, 2)
        c, s = np.cos(arg), np.sin(arg)
        return ((amp * c).sum(1), (-(n * amp) * s).sum(1), (-(n * n * amp) * c).sum(1))

    def mean_tilt(self, samples: int = 3600) -> float:
        """Average tilt magnitude |tau| over one turn (rad), cf. the paper's 0.27" case."""
        tau = self.tilt(np.arange(samples) * (2.0 * np.pi / samples))[0]
        return float(np.hypot(tau[:, 0], tau[:, 1]).mean())


@dataclass(frozen=True)
class AxisErrors:
    """Imperfections of one gimbal axis.

    non_orthogonality: rotation vector (rad, parent-frame axes) of the gimbal's bearing frame
        relative to its parent frame (base for outer, t3 for middle, t2 for inner); the rotation
        axis expressed in the parent is N^T e_axis ~ e_axis + nu x e_axis (Figure 9a).
    wobble: angle-dependent axis tilt (Figure 9b).
    """

    non_orthogonality: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wobble: Wobble = Wobble()

    def __post_init__(self) -> None:
        nu = _small_angles("non_orthogonality", self.non_orthogonality, 3)
        object.__setattr__(self, "non_orthogonality", nu)
        if not isinstance(self.wobble, Wobble):
            raise TypeError(f"AxisErrors.wobble = {self.wobble!r}: expected a Wobble")


@dataclass(frozen=True)
class Gimbals:
    """Axis imperfections of the three gimbals (defaults: ideal orthogonal, wobble-free)."""

    outer: AxisErrors = AxisErrors()
    middle: AxisErrors = AxisErrors()
    inner: AxisErrors = AxisErrors()

    @classmethod
    def pairwise(cls, outer_middle: float = 0.0, middle_inner: float = 0.0,
                 inner_outer: float = 0.0) -> Gimbals:
        """Non-orthogonality from pairwise angles (rad), as in the paper's 5" case:

        outer_middle: middle axis tilted from the outer axis' normal plane toward +z_t3;
        middle_inner: inner axis tilted from the middle axis' normal plane toward +x_t2;
        inner_outer: inner axis tilted toward +y_t2, i.e. off the outer axis at beta = 0.
        """
        return cls(middle=AxisErrors(non_orthogonality=(0.0, -outer_middle, 0.0)),
                   inner=AxisErrors(non_orthogonality=(-inner_outer, middle_inner, 0.0)))

    @property
    def axes(self) -> tuple[AxisErrors, AxisErrors, AxisErrors]:
        return (self.outer, self.middle, self.inner)


@dataclass(frozen=True, eq=False)
class AxisTilts:
    """Per-sample tilt of each gimbal's rotating part in its bearing, in Wobble's (u, v) axes
    (outer, inner: x, y of the parent; middle: y, z of t3), e.g. the elastic tilt under a load
    moment (turntable_node.imperfections.Unbalance). Unlike Wobble it may depend on every
    gimbal angle and on time; the caller supplies its time derivatives.

    tilt, rate, acceleration: (N, 3, 2) arrays (rad, rad/s, rad/s^2), axis index outer,
    middle, inner. Applied after the axis' wobble: parent -> N -> W(theta) -> T(t) -> R(theta).
    """

    tilt: np.ndarray
    rate: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self) -> None:
        for name in ("tilt", "rate", "acceleration"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 3 or arr.shape[1:] != (3, 2):
                raise ValueError(f"AxisTilts.{name} has shape {arr.shape}, expected (N, 3, 2)")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"AxisTilts.{name} contains non-finite values")
            object.__setattr__(self, name, arr)
        if np.any(np.abs(self.tilt) > SMALL_ANGLE_LIMIT):
            raise ValueError(f"AxisTilts.tilt max |value| {np.abs(self.tilt).max():.3g} rad is "
                             f"outside [-{SMALL_ANGLE_LIMIT}, {SMALL_ANGLE_LIMIT}] rad")
        if not len(self.tilt) == len(self.rate) == len(self.acceleration):
            raise ValueError("AxisTilts: tilt, rate and acceleration need the same samples")


def _cross(axis: np.ndarray, rate: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """(rate * axis) x vec for per-sample rates (N,) and vectors (N, 3)."""
    return rate[:, None] * np.cross(axis, vec)


def rows_times(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """m @ v_k for every row v_k of (N, 3) v, elementwise: a BLAS product (v @ m.T) rounds
    differently for different N, and the twin's results must not depend on batch sizes."""
    return v[:, 0, None] * m[:, 0] + v[:, 1, None] * m[:, 1] + v[:, 2, None] * m[:, 2]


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
