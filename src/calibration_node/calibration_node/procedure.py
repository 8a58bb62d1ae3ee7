"""The pure half of the calibration node: pose averages against the
reference motion estimated from the measured joint states (eq (3)/(4), ideal table, surveyed
lab), streamed over the window (WindowMean), and the 12 + 12 least-squares estimate (+ 9
gyro g-sensitivity unknowns on request; + the table's 3 non-orthogonality angles with
`estimate_table_axes`, labtwin.table_axes). No rclpy."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from calibration_node.plan import lab_and_mount, pose_joints
from labtwin.estimation import TriadEstimate, UnderdeterminedError, estimate_triad
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.schedule import Step
from labtwin.table_axes import AxesEstimate, estimate_accel, estimate_with_axes
from labtwin.units import ARCSEC

PAIRS = ("outer-middle", "middle-inner", "inner-outer")  # order of the `table` block


@dataclass(frozen=True)
class PoseMean:
    label: str
    kind: str
    samples: int
    start_ns: int
    measured_rate: np.ndarray
    measured_force: np.ndarray
    reference_rate: np.ndarray
    reference_force: np.ndarray
    duration_s: float = 0.0
    retries: int = 0  # windows refused at this pose before this one was averaged
    lost_samples: Mapping[str, int] | None = None  # per stream, inside this window


def reference_motion(stamps_ns: np.ndarray, js_stamps_ns: np.ndarray, js_position: np.ndarray,
                     js_velocity: np.ndarray, lab: Lab, mount: Mount, origin_ns: int = 0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Estimated UUT rate and specific force at the IMU stamps from measured joint states:
    the unwrapped positions and the rates interpolated linearly in time, the joint
    accelerations the slope of the rates between the bracketing joint samples (a joint
    sample at an IMU stamp is used as it is)."""
    t = (np.asarray(stamps_ns) - origin_ns) * 1e-9
    tj = (np.asarray(js_stamps_ns) - origin_ns) * 1e-9
    unwrapped = np.unwrap(js_position, axis=0)
    return _reference(t, tj, unwrapped, js_velocity, lab, mount)


def _reference(t: np.ndarray, tj: np.ndarray, unwrapped: np.ndarray, velocity: np.ndarray,
               lab: Lab, mount: Mount) -> tuple[np.ndarray, np.ndarray]:
    position = np.stack([np.interp(t, tj, unwrapped[:, i]) for i in range(3)], -1)
    rate = np.stack([np.interp(t, tj, velocity[:, i]) for i in range(3)], -1)
    if len(tj) > 1:
        j = np.clip(np.searchsorted(tj, t, side="right") - 1, 0, len(tj) - 2)
        acceleration = (velocity[j + 1] - velocity[j]) / (tj[j + 1] - tj[j])[:, None]
    else:
        acceleration = np.zeros_like(rate)
    return uut_motion(JointMotion(position, rate, acceleration), lab, mount)


def interval_integrals(t: np.ndarray, f: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Integral over [lo, hi] of the piecewise-linear interpolant of samples (t, f), per
    interval between consecutive samples ((N - 1, k); the trapezoid rule, each interval
    clipped to [lo, hi] with the interpolated values at the cut): every sample is weighted
    by the time it stands for, whatever the spacing of the stamps."""
    t0, t1, f0, f1 = t[:-1], t[1:], f[:-1], f[1:]
    a, b = np.maximum(t0, lo), np.minimum(t1, hi)
    span = (t1 - t0)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        fa = np.where((a > t0)[:, None], f0 + (f1 - f0) * ((a - t0)[:, None] / span), f0)
        fb = np.where((b < t1)[:, None], f0 + (f1 - f0) * ((b - t0)[:, None] / span), f1)
    width = np.maximum(b - a, 0.0)[:, None]
    return np.where(width > 0.0, width * (fa + fb) * 0.5, 0.0)


def time_mean(t: np.ndarray, f: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Time-weighted mean over [lo, hi] (interval_integrals over the covered span)."""
    span = min(hi, t[-1]) - max(lo, t[0])
    return interval_integrals(t, f, lo, hi).sum(0) / span


def pose_mean(step: Step, imu: tuple[np.ndarray, np.ndarray, np.ndarray],
              joints: tuple[np.ndarray, np.ndarray, np.ndarray], lab: Lab, mount: Mount,
              start_ns: int, end_ns: float) -> PoseMean:
    """Time-weighted means of the measured output and of the reference motion over the window
    [start_ns, end_ns], all at once (the definition WindowMean streams; kept as the
    reference for its tests). The IMU samples run from the last one at or before the start
    to the first one at or after the end."""
    stamps, omega, force = imu
    ref_omega, ref_force = reference_motion(stamps, *joints, lab, mount, start_ns)
    t = (stamps - start_ns) * 1e-9
    hi = (end_ns - start_ns) * 1e-9
    means = [time_mean(t, v, 0.0, hi) for v in (omega, force, ref_omega, ref_force)]
    inside = int(np.count_nonzero((t >= -EDGE_S) & (t <= hi + EDGE_S)))
    return PoseMean(step.label, step.kind, inside, int(start_ns), *means,
                    duration_s=min(hi, t[-1]) - max(0.0, t[0]))


EDGE_S = 1e-6  # a sample this close to a window's end counts as in it (the end of a rate
# window is interpolated: rounding must not decide whether the twin's end sample is counted)
BLOCK = 4096  # IMU intervals folded at a time: memory per window is O(BLOCK), not O(N)


class WindowMean:
    """Streaming pose_mean over the window that starts at `start_ns`: joint and IMU samples
    are fed in stamp order (each stream on its own: any rates, any interleaving) and the
    IMU intervals are folded in chunks of `block` once the joint states cover them, so a
    2-hour window holds a few blocks instead of every sample.

    The chunks are counted from the window's first IMU sample and their sums added in
    order, so the result does not depend on how the two streams interleaved on arrival
    (paced == flat out bit for bit). Interval contributions and references are computed
    element by element with pose_mean's formulas (equal to it to rounding: tested).
    """

    def __init__(self, step: Step, start_ns: int, lab: Lab, mount: Mount,
                 block: int = BLOCK) -> None:
        self.step, self.origin, self.lab, self.mount = step, int(start_ns), lab, mount
        self.block = max(1, block)
        self.end: float | None = None  # s from the origin, once known
        self.joints: dict[str, np.ndarray] = {"t": np.zeros(0), "position": np.zeros((0, 3)),
                                              "velocity": np.zeros((0, 3))}
        self._unwrap_carry: tuple[np.ndarray, np.ndarray] | None = None
        self.imu: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # pending, unreferenced
        self._pending = 0
        self._last: tuple[float, np.ndarray] | None = None  # last folded IMU sample: t, values
        self.sums: np.ndarray | None = None  # (4, 3): omega, force, ref omega, ref force
        self.first_t: float | None = None
        self.last_t: float | None = None
        self.inside = 0  # IMU samples in the window (EDGE_S either side)

    def add_joints(self, stamps_ns: np.ndarray, position: np.ndarray, velocity: np.ndarray
                   ) -> None:
        t = (np.asarray(stamps_ns) - self.origin) * 1e-9
        j = self.joints
        self.joints = {"t": np.concatenate([j["t"], t]),
                       "position": np.vstack([j["position"], self._unwrap(position)]),
                       "velocity": np.vstack([j["velocity"], velocity])}

    def add_imu(self, stamps_ns: np.ndarray, omega: np.ndarray, force: np.ndarray) -> None:
        t = (np.asarray(stamps_ns) - self.origin) * 1e-9
        if self.first_t is None and len(t):
            self.first_t = float(t[0])
        if len(t):
            self.last_t = float(t[-1])
        self.imu.append((t, omega, force))
        self._pending += len(t)
        self._fold(final=False)

    def set_end(self, end_ns: float) -> None:
        self.end = (end_ns - self.origin) * 1e-9

    def result(self) -> PoseMean:
        """The pose mean once the IMU samples reach the end (set_end) and the joints cover
        them."""
        self._fold(final=True)
        lo, hi = max(0.0, self.first_t), min(self.end, self.last_t)
        span = hi - lo
        means = (self.sums / span).reshape(4, 3)
        return PoseMean(self.step.label, self.step.kind, self.inside, self.origin, *means,
                        duration_s=span)

    def _unwrap(self, position: np.ndarray) -> np.ndarray:
        """np.unwrap over every joint sample of the window, block by block (the last raw
        position and the running correction carried)."""
        if self._unwrap_carry is None:
            joined, correction = position, np.zeros((0, 3))
        else:
            last, running = self._unwrap_carry
            joined, correction = np.vstack([last[None], position]), running[None]
        dd = np.diff(joined, axis=0)
        ddmod = np.mod(dd + np.pi, 2 * np.pi) - np.pi
        np.copyto(ddmod, np.pi, where=(ddmod == -np.pi) & (dd > 0))
        fix = ddmod - dd
        np.copyto(fix, 0, where=np.abs(dd) < np.pi)
        cumulative = np.cumsum(np.vstack([correction, fix]), axis=0)  # sequential: exact
        if self._unwrap_carry is None:
            out = position.copy()
            out[1:] = position[1:] + cumulative
            running = cumulative[-1] if len(cumulative) else np.zeros(3)
        else:
            out = position + cumulative[1:]
            running = cumulative[-1]
        self._unwrap_carry = (position[-1].copy(), running)
        return out

    def _covered(self) -> float:
        return float(self.joints["t"][-1]) if len(self.joints["t"]) else -np.inf

    def _fold(self, final: bool) -> None:
        """Fold whole chunks of `block` IMU intervals once the joints cover them; at the end
        (final) the rest too, still chunk by chunk (the same partition in every run)."""
        while self._pending:
            n = self._chunk_size(self._pending)
            if n is None:
                if not final:
                    return
                n = self._pending
            elif not final and self._pending_t(n - 1) >= self._covered():  # a joint after it
                return
            self._fold_rows(n)

    def _pending_t(self, k: int) -> float:
        for t, _, _ in self.imu:
            if k < len(t):
                return float(t[k])
            k -= len(t)
        raise IndexError(k)

    def _chunk_size(self, available: int) -> int | None:
        """IMU samples that make the next chunk: `block` intervals (one more sample for the
        window's very first interval, which has no folded sample before it)."""
        need = self.block + (0 if self._last is not None else 1)
        return need if available >= need else None

    def _fold_rows(self, n: int) -> None:
        t = np.concatenate([c[0] for c in self.imu])
        omega = np.vstack([c[1] for c in self.imu])
        force = np.vstack([c[2] for c in self.imu])
        rows_t, rest_t = t[:n], t[n:]
        j = self.joints
        ref = _reference(rows_t, j["t"], j["position"], j["velocity"], self.lab, self.mount)
        values = np.concatenate([omega[:n], force[:n], ref[0], ref[1]], axis=1)
        if self._last is not None:
            rows_t = np.concatenate([[self._last[0]], rows_t])
            values = np.vstack([self._last[1][None], values])
        hi = self.end if self.end is not None else np.inf
        if len(rows_t) > 1:
            part = interval_integrals(rows_t, values, 0.0, hi).sum(0)
            self.sums = part if self.sums is None else self.sums + part
        self.inside += int(np.count_nonzero((t[:n] >= -EDGE_S) & (t[:n] <= hi + EDGE_S)))
        self._last = (float(rows_t[-1]), values[-1].copy())
        self.imu = [(rest_t, omega[n:], force[n:])] if len(rest_t) else []
        self._pending = len(rest_t)
        keep = max(0, int(np.searchsorted(j["t"], self._last[0], side="right")) - 1)
        self.joints = {k: v[keep:] for k, v in j.items()}


def estimate(poses: list[PoseMean], g_sensitivity: bool = False) -> dict[str, TriadEstimate]:
    """Gyro from the rate poses (12 unknowns, 21 with the g-sensitivity against the
    reference specific force), accelerometer from the static poses (12 unknowns)."""
    out = {}
    rate = [p for p in poses if p.kind == "rate"]
    static = [p for p in poses if p.kind == "static"]
    if rate:
        force = [p.reference_force for p in rate] if g_sensitivity else None
        out["gyro"] = estimate_triad([p.measured_rate for p in rate],
                                     [p.reference_rate for p in rate], "gyro", force)
    if static:
        out["accel"] = estimate_triad([p.measured_force for p in static],
                                      [p.reference_force for p in static], "accelerometer")
    return out


def estimate_available(poses: list[PoseMean], warnings: list[str],
                       g_sensitivity: bool = False) -> dict[str, TriadEstimate]:
    """estimate() per sensor, so a run that lost the static poses still gives the gyro (a
    warning names what is missing); UnderdeterminedError if neither can be estimated."""
    out, reasons = {}, []
    for kind in ("rate", "static"):
        subset = [p for p in poses if p.kind == kind]
        try:
            out.update(estimate(subset, g_sensitivity))
        except UnderdeterminedError as exc:
            reasons.append(str(exc))
    if not out:
        raise UnderdeterminedError("; ".join(reasons or ["no pose was averaged"]))
    warnings.extend(reasons)
    return out


def estimate_with_table_axes(poses: list[PoseMean], steps: list[Step], lab: Lab, mount: Mount,
                             warnings: list[str], g_sensitivity: bool = False
                             ) -> tuple[dict[str, TriadEstimate], AxesEstimate | None]:
    """The gyro with the table's three non-orthogonality angles from the rate poses, the
    accelerometer against its reference corrected at those angles (labtwin.table_axes;
    each pose's nominal joint motion from its step). Without rate poses that determine the
    angles: estimate_available and a warning (None for the angles)."""
    joints = {s.label: pose_joints(s) for s in steps}
    rate = [p for p in poses if p.kind == "rate"]
    static = [p for p in poses if p.kind == "static"]
    try:
        if not rate:
            raise UnderdeterminedError("gyro with the table's axes: no rate pose averaged")
        axes = estimate_with_axes(
            [p.measured_rate for p in rate], [p.reference_rate for p in rate],
            [joints[p.label] for p in rate], lab, mount,
            rate_force=[p.reference_force for p in rate] if g_sensitivity else None)
    except UnderdeterminedError as exc:
        warnings.append(f"{exc}: the table's axes are not estimated")
        return estimate_available(poses, warnings, g_sensitivity), None
    out = {"gyro": axes.gyro}
    if static:
        try:
            out["accel"] = estimate_accel([p.measured_force for p in static],
                                          [p.reference_force for p in static],
                                          [joints[p.label] for p in static], lab, mount,
                                          axes.non_orthogonality, axes.non_orthogonality_cov)
        except UnderdeterminedError as exc:
            warnings.append(str(exc))
    return out, axes


def table_block(axes: AxesEstimate) -> dict:
    """results.yaml `table`: the estimated non-orthogonality and its 1-sigma (arcsec)."""
    return {"non_orthogonality_arcsec": (axes.non_orthogonality / ARCSEC).tolist(),
            "non_orthogonality_sigma_arcsec": (axes.non_orthogonality_sigma / ARCSEC).tolist(),
            "pairs": list(PAIRS)}


def estimate_from_params(poses: list[PoseMean], warnings: list[str], p: Mapping,
                         steps: list[Step]) -> tuple[dict[str, TriadEstimate], dict | None]:
    """The node's and the replay's estimate: estimate_available, or with
    `estimate_table_axes` estimate_with_table_axes; (estimates, `table` block or None)."""
    if not p.get("estimate_table_axes", False):
        return estimate_available(poses, warnings, p["estimate_g_sensitivity"]), None
    lab, mount = lab_and_mount(p)
    estimates, axes = estimate_with_table_axes(poses, steps, lab, mount, warnings,
                                               p["estimate_g_sensitivity"])
    return estimates, None if axes is None else table_block(axes)
