"""Direct dynamic loads on the foundation (pure numpy, no ROS).

Walking person (paper sec. 3, Figure 6)
---------------------------------------
Fourier series of the step frequency f_s after Bachmann, H. & Ammann, W. (1987)
"Vibrations in structures induced by man and machines", IABSE Structural
Engineering Documents 3e, sec. 2 (walking)::

    F_z(t)    = -G [1 + sum_i a_i sin(2 pi i f_s t - phi_i)]   a = 0.4, 0.1, 0.1
                                                              phi = 0, pi/2, pi/2
    F_lat(t)  =  G a_lat  sin(pi f_s t)          a_lat  = 0.1 at f_s / 2
    F_long(t) =  G a_long sin(2 pi f_s t)        a_long = 0.2 at f_s

(factors as tabulated by Bachmann & Ammann and reproduced e.g. in Zivanovic,
Pavic & Reynolds 2005, J. Sound Vib. 279).  G = 800 N, f_s = 2.2 Hz (paper).
The static weight is included (F_z < 0: downwards in ENU).  The person paces
back and forth between two points at constant speed; lateral is horizontal
and normal to the path, longitudinal follows the current walking direction.

Unbalanced payload (paper sec. 3, Figure 7)
-------------------------------------------
A payload of mass m whose CG sits at ``offset`` (inner-gimbal frame) from the
gimbal centre has the acceleration a = w' x p + w x (w x p); it loads the table
with F = -m a: the centrifugal m r w^2 (outward, rotating with the gimbal) plus
the tangential -m r dw/dt.  Gimbal chain as in paper sec. 5: outer about the
lab z axis (gamma), middle about the outer frame's x axis (beta), inner about the
middle frame's z axis (alpha); columns of the angle arrays are
[outer, middle, inner].  The force is applied at the table's mount point (plus
an optional height of the gimbal centre above it).  The ROS node feeds the TRUE
joint states (angles, rates) of the simulated turntable, not commanded values.
The payload's own weight (a rotating static moment) is not included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WALK_FACTORS = (0.4, 0.1, 0.1)
WALK_PHASES = (0.0, np.pi / 2, np.pi / 2)


@dataclass(frozen=True)
class WalkingPerson:
    """Bachmann & Ammann (1987) walking load moving on a straight path."""

    weight: float = 800.0                      # G [N]
    step_frequency: float = 2.2                # f_s [Hz]
    speed: float = 1.5                         # [m/s], ASSUMED
    path_start: tuple[float, float, float] = (-2.25, -1.45, 2.0)  # [m] w.r.t. base centre
    path_end: tuple[float, float, float] = (2.25, -1.45, 2.0)
    vertical_factors: tuple[float, ...] = WALK_FACTORS
    vertical_phases: tuple[float, ...] = WALK_PHASES
    lateral_factor: float = 0.1
    longitudinal_factor: float = 0.2

    def __post_init__(self) -> None:
        for name in ("weight", "step_frequency", "speed"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"walking.{name}={value!r} outside allowed range (0, inf)")
        if len(self.vertical_factors) != len(self.vertical_phases):
            raise ValueError(f"walking.vertical_phases={self.vertical_phases!r} must have "
                             f"{len(self.vertical_factors)} entries (one per factor)")
        if np.allclose(self.path_start, self.path_end):
            raise ValueError(f"walking.path_end={self.path_end!r} must differ from path_start")

    def position(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) point of application and (n,) walking direction sign (+1 / -1)."""
        start, end = np.asarray(self.path_start, float), np.asarray(self.path_end, float)
        length = np.linalg.norm(end - start)
        s = np.mod(np.asarray(t, float) * self.speed, 2.0 * length)  # there and back
        forward = s < length
        along = np.where(forward, s, 2.0 * length - s)
        return start + np.outer(along / length, end - start), np.where(forward, 1.0, -1.0)

    def load(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Force (n, 3) [N] on the foundation and its application point (n, 3) [m]."""
        t = np.asarray(t, dtype=float)
        point, sign = self.position(t)
        e_long = np.asarray(self.path_end, float) - np.asarray(self.path_start, float)
        e_long[2] = 0.0
        e_long /= np.linalg.norm(e_long) if np.linalg.norm(e_long) > 0 else 1.0
        e_lat = np.array([-e_long[1], e_long[0], 0.0])
        wt = 2.0 * np.pi * self.step_frequency * t
        dyn = sum(a * np.sin((i + 1) * wt - p)
                  for i, (a, p) in enumerate(zip(self.vertical_factors, self.vertical_phases)))
        force = np.zeros((t.size, 3))
        force[:, 2] = -self.weight * (1.0 + dyn)
        force += np.outer(self.weight * self.lateral_factor * np.sin(0.5 * wt), e_lat)
        force += np.outer(sign * self.weight * self.longitudinal_factor * np.sin(wt), e_long)
        return force, point


def _rot_x(a: np.ndarray) -> np.ndarray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], -1).reshape(-1, 3, 3)


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(-1, 3, 3)


def _as_gimbal(arr: np.ndarray | None, n: int) -> np.ndarray:
    """(n,) .. (n, 3) -> (n, 3) [outer, middle, inner], missing columns zero."""
    out = np.zeros((n, 3))
    if arr is not None:
        arr = np.asarray(arr, dtype=float).reshape(n, -1)
        out[:, :arr.shape[1]] = arr
    return out


def gimbal_rates_derivative(rates: np.ndarray, t: np.ndarray | None, dt: float | None
                            ) -> np.ndarray:
    """d(rates)/dt by central differences (zeros for fewer than 2 samples)."""
    if rates.shape[0] < 2:
        return np.zeros_like(rates)
    if t is None and dt is None:
        raise ValueError("t=None and dt=None: give the sample times or the time step")
    return np.gradient(rates, t if t is not None else dt, axis=0)


def unbalance_force(mass: float, offset: np.ndarray, angles: np.ndarray,
                    rates: np.ndarray, accelerations: np.ndarray | None = None,
                    t: np.ndarray | None = None, dt: float | None = None) -> np.ndarray:
    """(n, 3) force [N] of an unbalanced payload on the table, lab frame.

    angles [rad], rates [rad/s], accelerations [rad/s^2]: (n,) or (n, 1..3) joint
    states [outer, middle, inner].  Without accelerations they are differentiated
    from the rates over t (or uniform dt).
    """
    if not (np.isfinite(mass) and mass >= 0.0):
        raise ValueError(f"unbalance.mass={mass!r} outside allowed range [0, inf)")
    n = np.asarray(angles).shape[0]
    ang, rate = _as_gimbal(angles, n), _as_gimbal(rates, n)
    acc = (_as_gimbal(accelerations, n) if accelerations is not None
           else gimbal_rates_derivative(rate, t, dt))
    r_o, r_om = _rot_z(ang[:, 0]), _rot_z(ang[:, 0]) @ _rot_x(ang[:, 1])
    p = (r_om @ _rot_z(ang[:, 2])) @ np.asarray(offset, dtype=float)
    e_o = np.broadcast_to([0.0, 0.0, 1.0], (n, 3))
    e_m, e_i = r_o[:, :, 0], r_om[:, :, 2]  # middle axis x_outer, inner axis z_middle
    w_om = rate[:, :1] * e_o + rate[:, 1:2] * e_m
    omega = w_om + rate[:, 2:3] * e_i
    # axis directions turn with their parents: d e_m/dt = w_o x e_m, d e_i/dt = w_om x e_i
    omega_dot = (acc[:, :1] * e_o + acc[:, 1:2] * e_m + acc[:, 2:3] * e_i
                 + np.cross(rate[:, :1] * e_o, rate[:, 1:2] * e_m)
                 + np.cross(w_om, rate[:, 2:3] * e_i))
    accel = np.cross(omega_dot, p) + np.cross(omega, np.cross(omega, p))
    return -mass * accel


def drive_reaction_moment(inertia: np.ndarray, angles: np.ndarray,
                          accelerations: np.ndarray) -> np.ndarray:
    """(n, 3) moment [N m] the table's drives put on the foundation, lab frame.

    Each drive accelerating its gimbal (and what it carries) by alpha_k about its axis e_k
    pushes back on its parent: M = -sum_k J_k alpha_k e_k, J_k the moment of inertia about
    axis k (outer about z; middle about x of the outer gimbal; inner about z of the middle).
    Simplified: the gyroscopic and cross-coupling terms of the full gimbal dynamics are left
    out, as are the drives' friction torques.
    """
    j = np.asarray(inertia, dtype=float).reshape(3)
    if not (np.all(np.isfinite(j)) and np.all(j >= 0.0)):
        raise ValueError(f"reaction.inertia={inertia!r} outside allowed range [0, inf) kg m^2")
    n = np.asarray(angles).shape[0]
    ang, acc = _as_gimbal(angles, n), _as_gimbal(accelerations, n)
    r_o = _rot_z(ang[:, 0])
    r_om = r_o @ _rot_x(ang[:, 1])
    e_o = np.broadcast_to([0.0, 0.0, 1.0], (n, 3))
    e_m, e_i = r_o[:, :, 0], r_om[:, :, 2]
    return -(j[0] * acc[:, :1] * e_o + j[1] * acc[:, 1:2] * e_m + j[2] * acc[:, 2:3] * e_i)
