"""Turntable servo error models: resolver, tracking error, rate stability (paper section 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labtwin.lab_motion import JointMotion
from turntable_node import imperfections as im

DEG = math.pi / 180.0
ARCSEC = DEG / 3600.0
RATE = 40.0 * DEG  # rad/s: one turn in 9 s


def _constant_rate(duration: float, dt: float = 1e-3, rate: float = RATE,
                   start: float = 0.0) -> tuple[np.ndarray, JointMotion]:
    n = round(duration / dt) + 1
    t = np.arange(n) * dt
    pos = np.stack([0.3 + rate * t, 0.1 + 0.0 * t, -1.0 + 0.5 * rate * t], -1)
    vel = np.tile([rate, 0.0, 0.5 * rate], (n, 1))
    return t + start, JointMotion(pos, vel, np.zeros((n, 3)))


def test_defaults_are_off() -> None:
    t, ideal = _constant_rate(2.0)
    true, meas = im.apply(t, ideal, im.Imperfections())
    for a, b in ((true, ideal), (meas, ideal)):
        for name in ("position", "velocity", "acceleration"):
            assert np.array_equal(getattr(a, name), getattr(b, name))


def test_zero_rate_stability_terms_leave_the_axis_exact() -> None:
    """A rate stability with only zero ripple amplitudes is ideal (the node's fast path);
    a mean-rate error of 1 ppm is not, and scales the angle by exactly 1 + 1e-6."""
    assert im.RateStability((1, 2), (0.0, 0.0), (0.3, 0.0)).is_ideal
    t, ideal = _constant_rate(2.0)
    axes = im.AxisImperfections(rate=im.RateStability(mean_error=1e-6))
    assert not axes.rate.is_ideal
    true = im.true_motion(t, ideal, im.Imperfections(outer=axes))
    np.testing.assert_array_equal(true.position[:, 0], ideal.position[:, 0] * (1 + 1e-6))
    assert np.array_equal(true.position[:, 1:], ideal.position[:, 1:])


def test_resolver_harmonics_noise_and_quantisation() -> None:
    t, ideal = _constant_rate(9.0)
    res = im.ResolverError(orders=(1, 4), amplitude=(1.0 * ARCSEC, 0.3 * ARCSEC),
                           phase=(0.2, -1.0))
    meas = im.measured_motion(ideal, im.Imperfections(outer=im.AxisImperfections(resolver=res)))
    th = ideal.position[:, 0]
    expected = 1.0 * ARCSEC * np.sin(th + 0.2) + 0.3 * ARCSEC * np.sin(4 * th - 1.0)
    assert meas.position[:, 0] - th == pytest.approx(expected, abs=1e-15)
    # the reported rate is the derivative of the reported angle (noise-free part)
    rate_expected = RATE * (1 + 1.0 * ARCSEC * np.cos(th + 0.2)
                            + 1.2 * ARCSEC * np.cos(4 * th - 1.0))
    assert meas.velocity[:, 0] == pytest.approx(rate_expected, rel=1e-15)
    assert np.array_equal(meas.position[:, 1:], ideal.position[:, 1:])
    # white noise: seeded, the requested sigma, chunk-invariant by absolute sample index
    noisy = im.Imperfections(inner=im.AxisImperfections(
        resolver=im.ResolverError(noise=0.2 * ARCSEC, seed=5)))
    whole = im.measured_motion(ideal, noisy).position[:, 2] - ideal.position[:, 2]
    assert np.std(whole) == pytest.approx(0.2 * ARCSEC, rel=0.03)
    parts = []
    for lo, hi in ((0, 1000), (1000, 1001), (1001, 5000), (5000, len(t))):
        sub = JointMotion(ideal.position[lo:hi], ideal.velocity[lo:hi], ideal.acceleration[lo:hi])
        parts.append(im.measured_motion(sub, noisy, start_index=lo).position[:, 2])
    assert np.array_equal(np.concatenate(parts) - ideal.position[:, 2], whole)
    other = im.Imperfections(inner=im.AxisImperfections(
        resolver=im.ResolverError(noise=0.2 * ARCSEC, seed=6)))
    assert not np.allclose(im.measured_motion(ideal, other).position[:, 2] - ideal.position[:, 2],
                           whole)
    # quantisation to a 2^-20 turn LSB
    lsb = 2 * np.pi / 2 ** 20
    q = im.Imperfections(middle=im.AxisImperfections(resolver=im.ResolverError(resolution=lsb)))
    got = im.measured_motion(ideal, q).position[:, 1]
    assert np.allclose(got / lsb, np.round(got / lsb), atol=1e-6)
    assert np.abs(got - ideal.position[:, 1]).max() <= lsb / 2


def test_tracking_error_is_band_limited_seeded_and_consistent() -> None:
    trk = im.TrackingError(rms=1.0 * ARCSEC, bandwidth=2.0, seed=3)
    t = np.arange(0.0, 600.0, 0.01)
    e = trk.signal(t, 0)[0]
    assert np.sqrt(np.mean(e * e)) == pytest.approx(1.0 * ARCSEC, rel=0.1)
    assert np.abs(e).max() <= trk.peak(0)  # a (conservative) bound: sum of amplitudes
    assert np.abs(e).max() < 5 * ARCSEC  # the paper: typically below 5"
    # derivatives agree with central differences
    h = 1e-4
    for ti in (1.0, 77.7, 301.3):
        ep, _, _ = trk.signal(np.array([ti + h]), 0)
        em, _, _ = trk.signal(np.array([ti - h]), 0)
        e0, d0, dd0 = trk.signal(np.array([ti]), 0)
        assert d0[0] == pytest.approx((ep[0] - em[0]) / (2 * h), rel=1e-6, abs=1e-13)
        assert dd0[0] == pytest.approx((ep[0] - 2 * e0[0] + em[0]) / h ** 2, rel=1e-4, abs=1e-9)
    # band limit: no power above the bandwidth
    spectrum = np.abs(np.fft.rfft(e * np.hanning(len(e))))
    freq = np.fft.rfftfreq(len(e), 0.01)
    assert spectrum[freq > 2.5].max() < 1e-3 * spectrum.max()
    # axes have independent streams; a function of absolute time (chunk-invariant)
    assert not np.allclose(trk.signal(t[:100], 0)[0], trk.signal(t[:100], 1)[0])
    assert np.array_equal(trk.signal(t[500:600], 2)[0], trk.signal(t, 2)[0][500:600])


def test_true_motion_derivatives_are_consistent() -> None:
    imp = im.Imperfections.typical(seed=1)
    dt = 2e-4
    t = np.arange(0.0, 4.0, dt)
    a, f = 0.8, 0.4 * 2 * np.pi
    pos = np.stack([RATE * t, a * np.sin(f * t), -0.3 * RATE * t], -1)
    vel = np.stack([RATE + 0 * t, a * f * np.cos(f * t), -0.3 * RATE + 0 * t], -1)
    acc = np.stack([0 * t, -a * f * f * np.sin(f * t), 0 * t], -1)
    true = im.true_motion(t, JointMotion(pos, vel, acc), imp)
    # the added errors (true - ideal) and their rates/accelerations agree with differences
    dp, dv, da = true.position - pos, true.velocity - vel, true.acceleration - acc
    assert np.abs(dp).max() > 1 * ARCSEC
    assert np.abs(dv[1:-1] - (dp[2:] - dp[:-2]) / (2 * dt)).max() < 1e-8
    assert np.abs(da[1:-1] - (dv[2:] - dv[:-2]) / (2 * dt)).max() < 5e-8


def test_positioning_error_of_the_typical_set_is_below_5_arcsec() -> None:
    t, ideal = _constant_rate(90.0, dt=2e-3)
    true, meas = im.apply(t, ideal, im.Imperfections.typical(seed=2))
    err = np.abs(true.position - ideal.position)
    assert err.max() < 5 * ARCSEC
    assert err.max() > 1 * ARCSEC  # and it is actually there
    assert np.abs(meas.position - true.position).max() < 3 * ARCSEC


def test_rate_stability_2ppm_over_one_full_turn() -> None:
    # 40 deg/s: one turn = 9 s = 9000 samples at 1 kHz; three turns plus a bit
    t, ideal = _constant_rate(30.0)
    ripple = im.RateStability(orders=(1, 2, 16), ripple=(1e-5, 5e-6, 5e-5), phase=(0.0, 1.0, 2.0))
    imp = im.Imperfections(outer=im.AxisImperfections(
        rate=ripple, tracking=im.TrackingError(rms=0.3 * ARCSEC, bandwidth=2.0, seed=4)))
    true = im.true_motion(t, ideal, imp)
    rate_error = true.velocity[:, 0] / RATE - 1.0
    assert np.abs(rate_error).max() > 50e-6  # tens of ppm of ripple within the turn ...
    turn = im.turn_rate_error(t, true.position[:, 0], RATE)
    assert len(turn) == len(t) - 9000
    assert np.abs(turn).max() < 2e-6  # ... but every full-turn average is within 2 ppm
    # by hand, index-exact: (theta(t + 9 s) - theta(t)) / (2 pi) - 1
    i = np.arange(0, len(t) - 9000, 997)
    direct = (true.position[i + 9000, 0] - true.position[i, 0]) / (2 * np.pi) - 1.0
    assert turn[i] == pytest.approx(direct, abs=1e-12)
    # the ripple alone averages out exactly; a mean-rate error shows up one to one
    only = im.Imperfections(outer=im.AxisImperfections(rate=ripple))
    assert np.abs(im.turn_rate_error(t, im.true_motion(t, ideal, only).position[:, 0], RATE)
                  ).max() < 1e-12
    biased = im.Imperfections(outer=im.AxisImperfections(rate=im.RateStability(
        (1, 2, 16), (1e-5, 5e-6, 5e-5), (0.0, 1.0, 2.0), mean_error=1.5e-6)))
    turn = im.turn_rate_error(t, im.true_motion(t, ideal, biased).position[:, 0], RATE)
    assert turn == pytest.approx(np.full(len(turn), 1.5e-6), abs=1e-12)
    # the inner axis at half the rate is untouched
    assert np.array_equal(true.position[:, 2], ideal.position[:, 2])


def test_chunked_true_motion_matches_whole() -> None:
    imp = im.Imperfections.typical(seed=9)
    t, ideal = _constant_rate(3.0, start=1234.5)
    whole_true, whole_meas = im.apply(t, ideal, imp, start_index=100)
    for lo, hi in ((0, 700), (700, 2001), (2001, len(t))):
        sub = JointMotion(ideal.position[lo:hi], ideal.velocity[lo:hi], ideal.acceleration[lo:hi])
        true, meas = im.apply(t[lo:hi], sub, imp, start_index=100 + lo)
        assert np.array_equal(true.position, whole_true.position[lo:hi])
        assert np.array_equal(meas.position, whole_meas.position[lo:hi])


@pytest.mark.parametrize("build, name", [
    (lambda: im.ResolverError(noise=-1e-6), "ResolverError.noise"),
    (lambda: im.ResolverError(orders=(1.5,), amplitude=(1e-6,), phase=(0.0,)),
     "ResolverError.orders"),
    (lambda: im.ResolverError(orders=(1, 2), amplitude=(1e-6,), phase=(0.0,)), "ResolverError"),
    (lambda: im.ResolverError(orders=(1,), amplitude=(5.0,), phase=(0.0,)),
     "ResolverError.amplitude"),
    (lambda: im.TrackingError(rms=float("nan")), "TrackingError.rms"),
    (lambda: im.TrackingError(bandwidth=0.0), "TrackingError.bandwidth"),
    (lambda: im.TrackingError(components=0), "TrackingError.components"),
    (lambda: im.RateStability(orders=(0,), ripple=(1e-5,), phase=(0.0,)),
     "RateStability.orders"),
    (lambda: im.RateStability(mean_error=0.1), "RateStability.mean_error"),
    (lambda: im.ResolverError(seed=-1), "ResolverError.seed"),
])
def test_validation_names_the_parameter(build, name: str) -> None:
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        build()


def test_turn_rate_error_needs_a_full_turn() -> None:
    t, ideal = _constant_rate(5.0)
    with pytest.raises(ValueError, match="shorter than one turn"):
        im.turn_rate_error(t, ideal.position[:, 0], RATE)
    with pytest.raises(ValueError, match="rate"):
        im.turn_rate_error(t, ideal.position[:, 0], 0.0)
