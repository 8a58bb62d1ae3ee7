"""labtwin.sampling.IndexCount: lost samples = indices missing between the lowest and the
highest + arrivals of an index already seen, whatever the arrival order."""

from __future__ import annotations

import numpy as np
import pytest

from labtwin.sampling import IndexCount


def set_count(indices: list[int]) -> tuple[int, int]:
    """The independent count: (missing, repeats) from the set of indices."""
    unique = set(indices)
    return max(unique) - min(unique) + 1 - len(unique), len(indices) - len(unique)


def counted(indices, by_batches: int = 0) -> IndexCount:
    count = IndexCount()
    if by_batches:
        for part in np.array_split(np.array(indices, dtype=np.int64), by_batches):
            count.add_many(part)
    else:
        for index in indices:
            count.add(index)
    return count


def test_hand_counts():
    assert counted([0, 1, 2, 3]).lost == 0
    assert counted([0, 2, 1, 3]).lost == 0  # reordered: nothing missing, nothing repeated
    count = counted([5, 3, 4, 6, 6, 9])  # 7 and 8 missing, 6 twice
    assert (count.samples, count.missing, count.repeats, count.lost) == (6, 2, 1, 3)
    assert counted([10, 11, 12, 0]).missing == 9  # a late low index opens a hole below


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("batches", [0, 1, 7])
def test_matches_the_set_count_for_shuffled_streams_with_drops_and_repeats(seed, batches):
    rng = np.random.default_rng(seed)
    stream = [int(i) for i in np.arange(rng.integers(50, 400)) if rng.random() > 0.05]
    stream += [int(i) for i in rng.choice(stream, size=rng.integers(0, 6))]  # repeats
    order = np.arange(len(stream))
    for _ in range(rng.integers(0, 8)):  # local reorderings, as a late message would make
        a = int(rng.integers(0, len(stream) - 5))
        order[a:a + 5] = rng.permutation(order[a:a + 5])
    stream = [stream[k] for k in order]
    count = counted(stream, batches)
    assert (count.missing, count.repeats) == set_count(stream)
    assert count.samples == len(stream)
