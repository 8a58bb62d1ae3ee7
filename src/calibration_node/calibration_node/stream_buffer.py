"""One stream's samples inside the sequencer (pure): added in arrival order, accepted in
stamp order by its labtwin.streams.StreamStats (duplicates and late ones counted and left
out), consumed from `pos` in chunks of at most PARSE samples."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from labtwin.streams import StreamStats

PARSE = 4096  # samples parsed at a time


@dataclass
class StreamBuffer:
    """One stream's samples: added in arrival order, accepted in stamp order (StreamStats),
    consumed by the sequencer from `pos`."""

    stats: StreamStats
    new_stamps: list[int] = field(default_factory=list)
    new_raws: list[bytes] = field(default_factory=list)
    new_received: list[int] = field(default_factory=list)
    stamps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    raws: list[bytes] = field(default_factory=list)
    pos: int = 0
    latest: int | None = None  # newest stamp added

    def add(self, stamp_ns: int, raw: bytes, received_ns: int | None = None) -> None:
        """One serialized sample, in arrival order (accept() takes it in)."""
        self.new_stamps.append(stamp_ns)
        self.new_raws.append(raw)
        if received_ns is not None:
            self.new_received.append(received_ns)
        if self.latest is None or stamp_ns > self.latest:
            self.latest = stamp_ns

    def add_many(self, stamps_ns: np.ndarray, raws: Sequence[bytes],
                 received_ns: np.ndarray | None = None) -> None:
        """add() of a batch."""
        if not len(stamps_ns):
            return
        self.new_stamps.extend(np.asarray(stamps_ns, dtype=np.int64).tolist())
        self.new_raws.extend(raws)
        if received_ns is not None:
            self.new_received.extend(np.asarray(received_ns, dtype=np.int64).tolist())
        top = int(np.max(stamps_ns))
        if self.latest is None or top > self.latest:
            self.latest = top

    def accept(self) -> None:
        """Move the samples added since the last call behind the consumed ones."""
        if not self.new_stamps:
            return
        stamps = np.array(self.new_stamps, dtype=np.int64)
        received = (np.array(self.new_received, dtype=np.int64)
                    if len(self.new_received) == len(stamps) else None)
        keep = self.stats.accept(stamps, received)
        raws = self.new_raws
        if not keep.all():
            raws = [r for r, k in zip(raws, keep.tolist()) if k]
            stamps = stamps[keep]
        self.new_stamps, self.new_raws, self.new_received = [], [], []
        if self.pos:
            self.stamps, self.raws = self.stamps[self.pos:], self.raws[self.pos:]
            self.pos = 0
        self.stamps = np.concatenate([self.stamps, stamps])
        self.raws.extend(raws)

    @property
    def available(self) -> int:
        return len(self.stamps) - self.pos

    def chunk_end(self, stop: int | None = None) -> int:
        """The end of the next chunk to parse from `pos`: at most PARSE samples, and not
        past `stop` (None: the accepted samples)."""
        end = min(self.pos + PARSE, len(self.stamps))
        return end if stop is None else min(stop, end)
