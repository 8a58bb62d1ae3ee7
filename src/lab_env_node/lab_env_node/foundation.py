"""Floating foundation: a rigid concrete block on six soil spring-dashpots (no ROS).

Mechanics (paper sec. 3, Figure 3)
----------------------------------
The block (plus the motion simulator as a rigid attached mass) is a rigid body
with 6 DOF q = [x, y, z, rx, ry, rz] of its centre of gravity (CG), small angles,
ENU lab axes.  The soil acts through one spring-dashpot per DOF attached at the
centre P of the base, directly below the block's CG (which is h/2 above P).
With r = P - CG the rigid-body map u_P = T q, T = [[I, -[r]x], [0, I]] gives::

    M q'' = T^T K_P (u_g - T q) + T^T C_P (v_g - T q') + Q_ext

so sway and rocking are coupled through the lever h_cg.  u_g, v_g are the
ground displacement / velocity (3 translations, optionally 3 rotations) and
Q_ext = [sum F, sum (s - CG) x F + M] for forces F applied at points s.
The equations are linear about the static equilibrium (self-weight settlement
is not part of the output).

Soil springs and dashpots (per DOF, at P)
-----------------------------------------
One spring-dashpot per DOF from the block's footprint and the soil (lab_env_node.soil):
stiffness_model "gazetas" (default, Gazetas 1991, with embedment) or "lysmer" (the disc
analogues of DGGT 1998 / Richart, Hall & Woods 1970); radiation dashpots of the disc
analogues for both.

Time integration
----------------
The 12-state system x' = A x + B u is discretised exactly for inputs that are
piecewise linear between samples (first-order / triangle hold), from
``scipy.linalg.expm`` of the augmented matrix [[A, B, 0], [0, 0, I], [0, 0, 0]] dt.
The only approximation is the hold: for a sinusoid of frequency f the
reconstructed input's fundamental is scaled by sinc^2(f dt) (error
(pi f dt)^2 / 3, 0.087 % at 6.5 Hz and dt = 1/400 s) plus images above Nyquist;
callers with high-frequency inputs should sub-step (LabEnvironment does).
The discrete map is exact, hence unconditionally stable at any dt.  The sample
loop runs in modal coordinates of the discrete map: one complex first-order
recursion per conjugate mode pair (6), each a ``scipy.signal.lfilter`` call over a
block of samples (falls back to the loop if the eigenvectors are ill-conditioned);
:meth:`Foundation.step_loop` is the same recursion as a plain Python per-step loop
(reference / benchmark).

Outputs are at the motion-simulator mount point (lever arm from the CG, lab
frame): attitude (rad), angular_rate, angular_acceleration, position
(displacement from rest, m), velocity, acceleration (absolute, linearised: the
omega x (omega x r) term is second order and dropped).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter

from labtwin.rotations import skew

from .soil import (
    analog_damping,
    gazetas_embedment_factors,
    gazetas_surface_stiffness,
    lysmer_stiffness,
)

DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")
OUTPUT_NAMES = ("attitude", "angular_rate", "angular_acceleration",
                "position", "velocity", "acceleration")
STIFFNESS_MODELS = ("gazetas", "lysmer")
BLOCK = 8192  # samples per vectorised block


@dataclass(frozen=True)
class FoundationParams:
    """Block, soil and motion-simulator parameters (defaults: paper Table 1).

    Coordinates: origin at the base centre P, ENU axes, block edges along x/y.
    """

    length_x: float = 4.5            # [m] block edge along East
    length_y: float = 3.5            # [m] block edge along North
    height: float = 2.0              # [m]
    density: float = 2400.0          # [kg/m^3] concrete, ASSUMED
    shear_modulus: float = 10e6      # Gd [Pa]
    poisson_ratio: float = 0.3       # nu [-]
    soil_density: float = 1900.0     # [kg/m^3]
    embedment_depth: float = 0.0     # D [m], 0 = surface foundation (Table 1)
    mount_x: float = 1.5             # [m] AC3350 mount offset on the top face
    mount_y: float = 1.0             # [m]
    table_mass: float = 1500.0       # [kg] AC3350, ASSUMED
    table_inertia: tuple[float, float, float] = (500.0, 500.0, 400.0)  # [kg m^2] ASSUMED
    table_cg_height: float = 0.6     # [m] table CG above the mount point, ASSUMED
    stiffness_model: str = "gazetas"

    def __post_init__(self) -> None:
        validate_params(self)


_POSITIVE = ("length_x", "length_y", "height", "density", "shear_modulus",
             "soil_density", "table_mass")


def _fail(name: str, value: object, allowed: str) -> None:
    raise ValueError(f"{name}={value!r} outside allowed range {allowed}")


def validate_params(p: FoundationParams) -> None:
    """Raise ValueError naming the parameter, its value and the allowed range."""
    for f in fields(p):
        if f.name == "stiffness_model":
            continue
        value = np.asarray(getattr(p, f.name), dtype=float)
        if not np.all(np.isfinite(value)):
            _fail(f.name, getattr(p, f.name), "finite numbers")
    for name in _POSITIVE:
        if not getattr(p, name) > 0.0:
            _fail(name, getattr(p, name), "(0, inf)")
    if not 0.0 < p.poisson_ratio < 0.5:
        _fail("poisson_ratio", p.poisson_ratio, "(0, 0.5)")
    if not 0.0 <= p.embedment_depth <= p.height:
        _fail("embedment_depth", p.embedment_depth, f"[0, height={p.height}]")
    for name, half in (("mount_x", p.length_x / 2), ("mount_y", p.length_y / 2)):
        if abs(getattr(p, name)) > half:
            _fail(name, getattr(p, name), f"[-{half}, {half}] (on the top face)")
    inertia = np.asarray(p.table_inertia, dtype=float)
    if inertia.shape != (3,) or np.any(inertia < 0.0):
        _fail("table_inertia", p.table_inertia, "3 values >= 0 [kg m^2]")
    if p.table_cg_height < 0.0:
        _fail("table_cg_height", p.table_cg_height, "[0, inf)")
    if p.stiffness_model not in STIFFNESS_MODELS:
        _fail("stiffness_model", p.stiffness_model, str(STIFFNESS_MODELS))


def soil_stiffness(p: FoundationParams) -> np.ndarray:
    """Spring constants at P per DOF, for the chosen model and embedment."""
    model = gazetas_surface_stiffness if p.stiffness_model == "gazetas" else lysmer_stiffness
    k = model(p.shear_modulus, p.poisson_ratio, p.length_x, p.length_y)
    return k * gazetas_embedment_factors(p.length_x, p.length_y, p.embedment_depth)


# --- rigid body -------------------------------------------------------------------

def _shift_inertia(inertia: np.ndarray, mass: float, offset: np.ndarray) -> np.ndarray:
    """Parallel-axis theorem: inertia about a point at -offset from the CG."""
    return inertia + mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))


def rigid_body(p: FoundationParams) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, CG position w.r.t. P, 3x3 inertia about the CG) of block + table."""
    m_b = p.density * p.length_x * p.length_y * p.height
    i_b = m_b / 12 * np.diag([p.length_y**2 + p.height**2, p.length_x**2 + p.height**2,
                              p.length_x**2 + p.length_y**2])
    cg_b = np.array([0.0, 0.0, p.height / 2])
    cg_t = np.array([p.mount_x, p.mount_y, p.height + p.table_cg_height])
    mass = m_b + p.table_mass
    cg = (m_b * cg_b + p.table_mass * cg_t) / mass
    inertia = (_shift_inertia(i_b, m_b, cg_b - cg)
               + _shift_inertia(np.diag(p.table_inertia), p.table_mass, cg_t - cg))
    return mass, cg, inertia


# --- discrete system --------------------------------------------------------------

def foh_discretise(a: np.ndarray, b: np.ndarray, dt: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact map for piecewise-linear u: x1 = Phi x0 + G0 u0 + G1 (u1 - u0).

    From expm([[A, B, 0], [0, 0, I], [0, 0, 0]] dt) (u' = (u1 - u0)/dt).
    """
    n, m = b.shape
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n], aug[:n, n:n + m], aug[n:n + m, n + m:] = a, b, np.eye(m)
    e = expm(aug * dt)
    return e[:n, :n], e[:n, n:n + m], e[:n, n + m:] / dt


class Foundation:
    """Streaming 6-DOF foundation model, exact discrete state space (FOH inputs).

    Inputs per sample: ground displacement / velocity (3 translations or 6 incl.
    rotations, lab frame, at the base), forces at points (w.r.t. P) and moments.
    ``step`` carries the state, so two calls of n samples equal one call of 2n.
    """

    n_inputs = 18  # [u_g (6), v_g (6), Q_ext about the CG (6)]

    def __init__(self, params: FoundationParams | None = None, dt: float = 1 / 400) -> None:
        if not (np.isfinite(dt) and dt > 0.0):
            _fail("dt", dt, "(0, inf) [s]")
        self.params = params or FoundationParams()
        self.dt = float(dt)
        self.mass, self.cg, self.inertia = rigid_body(self.params)
        self.mount = np.array([self.params.mount_x, self.params.mount_y, self.params.height])
        self.base_inertia = np.diag(_shift_inertia(self.inertia, self.mass, self.cg))
        self.k_base = soil_stiffness(self.params)
        self.c_base = analog_damping(self.params.shear_modulus, self.params.poisson_ratio,
                                     self.params.soil_density, self.params.length_x,
                                     self.params.length_y, self.mass, self.base_inertia)
        self._build_continuous()
        self._build_discrete()
        self.reset()

    # -- model assembly --
    def _build_continuous(self) -> None:
        t = np.eye(6)
        t[:3, 3:] = -skew(-self.cg)  # r = P - CG
        kp, cp = np.diag(self.k_base), np.diag(self.c_base)
        m = np.zeros((6, 6))
        m[:3, :3], m[3:, 3:] = self.mass * np.eye(3), self.inertia
        m_inv = np.linalg.inv(m)
        self.mass_matrix, self.stiffness = m, t.T @ kp @ t
        self.damping = t.T @ cp @ t
        a = np.zeros((12, 12))
        a[:6, 6:] = np.eye(6)
        a[6:, :6], a[6:, 6:] = -m_inv @ self.stiffness, -m_inv @ self.damping
        b = np.zeros((12, self.n_inputs))
        b[6:, :6], b[6:, 6:12], b[6:, 12:] = m_inv @ t.T @ kp, m_inv @ t.T @ cp, m_inv
        self.a, self.b = a, b
        self._build_output(a, b)

    def _build_output(self, a: np.ndarray, b: np.ndarray) -> None:
        """y = Cx x + Du u for the 18 mount-point outputs (6 blocks of 3)."""
        lever = -skew(self.mount - self.cg)  # theta x r = -[r]x theta
        cx, du = np.zeros((18, 12)), np.zeros((18, self.n_inputs))
        cx[0:3, 3:6], cx[3:6, 9:12] = np.eye(3), np.eye(3)
        cx[6:9], du[6:9] = a[9:12], b[9:12]
        cx[9:12, 0:3], cx[9:12, 3:6] = np.eye(3), lever
        cx[12:15, 6:9], cx[12:15, 9:12] = np.eye(3), lever
        cx[15:18], du[15:18] = a[6:9] + lever @ a[9:12], b[6:9] + lever @ b[9:12]
        self.c_out, self.d_out = cx, du

    def _build_discrete(self) -> None:
        phi, g0, g1 = foh_discretise(self.a, self.b, self.dt)
        # shifted state xi = x - G1 u turns the FOH map into a causal recursion
        self.phi, self.g1 = phi, g1
        self.b_xi = g0 + phi @ g1 - g1
        self.d_xi = self.d_out + self.c_out @ g1
        lam, vec = np.linalg.eig(phi)
        self.modal_ok = bool(np.linalg.cond(vec) < 1e8)
        vec_inv = np.linalg.inv(vec)
        # real input -> conjugate modes carry conjugate coordinates: keep Im >= 0 only
        keep = lam.imag >= 0.0
        self.modal_ok &= int(keep.sum() + (lam.imag > 0.0).sum()) == 12
        weight = np.where(lam[keep].imag > 0.0, 2.0, 1.0)
        self.lam, self.vec_inv = lam[keep], vec_inv[keep]
        self.vec = vec[:, keep] * weight  # xi = Re(vec @ z)
        b_m = vec_inv[keep] @ self.b_xi
        c_m = self.c_out @ self.vec
        self.b_stack = np.vstack([b_m.real, b_m.imag])  # real matmul, then re + i im
        self.c_stack = np.hstack([c_m.real, -c_m.imag])  # Re(c z) = c_re z_re - c_im z_im
        self.bd_stack = np.vstack([self.b_stack, self.d_xi])

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Restart from state x0 (12,) [q, q'] (default: at rest)."""
        self._x0 = np.zeros(12) if x0 is None else np.asarray(x0, dtype=float).copy()
        self._xi: np.ndarray | None = None  # set on the first sample (needs u0)

    def settle(self, u0: np.ndarray) -> None:
        """Restart at rest in static equilibrium under the external loads of the input row u0
        (18,), ground inputs ignored: A x0 + B u0 = 0 with zero velocity. A load that is
        already there when the simulation starts (a person standing on the block) then
        causes no start-up transient."""
        u = np.zeros(self.n_inputs)
        u[12:] = np.asarray(u0, dtype=float)[12:]
        self.reset(np.linalg.solve(self.a, -(self.b @ u)))

    # -- inputs --
    def wrench(self, force: np.ndarray, point: np.ndarray) -> np.ndarray:
        """(n, 6) generalised force about the CG of forces (n,3) at points (n,3)|(3,)."""
        force = np.atleast_2d(np.asarray(force, dtype=float))
        arm = np.asarray(point, dtype=float) - self.cg
        return np.hstack([force, np.cross(arm, force)])

    def inputs(self, n: int, ground_displacement: np.ndarray | None = None,
               ground_velocity: np.ndarray | None = None,
               loads: Sequence[tuple[np.ndarray, np.ndarray]] = (),
               moment: np.ndarray | None = None) -> np.ndarray:
        """Assemble the (n, 18) input matrix."""
        u = np.zeros((n, self.n_inputs))
        for col, arr in ((0, ground_displacement), (6, ground_velocity)):
            if arr is not None:
                arr = np.asarray(arr, dtype=float).reshape(n, -1)
                u[:, col:col + arr.shape[1]] = arr
        for force, point in loads:
            u[:, 12:] += self.wrench(force, point).reshape(n, 6)
        if moment is not None:
            u[:, 15:] += np.asarray(moment, dtype=float).reshape(n, 3)
        return u

    # -- stepping --
    def step(self, ground_displacement: np.ndarray | None = None,
             ground_velocity: np.ndarray | None = None,
             loads: Sequence[tuple[np.ndarray, np.ndarray]] = (),
             moment: np.ndarray | None = None, n: int | None = None) -> dict[str, np.ndarray]:
        """Advance n samples (inferred from the inputs) and return mount-point motion."""
        n = _infer_n(n, ground_displacement, ground_velocity, moment,
                     *(f for f, _ in loads))
        return self.step_inputs(self.inputs(n, ground_displacement, ground_velocity,
                                            loads, moment))

    def step_inputs(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Advance over the (n, 18) input samples u (vectorised, modal lfilter)."""
        u = np.asarray(u, dtype=float)
        if u.shape[0] == 0:
            return _split(np.zeros((0, 18)))
        if not self.modal_ok:
            return self.step_loop(u)
        self._start(u[0])
        z0 = self.vec_inv @ self._xi
        y = np.empty((u.shape[0], 18))
        for k0 in range(0, u.shape[0], BLOCK):  # blocks stay in cache
            y[k0:k0 + BLOCK] = self._modal_block(u[k0:k0 + BLOCK], z0)
        self._xi = (self.vec @ z0).real
        return _split(y)

    def _modal_block(self, u: np.ndarray, z0: np.ndarray) -> np.ndarray:
        """Outputs (n, 18) of one block; advances the modal state z0 in place."""
        k = self.lam.size
        uu = self.bd_stack @ u.T  # modal inputs (re, im) and direct feed-through at once
        bz = uu[:k] + 1j * uu[k:2 * k]
        zz = np.empty((2 * k, u.shape[0]))  # rows: Re z, then Im z
        for i, lam in enumerate(self.lam):
            # z_{j+1} = lam z_j + b_j; lfilter returns z_1..z_n given zi = lam z_0
            nxt = lfilter([1.0], [1.0, -lam], bz[i], zi=[lam * z0[i]])[0]
            zz[i, 0], zz[k + i, 0] = z0[i].real, z0[i].imag
            zz[i, 1:], zz[k + i, 1:] = nxt[:-1].real, nxt[:-1].imag
            z0[i] = nxt[-1]
        return zz.T @ self.c_stack.T + uu[2 * k:].T

    def step_loop(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Same as :meth:`step_inputs` with a plain per-sample Python loop."""
        u = np.asarray(u, dtype=float)
        if u.shape[0] == 0:
            return _split(np.zeros((0, 18)))
        self._start(u[0])
        xi, y = self._xi, np.empty((u.shape[0], 18))
        for k in range(u.shape[0]):
            y[k] = self.c_out @ xi + self.d_xi @ u[k]
            xi = self.phi @ xi + self.b_xi @ u[k]
        self._xi = xi
        return _split(y)

    def _start(self, u0: np.ndarray) -> None:
        if self._xi is None:
            self._xi = self._x0 - self.g1 @ u0

    # -- reporting --
    def dof_mass(self) -> np.ndarray:
        """Mass / inertia per DOF used for the uncoupled figures (rotations about P)."""
        return np.concatenate([np.full(3, self.mass), self.base_inertia])

    def modal_table(self) -> dict[str, dict[str, float]]:
        """Per DOF (uncoupled): stiffness, damping coefficient, f_n [Hz], damping ratio."""
        m = self.dof_mass()
        wn = np.sqrt(self.k_base / m)
        zeta = self.c_base / (2 * np.sqrt(self.k_base * m))
        return {name: {"stiffness": float(self.k_base[i]), "damping": float(self.c_base[i]),
                       "mass": float(m[i]), "natural_frequency_hz": float(wn[i] / (2 * np.pi)),
                       "damping_ratio": float(zeta[i])}
                for i, name in enumerate(DOF_NAMES)}

    def coupled_modes(self) -> list[dict[str, float]]:
        """Modes of the full coupled system: undamped f_n [Hz] and damping ratio."""
        s = np.linalg.eigvals(self.a)
        s = s[s.imag >= 0.0]
        order = np.argsort(np.abs(s))
        return [{"natural_frequency_hz": float(abs(v) / (2 * np.pi)),
                 "damping_ratio": float(-v.real / abs(v))} for v in s[order]]


def _infer_n(n: int | None, *arrays: np.ndarray | None) -> int:
    if n is not None:
        return int(n)
    for arr in arrays:
        if arr is not None and np.ndim(arr) == 2:
            return int(np.shape(arr)[0])
    raise ValueError("n=None: give n or at least one (n, 3) input array")


def _split(y: np.ndarray) -> dict[str, np.ndarray]:
    return {name: y[:, 3 * i:3 * i + 3] for i, name in enumerate(OUTPUT_NAMES)}
