"""The pure half of the calibration node: settle detection, pose averages against the
reference motion estimated from the measured joint states (eq (3)/(4), ideal table, surveyed
lab), streamed over the window (WindowMean), and the 12 + 12 least-squares estimate (+ 9
gyro g-sensitivity unknowns on request). No rclpy."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from labtwin.angles import wrap_angle
from labtwin.cdr import parse_imu, parse_joint_states
from labtwin.estimation import TriadEstimate, estimate_triad
from labtwin.kinematics import JointMotion, Lab, Mount, uut_motion
from labtwin.schedule import AXES, Step
from labtwin.topics import JOINT_NAMES


@dataclass
class SettleDetector:
    """'Settled' = every commanded axis within tolerance of its command for `hold` samples."""

    step: Step
    position_tol: float  # rad
    rate_tol: float  # rad/s
    hold: int
    run: int = 0

    def update(self, position: np.ndarray, velocity: np.ndarray) -> bool:
        """Feed one measured joint sample (outer, middle, inner); True once settled."""
        ok = True
        for axis, target in self.step.positions.items():
            i = AXES.index(axis)
            ok &= abs(float(wrap_angle(position[i] - target))) <= self.position_tol
            ok &= abs(velocity[i]) <= self.rate_tol
        if self.step.spin_axis is not None:
            spin = velocity[AXES.index(self.step.spin_axis)]
            ok &= abs(spin - self.step.spin_rate) <= self.rate_tol
        self.run = self.run + 1 if ok else 0
        return self.run >= self.hold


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


def reference_motion(stamps_ns: np.ndarray, js_stamps_ns: np.ndarray, js_position: np.ndarray,
                     js_velocity: np.ndarray, lab: Lab, mount: Mount
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Estimated UUT rate and specific force at the IMU stamps from measured joint states.

    Joint samples at the IMU's own stamps are used as they are (the twin's lockstep case);
    otherwise the unwrapped positions and the rates are interpolated linearly in time.
    Joint accelerations are the time derivative of the measured rates.
    """
    if len(js_stamps_ns) == len(stamps_ns) and np.array_equal(js_stamps_ns, stamps_ns):
        position, velocity = js_position, js_velocity
    else:
        t, tj = (stamps_ns - stamps_ns[0]) * 1e-9, (js_stamps_ns - stamps_ns[0]) * 1e-9
        unwrapped = np.unwrap(js_position, axis=0)
        position = np.stack([np.interp(t, tj, unwrapped[:, i]) for i in range(3)], -1)
        velocity = np.stack([np.interp(t, tj, js_velocity[:, i]) for i in range(3)], -1)
    t = (stamps_ns - stamps_ns[0]) * 1e-9
    acceleration = np.gradient(velocity, t, axis=0) if len(t) > 1 else np.zeros_like(velocity)
    return uut_motion(JointMotion(position, velocity, acceleration), lab, mount)


def pose_mean(step: Step, imu: tuple[np.ndarray, np.ndarray, np.ndarray],
              joints: tuple[np.ndarray, np.ndarray, np.ndarray], lab: Lab, mount: Mount
              ) -> PoseMean:
    """Average measured output and reference motion over one pose's window, all at once
    (the definition WindowMean streams; kept as the reference for its tests)."""
    stamps, omega, force = imu
    ref_omega, ref_force = reference_motion(stamps, *joints, lab, mount)
    return PoseMean(step.label, step.kind, len(stamps), int(stamps[0]), omega.mean(0),
                    force.mean(0), ref_omega.mean(0), ref_force.mean(0))


BLOCK = 4096  # samples parsed and folded at a time: memory per window is O(BLOCK), not O(N)
OVERLAP = 3  # rows each side of a block: gradient (1) + the interpolation's bracket (1) + 1


def _add(total: np.ndarray | None, rows: np.ndarray) -> np.ndarray:
    """Running column sums in the order np.sum(axis=0) of the whole window uses: numpy
    reduces an (N, 3) array along axis 0 row by row, so seeding the next block with the
    running total gives the one-shot sum bit for bit (tested)."""
    return rows.sum(0) if total is None else np.vstack([total[None], rows]).sum(0)


def gradient(f: np.ndarray, t: np.ndarray, uniform_dx: float | None) -> np.ndarray:
    """np.gradient(f, t, axis=0) (edge_order 1) with numpy's arithmetic, but the choice
    between its uniform-spacing formula (`uniform_dx`, the window's spacing) and the general
    one made by the caller: numpy picks it from the spacings of the array it is given, and a
    block's spacings may be uniform where the window's are not."""
    out = np.empty_like(f)
    dx = np.diff(t)
    if uniform_dx is not None:
        out[1:-1] = (f[2:] - f[:-2]) / (2.0 * uniform_dx)
        first = last = uniform_dx
    else:
        dx1, dx2 = dx[:-1, None], dx[1:, None]
        a = -(dx2) / (dx1 * (dx1 + dx2))
        b = (dx2 - dx1) / (dx1 * dx2)
        c = dx1 / (dx2 * (dx1 + dx2))
        out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
        first, last = dx[0], dx[-1]
    out[0] = (f[1] - f[0]) / first
    out[-1] = (f[-1] - f[-2]) / last
    return out


class WindowMean:
    """Streaming pose_mean: the samples of one window [0, n) of both streams (fed in index
    order, the sequencer checks that) are parsed and folded in blocks of BLOCK, so a 2-hour
    window holds a few blocks of raw messages instead of every message.

    Same arithmetic as pose_mean: per block [a, b) the reference motion is computed on the
    rows [a - OVERLAP, b + OVERLAP) clipped to the window, with the window's first IMU stamp
    as the time origin, then cut to [a, b). np.gradient's central difference at k uses only
    k - 1 and k + 1 and its one-sided ends only occur at the window's ends; its uniform-
    spacing shortcut is decided for the whole window (both variants are summed while the
    spacings seen so far are uniform); np.interp uses only the bracketing joint samples; the
    unwrapping of the joint positions carries its running correction from block to block;
    the sums are _add's. So the means equal pose_mean's bit for bit (tests/unit/
    test_schedules.py). One exception: whether the joint stamps equal the IMU stamps (use
    the samples as they are) or not (interpolate) is decided per block; a window mixing both
    (never the twin's: its streams share the sample stamps) can differ by rounding.
    """

    def __init__(self, step: Step, n: int, lab: Lab, mount: Mount, block: int = BLOCK) -> None:
        self.step, self.n, self.lab, self.mount = step, n, lab, mount
        self.block = max(block, 2 * OVERLAP)
        self.pending: dict[str, list[bytes]] = {"imu": [], "js": []}
        self.parsed = 0  # window samples parsed into the tail arrays (both streams)
        self.folded = 0  # window samples folded into the sums
        self.base = 0  # window index of the first row of the tail arrays
        self.tail: dict[str, np.ndarray] = {}
        self.sums: dict[str, np.ndarray | None] = dict.fromkeys(
            ("omega", "force", "ref_omega", "ref_force", "uniform_omega", "uniform_force"))
        self.origin = 0  # first IMU stamp (ns): the time origin of every block
        self.dx0: float | None = None  # the window's first spacing (s)
        self.uniform = True  # every spacing so far equals dx0
        self.unwrap_carry: tuple[np.ndarray, np.ndarray] | None = None

    def add(self, stream: str, raw: bytes) -> None:
        """Feed the next window sample of stream 'imu' or 'js'."""
        self.add_many(stream, (raw,))

    def add_many(self, stream: str, raws: Sequence[bytes]) -> None:
        """Feed the next window samples of one stream: the same blocks as one add() each (a
        block is parsed once both streams hold BLOCK pending, whatever the interleaving)."""
        self.pending[stream].extend(raws)
        pending = self.pending
        while len(pending["imu"]) >= self.block and len(pending["js"]) >= self.block:
            self._parse(self.block)
            self._fold(self.parsed - OVERLAP)

    def result(self) -> PoseMean:
        """The pose mean once all n samples of both streams were fed."""
        self._parse(min(len(v) for v in self.pending.values()))
        if self.parsed != self.n:
            raise ValueError(f"window of {self.n} samples got {self.parsed} of both streams")
        self._fold(self.n)
        s = self.sums
        pick = ("uniform_omega", "uniform_force") if self.uniform else ("ref_omega",
                                                                        "ref_force")
        return PoseMean(self.step.label, self.step.kind, self.n, self.origin,
                        s["omega"] / self.n, s["force"] / self.n, s[pick[0]] / self.n,
                        s[pick[1]] / self.n)

    def _parse(self, count: int) -> None:
        if count == 0:
            return
        imu = parse_imu(self.pending["imu"][:count])
        js = parse_joint_states(self.pending["js"][:count], JOINT_NAMES)
        for stream in self.pending:
            del self.pending[stream][:count]
        if self.parsed == 0:
            self.origin = int(imu[0][0])
        t = (imu[0] - self.origin) * 1e-9
        self._spacing(t)
        new = {"t": t, "imu_stamps": imu[0], "omega": imu[1], "force": imu[2],
               "js_stamps": js[0], "position": js[1], "unwrapped": self._unwrap(js[1]),
               "velocity": js[2]}
        self.tail = new if not self.tail else {
            k: np.concatenate([self.tail[k], v]) for k, v in new.items()}
        self.parsed += count

    def _spacing(self, t: np.ndarray) -> None:
        """Track whether the window's time spacings are all equal (np.gradient's test)."""
        joined = np.concatenate([self.tail["t"][-1:], t]) if self.tail else t
        dx = np.diff(joined)
        if len(dx) and self.dx0 is None:
            self.dx0 = float(dx[0])
        if len(dx):
            self.uniform = self.uniform and bool((dx == self.dx0).all())

    def _unwrap(self, position: np.ndarray) -> np.ndarray:
        """np.unwrap(position, axis=0) of the whole window, block by block: numpy's own
        steps, with the last raw position and the running correction carried over."""
        if self.unwrap_carry is None:
            joined, correction = position, np.zeros((0, 3))
        else:
            last, running = self.unwrap_carry
            joined, correction = np.vstack([last[None], position]), running[None]
        dd = np.diff(joined, axis=0)
        ddmod = np.mod(dd + np.pi, 2 * np.pi) - np.pi
        np.copyto(ddmod, np.pi, where=(ddmod == -np.pi) & (dd > 0))
        fix = ddmod - dd
        np.copyto(fix, 0, where=np.abs(dd) < np.pi)
        cumulative = np.cumsum(np.vstack([correction, fix]), axis=0)  # sequential: exact
        out = position.copy()
        if self.unwrap_carry is None:
            out[1:] = position[1:] + cumulative
            running = cumulative[-1] if len(cumulative) else np.zeros(3)
        else:
            out = position + cumulative[1:]
            running = cumulative[-1]
        self.unwrap_carry = (position[-1].copy(), running)
        return out

    def _fold(self, end: int) -> None:
        """Fold window samples [folded, end) into the sums; keep OVERLAP rows before it."""
        a, b = self.folded, min(end, self.n)
        if b <= a:
            return
        lo, hi = max(a - OVERLAP, self.base), min(b + OVERLAP, self.parsed)
        rows = {k: v[lo - self.base:hi - self.base] for k, v in self.tail.items()}
        cut = slice(a - lo, b - lo)
        parts = [("omega", rows["omega"]), ("force", rows["force"])]
        ref = self._reference(rows, None)
        parts += [("ref_omega", ref[0]), ("ref_force", ref[1])]
        if self.uniform:  # the window may still turn out uniformly spaced
            ref = self._reference(rows, self.dx0)
            parts += [("uniform_omega", ref[0]), ("uniform_force", ref[1])]
        for key, values in parts:
            self.sums[key] = _add(self.sums[key], values[cut])
        self.folded = b
        keep = max(b - OVERLAP, self.base)
        self.tail = {k: v[keep - self.base:] for k, v in self.tail.items()}
        self.base = keep

    def _reference(self, rows: dict[str, np.ndarray], uniform_dx: float | None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """reference_motion on `rows` (time origin: the window's first IMU stamp)."""
        stamps, t = rows["imu_stamps"], rows["t"]
        if np.array_equal(rows["js_stamps"], stamps):
            position, velocity = rows["position"], rows["velocity"]
        else:
            tj = (rows["js_stamps"] - self.origin) * 1e-9
            position = np.stack([np.interp(t, tj, rows["unwrapped"][:, i]) for i in range(3)],
                                -1)
            velocity = np.stack([np.interp(t, tj, rows["velocity"][:, i]) for i in range(3)],
                                -1)
        if self.n > 1:
            acceleration = gradient(velocity, t, uniform_dx)
        else:
            acceleration = np.zeros_like(velocity)
        return uut_motion(JointMotion(position, velocity, acceleration), self.lab, self.mount)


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


def triad_block(est: TriadEstimate) -> dict:
    block = {"bias": est.bias.tolist(), "scale_factor": est.scale_factor.tolist(),
             "misalignment": est.misalignment.tolist()}
    if est.g_sensitivity is not None:
        block["g_sensitivity"] = est.g_sensitivity.tolist()
    return block


def sigma_block(est: TriadEstimate) -> dict:
    block = {"bias": est.bias_sigma.tolist(), "scale_factor": est.scale_factor_sigma.tolist(),
             "misalignment": est.misalignment_sigma.tolist()}
    if est.g_sensitivity_sigma is not None:
        block["g_sensitivity"] = est.g_sensitivity_sigma.tolist()
    return block


def results_document(estimates: dict[str, TriadEstimate], poses: list[PoseMean]) -> dict:
    """results.yaml content of the calibration itself (the runner adds truth and error).
    Per pose: its residual (3, the sensor's unit) and `residual_rms` (RMS over the axes)."""
    doc: dict = {name: triad_block(est) for name, est in estimates.items()}
    doc["sigma"] = {name: sigma_block(est) for name, est in estimates.items()}
    residual = {}
    for name, est in estimates.items():
        kind = "rate" if name == "gyro" else "static"
        labels = [p.label for p in poses if p.kind == kind]
        residual.update({label: {f"{name}_residual": r.tolist(), "residual_rms": float(rms)}
                         for label, r, rms in zip(labels, est.residuals, est.residual_rms())})
    doc["poses"] = [{"label": p.label, "kind": p.kind, "samples": p.samples,
                     "start_time_s": p.start_ns * 1e-9, **residual.get(p.label, {})}
                    for p in poses]
    return doc
