"""Simplified deterministic IMU error model, eq (7)/(8) of the paper.

Sign convention (pinned by tests/unit/test_error_model.py): the errors act on the TRUE side,

    measured = bias + (I + S + M) @ true

with S = diag(scale_factor) and M the misalignment matrix (zero diagonal, M[i, j] couples the
true axis j into the measured axis i). eq (7) as printed omits the identity; without it the
left side would be the error, not the measurement. Calibration results are stated in this
convention.
"""

from __future__ import annotations

import numpy as np

from labtwin.rotations import rows_times


def error_matrix(scale_factor: np.ndarray, misalignment: np.ndarray) -> np.ndarray:
    """Return (I + S + M) for a triad; the misalignment's diagonal must be zero."""
    misalignment = np.asarray(misalignment, dtype=float).reshape(3, 3)
    if np.any(np.diag(misalignment) != 0.0):
        raise ValueError(f"misalignment diagonal must be zero, got {np.diag(misalignment)}")
    return np.eye(3) + np.diag(np.asarray(scale_factor, dtype=float)) + misalignment


def apply_simplified(
    true: np.ndarray, bias: np.ndarray, scale_factor: np.ndarray, misalignment: np.ndarray
) -> np.ndarray:
    """eq (7)/(8) without noise: measured = b + (I + S + M) @ true, for (N, 3) samples."""
    matrix = error_matrix(scale_factor, misalignment)
    return rows_times(np.asarray(true, dtype=float), matrix) + np.asarray(bias, dtype=float)
