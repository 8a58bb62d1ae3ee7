"""Sample index <-> sim-time stamp: sample k of a stream at rate_hz has time k / rate_hz.
One definition for every node, the recorder and the bag readers (pure, no rclpy)."""

from __future__ import annotations

import numpy as np


def sample_stamp_ns(index: np.ndarray | int, rate_hz: float) -> np.ndarray:
    """Sim time of sample k in ns, k / rate. Integer arithmetic for integer rates: wall-clock
    indices (~1e12) times 1e9 would lose nanoseconds in float64."""
    index = np.asarray(index, dtype=np.int64)
    if float(rate_hz).is_integer():
        rate = int(rate_hz)
        return (index // rate) * 1_000_000_000 + (index % rate) * 1_000_000_000 // rate
    return np.round(index.astype(np.float64) * (1e9 / rate_hz)).astype(np.int64)


def sample_index(stamp_ns: int, rate_hz: float) -> int:
    """The sample a stamp belongs to (nearest k with k / rate_hz = stamp)."""
    return round(stamp_ns * rate_hz / 1e9)


def sample_indices(stamps_ns: np.ndarray, rate_hz: float) -> np.ndarray:
    """sample_index of every stamp (the same float64 arithmetic; np.rint and round() both
    round half to even)."""
    return np.rint(np.asarray(stamps_ns, dtype=np.int64) * rate_hz / 1e9).astype(np.int64)
