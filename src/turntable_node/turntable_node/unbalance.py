"""The acentric UUT's load on a compliant table (paper section 7, "UUT positioning"; issue 17),
pure numpy, no ROS: the unbalance's torques and moments (eq (4) at the UUT's centre of gravity)
and the table's quasi-static response to them, the servos' angle errors (seen by the resolver
or not) and the bearings' elastic tilts. turntable_node.imperfections.apply adds the angle
errors to the joint motion; the tilts enter eq (3)/(4) as labtwin.axis_errors.AxisTilts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from labtwin.axis_errors import AxisTilts
from labtwin.gimbals import TILT_AXES
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.rotations import rot_x, rot_z
from turntable_node.imperfections import bounded

__all__ = ["AxisCompliance", "LoadResponse", "Unbalance"]


@dataclass(frozen=True)
class AxisCompliance:
    """How one gimbal axis yields under a load (stiffnesses in N m/rad; math.inf = rigid).

    servo: static stiffness of the position loop, the torque per angle error the controller
        lets through at the resolver. A PD loop of closed-loop bandwidth f_bw on the axis
        inertia J has K_p = J (2 pi f_bw)^2 (second-order loop, natural frequency ~ bandwidth;
        e.g. Franklin, Powell & Emami-Naeini, Feedback Control of Dynamic Systems, ch. 4: a
        constant disturbance torque T leaves the error T / K_p). An integrator drives the
        static error to zero; against a torque at frequency f << f_bw it raises the stiffness
        by ~ f_i / f, so K_p bounds the error from above. Quasi-static: the unbalance's torques
        vary at the axis rates (<= 1 Hz at 400 deg/s), far below f_bw, so delta = T / K
        (the loop's dynamic amplification ~ (f / f_bw)^2 ~ 1e-4 is left out).
    structural: torsional stiffness between the resolver and the payload (shaft, gimbal
        structure); the resolver does not see this twist T / K_struct. With the first
        torsional mode f_s of the axis, K_struct ~ J (2 pi f_s)^2: the servo bandwidth is kept
        a factor 3-5 below that mode, so the unseen share (f_bw / f_s)^2 is ~ 4-10%.
    tilt: tilting stiffness of the axis' bearing (moment per tilt about an axis normal to the
        rotation axis); catalogues of precision rotary-table / crossed-roller bearings of
        150-400 mm bore give ~ 1e6 - 1e7 N m/rad (1-10 kN m/mrad).
    bearing_offset: position of the bearing's centre along the rotation axis from the
        centre of rotation (m): the moment it carries is M_c - d e x F.
    """

    servo: float = math.inf
    structural: float = math.inf
    tilt: float = math.inf
    bearing_offset: float = 0.0

    def __post_init__(self) -> None:
        for name in ("servo", "structural", "tilt"):
            value = bounded(f"AxisCompliance.{name}", getattr(self, name), 1e-3, math.inf,
                            "N m/rad")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "bearing_offset", bounded(
            "AxisCompliance.bearing_offset", self.bearing_offset, -10.0, 10.0, "m"))

    @staticmethod
    def loop_stiffness(inertia: float, frequency: float) -> float:
        """K = J (2 pi f)^2 (N m/rad) of inertia J (kg m^2) and a frequency f (Hz)."""
        return inertia * (2.0 * math.pi * frequency) ** 2


@dataclass(frozen=True, eq=False)
class LoadResponse:
    """The table's response to the unbalance, per sample: `seen` = the servo's angle error
    at the resolver, `unseen` = the structural twist beyond it (JointMotion deltas: angle,
    rate, acceleration, columns outer, middle, inner), `tilts` = the bearings' elastic tilts
    (axis_errors.AxisTilts; None when every bearing is rigid)."""

    seen: JointMotion
    unseen: JointMotion
    tilts: AxisTilts | None


@dataclass(frozen=True)
class Unbalance:
    """The acentric UUT (paper section 7, 'UUT positioning'): mass m at r_t1 off the centre
    of rotation (where every gimbal axis passes), on a table whose axes yield (AxisCompliance).

    Load. The UUT's centre of gravity moves with specific force f_t1 = W W r + W_dot r -
    R_t1_l gamma_l (eq (4) at r); the support carries F = -m f_t1, i.e. gravity m gamma and
    the centrifugal and Euler forces -m (W W r + W_dot r), and the moment about the centre
        M = r x F = -m r x f_t1,
    e.g. 1 kg at 0.1 m horizontal: |M| = m g r = 0.981 N m (gravity), plus m w^2 r x (...)
    when an axis turns (zero for r normal to or along the one turning axis).
    Mechanism a, the servos: axis k (unit vector e_k) carries the torque T_k = e_k . M; its
        angle error is delta_k = T_k / K_servo (seen by the resolver, in /joint_states and
        so in the calibration's reference motion) + T_k / K_struct (unseen).
    Mechanism b, the bearings: the moment normal to e_k about the bearing's centre,
        M_k = M - d_k e_k x F, tilts the rotating part by M_k / K_tilt (rad, in the parent
        frame's Wobble axes): an axis error the resolver does not see.
    Mechanism c, the foundation: the centrifugal force on the floating foundation is
        lab_env_node's loads.unbalance (not here).
    First order: the loads are evaluated on the commanded (ideal) trajectory and the true lab,
    without the foundation's motion; rates and accelerations of the deflections are central
    differences in absolute time (step `step` s), so blocks give the same values as the whole.
    """

    mass: float
    offset: tuple[float, float, float]
    axes: tuple[AxisCompliance, AxisCompliance, AxisCompliance] = (
        AxisCompliance(), AxisCompliance(), AxisCompliance())
    step: float = 1e-3

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", bounded("Unbalance.mass", self.mass, 0.0, 1e3, "kg"))
        r = np.asarray(self.offset, dtype=float).reshape(-1)
        if r.shape != (3,) or not np.all(np.isfinite(r)) or np.abs(r).max() > 10.0:
            raise ValueError(f"Unbalance.offset = {self.offset!r}: expected 3 finite values "
                             "in [-10, 10] m")
        object.__setattr__(self, "offset", tuple(float(x) for x in r))
        if len(self.axes) != 3 or not all(isinstance(a, AxisCompliance) for a in self.axes):
            raise ValueError("Unbalance.axes: expected three AxisCompliance (outer, middle, "
                             "inner)")
        object.__setattr__(self, "step", bounded("Unbalance.step", self.step, 1e-6, 0.1, "s"))

    def load(self, joints: JointMotion, lab: Lab) -> tuple[np.ndarray, np.ndarray]:
        """Moment M about the centre (N m) and force F (N) of the UUT on the table, in t1."""
        r = np.array(self.offset)
        force = -self.mass * uut_motion(joints, lab, Mount(np.eye(3), r))[1]
        return np.cross(r, force), force

    @staticmethod
    def axes_t1(joints: JointMotion) -> np.ndarray:
        """Unit vectors of the outer, middle and inner axes in t1, (N, 3, 3) [sample, axis]:
        z_t0 = Rz(a) Rx(b) e_z, x_t3 = Rz(a) e_x, z_t2 = e_z (passive matrices)."""
        alpha, beta = joints.position[:, 2], joints.position[:, 1]
        r_a = rot_z(alpha)
        inner = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (len(alpha), 3))
        middle = r_a[:, :, 0]
        outer = np.einsum("nij,nj->ni", r_a, rot_x(beta)[:, :, 2])
        return np.stack([outer, middle, inner], 1)

    def torques(self, joints: JointMotion, lab: Lab) -> np.ndarray:
        """T_k = e_k . M per sample and axis (N m), (N, 3)."""
        moment, _ = self.load(joints, lab)
        return np.einsum("nkj,nj->nk", self.axes_t1(joints), moment)

    def deflection(self, joints: JointMotion, lab: Lab
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Quasi-static (seen, unseen) angle errors (N, 3) and bearing tilts (N, 3, 2), rad."""
        moment, force = self.load(joints, lab)
        axes = self.axes_t1(joints)
        torque = np.einsum("nkj,nj->nk", axes, moment)
        seen = torque * np.array([1.0 / a.servo for a in self.axes])
        unseen = torque * np.array([1.0 / a.structural for a in self.axes])
        tilts = np.zeros((len(torque), 3, 2))
        to_parent = self._to_parents(joints)
        for k, axis in enumerate(self.axes):
            if axis.tilt == math.inf:
                continue
            m_k = moment - axis.bearing_offset * np.cross(axes[:, k], force)
            m_parent = np.einsum("nji,nj->ni", to_parent[k], m_k)  # R^T M: t1 -> parent
            tilts[:, k] = m_parent[:, list(TILT_AXES[k])] / axis.tilt
        return seen, unseen, tilts

    @staticmethod
    def _to_parents(joints: JointMotion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Passive R_t1_parent of each gimbal's parent frame (t0, t3, t2), (N, 3, 3) each."""
        gamma, beta, alpha = (joints.position[:, k] for k in range(3))
        r_t1_t2 = rot_z(alpha)
        r_t1_t3 = r_t1_t2 @ rot_x(beta)
        return r_t1_t3 @ rot_z(gamma), r_t1_t3, r_t1_t2

    @property
    def bearings_rigid(self) -> bool:
        return all(a.tilt == math.inf for a in self.axes)

    def response(self, time: np.ndarray, trajectory: Callable[[np.ndarray], JointMotion],
                 lab: Lab) -> LoadResponse:
        """Deflections at absolute `time` (s) with rates and accelerations by central
        differences of the commanded `trajectory` (a function of time: the servos)."""
        time = np.asarray(time, dtype=float)
        h = self.step
        at = [self.deflection(trajectory(time + d), lab) for d in (-h, 0.0, h)]
        parts = []
        for i in range(3):
            lo, mid, hi = (a[i] for a in at)
            parts.append((mid, (hi - lo) / (2.0 * h), (hi - 2.0 * mid + lo) / (h * h)))
        tilts = None if self.bearings_rigid else AxisTilts(*parts[2])
        return LoadResponse(JointMotion(*parts[0]), JointMotion(*parts[1]), tilts)
