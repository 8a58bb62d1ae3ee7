"""imu_node's hardware mode: the samples a real IMU sends, from the twin's true motion (pure
numpy, no rclpy).

A real IMU samples on its own oscillator, so its samples are evenly spaced in DEVICE time, not
on the twin's k / sample_rate_hz grid: sample k sits at device time (k + phase) / rate_hz,
and the device clock reads t_dev = t_host + (t_host - epoch) drift + offset (t_host: the
twin's true time, the host clock at wall time; epoch: the whole second the IMU started in, so
that a drift of ppm does not put an epoch-stamped clock hours off, as a driver that maps the
device clock to host time at start-up gives it). Each sample's value is the true motion
linearly interpolated at its true time (the clock inverted); the node then applies its
error model.

Precision: wall-clock times are ~1.8e9 s, where float64 resolves only ~0.2 us. Times are held
relative to a whole-second origin, and the one constant that links device sample indices to
those times is computed exactly (fractions), so sample spacing and interpolation are exact
to ~1e-12 s however long the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from labtwin.sampling import sample_stamp_ns


@dataclass(frozen=True)
class DeviceClock:
    """The IMU's clock and sample grid: t_dev = t_host + (t_host - epoch_s) drift_ppm 1e-6
    + offset_s, samples at t_dev = (k + phase) / rate_hz."""

    rate_hz: float
    offset_s: float = 0.0
    drift_ppm: float = 0.0
    phase: float = 0.0
    epoch_s: int = 0

    @property
    def scale(self) -> float:
        """Device seconds per host second."""
        return 1.0 + self.drift_ppm * 1e-6

    def stamps_ns(self, k: np.ndarray) -> np.ndarray:
        """Device time of samples k in ns (integer arithmetic, as labtwin.sampling)."""
        return sample_stamp_ns(k, self.rate_hz) + round(self.phase * 1e9 / self.rate_hz)

    def first_sample(self, host_s: Fraction) -> int:
        """The first device sample at or after host time `host_s` (exact)."""
        epoch = Fraction(self.epoch_s)
        device = epoch + (host_s - epoch) * Fraction(self.scale) + Fraction(self.offset_s)
        return math.ceil(device * Fraction(self.rate_hz) - Fraction(self.phase))

    def host_time(self, k: int, origin_s: int) -> float:
        """True (host) time of device sample k minus origin_s (exact, then rounded)."""
        device = (Fraction(k) + Fraction(self.phase)) / Fraction(self.rate_hz)
        epoch = Fraction(self.epoch_s)
        host = epoch + (device - Fraction(self.offset_s) - epoch) / Fraction(self.scale)
        return float(host - origin_s)


class DeviceSampler:
    """Device samples of the true motion received so far: `add` the twin's true-motion
    batches, `take` every device sample their span now covers (each once, in order)."""

    def __init__(self, clock: DeviceClock) -> None:
        self.clock = clock
        self.origin_s: int | None = None  # whole seconds: host times are held relative to it
        self.times = np.zeros(0)  # true-motion sample times - origin_s (s)
        self.values = np.zeros((0, 6))  # angular_rate, specific_force
        self.k0 = 0  # first device sample; next_k - k0 stays small, so times stay exact
        self.t0 = 0.0  # its host time - origin_s
        self.next_k = 0

    def add(self, first_index: int, rate_hz: float, angular_rate: np.ndarray,
            specific_force: np.ndarray) -> None:
        """Samples first_index + i of the true motion at host time (first_index + i) / rate_hz."""
        if self.origin_s is None:
            self.origin_s = math.floor(first_index / rate_hz)
            self.clock = replace(self.clock, epoch_s=self.origin_s)
            self.k0 = self.next_k = self.clock.first_sample(Fraction(first_index)
                                                            / Fraction(rate_hz))
            self.t0 = self.clock.host_time(self.k0, self.origin_s)
        index = first_index - self.origin_s * rate_hz + np.arange(len(angular_rate))
        self.times = np.concatenate([self.times, index / rate_hz])
        self.values = np.concatenate([self.values, np.hstack([angular_rate, specific_force])])

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(device indices k, their host times - origin_s, angular_rate, specific_force) of
        the device samples whose true time the true motion received so far covers."""
        if len(self.times) < 2:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        period = 1.0 / (self.clock.rate_hz * self.clock.scale)  # host seconds per sample
        last = self.k0 + math.floor((self.times[-1] - self.t0) / period + 1e-9)
        k = np.arange(self.next_k, last + 1, dtype=np.int64)
        host = self.t0 + (k - self.k0) * period
        k, host = k[host <= self.times[-1]], host[host <= self.times[-1]]
        values = np.column_stack([np.interp(host, self.times, column)
                                  for column in self.values.T]) if len(k) else np.zeros((0, 6))
        if len(k):
            self.next_k = int(k[-1]) + 1
            keep = max(int(np.searchsorted(self.times, host[-1], side="right")) - 1, 0)
            self.times, self.values = self.times[keep:], self.values[keep:]
        return k, host, values[:, :3], values[:, 3:]
