"""Applying a calibration: the inverse of eq (7)/(8) (pure, no rclpy).

A results.yaml states the errors on the true side (README "results.yaml", imu_node.error_model,
labtwin.estimation):
    measured = b + (I + S + M) true [+ A f]
with S = diag(scale_factor), M the misalignment (zero diagonal) and, for a gyro calibrated with
`estimate_g_sensitivity`, A the g-sensitivity acting on the true specific force f. The corrected
output is the estimate of `true` this model gives:
    corrected = (I + S + M)^-1 (measured - b [- A f_c])
with f_c the corrected accelerometer output (the best estimate of f there is). This is the role
of imu_calib's apply_calib node (D. Koch, github.com/dpkoch/imu_calib), in labtwin's convention.

`residual_errors` says in closed form what a correction leaves of known (injected) errors: the
composition of the true model and the applied inverse, in the same blocks as results.yaml.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from labtwin.estimation import SENSORS
from labtwin.params import ParameterError, load_yaml
from labtwin.rotations import rows_times

CONDITION_LIMIT = 1e6  # (I + S + M) worse conditioned than this cannot be a calibration


class CorrectionError(ValueError):
    """A results document that gives no correction (one line naming the key)."""


@dataclass(frozen=True)
class TriadCorrection:
    """One triad's inverse model: bias b, (I + S + M)^-1, optionally the gyro g-sensitivity."""

    bias: np.ndarray
    inverse: np.ndarray
    g_sensitivity: np.ndarray | None = None

    def apply(self, measured: np.ndarray, force: np.ndarray | None = None) -> np.ndarray:
        """(I + S + M)^-1 (measured - b [- A force]) for (N, 3) or (3,) samples; row by row
        elementwise (rotations.rows_times), so a result never depends on the batch size."""
        x = np.asarray(measured, dtype=float)
        rows = np.atleast_2d(x) - self.bias
        if self.g_sensitivity is not None and force is not None:
            rows = rows - rows_times(np.atleast_2d(np.asarray(force, dtype=float)),
                                     self.g_sensitivity)
        out = rows_times(rows, self.inverse)
        return out.reshape(x.shape)


@dataclass(frozen=True)
class ImuCorrection:
    """The correction of both triads; a triad the results do not calibrate passes unchanged."""

    gyro: TriadCorrection | None
    accel: TriadCorrection | None

    def apply(self, omega: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corrected (angular rate, specific force): the accelerometer first, since the gyro's
        g-sensitivity acts on the true specific force."""
        f = np.asarray(force, dtype=float) if self.accel is None else self.accel.apply(force)
        w = np.asarray(omega, dtype=float) if self.gyro is None else self.gyro.apply(omega, f)
        return w, f


def _array(block: Mapping[str, Any], where: str, key: str, shape: tuple[int, ...]) -> np.ndarray:
    if key not in block:
        raise CorrectionError(f"{where} has no '{key}': expected {_shape_text(shape)}")
    try:
        value = np.asarray(block[key], dtype=float)
    except (TypeError, ValueError):
        raise CorrectionError(f"{where}.{key} = {block[key]!r}: expected "
                              f"{_shape_text(shape)}") from None
    if value.size == int(np.prod(shape)) and value.ndim <= 2:
        value = value.reshape(shape)  # 3x3 as nested lists or 9 values row-major
    if value.shape != shape or not np.all(np.isfinite(value)):
        raise CorrectionError(f"{where}.{key} = {block[key]!r}: expected {_shape_text(shape)}")
    return value


def _shape_text(shape: tuple[int, ...]) -> str:
    return ("3 finite numbers" if shape == (3,)
            else "a 3x3 matrix of finite numbers (nested or 9 values row-major)")


def error_matrix(block: Mapping[str, Any], where: str) -> np.ndarray:
    """I + S + M of a results block (scale_factor 3, misalignment 3x3 with zero diagonal)."""
    scale = _array(block, where, "scale_factor", (3,))
    mis = _array(block, where, "misalignment", (3, 3))
    if np.any(np.diag(mis) != 0.0):
        raise CorrectionError(f"{where}.misalignment has diagonal {np.diag(mis).tolist()}: "
                              "expected zeros (scale-factor errors are in scale_factor)")
    return np.eye(3) + np.diag(scale) + mis


def triad_correction(block: Mapping[str, Any], where: str) -> TriadCorrection:
    """The inverse model of one results block; CorrectionError for a singular matrix."""
    matrix = error_matrix(block, where)
    if not np.isfinite(np.linalg.cond(matrix)) or np.linalg.cond(matrix) > CONDITION_LIMIT:
        raise CorrectionError(f"{where}: I + S + M = {matrix.tolist()} is singular: expected "
                              "scale factors and misalignments well below 1")
    g_sens = (_array(block, where, "g_sensitivity", (3, 3)) if "g_sensitivity" in block
              else None)
    return TriadCorrection(_array(block, where, "bias", (3,)), np.linalg.inv(matrix), g_sens)


def from_results(doc: Mapping[str, Any], where: str = "results") -> ImuCorrection:
    """The correction a results.yaml document states (its `gyro` and / or `accel` blocks)."""
    if not isinstance(doc, Mapping) or not any(isinstance(doc.get(s), Mapping)
                                               for s in SENSORS):
        raise CorrectionError(f"{where} has no 'gyro' or 'accel' block: expected a results.yaml "
                              "of labtwin run / labtwin calibrate")
    triads = {s: triad_correction(doc[s], f"{where}: {s}") if isinstance(doc.get(s), Mapping)
              else None for s in SENSORS}
    if triads["accel"] is not None and triads["accel"].g_sensitivity is not None:
        raise CorrectionError(f"{where}: accel.g_sensitivity: expected the g-sensitivity on "
                              "the gyro only")
    return ImuCorrection(**triads)


def load_results(path: str | Path) -> ImuCorrection:
    """from_results of a results.yaml file; CorrectionError naming the file if it is none."""
    path = Path(path)
    if not path.is_file():
        raise CorrectionError(f"results file {path} does not exist: expected a results.yaml")
    try:
        doc = load_yaml(path, "results file")  # bounded, UTF-8, one line
    except ParameterError as exc:
        raise CorrectionError(str(exc)) from None
    return from_results(doc, str(path))


def _blocks(matrix: np.ndarray, bias: np.ndarray) -> dict[str, list]:
    """A results block (bias, scale_factor, misalignment) of measured = b + matrix true."""
    return {"bias": bias.tolist(), "scale_factor": (np.diag(matrix) - 1.0).tolist(),
            "misalignment": np.where(np.eye(3, dtype=bool), 0.0, matrix).tolist()}


def residual_errors(truth: Mapping[str, Any], applied: ImuCorrection) -> dict[str, dict]:
    """The errors the correction leaves of the true ones, in results.yaml blocks: with the
    true accel f_m = b_a + K_a f and f_c = P f + p (P = Ka_E^-1 K_a, p = Ka_E^-1 (b_a - b_aE)),
    the corrected gyro is Kg_E^-1 K_g w + Kg_E^-1 (b_g - b_gE - A_E p) + Kg_E^-1 (A - A_E P) f.
    The g-sensitivity residual only where the truth states A (else unknown)."""
    true = {s: (np.asarray(truth[s]["bias"], dtype=float), error_matrix(truth[s], f"truth {s}"))
            for s in SENSORS}
    bias_a, matrix_a = true["accel"]
    if applied.accel is not None:
        bias_a = applied.accel.inverse @ (bias_a - applied.accel.bias)
        matrix_a = applied.accel.inverse @ matrix_a
    bias_g, matrix_g = true["gyro"]
    a_true = (_array(truth["gyro"], "truth gyro", "g_sensitivity", (3, 3))
              if "g_sensitivity" in truth["gyro"] else None)
    a_res = a_true
    if applied.gyro is not None:
        a_applied = (applied.gyro.g_sensitivity if applied.gyro.g_sensitivity is not None
                     else np.zeros((3, 3)))
        bias_g = applied.gyro.inverse @ (bias_g - applied.gyro.bias - a_applied @ bias_a)
        matrix_g = applied.gyro.inverse @ matrix_g
        if a_true is not None:
            a_res = applied.gyro.inverse @ (a_true - a_applied @ matrix_a)
    out = {"gyro": _blocks(matrix_g, bias_g), "accel": _blocks(matrix_a, bias_a)}
    if a_res is not None:
        out["gyro"]["g_sensitivity"] = a_res.tolist()
    return out
