"""What a stream of stamped samples looks like, judged by its stamps alone (pure, no rclpy):
its nominal period, gaps, duplicates, late (out-of-order) samples, jitter and, against the
times the samples were received, its clock rate. The calibration uses it for every stream
online and offline, so a real driver's timer-jittered host stamps, an IMU's own drifting
clock and a stream at its own rate are handled alike; nothing assumes the twin's k / rate
grid or a sample index shared by the streams.

Rules (one place for node, replay and results.yaml):
  period   `period_s` when given, else the median of the first PERIOD_INTERVALS positive
           stamp intervals (frozen then: a median ignores drops and jitter).
  gap      an interval longer than `gap_periods` x period; it lost round(dt / period) - 1
           samples (at least 1).
  jitter   |interval - period| of the intervals that are not gaps: the p99 in results.yaml
           (histogram of log-spaced bins, JITTER_BINS_PER_DECADE per decade from 1 ns).
  drift    the slope of (stamp - receive time) over receive time, in ppm: the stream's
           clock rate relative to the receiving host. Fitted (least squares) to the least
           delayed sample of every DRIFT_BIN_S of receive time: a driver that sends in
           bursts delays most samples by a varying part of a burst, its quickest one by
           about the same each time (needs receive times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PERIOD_INTERVALS = 400
DRIFT_BIN_S = 1.0
GAP_PERIODS = 1.5
JITTER_BINS_PER_DECADE = 40
_JITTER_EDGES = np.concatenate([[0.0], np.logspace(-9, 1, 10 * JITTER_BINS_PER_DECADE + 1)])


@dataclass(frozen=True)
class Gap:
    """A hole in a stream: no sample between two stamps (ns) that lie `missing` + 1 periods
    apart."""

    start_ns: int
    end_ns: int
    missing: int


class StreamStats:
    """Accepts a stream's samples (stamps in ns, in arrival order) and keeps what results.yaml
    reports. `accept` says which samples continue the stream: a stamp that is not later than
    the last accepted one is a duplicate (equal) or late (earlier) and is counted, not used."""

    def __init__(self, name: str, period_s: float = 0.0, gap_periods: float = GAP_PERIODS
                 ) -> None:
        self.name = name
        self.fixed_period = period_s > 0.0
        self.period_ns = period_s * 1e9 if self.fixed_period else 0.0
        self.gap_periods = gap_periods
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.samples = self.duplicates = self.late = self.lost = self.gaps = 0
        self._early: list[int] = []  # intervals (ns) until the period is known
        self._jitter = np.zeros(len(_JITTER_EDGES), dtype=np.int64)
        self._clock_bins: dict[int, tuple[float, float]] = {}  # bin -> (x, max y) (s)
        self._clock_origin: tuple[int, int] | None = None

    # --- feeding ----------------------------------------------------------------------------
    def accept(self, stamps_ns: np.ndarray, received_ns: np.ndarray | None = None
               ) -> np.ndarray:
        """Mask of the samples that continue the stream (strictly later than every accepted
        one); the others are counted as duplicates or late."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if not len(stamps):
            return np.zeros(0, dtype=bool)
        running = np.maximum.accumulate(stamps)
        previous = np.concatenate([[self.last_ns if self.last_ns is not None
                                    else np.iinfo(np.int64).min], running[:-1]])
        keep = stamps > previous
        dropped = stamps[~keep]
        self.duplicates += int(np.count_nonzero(dropped == previous[~keep]))
        self.late += int(np.count_nonzero(dropped < previous[~keep]))
        kept = stamps[keep]
        if len(kept):
            self._intervals(kept)
            if received_ns is not None:
                self._received(kept, np.asarray(received_ns, dtype=np.int64)[keep])
        return keep

    def _intervals(self, kept: np.ndarray) -> None:
        if self.first_ns is None:
            self.first_ns = int(kept[0])
            intervals = np.diff(kept)
        else:
            intervals = np.diff(np.concatenate([[self.last_ns], kept]))
        self.last_ns = int(kept[-1])
        self.samples += len(kept)
        if not self.period_known:
            self._early.extend(intervals.tolist())
            if len(self._early) < PERIOD_INTERVALS:
                return
            self._freeze_period()
            intervals, self._early = np.array(self._early, dtype=np.int64), []
        self._count(intervals)

    @property
    def period_known(self) -> bool:
        return self.period_ns > 0.0

    def _freeze_period(self) -> None:
        if not self._early:
            return
        self.period_ns = float(np.median(self._early))

    def _count(self, intervals: np.ndarray) -> None:
        gap = intervals > self.gap_periods * self.period_ns
        if gap.any():
            self.gaps += int(np.count_nonzero(gap))
            self.lost += int(_missing(intervals[gap], self.period_ns).sum())
        deviation = np.abs(intervals[~gap] - self.period_ns) * 1e-9
        self._jitter += np.bincount(np.searchsorted(_JITTER_EDGES, deviation, side="left"),
                                    minlength=len(_JITTER_EDGES))[:len(_JITTER_EDGES)]

    def _received(self, stamps: np.ndarray, received: np.ndarray) -> None:
        if self._clock_origin is None:
            self._clock_origin = (int(received[0]), int(stamps[0]))
        r0, s0 = self._clock_origin
        x = (received - r0) * 1e-9
        y = (stamps - s0) * 1e-9 - x
        bins = np.floor(x / DRIFT_BIN_S).astype(np.int64)
        for b in np.unique(bins).tolist():
            k = int(np.flatnonzero(bins == b)[np.argmax(y[bins == b])])
            best = self._clock_bins.get(b)
            if best is None or y[k] > best[1]:
                self._clock_bins[b] = (float(x[k]), float(y[k]))

    # --- what it found ----------------------------------------------------------------------
    def period_s(self) -> float | None:
        """The nominal period (estimated from what came so far if not yet frozen)."""
        if not self.period_known and self._early:
            positive = [d for d in self._early if d > 0]
            return float(np.median(positive)) * 1e-9 if positive else None
        return self.period_ns * 1e-9 if self.period_known else None

    def finish(self) -> None:
        """Judge the intervals still waiting for the period (a stream shorter than
        PERIOD_INTERVALS)."""
        if not self.period_known and self._early:
            self._freeze_period()
            early, self._early = np.array(self._early, dtype=np.int64), []
            if self.period_known:
                self._count(early)

    def jitter_p99_s(self) -> float:
        total = int(self._jitter.sum())
        if total == 0:
            return 0.0
        k = int(np.searchsorted(np.cumsum(self._jitter), 0.99 * total, side="left"))
        return float(_JITTER_EDGES[k])  # upper edge of the bin holding the p99

    def clock_drift_ppm(self) -> float | None:
        """Rate of the stamps' clock relative to the receive clock (ppm), or None."""
        if len(self._clock_bins) < 3:
            return None
        x, y = np.array(list(self._clock_bins.values())).T
        if np.ptp(x) < 2 * DRIFT_BIN_S:
            return None
        return float(np.polyfit(x, y, 1)[0] * 1e6)

    def rate_hz(self) -> float | None:
        """Measured rate: accepted samples over their time span."""
        if self.samples < 2 or self.last_ns == self.first_ns:
            return None
        return (self.samples - 1) / ((self.last_ns - self.first_ns) * 1e-9)

    def report(self) -> dict:
        """results.yaml `run.streams.<topic>`."""
        self.finish()
        period = self.period_s()
        return {"samples": self.samples, "rate_hz": _rounded(self.rate_hz()),
                "period_s": _rounded(period), "jitter_p99_s": self.jitter_p99_s(),
                "lost_samples": self.lost, "gaps": self.gaps, "duplicates": self.duplicates,
                "late": self.late, "clock_drift_ppm": _rounded(self.clock_drift_ppm())}


def _rounded(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(f"{value:.9g}")


def _missing(intervals_ns: np.ndarray, period_ns: float) -> np.ndarray:
    """Samples a gap of each interval lost: round(dt / period) - 1, at least 1."""
    return np.maximum(np.rint(intervals_ns / period_ns) - 1, 1).astype(np.int64)


def gaps_in(stamps_ns: np.ndarray, period_s: float, gap_periods: float = GAP_PERIODS
            ) -> list[Gap]:
    """The gaps between consecutive stamps (the rule of StreamStats)."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if len(stamps) < 2 or not period_s > 0.0:
        return []
    dt = np.diff(stamps)
    period_ns = period_s * 1e9
    where = np.flatnonzero(dt > gap_periods * period_ns)
    missing = _missing(dt[where], period_ns).tolist()
    return [Gap(int(stamps[k]), int(stamps[k + 1]), m) for k, m in zip(where, missing)]
