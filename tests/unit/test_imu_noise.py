"""Allan-deviation noise synthesis (imu_node.noise, imu_node.noise_synthesis, imu_node.allan)
against independent numbers.

Expected levels are written out from IEEE Std 952-1997 Annex C, not taken from the module:
ARW N at tau = 1 s, quantisation Q at tau = sqrt(3) s, rate random walk K at tau = 3 s,
bias-instability floor 0.664 B, rate ramp R tau / sqrt(2), first-order Markov at tau = T.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from imu_node import noise
from imu_node.allan import overlapping_adev, plot_allan
from imu_node.noise_synthesis import NoiseGenerator

RATES_HZ = (100.0, 400.0)
DURATION_S = 2 * 3600.0
DEG = math.pi / 180.0
TOLERANCE = 0.10

Q_RAD = 2.0 * DEG / 3600.0  # 2 arcsec
N_SI = 0.1 * DEG / 60.0  # 0.1 deg/sqrt(h)
B_SI = 1.0 * DEG / 3600.0  # 1 deg/h
K_SI = 10.0 * DEG / 3600.0 / 60.0  # 10 deg/h/sqrt(h)
R_SI = 100.0 * DEG / 3600.0**2  # 100 deg/h^2
MARKOV_SIGMA, MARKOV_TAU = 5.0 * DEG / 3600.0, 5.0  # 5 deg/h, 5 s
# first-order Gauss-Markov ADEV at tau = T: sigma sqrt(2 [1 - (3 - 4/e + 1/e^2) / 2])
MARKOV_AT_T = MARKOV_SIGMA * math.sqrt(2.0 * (1.0 - (3.0 - 4.0 / math.e + math.e**-2) / 2.0))
FLOOR = 0.664 * B_SI

# term -> (parameters with only that term on, [(tau, expected ADEV)])
SINGLE_TERMS = {
    "quantisation": (noise.NoiseParams(quantisation=Q_RAD), [(math.sqrt(3.0), Q_RAD)]),
    "random_walk": (noise.NoiseParams(random_walk=N_SI), [(1.0, N_SI)]),
    "bias_instability": (
        noise.NoiseParams(bias_instability=B_SI, bias_instability_taus=(1.0, 100.0)),
        [(3.0, FLOOR), (10.0, FLOOR)],
    ),
    "rate_random_walk": (noise.NoiseParams(rate_random_walk=K_SI), [(3.0, K_SI)]),
    "rate_ramp": (noise.NoiseParams(rate_ramp=R_SI), [(100.0, R_SI * 100.0 / math.sqrt(2.0))]),
    "markov": (
        noise.NoiseParams(markov_sigma=MARKOV_SIGMA, markov_tau=MARKOV_TAU),
        [(MARKOV_TAU, MARKOV_AT_T)],
    ),
}
ALL_TERMS = noise.NoiseParams(
    quantisation=Q_RAD,
    random_walk=N_SI,
    bias_instability=B_SI,
    rate_random_walk=K_SI,
    rate_ramp=R_SI,
    markov_sigma=MARKOV_SIGMA,
    markov_tau=MARKOV_TAU,
)


@pytest.mark.parametrize("rate_hz", RATES_HZ)
@pytest.mark.parametrize("term", sorted(SINGLE_TERMS))
def test_two_hour_adev_matches_each_term_alone(term: str, rate_hz: float) -> None:
    params, checks = SINGLE_TERMS[term]
    static = NoiseGenerator(params, rate_hz, seed=2024).generate(int(DURATION_S * rate_hz))
    taus, adev = overlapping_adev(static, rate_hz, [tau for tau, _ in checks])
    for (tau, expected), used_tau, row in zip(checks, taus, adev):
        assert used_tau == pytest.approx(tau, abs=0.5 / rate_hz)
        ratio = row / expected
        assert np.all(np.abs(ratio - 1.0) < TOLERANCE), f"{term} at tau={tau}: {ratio}"


def test_expected_adev_closed_forms_at_characteristic_taus() -> None:
    def at(tau: float) -> dict[str, float]:
        return {k: float(v[0]) for k, v in noise.expected_adev(ALL_TERMS, [tau]).items()}

    assert at(math.sqrt(3.0))["quantisation"] == pytest.approx(Q_RAD, rel=1e-12)
    assert at(1.0)["random_walk"] == pytest.approx(N_SI, rel=1e-12)
    assert at(3.0)["rate_random_walk"] == pytest.approx(K_SI, rel=1e-12)
    assert at(math.sqrt(2.0))["rate_ramp"] == pytest.approx(R_SI, rel=1e-12)
    assert at(MARKOV_TAU)["markov"] == pytest.approx(MARKOV_AT_T, rel=1e-12)


def test_bias_instability_floor_is_flat_over_its_range_and_falls_outside() -> None:
    params = noise.NoiseParams(bias_instability=B_SI, bias_instability_taus=(2.0, 2000.0))
    inside = noise.expected_adev(params, np.geomspace(2.0, 2000.0, 300))["bias_instability"]
    assert np.all(np.abs(inside / FLOOR - 1.0) < 0.02)
    outside = noise.expected_adev(params, [2e-3, 2e6])["bias_instability"]
    assert np.all(outside < 0.5 * FLOOR)


def test_gauss_markov_avar_limits_are_random_walk_and_white() -> None:
    sigma, corr = 2.0, 50.0
    short, long = noise.gauss_markov_avar(sigma, corr, [1e-4, 1e5])
    assert short == pytest.approx((2.0 * sigma**2 / corr) * 1e-4 / 3.0, rel=1e-4)  # K^2 tau/3
    assert long == pytest.approx(2.0 * sigma**2 * corr / 1e5, rel=1e-3)  # N^2 / tau


def test_datasheet_unit_conversions() -> None:
    g = 9.80665
    assert noise.deg_per_sqrt_h_to_si(1.0) == pytest.approx(DEG / 60.0)
    assert noise.deg_per_h_to_si(3600.0) == pytest.approx(DEG)
    assert noise.deg_per_h_per_sqrt_h_to_si(1.0) == pytest.approx(DEG / 3600.0 / 60.0)
    assert noise.deg_per_h2_to_si(1.0) == pytest.approx(DEG / 3600.0**2)
    assert noise.deg_per_s_per_sqrt_hz_to_si(1.0 / 60.0) == pytest.approx(
        noise.deg_per_sqrt_h_to_si(1.0)
    )
    assert noise.arcsec_to_si(3600.0) == pytest.approx(DEG)
    assert noise.ug_to_si(1e6) == pytest.approx(g)
    assert noise.ug_per_sqrt_hz_to_si(1.0) == pytest.approx(1e-6 * g)
    assert noise.m_per_s_per_sqrt_h_to_si(60.0) == pytest.approx(1.0)
    assert noise.ug_per_sqrt_h_to_si(60.0) == pytest.approx(1e-6 * g)
    assert noise.ug_per_h_to_si(3600.0) == pytest.approx(1e-6 * g)


def test_datasheet_builders_convert_every_term() -> None:
    gyro = noise.gyro_noise(2.0, 0.1, 1.0, 10.0, 100.0, 5.0, MARKOV_TAU)
    assert (gyro.quantisation, gyro.random_walk, gyro.bias_instability) == pytest.approx(
        (Q_RAD, N_SI, B_SI)
    )
    assert (gyro.rate_random_walk, gyro.rate_ramp, gyro.markov_sigma) == pytest.approx(
        (K_SI, R_SI, MARKOV_SIGMA)
    )
    accel = noise.accel_noise(vrw_ug_per_sqrt_hz=100.0, bias_instability_ug=50.0)
    assert accel.random_walk == pytest.approx(100e-6 * 9.80665)
    assert accel.bias_instability == pytest.approx(50e-6 * 9.80665)


def test_datasheet_builders_refuse_an_unknown_a_repeated_or_an_extra_figure() -> None:
    with pytest.raises(TypeError, match=r"'arw_deg_per_sqrt' \(did you mean 'arw_deg_per_sqrt_h'"):
        noise.gyro_noise(arw_deg_per_sqrt=0.1)
    with pytest.raises(TypeError, match="'quantisation_m_per_s' given twice"):
        noise.accel_noise(1e-4, quantisation_m_per_s=1e-4)
    with pytest.raises(TypeError, match="9 datasheet figures given: expected at most 8"):
        noise.gyro_noise(*[0.0] * 9)


def test_same_seed_same_stream_different_seed_different_axes_independent() -> None:
    first = NoiseGenerator(ALL_TERMS, 200.0, seed=11).generate(4000)
    again = NoiseGenerator(ALL_TERMS, 200.0, seed=11).generate(4000)
    other = NoiseGenerator(ALL_TERMS, 200.0, seed=12).generate(4000)
    assert np.array_equal(first, again)
    assert not np.allclose(first, other)
    white = NoiseGenerator(noise.NoiseParams(random_walk=N_SI), 200.0, 11).generate(20000)
    correlation = np.corrcoef(white.T)
    assert np.all(np.abs(correlation[np.triu_indices(3, 1)]) < 0.05)


def test_chunked_generation_equals_one_shot() -> None:
    one_shot = NoiseGenerator(ALL_TERMS, 400.0, seed=5).generate(10_000)
    streaming = NoiseGenerator(ALL_TERMS, 400.0, seed=5)
    chunks = [streaming.generate(n) for n in (1, 0, 2499, 5000, 2500)]
    assert np.array_equal(one_shot, np.vstack(chunks))
    halves = NoiseGenerator(ALL_TERMS, 400.0, seed=5)
    assert np.array_equal(one_shot, np.vstack([halves.generate(5000), halves.generate(5000)]))


def test_switching_a_term_on_leaves_the_other_streams_unchanged() -> None:
    both = noise.NoiseParams(random_walk=N_SI, bias_instability=B_SI)
    alone = [noise.NoiseParams(random_walk=N_SI), noise.NoiseParams(bias_instability=B_SI)]
    total = NoiseGenerator(both, 100.0, seed=3).generate(3000)
    parts = [NoiseGenerator(p, 100.0, seed=3).generate(3000) for p in alone]
    assert np.array_equal(total, parts[0] + parts[1])


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"random_walk": -1e-3}, "noise.random_walk"),
        ({"bias_instability": float("nan")}, "noise.bias_instability"),
        ({"rate_random_walk": float("inf")}, "noise.rate_random_walk"),
        ({"markov_tau": 0.0}, "noise.markov_tau"),
        ({"bias_instability_taus": (10.0, 1.0)}, "noise.bias_instability_taus[1]"),
        ({"bias_instability_taus": (1.0,)}, "noise.bias_instability_taus"),
    ],
)
def test_out_of_range_parameters_are_refused_by_name(changes: dict, named: str) -> None:
    with pytest.raises(ValueError, match=named.replace("[", r"\[").replace("]", r"\]")):
        NoiseGenerator(noise.NoiseParams(**changes), 100.0)


def test_non_positive_rate_is_refused() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        NoiseGenerator(ALL_TERMS, 0.0)


def test_overlapping_adev_shapes_and_plot(tmp_path) -> None:
    samples = NoiseGenerator(ALL_TERMS, 100.0, seed=1).generate(20_000)
    taus, triad = overlapping_adev(samples, 100.0)
    _, single = overlapping_adev(samples[:, 0], 100.0, taus)
    assert triad.shape == (len(taus), 3)
    assert np.array_equal(single, triad[:, 0])
    path = plot_allan(
        taus, triad, noise.expected_adev(ALL_TERMS, taus), tmp_path / "adev.png", "t", "rad/s"
    )
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
