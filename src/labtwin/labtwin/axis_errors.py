"""Imperfections of the gimbal axes as the chain of eq (3)/(4) takes them (paper section 5,
Figure 9): the constant non-orthogonality of each axis (Figure 9a), its angle-dependent
wobble (Figure 9b), and per-sample bearing tilts (`AxisTilts`), each validated on construction.
labtwin.kinematics applies them; every default is the ideal axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labtwin.gimbals import PerGimbal
from labtwin.rotations import SMALL_ANGLE_LIMIT, small_angles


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
        nu = small_angles("non_orthogonality", self.non_orthogonality, 3)
        object.__setattr__(self, "non_orthogonality", nu)
        if not isinstance(self.wobble, Wobble):
            raise TypeError(f"AxisErrors.wobble = {self.wobble!r}: expected a Wobble")


class Gimbals(PerGimbal[AxisErrors]):
    """Axis imperfections of the three gimbals (defaults: ideal orthogonal, wobble-free)."""

    ideal = AxisErrors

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


@dataclass(frozen=True, eq=False)
class AxisTilts:
    """Per-sample tilt of each gimbal's rotating part in its bearing, in Wobble's (u, v) axes
    (outer, inner: x, y of the parent; middle: y, z of t3), e.g. the elastic tilt under a load
    moment (turntable_node.unbalance.Unbalance). Unlike Wobble it may depend on every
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
