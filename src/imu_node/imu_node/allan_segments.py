"""Which samples of an IMU recording (labtwin.imu_recording.Recording) an Allan deviation may
use: the static segments of /joint_states, stamp spans as IMU index ranges, the joint motion
inside a span, and whether the gyro itself shows motion. The segments are pooled by
imu_node.allan.pooled_adev (no second difference across a move).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from labtwin.imu_recording import MIN_SAMPLES, Recording
from labtwin.topics import IMU_DATA
from labtwin.units import DEG

STATIC_LIMIT = 0.1 * DEG  # rad/s: 1 s means varying more than this = moving


def static_segments(stamps_ns: ArrayLike, velocity: ArrayLike, rate_tol: float,
                    settle_s: float, gap_factor: float = 10.0) -> list[tuple[int, int]]:
    """(start_ns, end_ns) of every stretch where all joints are at rest, |velocity| <=
    rate_tol (rad/s), from the first rest sample + settle_s to the last rest sample.

    Only changes of the rate disturb an Allan deviation, so rest is judged on the joint
    velocities alone. A joint-state gap over gap_factor median periods ends a stretch (the
    table's motion in it is unknown). Stretches shorter than the settle margin are dropped.
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if stamps.size == 0:
        return []
    rest = np.all(np.abs(np.asarray(velocity, dtype=float)) <= rate_tol, axis=1)
    steps = np.diff(stamps)
    period = float(np.median(steps)) if steps.size else 0.0
    breaks = np.flatnonzero(steps > gap_factor * period) + 1 if period > 0 else np.array([])
    rest_runs = []
    for piece in np.split(np.arange(stamps.size), breaks.astype(int)):
        flags = np.concatenate([[False], rest[piece], [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(flags))
        rest_runs += [(piece[a], piece[b - 1]) for a, b in zip(edges[::2], edges[1::2])]
    settle_ns = int(round(settle_s * 1e9))
    return [(int(stamps[a]) + settle_ns, int(stamps[b])) for a, b in rest_runs
            if int(stamps[b]) - int(stamps[a]) > settle_ns]


def index_slices(rec: Recording, spans_ns: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """IMU index ranges [lo, hi) of stamp spans [start, end]."""
    lo = np.searchsorted(rec.stamps, [a for a, _ in spans_ns], side="left")
    hi = np.searchsorted(rec.stamps, [b for _, b in spans_ns], side="right")
    return [(int(a), int(b)) for a, b in zip(lo, hi)]


def usable_slices(rec: Recording, spans_ns: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The IMU index ranges of stamp spans that hold at least MIN_SAMPLES samples."""
    return [s for s in index_slices(rec, spans_ns) if s[1] - s[0] >= MIN_SAMPLES]


def static_slices(rec: Recording, rate_tol: float, settle_s: float) -> list[tuple[int, int]]:
    """IMU index ranges (each of at least MIN_SAMPLES) of the recording's static segments:
    joints within rate_tol (rad/s), settle_s after they came to rest (static_segments)."""
    return usable_slices(rec, static_segments(rec.joint_stamps, rec.joint_velocity, rate_tol,
                                              settle_s))


def joint_motion(rec: Recording, start_ns: int, end_ns: int) -> float:
    """Largest |joint velocity| (rad/s) inside a span, 0 without joint states."""
    if rec.joint_stamps is None:
        return 0.0
    inside = (rec.joint_stamps >= start_ns) & (rec.joint_stamps <= end_ns)
    return float(np.max(np.abs(rec.joint_velocity[inside]), initial=0.0))


def span_info(rec: Recording, piece: tuple[int, int]) -> dict[str, float]:
    """start_s, end_s (from the recording's origin_ns) and samples of an IMU index range."""
    lo, hi = piece
    return {"start_s": (int(rec.stamps[lo]) - rec.origin_ns) * 1e-9,
            "end_s": (int(rec.stamps[hi - 1]) - rec.origin_ns) * 1e-9, "samples": hi - lo}


def static_warning(gyro: np.ndarray, rate_hz: float) -> str | None:
    """A warning when 1 s means of the gyro vary by more than STATIC_LIMIT (not static)."""
    m = max(1, int(round(rate_hz)))
    blocks = len(gyro) // m
    if blocks < 2:
        return None
    means = gyro[: blocks * m].reshape(blocks, m, 3).mean(axis=1)
    spread = float(np.max(np.ptp(means, axis=0)))
    if spread <= STATIC_LIMIT:
        return None
    return (f"warning: {IMU_DATA} is not static (1 s mean rates vary by {spread / DEG:.3g}"
            " deg/s); the Allan deviation includes the motion")
