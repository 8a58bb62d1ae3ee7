"""One stream's samples inside the sequencer (pure): added in arrival order, accepted in
stamp order by its labtwin.streams.StreamStats (duplicates and late ones counted and left
out), consumed from `pos`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from labtwin.streams import StreamStats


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
