"""Servo-side error models of the motion simulator (paper section 5), pure numpy, no ROS.

Applied on top of an ideal servo trajectory (commanded angle/rate/acceleration per axis):

    true     = ideal + rate-stability error (angle-periodic ripple, mean-rate error)
                     + controller tracking error (seeded band-limited multisine)
    measured = true + resolver error (angle harmonics) + seeded white noise, quantised

The paper's specification: positioning errors (resolver + controller) typically < 5"; the
average rate over one full turn within 2 ppm of the command (`turn_rate_error` checks it).

A rate ripple r cos(n theta + p) (relative) integrates to the angle error (r / n)
sin(n theta + p); being periodic in the angle it leaves the turn average untouched, so the
turn-average error is `mean_error` plus the tracking-error change over one turn.

Everything is deterministic given the seeds and chunk-invariant: the tracking error is a function
of absolute time and the resolver noise of the absolute sample index (`start_index`), so a node
may process its stream in blocks of any size. Columns: outer, middle, inner, as in
labtwin.lab_motion.JointMotion. All defaults are off (true = ideal, measured = true).

The acentric UUT's load on the table, whose angle errors `apply` adds, is
turntable_node.unbalance's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from labtwin.gimbals import PerGimbal
from labtwin.lab_motion import JointMotion
from labtwin.units import ARCSEC

if TYPE_CHECKING:  # only apply()'s annotation: turntable_node.unbalance imports this module
    from turntable_node.unbalance import LoadResponse

__all__ = [
    "AxisImperfections",
    "Imperfections",
    "RateStability",
    "ResolverError",
    "TrackingError",
    "apply",
    "measured_motion",
    "true_motion",
    "turn_rate_error",
]

_NOISE_BLOCK = 1024  # samples per independently seeded noise block (chunk invariance)


def _series(name: str, orders: object, amplitude: object, phase: object, min_order: int,
            limit: float) -> tuple[tuple[int, ...], tuple[float, ...], tuple[float, ...]]:
    """Validate a harmonic series: integer orders >= min_order, |amplitude| <= limit, phases."""
    o = np.asarray(orders, dtype=float).reshape(-1)
    a = np.asarray(amplitude, dtype=float).reshape(-1)
    p = np.asarray(phase, dtype=float).reshape(-1)
    if not (len(o) == len(a) == len(p)):
        raise ValueError(f"{name}: orders {orders!r}, amplitude {amplitude!r} and phase "
                         f"{phase!r} must have the same length")
    if np.any(~np.isfinite(o)) or np.any(o != np.round(o)) or np.any(o < min_order):
        raise ValueError(f"{name}.orders = {orders!r}: integers >= {min_order} (harmonics of "
                         "the axis angle, periodic over one turn)")
    if np.any(~np.isfinite(a)) or np.any(np.abs(a) > limit):
        raise ValueError(f"{name}.amplitude = {amplitude!r} is outside [-{limit}, {limit}]")
    if np.any(~np.isfinite(p)):
        raise ValueError(f"{name}.phase = {phase!r} must be finite (rad)")
    return (tuple(int(x) for x in o), tuple(float(x) for x in a), tuple(float(x) for x in p))


def _store_series(obj: object, amplitude: str, min_order: int, limit: float) -> None:
    """Validate the harmonic series of a frozen dataclass (its orders, `amplitude` and phase
    fields: _series) and store the three back as tuples."""
    series = _series(type(obj).__name__, obj.orders, getattr(obj, amplitude),
                     obj.phase, min_order, limit)
    for name, value in zip(("orders", amplitude, "phase"), series):
        object.__setattr__(obj, name, value)


def bounded(name: str, value: object, low: float, high: float, unit: str) -> float:
    """ValueError naming the parameter, value and range unless low <= value <= high."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number") from None
    if not (low <= v <= high):
        raise ValueError(f"{name} = {v!r} {unit} is outside [{low}, {high}] {unit}")
    return v


def _store_bounded(obj: object, name: str, low: float, high: float, unit: str) -> None:
    """bounded() of one field of a frozen dataclass, named Class.field, stored back."""
    value = bounded(f"{type(obj).__name__}.{name}", getattr(obj, name), low, high, unit)
    object.__setattr__(obj, name, value)


def _seed(name: str, value: object) -> int:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 0:
        raise ValueError(f"{name} = {value!r}: expected an integer >= 0")
    return int(value)


@dataclass(frozen=True)
class ResolverError:
    """Angle-measurement error: harmonics sum_h a_h sin(n_h theta + p_h) (rad) of the true
    angle, plus white noise (1 sigma, rad) per sample, then quantisation to `resolution` (rad,
    0 = none). Order 0 is a constant zero offset. Off by default."""

    orders: tuple[int, ...] = ()
    amplitude: tuple[float, ...] = ()
    phase: tuple[float, ...] = ()
    noise: float = 0.0
    resolution: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        _store_series(self, "amplitude", 0, 1e-3)
        _store_bounded(self, "noise", 0.0, 1e-3, "rad")
        _store_bounded(self, "resolution", 0.0, 1e-2, "rad")
        object.__setattr__(self, "seed", _seed("ResolverError.seed", self.seed))

    def harmonic(self, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Deterministic part e(theta) and its first two angle derivatives (rad, 1, 1/rad)."""
        return _harmonics(angle, self.orders, self.amplitude, self.phase)


@dataclass(frozen=True)
class TrackingError:
    """Controller tracking error: a seeded band-limited multisine of absolute time,
    e(t) = sum_k a_k sin(2 pi f_k t + p_k), f_k uniform in (0, bandwidth], Rayleigh amplitudes
    scaled to the given RMS (rad). Peak |e| <= `peak` (= sum a_k). Typical < 5". Off by default.
    """

    rms: float = 0.0
    bandwidth: float = 1.0
    components: int = 16
    seed: int = 0

    def __post_init__(self) -> None:
        _store_bounded(self, "rms", 0.0, 1e-3, "rad")
        _store_bounded(self, "bandwidth", 1e-6, 1e4, "Hz")
        c = self.components
        if not isinstance(c, (int, np.integer)) or isinstance(c, bool) or not 1 <= c <= 1024:
            raise ValueError(f"TrackingError.components = {c!r} is outside [1, 1024]")
        object.__setattr__(self, "components", int(c))
        object.__setattr__(self, "seed", _seed("TrackingError.seed", self.seed))

    def _terms(self, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = np.random.default_rng([self.seed, axis, 1])
        freq = self.bandwidth * (1.0 - rng.random(self.components))  # (0, bandwidth]
        amp = rng.rayleigh(size=self.components)
        amp *= self.rms / math.sqrt(0.5 * float(np.sum(amp * amp)))
        return 2.0 * np.pi * freq, amp, rng.uniform(0.0, 2.0 * np.pi, self.components)

    def peak(self, axis: int = 0) -> float:
        """Upper bound of |e(t)| (rad) for the given axis index."""
        return float(np.sum(self._terms(axis)[1])) if self.rms > 0.0 else 0.0

    def signal(self, time: np.ndarray, axis: int = 0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """e, de/dt, d2e/dt2 at absolute times (s) for axis index 0/1/2 (own random stream)."""
        time = np.asarray(time, dtype=float)
        if self.rms == 0.0:
            z = np.zeros_like(time)
            return z, z, z
        w, a, p = self._terms(axis)
        arg = time[:, None] * w + p
        s, c = np.sin(arg), np.cos(arg)
        return s @ a, c @ (a * w), -(s @ (a * w * w))


@dataclass(frozen=True)
class RateStability:
    """Rate ripple within the turn and mean-rate error (section 5, "rate stability").

    True rate = command (1 + mean_error + sum_h r_h cos(n_h theta_c + p_h)): `ripple` r_h is
    relative (1e-6 = 1 ppm), orders n_h >= 1 integers, so the ripple averages out over one
    full turn; its angle error is (r_h / n_h) sin(n_h theta_c + p_h), present at rest too.
    `mean_error` (relative) scales the commanded angle (theta_c measured from 0): the paper's
    specification is |turn-average error| < 2e-6. Off by default.
    """

    orders: tuple[int, ...] = ()
    ripple: tuple[float, ...] = ()
    phase: tuple[float, ...] = ()
    mean_error: float = 0.0

    def __post_init__(self) -> None:
        _store_series(self, "ripple", 1, 1e-2)
        _store_bounded(self, "mean_error", -1e-3, 1e-3, "(relative)")

    @property
    def is_ideal(self) -> bool:
        """No ripple and no mean-rate error: the true rate is the command."""
        return self.mean_error == 0.0 and not any(self.ripple)

    def angle_error(self, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ripple angle error e(theta_c) = sum (r/n) sin(n theta_c + p) and its derivatives."""
        amp = tuple(r / n for r, n in zip(self.ripple, self.orders))
        return _harmonics(angle, self.orders, amp, self.phase)


@dataclass(frozen=True)
class AxisImperfections:
    """Error models of one axis (defaults: off)."""

    resolver: ResolverError = ResolverError()
    tracking: TrackingError = TrackingError()
    rate: RateStability = RateStability()


class Imperfections(PerGimbal[AxisImperfections]):
    """Error models of the three axes, columns outer, middle, inner (defaults: off)."""

    ideal = AxisImperfections

    @classmethod
    def typical(cls, seed: int = 0) -> Imperfections:
        """An illustrative set within the paper's figures: resolver 1" and 0.5" (1st, 2nd
        harmonic) + 0.2" noise, tracking 0.3" RMS up to 2 Hz, rate ripple 10, 5, 50 ppm at
        n = 1, 2, 16 (angle errors 2.1", 0.5", 0.6"): positioning error < 5", turn-average
        rate error < 2 ppm."""
        axes = []
        for k in range(3):
            axes.append(AxisImperfections(
                resolver=ResolverError((1, 2), (1.0 * ARCSEC, 0.5 * ARCSEC), (0.3 * k, 1.0),
                                       noise=0.2 * ARCSEC, seed=seed + k),
                tracking=TrackingError(rms=0.3 * ARCSEC, bandwidth=2.0, seed=seed + k),
                rate=RateStability((1, 2, 16), (1e-5, 5e-6, 5e-5), (0.0, 0.5, 1.0 + k))))
        return cls(*axes)


def _harmonics(angle: np.ndarray, orders: tuple[int, ...], amplitude: tuple[float, ...],
               phase: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sum a sin(n theta + p), its d/d theta and d2/d theta2, for angles (N,)."""
    angle = np.asarray(angle, dtype=float)
    if not orders or not any(amplitude):
        z = np.zeros_like(angle)
        return z, z, z
    n = np.array(orders, dtype=float)
    a = np.array(amplitude)
    arg = angle[:, None] * n + np.array(phase)
    s, c = np.sin(arg), np.cos(arg)
    return s @ a, c @ (a * n), -(s @ (a * n * n))


def _check_joints(joints: JointMotion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    arrays = []
    for name in ("position", "velocity", "acceleration"):
        arr = np.asarray(getattr(joints, name), dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(f"joints.{name} has shape {arr.shape}, expected (N, 3)")
        arrays.append(arr)
    if not arrays[0].shape == arrays[1].shape == arrays[2].shape:
        raise ValueError("joints.position, velocity and acceleration differ in shape")
    return arrays[0], arrays[1], arrays[2]


def true_motion(time: np.ndarray, ideal: JointMotion, imperfections: Imperfections
                ) -> JointMotion:
    """True joint motion from the ideal servo trajectory (commanded theta_c, rates, accel):

    theta = theta_c (1 + s) + e_r(theta_c) + e_t(t),
    theta_dot = theta_c_dot (1 + s + e_r') + e_t_dot,
    theta_ddot = theta_c_ddot (1 + s + e_r') + theta_c_dot^2 e_r'' + e_t_ddot,
    with s the mean-rate error, e_r the rate-ripple angle error, e_t the tracking error.
    `time` (N,) is absolute (s) so blocks of a stream give the same result as the whole.
    """
    pos, vel, acc = _check_joints(ideal)
    time = np.asarray(time, dtype=float)
    if time.shape != (len(pos),):
        raise ValueError(f"time has shape {time.shape}, expected ({len(pos)},)")
    out_p, out_v, out_a = pos.copy(), vel.copy(), acc.copy()
    for k, axis in enumerate(imperfections.axes):
        if axis.rate.is_ideal and axis.tracking.rms == 0.0:  # (not == RateStability(): 50 us)
            continue  # exact copy of the ideal axis
        th, th_d, th_dd = pos[:, k], vel[:, k], acc[:, k]
        e, de, dde = axis.rate.angle_error(th)
        s = axis.rate.mean_error
        et, det, ddet = axis.tracking.signal(time, k)
        out_p[:, k] = th * (1.0 + s) + e + et
        out_v[:, k] = th_d * (1.0 + s + de) + det
        out_a[:, k] = th_dd * (1.0 + s + de) + th_d * th_d * dde + ddet
    return JointMotion(out_p, out_v, out_a)


def _noise(seed: int, axis: int, start: int, n: int) -> np.ndarray:
    """Standard normal noise of samples start .. start+n-1; block-seeded by absolute index."""
    out = np.empty(n)
    first, last = start // _NOISE_BLOCK, (start + n - 1) // _NOISE_BLOCK if n else -1
    for b in range(first, last + 1):
        block = np.random.default_rng([seed, axis, 2, b]).standard_normal(_NOISE_BLOCK)
        lo = max(start, b * _NOISE_BLOCK)
        hi = min(start + n, (b + 1) * _NOISE_BLOCK)
        out[lo - start:hi - start] = block[lo - b * _NOISE_BLOCK:hi - b * _NOISE_BLOCK]
    return out


def measured_motion(true: JointMotion, imperfections: Imperfections, start_index: int = 0
                    ) -> JointMotion:
    """Joint states as the resolvers report them: theta_m = Q(theta + e(theta) + noise).

    Rates and accelerations are the noise-free derivatives of theta + e(theta)
    (theta_dot (1 + e'), theta_ddot (1 + e') + theta_dot^2 e''), i.e. what a resolver-derived
    rate shows apart from noise and quantisation. `start_index` is the absolute index of the
    first sample (noise is a function of it: chunk-invariant).
    """
    pos, vel, acc = _check_joints(true)
    if not isinstance(start_index, (int, np.integer)) or start_index < 0:
        raise ValueError(f"start_index = {start_index!r}: expected an integer >= 0")
    out_p, out_v, out_a = pos.copy(), vel.copy(), acc.copy()
    for k, axis in enumerate(imperfections.axes):
        res = axis.resolver
        if not any(res.amplitude) and res.noise == 0.0 and res.resolution == 0.0:
            continue  # exact copy of the true axis
        th, th_d, th_dd = pos[:, k], vel[:, k], acc[:, k]
        e, de, dde = res.harmonic(th)
        meas = th + e
        if res.noise > 0.0:
            meas = meas + res.noise * _noise(res.seed, k, int(start_index), len(th))
        if res.resolution > 0.0:
            meas = np.round(meas / res.resolution) * res.resolution
        out_p[:, k] = meas
        out_v[:, k] = th_d * (1.0 + de)
        out_a[:, k] = th_dd * (1.0 + de) + th_d * th_d * dde
    return JointMotion(out_p, out_v, out_a)


def _added(a: JointMotion, b: JointMotion) -> JointMotion:
    return JointMotion(a.position + b.position, a.velocity + b.velocity,
                       a.acceleration + b.acceleration)


def apply(time: np.ndarray, ideal: JointMotion, imperfections: Imperfections,
          start_index: int = 0, load: LoadResponse | None = None
          ) -> tuple[JointMotion, JointMotion]:
    """(true, measured) joint motion for an ideal servo trajectory: the turntable node feeds
    `true` to kinematics.uut_motion with the true lab and publishes `measured`.

    `load` (turntable_node.unbalance.Unbalance.response): the servo's angle error under the
    unbalance's torque is part of the axis' true angle the resolver measures; the structural
    twist between resolver and payload is added after the measurement (the resolver does not
    see it)."""
    true = true_motion(time, ideal, imperfections)
    if load is not None:
        true = _added(true, load.seen)
    measured = measured_motion(true, imperfections, start_index)
    return (true if load is None else _added(true, load.unseen)), measured


def turn_rate_error(time: np.ndarray, angle: np.ndarray, rate: float) -> np.ndarray:
    """Relative error of the average rate over every full turn window [t, t + 2 pi/|rate|]
    that fits in the record: (theta(t + T) - theta(t)) / (rate T) - 1 (linear interpolation
    of theta at t + T). The paper's rate-stability specification: |error| < 2e-6."""
    time = np.asarray(time, dtype=float)
    angle = np.asarray(angle, dtype=float)
    if rate == 0.0 or not math.isfinite(rate):
        raise ValueError(f"rate = {rate!r} rad/s: expected a finite non-zero commanded rate")
    period = 2.0 * np.pi / abs(rate)
    start = time[time + period <= time[-1] + 1e-12 * period]
    if start.size == 0:
        raise ValueError(f"record of {time[-1] - time[0]:.6g} s is shorter than one turn "
                         f"({period:.6g} s)")
    end_angle = np.interp(start + period, time, angle)
    return (end_angle - angle[: start.size]) / (rate * period) - 1.0
