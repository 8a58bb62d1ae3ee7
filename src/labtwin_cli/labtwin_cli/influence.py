"""The error-influence study of the paper's section 7 and Figure 11 (issue 7).

The influence of a lab error on a calibration = the calibration from the motion *estimated*
from the measured joint states (what the calibration node did) minus the calibration from
the *true* motion (paper section 7). The twin knows both: the true-motion calibration here
averages the recorded /imu/data and the recorded truth /uut/true_motion over exactly the
windows the calibration node averaged (its `poses`: start time and span) with its time
weights (the trapezoid rule) and solves
the same least squares (labtwin.estimation.estimate_triad). With the sensor's noise off, an
ideal lab gives an influence of zero (to rounding).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from labtwin.bag_source import BagSource, iter_batches
from labtwin.cdr import parse_imu
from labtwin.estimation import BLOCKS, estimate_triad
from labtwin.topics import IMU_DATA, TRUE_UUT_MOTION
from labtwin.units import ARCSEC_PER_RAD, DEG_H_PER_RAD_S, PPM, UG

# Display units per sensor and block: (factor from SI, unit).
UNITS = {("gyro", "bias"): (DEG_H_PER_RAD_S, "deg/h"),
         ("accel", "bias"): (1.0 / UG, "ug"),
         ("gyro", "scale_factor"): (1.0 / PPM, "ppm"),
         ("accel", "scale_factor"): (1.0 / PPM, "ppm"),
         ("gyro", "misalignment"): (ARCSEC_PER_RAD, "arcsec"),
         ("accel", "misalignment"): (ARCSEC_PER_RAD, "arcsec")}
# Typical navigation-grade calibration requirements (ASSUMED, the reference lines of the
# figure): gyro bias 0.003 deg/h, scale factor 1 ppm, misalignment 1 arcsec; accel bias 10 ug.
NAV_GRADE = {("gyro", "bias"): 0.003, ("accel", "bias"): 10.0,
             ("gyro", "scale_factor"): 1.0, ("accel", "scale_factor"): 1.0,
             ("gyro", "misalignment"): 1.0, ("accel", "misalignment"): 1.0}


class InfluenceError(RuntimeError):
    """The run's bag or results cannot give a true-motion calibration."""


def _windows(results: dict) -> list[tuple[str, int, int]]:
    """(kind, first index, last index) of every averaged pose of a results document (the
    twin's grid: its start time and the span it averaged)."""
    rate = results["run"]["sample_rate_hz"]
    return [(p["kind"], round(p["start_time_s"] * rate),
             round((p["start_time_s"] + p["duration_s"]) * rate)) for p in results["poses"]]


def _trapezoid_weights(index: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """The calibration's time weights on the twin's uniform grid (procedure.time_mean over
    [lo, hi]): 1 per sample, 1/2 for the two end samples."""
    return np.where((index == lo) | (index == hi), 0.5, 1.0)


def _true_means(source: BagSource, windows: list[tuple[str, int, int]]) -> list[np.ndarray]:
    """Mean true angular rate (rate poses) or specific force (static poses) per window."""
    sums = [np.zeros(3) for _ in windows]
    counts = [0] * len(windows)
    for first, _, channels in iter_batches(source, TRUE_UUT_MOTION):
        last = first + len(channels["angular_rate"]) - 1
        for w, (kind, lo, hi) in enumerate(windows):
            if hi < first or lo > last:
                continue
            channel = "angular_rate" if kind == "rate" else "specific_force"
            part = channels[channel][max(lo, first) - first:min(hi, last) - first + 1]
            weights = _trapezoid_weights(np.arange(max(lo, first), min(hi, last) + 1), lo, hi)
            sums[w] += (part * weights[:, None]).sum(0)
            counts[w] += weights.sum()
    return [s / c if c else s * np.nan for s, c in zip(sums, counts)]


def _measured_means(source: BagSource, windows: list[tuple[str, int, int]],
                    rate_hz: float) -> list[np.ndarray]:
    """Mean IMU output per window (gyro for rate poses, accelerometer for static poses)."""
    raws: list[list[bytes]] = [[] for _ in windows]
    for batch in source.batches([IMU_DATA]):
        index = batch.sample_indices(rate_hz)
        for w, (_, lo, hi) in enumerate(windows):
            raws[w] += batch.raws(np.flatnonzero((index >= lo) & (index <= hi)))
    means = []
    for (kind, lo, hi), window in zip(windows, raws):
        if len(window) != hi - lo + 1:
            raise InfluenceError(f"/imu/data has {len(window)} of {hi - lo + 1} samples in the "
                                 f"window [{lo}, {hi}]: the bag does not hold the run's poses")
        _, omega, force = parse_imu(window)
        weights = _trapezoid_weights(np.arange(lo, hi + 1), lo, hi)
        means.append(((omega if kind == "rate" else force) * weights[:, None]).sum(0)
                     / weights.sum())
    return means


def true_motion_calibration(bag_dir: Path, results: dict) -> dict:
    """gyro / accel estimates (bias, scale_factor, misalignment) from the true motion."""
    windows = _windows(results)
    source = BagSource(bag_dir)
    try:
        truth = _true_means(source, windows)
        measured = _measured_means(source, windows, results["run"]["sample_rate_hz"])
    finally:
        source.close()
    out = {}
    for sensor, kind, name in (("gyro", "rate", "gyro"), ("accel", "static", "accelerometer")):
        picks = [i for i, (k, _, _) in enumerate(windows) if k == kind]
        if sensor in results and picks:
            est = estimate_triad([measured[i] for i in picks], [truth[i] for i in picks], name)
            out[sensor] = {"bias": est.bias.tolist(), "scale_factor": est.scale_factor.tolist(),
                           "misalignment": est.misalignment.tolist()}
    return out


def influence_block(results: dict, from_truth: dict) -> dict:
    """estimate (estimated motion) minus estimate (true motion), same shape as `error`."""
    return {sensor: {b: (np.array(results[sensor][b]) - np.array(from_truth[sensor][b])
                         ).tolist() for b in BLOCKS} for sensor in from_truth}


def peaks(influence: dict) -> dict[tuple[str, str], float]:
    """max |influence| per sensor and block, in display units (UNITS)."""
    out = {}
    for sensor, blocks in influence.items():
        for block in BLOCKS:
            factor, _ = UNITS[(sensor, block)]
            out[(sensor, block)] = float(np.abs(blocks[block]).max() * factor)
    return out
