"""Passive rotation matrices and rotation vectors: the algebra of the frames of the paper's
Figure 8 (l, t0, t3, t2, t1, b) that eq (3)/(4) chains together (labtwin.kinematics).

Every matrix is passive (it transforms vector components): rot_z(g) = Rz(g)^T of the active
rotation. Also here: the small-angle bound of the parameters given as small rotation angles
and its check, and the batch-size-invariant matrix-times-rows product `rows_times`.
"""

from __future__ import annotations

import numpy as np

SMALL_ANGLE_LIMIT = 0.01  # rad (~34'): bound for parameters documented as small angles


def _axis_rotation(angle: np.ndarray, i: int) -> np.ndarray:
    """Passive rotation about axis i by `angle`: cos on the diagonal, +sin above it in the
    cyclic order (x -> y -> z), exactly the entries of the stacked form."""
    c, s = np.cos(angle), np.sin(angle)
    j, k = (i + 1) % 3, (i + 2) % 3
    out = np.zeros(np.shape(c) + (3, 3), dtype=np.result_type(c))
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = s
    out[..., k, j] = -s
    return out


def rot_x(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about x by `angle` (rad): shape (..., 3, 3)."""
    return _axis_rotation(angle, 0)


def rot_y(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about y by `angle` (rad): shape (..., 3, 3)."""
    return _axis_rotation(angle, 1)


def rot_z(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about z by `angle` (rad): shape (..., 3, 3)."""
    return _axis_rotation(angle, 2)



def rot_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Passive rotation b <- t1 from Tait-Bryan z-y-x angles (rad) of the UUT mount."""
    cy, sy, cp, sp, cr, sr = (np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch),
                              np.cos(roll), np.sin(roll))
    active = np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
    return active.T


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v x] of (..., 3) vectors: shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1),
                     np.stack([-y, x, o], -1)], -2)


def rot_vec(phi: np.ndarray) -> np.ndarray:
    """Passive matrix of a frame rotated by the rotation vector `phi` (rad, (..., 3)).

    Rodrigues: R = exp(-[phi x]) = cos(t) I - sinc(t) [phi x] + (1 - cos t)/t^2 phi phi^T with
    t = |phi| and (1 - cos t)/t^2 = sinc^2(t/2)/2 (no cancellation for tiny angles). For
    phi = [0, 0, a] it equals rot_z(a); a zero vector gives the identity exactly.
    """
    phi = np.asarray(phi, dtype=float)
    t = np.linalg.norm(phi, axis=-1)
    a = np.sinc(t / np.pi)[..., None, None]
    b = (0.5 * np.sinc(t / (2.0 * np.pi)) ** 2)[..., None, None]
    eye = np.cos(t)[..., None, None] * np.eye(3)
    return eye - a * skew(phi) + b * (phi[..., :, None] * phi[..., None, :])


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """Inverse of `rot_vec` for a passive matrix (3, 3): rotation vector (rad), |phi| < pi."""
    r = np.asarray(r, dtype=float)
    v = 0.5 * np.array([r[1, 2] - r[2, 1], r[2, 0] - r[0, 2], r[0, 1] - r[1, 0]])
    s = np.linalg.norm(v)
    t = np.arctan2(s, 0.5 * (np.trace(r) - 1.0))
    return v / np.sinc(t / np.pi)



def small_angles(name: str, value: object, size: int, limit: float = SMALL_ANGLE_LIMIT
                 ) -> tuple[float, ...]:
    """Validate a tuple of `size` finite angles with |angle| <= limit (rad)."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"{name} = {value!r}: expected {size} angles in rad")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > limit):
        raise ValueError(f"{name} = {value!r} rad is outside [-{limit}, {limit}] rad "
                         "(small angles in radians; 1 arcsec = 4.848e-6 rad)")
    return tuple(float(x) for x in arr)


def rows_times(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """m @ v_k for every row v_k of (N, 3) v, elementwise: a BLAS product (v @ m.T) rounds
    differently for different N, and the twin's results must not depend on batch sizes."""
    return v[:, 0, None] * m[:, 0] + v[:, 1, None] * m[:, 1] + v[:, 2, None] * m[:, 2]
