"""Decimation to a viewer's rate (pure): a per-sample stream is sampled, not queued. The viewer
node keeps only the newest message of each stream (a depth-1 subscription that DDS
overwrites) and, at each tick of its timer, forwards it if that stream's slot of wall time
is new and the message is one not forwarded yet. So a stream goes out at min(its arrival
rate, rate_hz) whatever the sample rate and however fast the run goes (a flat-out twin at
RTF 30 delivers 12 000 samples per wall second at 400 Hz), and no message waits in a queue."""

from __future__ import annotations

import math


class Decimator:
    """Slots of 1/rate_hz seconds of a steady clock: the first tick of each slot that finds
    a fresh message sends it."""

    def __init__(self, rate_hz: float) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz = {rate_hz!r}: expected > 0")
        self.rate_hz = rate_hz
        self.last_slot: int | None = None
        self.sent = 0

    def due(self, now_s: float) -> bool:
        """Whether a message may go out at `now_s` (steady clock, s): its slot has sent none.
        Ask only with a fresh message in hand, and call `sent_one` when it went out."""
        return self.last_slot is None or math.floor(now_s * self.rate_hz) > self.last_slot

    def sent_one(self, now_s: float) -> None:
        self.last_slot = math.floor(now_s * self.rate_hz)
        self.sent += 1


def tick_period_s(rates_hz: list[float]) -> float:
    """The timer's period: twice per slot of the fastest stream, so that timer jitter never
    lets a slot pass without a tick in it."""
    return 0.5 / max(rates_hz)
