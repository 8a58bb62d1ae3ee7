"""The UUT's true motion over a run, read back from its bag (/uut/true_motion, which
turntable_node publishes): its angular rate and specific force and the lab environment's
part of them (labtwin.batch_channels), SI units, UUT frame, by sample time. Read once per
run, in the same pass as the sample counts (labtwin_cli.results): results.yaml's
`environment` block and the report's motion figure both take it from here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labtwin.bag_source import BagSource, iter_batches
from labtwin.batch_channels import TRUE_MOTION_CHANNELS
from labtwin.topics import TRUE_UUT_MOTION

(RATE, _), (FORCE, _), (DISTURBANCE_RATE, _), (DISTURBANCE_FORCE, _) = TRUE_MOTION_CHANNELS


@dataclass(frozen=True)
class TrueMotion:
    time_s: np.ndarray  # (N,) sim time of each sample
    angular_rate: np.ndarray  # (N, 3) rad/s
    specific_force: np.ndarray  # (N, 3) m/s^2
    disturbance_rate: np.ndarray  # (N, 3) rad/s: zero on a foundation at rest
    disturbance_force: np.ndarray  # (N, 3) m/s^2


class MotionCollector:
    """TrueMotion from batches as they are read (iter_batches' tuples, channels zero-filled)."""

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, ...]] = []

    def add(self, first: int, rate_hz: float, channels: dict[str, np.ndarray]) -> int:
        """One batch (first sample index, its rate, its channels): its sample count."""
        count = len(channels[RATE])
        self.parts.append(((first + np.arange(count)) / rate_hz, channels[RATE],
                           channels[FORCE], channels[DISTURBANCE_RATE],
                           channels[DISTURBANCE_FORCE]))
        return count

    def result(self) -> TrueMotion | None:
        """The motion collected; None when there was none (a real lab's bag)."""
        if not self.parts:
            return None
        return TrueMotion(*(np.concatenate(column) for column in zip(*self.parts)))


def read_true_motion(bag_dir: Path) -> TrueMotion | None:
    """The true motion of the bag `bag_dir` on its own (one pass over its /uut/true_motion)."""
    collector, source = MotionCollector(), BagSource(bag_dir)
    try:
        for batch in iter_batches(source, TRUE_UUT_MOTION):
            collector.add(*batch)
    finally:
        source.close()
    return collector.result()
