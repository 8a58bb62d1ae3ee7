"""labtwin.streams.StreamStats against numbers made by hand: the period of a jittered stream,
its gaps and the samples they lost, duplicates and late samples, the jitter p99, and the
clock drift of a stream received in bursts."""

from __future__ import annotations

import numpy as np
import pytest

from labtwin.streams import StreamStats, gaps_in


def test_period_gaps_duplicates_and_late_samples_by_hand():
    period = 2_500_000  # 400 Hz
    stamps = 1_700_000_000_000_000_000 + period * np.arange(1000)
    stamps = np.delete(stamps, [100, 500, 501, 502])  # one drop, then a burst of three
    arrived = np.concatenate([stamps[:50], stamps[49:50], stamps[50:60], stamps[55:56],
                              stamps[60:]])  # a duplicate, then a late one (older stamp)
    stats = StreamStats("/imu/data")
    keep = stats.accept(arrived[:300])
    keep = np.concatenate([keep, stats.accept(arrived[300:])])
    report = stats.report()
    assert keep.sum() == len(stamps) and report["samples"] == len(stamps)
    assert report["duplicates"] == 1 and report["late"] == 1
    assert report["period_s"] == pytest.approx(1 / 400)
    assert report["gaps"] == 2 and report["lost_samples"] == 4
    assert report["rate_hz"] == pytest.approx((len(stamps) - 1) / (999 * 2.5e-3))
    assert report["jitter_p99_s"] == 0.0  # on a grid
    gaps = gaps_in(stamps, 1 / 400)
    assert [(g.end_ns - g.start_ns, g.missing) for g in gaps] == [(2 * period, 1),
                                                                   (4 * period, 3)]


def test_jitter_p99_of_gaussian_stamp_noise():
    rng = np.random.default_rng(1)
    sigma = 50e-6
    stamps = np.round((np.arange(20000) / 400 + rng.normal(0, sigma, 20000)) * 1e9)
    stats = StreamStats("s")
    stats.accept(stamps.astype(np.int64))
    # interval noise: sigma sqrt(2); |N(0, s)| has its p99 at 2.576 s (the bins: 6% wide)
    assert stats.jitter_p99_s() == pytest.approx(2.576 * sigma * np.sqrt(2), rel=0.08)
    assert stats.report()["lost_samples"] == 0


def test_clock_drift_from_bursty_receive_times():
    """An IMU clock 50 ppm fast, its samples sent in bursts every 20 ms (latency 0-20 ms
    plus 0.1-0.3 ms): the least delayed sample per second gives the drift."""
    rng = np.random.default_rng(2)
    true = np.arange(0, 120, 1 / 250)  # 2 minutes at 250 Hz
    stamps = (1.7e9 + true * (1 + 50e-6)) * 1e9
    received = (1.7e9 + np.ceil(true / 0.02) * 0.02 + rng.uniform(1e-4, 3e-4, len(true))) * 1e9
    stats = StreamStats("/imu/data")
    for part in np.array_split(np.arange(len(true)), 40):
        stats.accept(stamps[part].astype(np.int64), received[part].astype(np.int64))
    assert stats.clock_drift_ppm() == pytest.approx(50.0, abs=3.0)
    assert StreamStats("x").clock_drift_ppm() is None  # no receive times: no drift
