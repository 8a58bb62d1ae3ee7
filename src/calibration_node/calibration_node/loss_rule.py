"""When a window that lost samples is still averaged (pure, no rclpy). The rule, stated in
docs/streams.md with its numbers; the holes come from labtwin.streams (a late sample that
the stream catches up is no hole at all).

A window is refused only when what it lost could matter to the estimate:
  noise  the IMU samples lost could move the window's mean by more than
         `max_loss_shift_sigma` of the pose's own 1-sigma. Under the trapezoid rule a hole
         of m samples hands its time to the two samples beside it; with white noise of any
         level the mean then moves by a zero-mean amount whose standard deviation, relative
         to the mean's 1-sigma over N samples, is sqrt(sum m (m + 2) / (2 N)) (the variance
         of the mean with the holes less that without: the full mean is the efficient one).
         Correlated noise (bias instability, rate random walk) makes the pose's 1-sigma
         larger and the neighbours better stand-ins, so white noise is the worst case; the
         ratio does not depend on the noise level, so noise-free streams are judged alike.
         The IMU's values and the reference motion are both taken at the IMU stamps with
         the same weights, so for the linear error model the hole moves nothing else.
  span   a hole in either stream longer than `max_gap_fraction` of the window (of one turn
         in a rate pose): the reference motion is interpolated linearly across a hole, exact
         for a held or a constant-rate pose, no longer to be trusted across a large part of
         a turn (and a joint-state hole of half a turn would break the angle's unwrapping).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from labtwin.schedule import Step
from labtwin.streams import Gap
from labtwin.topics import IMU_DATA


def shift_sigma(missing: Sequence[int], samples: int) -> float:
    """Standard deviation of the shift of a window's mean that holes of `missing` samples
    each can cause, in units of the mean's 1-sigma over `samples` samples (white noise)."""
    if not missing:
        return 0.0
    return math.sqrt(sum(m * (m + 2) for m in missing) / (2.0 * max(1, samples)))


def span_reference_s(step: Step) -> float:
    """What a hole is compared with: the window, or one turn of a rate window."""
    if step.kind == "rate" and step.turns:
        return step.window_s / step.turns
    return step.window_s


@dataclass(frozen=True)
class LossRule:
    """The two limits (schema parameters `max_loss_shift_sigma`, `max_gap_fraction`)."""

    max_shift_sigma: float
    max_gap_fraction: float

    @classmethod
    def from_params(cls, p: Mapping) -> LossRule:
        return cls(p["max_loss_shift_sigma"], p["max_gap_fraction"])

    def problems(self, step: Step, holes: Mapping[str, list[Gap]], imu_samples: int,
                 seconds: Callable[[float], float]) -> list[str]:
        """Why a window with these holes may not be averaged: one line per broken limit
        (empty: average it). `seconds`: a stamp as a duration from the run's start."""
        lines = []
        reference = span_reference_s(step)
        limit = self.max_gap_fraction * reference
        what = "one turn" if step.kind == "rate" and step.turns else "the window"
        for topic, gaps in holes.items():
            for gap in gaps:
                span = (gap.end_ns - gap.start_ns) * 1e-9
                if span > limit:
                    lines.append(
                        f"pose '{step.label}': {topic} has no samples for {span * 1e3:.1f} ms "
                        f"inside the averaging window (t = {seconds(gap.start_ns):.4f} .. "
                        f"{seconds(gap.end_ns):.4f} s, ~{gap.missing} samples lost), more "
                        f"than max_gap_fraction = {self.max_gap_fraction:g} of {what} "
                        f"({limit * 1e3:.1f} ms): not averaged")
        missing = [g.missing for g in holes.get(IMU_DATA, [])]
        shift = shift_sigma(missing, imu_samples)
        if shift > self.max_shift_sigma:
            lines.append(
                f"pose '{step.label}': {IMU_DATA} lost {sum(missing)} of {imu_samples} samples "
                f"in {len(missing)} hole(s) inside the averaging window: they could move its "
                f"mean by {shift:.2f} of its 1-sigma, more than max_loss_shift_sigma = "
                f"{self.max_shift_sigma:g}: not averaged")
        return lines
