"""What a stream of stamped samples looks like, judged by its stamps alone (pure, no rclpy):
its nominal period, lost samples, duplicates, late (out-of-order) samples, jitter and,
against the times the samples were received, its clock rate. The calibration uses it for
every stream online and offline, so a real driver's timer-jittered host stamps, an IMU's own
drifting clock and a stream at its own rate are handled alike; nothing assumes the twin's
k / rate grid or a sample index shared by the streams.

Rules (one place for node, replay and results.yaml; docs/streams.md states them in full):
  period   `period_s` when given, else measured over the first PERIOD_INTERVALS intervals:
           the median of the spans of PERIOD_SPAN intervals, each over PERIOD_SPAN (a span
           averages a late read and its catch-up, the median leaves out the few spans with
           a drop). Frozen then; a window that closes earlier freezes it from the samples
           up to its end (`freeze`).
  loss     judged by count, not by one interval: an interval over `gap_periods` x period
           is a candidate, anchored at the sample before it (stamp s_a, ordinal a). Each sample
           j stamped up to CATCHUP_S after the interval says how many samples are missing
           between the anchor and itself, rint((s_j - s_a) / period) - (j - a) (samples
           are read late, never early: lateness only adds to it); the candidate lost the
           smallest of these (at least 0), judged once a sample past CATCHUP_S came. A
           sample read late and followed by a catch-up (any host timer, USB or serial
           driver) is on time on average: it loses nothing. A candidate that lost samples
           is a hole (`Gap`), `gaps` counts them.
  jitter   |interval - period| of the intervals that lost nothing: the p99 and the max in
           results.yaml (histogram of log-spaced bins, JITTER_BINS_PER_DECADE per decade
           from 1 ns).
  drift    the slope of (stamp - receive time) over receive time, in ppm: the stream's
           clock rate relative to the receiving host, from the least delayed sample of
           every DRIFT_BIN_S of receive time (a driver that sends in bursts delays most
           samples by a varying part of a burst, its quickest one by about the same each
           time). The line is the upper envelope of those points by linear programming
           (Moon, Skelly, Towsley, "Estimation and removal of clock skew from network delay
           measurements", IEEE INFOCOM 1999): it lies above every point with the least sum
           of distances. Latency only adds delay, so a loaded second lowers its point and
           leaves the line alone, where a least-squares line would tilt (needs receive
           times).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

PERIOD_INTERVALS = 400
PERIOD_SPAN = 16
CATCHUP_S = 0.5  # time after a long interval in which a stream may catch up
DRIFT_BIN_S = 1.0
GAP_PERIODS = 1.5
JITTER_BINS_PER_DECADE = 40
_JITTER_EDGES = np.concatenate([[0.0], np.logspace(-9, 1, 10 * JITTER_BINS_PER_DECADE + 1)])


@dataclass(frozen=True)
class Gap:
    """A hole in a stream: `missing` samples lost after the sample stamped `start_ns`; the
    next sample came at `end_ns`."""

    start_ns: int
    end_ns: int
    missing: int


@dataclass
class _Candidate:
    """An interval over gap_periods periods, judged over the samples after its anchor."""

    anchor_ns: int
    anchor: int  # ordinal of the anchor sample
    end_ns: int  # stamp of the sample after the long interval
    interval_ns: int
    lost: int | None = None  # smallest count of missing samples so far
    judged: bool = False  # a sample past the catch-up time has come

    def update(self, stamps: np.ndarray, ordinals: np.ndarray, period_ns: float) -> None:
        if self.judged or not len(stamps):
            return
        take = int(np.searchsorted(stamps, self.end_ns + CATCHUP_S * 1e9, side="right"))
        self.judged = take < len(stamps)
        if take:
            missing = (np.rint((stamps[:take] - self.anchor_ns) / period_ns).astype(np.int64)
                       - (ordinals[:take] - self.anchor))
            low = int(missing.min())
            self.lost = low if self.lost is None else min(self.lost, low)

    def gap(self) -> Gap | None:
        lost = max(0, self.lost or 0)
        return Gap(self.anchor_ns, self.end_ns, lost) if lost else None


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
        self.samples = self.duplicates = self.late = 0
        self._early: list[int] = []  # accepted stamps until the period is known
        self._prev: tuple[int, int] | None = None  # last judged sample: (stamp, ordinal)
        self._pending: list[_Candidate] = []
        self._holes: deque[Gap] = deque()  # judged holes not yet forgotten
        self._lost = self._gaps = 0  # of the judged candidates
        self._unjudged = 0  # long intervals the stream ended too soon after to judge
        self._jitter = np.zeros(len(_JITTER_EDGES), dtype=np.int64)
        self._jitter_max_ns = 0.0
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
            self._take(kept)
            if received_ns is not None:
                self._received(kept, np.asarray(received_ns, dtype=np.int64)[keep])
        return keep

    def _take(self, kept: np.ndarray) -> None:
        if self.first_ns is None:
            self.first_ns = int(kept[0])
        self.last_ns = int(kept[-1])
        self.samples += len(kept)
        if self.period_known:
            self._judge(kept)
            return
        self._early.extend(kept.tolist())
        if len(self._early) > PERIOD_INTERVALS:
            self.freeze()

    @property
    def period_known(self) -> bool:
        return self.period_ns > 0.0

    def freeze(self, until_ns: int | None = None) -> None:
        """Fix the period now (the median of the positive intervals of the samples so far,
        those stamped up to `until_ns` if given) and judge the samples waiting for it. A
        no-op once the period is known or with fewer than two samples."""
        if self.period_known or len(self._early) < 2:
            return
        early = np.array(self._early, dtype=np.int64)
        upto = early if until_ns is None else early[early <= until_ns]
        self.period_ns = _period_ns(upto if len(upto) >= 2 else early)
        self._early = []
        self._judge(early)

    def _judge(self, stamps: np.ndarray) -> None:
        """Judge stamps that continue the stream (period known): long intervals become
        candidates, the others are jitter; candidates are judged as later samples come."""
        if self._prev is None:
            self._prev = (int(stamps[0]), 0)
            stamps = stamps[1:]
            if not len(stamps):
                return
        prev_ns, prev_ordinal = self._prev
        period = self.period_ns
        ordinals = prev_ordinal + 1 + np.arange(len(stamps), dtype=np.int64)
        for candidate in self._pending:
            candidate.update(stamps, ordinals, period)
        intervals = np.diff(np.concatenate([[prev_ns], stamps]))
        long = intervals > self.gap_periods * period
        for k in np.flatnonzero(long).tolist():
            anchor_ns = prev_ns if k == 0 else int(stamps[k - 1])
            candidate = _Candidate(anchor_ns, int(ordinals[k]) - 1, int(stamps[k]),
                                   int(intervals[k]))
            candidate.update(stamps[k:], ordinals[k:], period)
            self._pending.append(candidate)
        self._add_jitter(intervals[~long])
        self._prev = (int(stamps[-1]), int(ordinals[-1]))
        self._resolve(lambda c: c.judged)

    def _resolve(self, ready) -> None:
        """Move the candidates that `ready` picks from pending to holes or jitter. A
        candidate the stream ended before judging (fewer than CATCHUP_S of samples after it)
        stays a hole for the windows around it (the cautious side) but is not counted lost
        in the stream's totals: a driver's late read just before the end is not a loss."""
        still = []
        for candidate in self._pending:
            if not ready(candidate):
                still.append(candidate)
                continue
            gap = candidate.gap()
            if gap is None:
                self._add_jitter(np.array([candidate.interval_ns]))
                continue
            self._holes.append(gap)
            if candidate.judged:
                self._lost += gap.missing
                self._gaps += 1
            else:
                self._unjudged += 1
        self._pending = still

    def _add_jitter(self, intervals: np.ndarray) -> None:
        if not len(intervals):
            return
        deviation = np.abs(intervals - self.period_ns) * 1e-9
        self._jitter_max_ns = max(self._jitter_max_ns, float(deviation.max()) * 1e9)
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
    @property
    def lost(self) -> int:
        """Samples lost so far (candidates still being judged count with what they lost so
        far: that can only shrink)."""
        return self._lost + sum(g.missing for g in self._pending_gaps())

    @property
    def gaps(self) -> int:
        return self._gaps + len(self._pending_gaps())

    def _pending_gaps(self) -> list[Gap]:
        return [g for c in self._pending if (g := c.gap()) is not None]

    def holes_between(self, lo_ns: float, hi_ns: float) -> list[Gap]:
        """The holes (judged, and those still being judged as far as judged) that overlap
        the span [lo_ns, hi_ns] of stamps."""
        return [g for g in (*self._holes, *self._pending_gaps())
                if g.end_ns > lo_ns and g.start_ns < hi_ns]

    def undecided(self, lo_ns: float, hi_ns: float) -> bool:
        """Whether a long interval overlapping [lo_ns, hi_ns] is still being judged (the
        stream may yet catch up within CATCHUP_S)."""
        return any(c.end_ns > lo_ns and c.anchor_ns < hi_ns for c in self._pending)

    def forget_before(self, stamp_ns: float) -> None:
        """Drop the judged holes that end before `stamp_ns` (memory stays bounded)."""
        while self._holes and self._holes[0].end_ns < stamp_ns:
            self._holes.popleft()

    def period_s(self) -> float | None:
        """The nominal period (estimated from what came so far if not yet frozen)."""
        if not self.period_known and len(self._early) > 1:
            return _period_ns(np.array(self._early, dtype=np.int64)) * 1e-9
        return self.period_ns * 1e-9 if self.period_known else None

    def finish(self) -> None:
        """The stream has ended: freeze the period (a stream shorter than PERIOD_INTERVALS)
        and judge every candidate on the samples that came (one within CATCHUP_S of the
        end: `unjudged_gaps`)."""
        self.freeze()
        self._resolve(lambda c: True)

    def jitter_p99_s(self) -> float:
        total = int(self._jitter.sum())
        if total == 0:
            return 0.0
        k = int(np.searchsorted(np.cumsum(self._jitter), 0.99 * total, side="left"))
        return float(_JITTER_EDGES[k])  # upper edge of the bin holding the p99

    def jitter_max_s(self) -> float:
        """The largest |interval - period| of the intervals that lost nothing."""
        return self._jitter_max_ns * 1e-9

    def clock_drift_ppm(self) -> float | None:
        """Rate of the stamps' clock relative to the receive clock (ppm), or None."""
        if len(self._clock_bins) < 3:
            return None
        x, y = np.array(list(self._clock_bins.values())).T
        if np.ptp(x) < 2 * DRIFT_BIN_S:
            return None
        return _envelope_slope(x - x.mean(), y * 1e6)  # us per s: ppm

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
                "jitter_max_s": _rounded(self.jitter_max_s()),
                "lost_samples": self.lost, "gaps": self.gaps, "unjudged_gaps": self._unjudged,
                "duplicates": self.duplicates, "late": self.late,
                "clock_drift_ppm": _rounded(self.clock_drift_ppm())}


def _envelope_slope(x: np.ndarray, y: np.ndarray) -> float:
    """Slope b of the line a + b x above every (x, y) with the least sum of a + b x_i - y_i
    (Moon et al. 1999, the linear program: minimise n a + b sum x subject to
    a + b x_i >= y_i). scipy.optimize is imported here, not at each import of this module
    (a node imports it in a thread while it starts: labtwin.preload)."""
    from scipy.optimize import linprog

    fit = linprog(c=[len(x), float(x.sum())], A_ub=-np.column_stack([np.ones_like(x), x]),
                  b_ub=-y, bounds=[(None, None), (None, None)], method="highs")
    if not fit.success:  # cannot be for two or more distinct x: the program is bounded
        raise RuntimeError(f"clock drift envelope: {fit.message}")
    return float(fit.x[1])


def _period_ns(stamps: np.ndarray) -> float:
    """The period of strictly increasing stamps (module docstring), at least 2 of them."""
    span = min(PERIOD_SPAN, len(stamps) - 1)
    return float(np.median((stamps[span:] - stamps[:-span]) / span))


def _rounded(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(f"{value:.9g}")
