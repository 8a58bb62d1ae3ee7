"""Sample index <-> sim-time stamp: sample k of a stream at rate_hz has time k / rate_hz.
One definition for every node, the recorder and the bag readers (pure, no rclpy)."""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

from labtwin.results_schema import lost_samples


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


class IndexCount:
    """Samples of a stream and how many are lost: the indices missing between its lowest
    and highest one plus the arrivals of an index already seen (results.yaml's
    `run.lost_samples` of the twin's bag, labtwin.results_schema). Exact in any arrival
    order (a late sample fills its hole, it is neither missing nor a repeat) and streaming:
    it keeps the holes, not the indices, so an in-order stream costs O(1) per batch."""

    def __init__(self) -> None:
        self.samples = 0
        self.repeats = 0
        self._lo: int | None = None
        self._hi = 0
        self._holes: list[tuple[int, int]] = []  # disjoint (first, last), ascending

    @property
    def missing(self) -> int:
        return sum(last - first + 1 for first, last in self._holes)

    @property
    def lost(self) -> int:
        """results.yaml `run.lost_samples`: the bag is counted whole, so none is late."""
        return lost_samples(self.missing, self.repeats, late=0)

    def add(self, index: int) -> None:
        self.add_run(index, index)

    def add_many(self, indices: np.ndarray) -> None:
        """add() of each index in order, by runs of consecutive ones."""
        if not len(indices):
            return
        breaks = (np.flatnonzero(np.diff(indices) != 1) + 1).tolist()
        for start, end in zip([0, *breaks], [*breaks, len(indices)]):
            self.add_run(int(indices[start]), int(indices[end - 1]))

    def add_run(self, first: int, last: int) -> None:
        """The consecutive indices first .. last."""
        self.samples += last - first + 1
        if not self._extend(first, last):  # overlaps what was seen: one by one
            for index in range(first, last + 1):
                if not self._extend(index, index):
                    self._fill(index)

    def _extend(self, first: int, last: int) -> bool:
        """Take a run wholly above or below the indices seen (the gap between becomes a
        hole); False if it overlaps them."""
        if self._lo is None:
            self._lo, self._hi = first, last
        elif first > self._hi:
            if first > self._hi + 1:
                self._holes.append((self._hi + 1, first - 1))
            self._hi = last
        elif last < self._lo:
            if last < self._lo - 1:
                self._holes.insert(0, (last + 1, self._lo - 1))
            self._lo = first
        else:
            return False
        return True

    def _fill(self, index: int) -> None:
        """An index inside the seen range: it fills its hole, or it is a repeat."""
        k = bisect_right(self._holes, index, key=lambda hole: hole[0]) - 1
        if k < 0 or not self._holes[k][0] <= index <= self._holes[k][1]:
            self.repeats += 1
            return
        first, last = self._holes.pop(k)
        self._holes[k:k] = [h for h in ((first, index - 1), (index + 1, last)) if h[0] <= h[1]]
