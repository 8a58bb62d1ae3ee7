"""When a pose counts as settled (pure): the rule in SI (`SettleRule`, from the parameters and
a step's own `settle`) and the detector that applies it to the joint states, sample by
sample (`SettleDetector`: every commanded axis held within tolerance for `hold_s` of
joint-state time; `first_off_pose`: where a table left the pose during a window)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from labtwin.angles import wrap_angle
from labtwin.schedule import AXES, Step


@dataclass(frozen=True)
class SettleRule:
    """When a pose counts as settled, in SI and seconds."""

    position_tol: float  # rad
    rate_tol: float  # rad/s
    hold_s: float  # time the command must be held
    timeout_s: float  # from the step's first joint sample to giving up

    @classmethod
    def from_params(cls, p: Mapping) -> SettleRule:
        """From calibration_node parameters (schema.SCHEMA names, degrees and seconds)."""
        return cls(math.radians(p["settle_position_tol_deg"]),
                   math.radians(p["settle_rate_tol_deg_s"]), p["settle_hold_s"],
                   p["settle_timeout_s"])

    def for_step(self, step: Step) -> SettleRule:
        """This rule with the step's own settle values (a schedule file's `settle`)."""
        own = step.settle
        values = {"position_tol": own.position_tol, "rate_tol": own.rate_tol,
                  "hold_s": own.hold_s, "timeout_s": own.timeout_s}
        return replace(self, **{k: v for k, v in values.items() if v is not None})


LEFT_POSE_FACTOR = 100.0  # x the settle tolerance: the table has left the pose
LEFT_POSE_MIN = np.radians(0.1)  # rad and rad/s, whatever the settle tolerance


@dataclass
class SettleDetector:
    """'Settled' = every commanded axis within tolerance of its command, continuously for
    `hold_s` seconds of joint-state time (the stamps' time, whatever the stream's rate)."""

    step: Step
    position_tol: float  # rad
    rate_tol: float  # rad/s
    hold_s: float
    run_start_ns: int | None = None  # first stamp of the current run of in-tolerance samples

    def within(self, position: np.ndarray, velocity: np.ndarray, scale: float = 1.0,
               floor: float = 0.0) -> np.ndarray:
        """Per joint sample (rows outer, middle, inner): every commanded axis within
        max(scale x tolerance, floor) (rad, rad/s) of its command."""
        position_tol = max(scale * self.position_tol, floor)
        rate_tol = max(scale * self.rate_tol, floor)
        ok = np.ones(len(position), dtype=bool)
        for axis, target in self.step.positions.items():
            i = AXES.index(axis)
            ok &= np.abs(wrap_angle(position[:, i] - target)) <= position_tol
            ok &= np.abs(velocity[:, i]) <= rate_tol
        if self.step.spin_axis is not None:
            spin = velocity[:, AXES.index(self.step.spin_axis)]
            ok &= np.abs(spin - self.step.spin_rate) <= rate_tol
        return ok

    def first_off_pose(self, position: np.ndarray, velocity: np.ndarray) -> int | None:
        """The first joint sample at which the table has left the pose (an axis off its
        command by LEFT_POSE_FACTOR x the settle tolerance, at least LEFT_POSE_MIN: far
        beyond what a held pose wobbles, reached at once by a table that moves on), or
        None."""
        off = np.flatnonzero(~self.within(position, velocity, LEFT_POSE_FACTOR, LEFT_POSE_MIN))
        return int(off[0]) if len(off) else None

    def first_settled(self, stamps_ns: np.ndarray, position: np.ndarray,
                      velocity: np.ndarray) -> int | None:
        """Feed joint samples in stamp order: the position of the first at which the pose
        counts as settled (the samples after it are not taken in), or None."""
        ok = self.within(position, velocity)
        n = len(ok)
        if n == 0:
            return None
        # each sample's run start: the stamp after the last out-of-tolerance sample
        last_bad = np.maximum.accumulate(np.where(~ok, np.arange(n), -1))
        carried = self.run_start_ns if self.run_start_ns is not None else int(stamps_ns[0])
        starts = np.where(last_bad >= 0, stamps_ns[np.minimum(last_bad + 1, n - 1)], carried)
        held = ok & ((stamps_ns - starts) * 1e-9 >= self.hold_s)
        hits = np.flatnonzero(held)
        if len(hits):
            return int(hits[0])
        self.run_start_ns = None if not ok[-1] else int(starts[-1])
        return None
