"""The lab and the motions that drive the gimbal chain of eq (3)/(4) (labtwin.kinematics):
the site (`Lab`: latitude, gravity, deflection of the vertical, base misalignment), the UUT's
mount in the inner gimbal (`Mount`), the gimbals' joint motion (`JointMotion`) and the
foundation's motion under the table base (`BaseMotion`), each validated on construction.

Frames (Figure 8): l = local level ENU (the ellipsoidal ENU frame at the geodetic latitude),
t0 = table base, t1 = inner gimbal, b = UUT.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from labtwin.rotations import SMALL_ANGLE_LIMIT, rot_vec, small_angles
from labtwin.units import EARTH_RATE


def earth_rate_enu(latitude: float) -> np.ndarray:
    """Earth rate in ENU at geodetic latitude (rad): R_le(phi) @ omega_ie = W [0, cos, sin]."""
    return EARTH_RATE * np.array([0.0, np.cos(latitude), np.sin(latitude)])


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
        object.__setattr__(self, "deflection", small_angles("deflection", self.deflection, 2))
        mis = small_angles("base_misalignment", self.base_misalignment, 3, np.pi)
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

