"""labtwin.streams.StreamStats against numbers made by hand: the period of a jittered stream,
its gaps and the samples they lost, duplicates and late samples, the jitter p99, and the
clock drift of a stream received in bursts."""

from __future__ import annotations

import numpy as np
import pytest

from labtwin.streams import CATCHUP_S, StreamStats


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
    assert report["jitter_p99_s"] == 0.0 and report["jitter_max_s"] == 0.0  # on a grid
    holes = stats.holes_between(stamps[0], stamps[-1])
    assert [(g.end_ns - g.start_ns, g.missing) for g in holes] == [(2 * period, 1),
                                                                   (4 * period, 3)]
    assert stats.holes_between(stamps[0], stamps[99]) == []  # before the first hole
    assert stats.holes_between(stamps[99] + 1, stamps[101]) == holes[:1]


P_NS = 2_500_000  # 400 Hz
LATE_NS = 6_900_000  # the host's worst wake-up in the log (2.76 periods)


def read_times(skip_missed: bool) -> np.ndarray:
    """Stamps of a 400 Hz driver that stamps each sample when its timer wakes it: on time,
    except that sample 100 wakes 6.9 ms late. A catching-up timer then reads samples 101
    and 102 at once (10 us apart) and 103 on time; an rclpy-like timer skips the missed
    periods: 101 and 102 are never read."""
    on_time = P_NS * np.arange(1000)
    late = on_time[100] + LATE_NS
    if skip_missed:
        return np.concatenate([on_time[:100], [late], on_time[103:]])
    return np.concatenate([on_time[:100], [late, late + 10_000, late + 20_000],
                           on_time[103:]])


def test_a_late_sample_the_stream_catches_up_loses_nothing():
    """Intervals 9.4, 0.01, 0.01, 0.58 ms, then 2.5 ms: the first is over 1.5 periods, but
    counted from sample 99, sample 103 is where 4 periods put it: nothing is missing. The
    jitter max is that interval's 6.9 ms off the period."""
    stats = StreamStats("/imu/data", period_s=P_NS * 1e-9)
    for part in np.array_split(read_times(skip_missed=False), 7):  # batches: any cut
        stats.accept(part)
    report = stats.report()
    assert report["lost_samples"] == 0 and report["gaps"] == 0
    assert report["jitter_max_s"] == pytest.approx(LATE_NS * 1e-9)
    assert stats.holes_between(0, 1e12) == []


def test_periods_a_timer_skipped_are_lost_samples():
    """The rclpy-like timer: samples 101 and 102 were never taken, 2 lost in one hole
    from sample 99 (at 99 P) to the late sample 100."""
    stats = StreamStats("/imu/data")
    stats.accept(read_times(skip_missed=True))
    report = stats.report()
    assert report["lost_samples"] == 2 and report["gaps"] == 1
    (hole,) = stats.holes_between(0, 1e12)
    assert (hole.start_ns, hole.end_ns, hole.missing) == (99 * P_NS, 100 * P_NS + LATE_NS, 2)


def test_a_hole_still_being_judged_counts_what_it_lost_so_far():
    """Right after a long interval the loss is provisional (the stream may still catch
    up); once a sample comes CATCHUP_S after it, it is final."""
    stamps = read_times(skip_missed=False)
    stats = StreamStats("/imu/data", period_s=P_NS * 1e-9)
    stats.accept(stamps[:101])  # up to the late sample: 3 periods' worth look missing
    assert stats.lost == 3 and stats.gaps == 1
    stats.accept(stamps[101:104])  # the catch-up
    assert stats.lost == 0 and stats.gaps == 0
    assert stats.undecided(0, 1e12)
    stats.accept(stamps[104:104 + round(CATCHUP_S / 2.5e-3) + 3])
    assert not stats.undecided(0, 1e12)
    assert stats.lost == 0 and stats.report()["gaps"] == 0


def test_a_late_read_just_before_the_end_is_not_counted_lost():
    """The stream ends 5 samples after the late sample 100 (a calibration that finishes,
    a bag that closes): nothing came CATCHUP_S after the long interval, so it cannot be
    told from jitter. The totals count no loss and name one unjudged interval; a window
    over it still sees the hole with what it lost so far (the cautious side)."""
    stamps = read_times(skip_missed=True)[:105]  # the rclpy-like timer: 2 really missing
    stats = StreamStats("/imu/data", period_s=P_NS * 1e-9)
    stats.accept(stamps)
    report = stats.report()
    assert report["lost_samples"] == 0 and report["gaps"] == 0
    assert report["unjudged_gaps"] == 1
    (hole,) = stats.holes_between(0, 1e12)
    assert hole.missing == 2
    judged = StreamStats("/imu/data", period_s=P_NS * 1e-9)
    judged.accept(read_times(skip_missed=True))  # the same hole, CATCHUP_S of samples after
    assert judged.report()["unjudged_gaps"] == 0 and judged.report()["lost_samples"] == 2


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


def test_clock_drift_ignores_a_loaded_stretch_that_delays_every_sample():
    """50 ppm fast, 30 s at 250 Hz, latency 0.1-0.3 ms, but for 6 s in the second half (a
    loaded host) every sample is 5-15 ms late. Latency only adds delay, so the envelope
    (Moon et al. 1999) keeps 50 ppm; a least-squares line through the same per-second
    points tilts by about 80 ppm (the hand figure: a 10 ms dip over 6 of 30 s, centred
    7.5 s after the middle, over the points' spread of x: 6 x 10 ms x 7.5 s / 2250 s^2)."""
    rng = np.random.default_rng(3)
    true = np.arange(0, 30, 1 / 250)
    stamps = (1.7e9 + true * (1 + 50e-6)) * 1e9
    latency = rng.uniform(1e-4, 3e-4, len(true))
    loaded = (true >= 19.5) & (true < 25.5)
    latency[loaded] += rng.uniform(5e-3, 15e-3, int(loaded.sum()))
    received = (1.7e9 + true + latency) * 1e9
    stats = StreamStats("/imu/data")
    for part in np.array_split(np.arange(len(true)), 30):
        stats.accept(stamps[part].astype(np.int64), received[part].astype(np.int64))
    assert stats.clock_drift_ppm() == pytest.approx(50.0, abs=3.0)
    # the control: least squares through the least delayed sample of each second
    x, y = (received - received[0]) * 1e-9, (stamps - stamps[0]) * 1e-9
    best = [np.argmax(np.where(np.floor(x) == b, y - x, -np.inf)) for b in range(30)]
    assert abs(np.polyfit(x[best], (y - x)[best], 1)[0] * 1e6 - 50.0) > 40.0
