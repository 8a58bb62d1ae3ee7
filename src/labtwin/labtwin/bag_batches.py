"""MessageBatch: the serialized messages of one topic as slices of one buffer (an MCAP chunk's
bytes, or messages read one by one and joined), so that a replay of the per-sample topics
works on whole chunks with numpy instead of one Python object per message."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from labtwin.cdr import header_stamps_ns
from labtwin.sampling import sample_indices

GROUP = 4096  # messages per batch when read one by one (rosbags, a truncated file)


@dataclass(frozen=True)
class MessageBatch:
    """Serialized messages of one topic, in file order: message k is
    buffer[starts[k]:ends[k]]."""

    topic: str
    buffer: bytes
    starts: np.ndarray  # int64
    ends: np.ndarray  # int64
    log_ns: np.ndarray | None = None  # the recorder's log (receive) times, where read

    def __len__(self) -> int:
        return len(self.starts)

    def raws(self, picked: np.ndarray | None = None) -> list[bytes]:
        """The messages; only those at the positions `picked`, if given."""
        buffer, starts, ends = self.buffer, self.starts, self.ends
        if picked is not None:
            starts, ends = starts[picked], ends[picked]
        return [buffer[a:b] for a, b in zip(starts.tolist(), ends.tolist())]

    def sample_indices(self, rate_hz: float) -> np.ndarray:
        """Sample index of every message from its std_msgs/Header stamp."""
        return sample_indices(self.stamps_ns(), rate_hz)

    def stamps_ns(self) -> np.ndarray:
        """The std_msgs/Header stamp of every message (int64 ns)."""
        return header_stamps_ns(self.buffer, self.starts, self.ends)

    @classmethod
    def of(cls, topic: str, raws: Sequence[bytes], log_ns: Sequence[int] | None = None
           ) -> MessageBatch:
        """A batch of separate messages (joined into one buffer)."""
        lengths = np.fromiter(map(len, raws), dtype=np.int64, count=len(raws))
        ends = np.cumsum(lengths)
        logs = None if log_ns is None else np.asarray(log_ns, dtype=np.int64)
        return cls(topic, b"".join(raws), ends - lengths, ends, logs)


def grouped(messages: Iterable[tuple[str, int, bytes]], topics: Iterable[str]
            ) -> Iterator[MessageBatch]:
    """MessageBatch per topic of every GROUP messages (each topic's own order kept)."""
    topics = set(topics)
    pending: dict[str, tuple[list[bytes], list[int]]] = {}
    count = 0
    for topic, log_ns, raw in messages:
        if topic in topics:
            raws, logs = pending.setdefault(topic, ([], []))
            raws.append(raw)
            logs.append(log_ns)
            count += 1
            if count >= GROUP:
                yield from (MessageBatch.of(t, r, g) for t, (r, g) in pending.items())
                pending, count = {}, 0
    yield from (MessageBatch.of(t, r, g) for t, (r, g) in pending.items())
