"""Inertial sensor noise from Allan-deviation terms: the terms' parameters (SI, and from
datasheet units) and their expected Allan deviation in closed form.

The noise term nu of eq (7)/(8) of the paper is the sum of the classic Allan-variance terms
of IEEE Std 952-1997 Annex C (also IEEE Std 647 Annex, IEEE Std 1293 for accelerometers),
the synthesis the paper's Figure 10 illustrates (imu_node.noise_synthesis). SI units inside;
"rate" means rad/s for a gyro and m/s^2 for an accelerometer.

| term             | symbol | SI unit (gyro / accel)   | Allan deviation sigma(tau)          |
|------------------|--------|--------------------------|-------------------------------------|
| quantisation     | Q      | rad / (m/s)              | sqrt(3) Q / tau                     |
| random_walk      | N      | rad/sqrt(s) / m/s/sqrt(s)| N / sqrt(tau)                       |
| bias_instability | B      | rad/s / m/s^2            | 0.664 B (flat over a tau range)     |
| rate_random_walk | K      | rad/s/sqrt(s) / ...      | K sqrt(tau / 3)                     |
| rate_ramp        | R      | rad/s^2 / m/s^3          | R tau / sqrt(2)                     |
| markov           | s, T   | rad/s / m/s^2, s         | exact first-order Gauss-Markov AVAR |
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike

from labtwin.params import did_you_mean
from labtwin.units import DEG, HOUR, STANDARD_GRAVITY

BIAS_INSTABILITY_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.664, IEEE 952 Annex C
TERMS = (
    "quantisation",
    "random_walk",
    "bias_instability",
    "rate_random_walk",
    "rate_ramp",
    "markov",
)
_GM_PER_DECADE = 1.0  # Gauss-Markov processes per decade of tau in the bias-instability fit
_GM_PEAK = 1.8926  # tau / T where a first-order Gauss-Markov ADEV peaks
_FIT_POINTS = 200
Figure = float | tuple[float, float]  # a datasheet figure: a term's value, or a tau range


# --- datasheet units -> SI ----------------------------------------------------------------


def arcsec_to_si(value: float) -> float:
    """Gyro quantisation Q: arcsec -> rad."""
    return value * DEG / HOUR


def deg_per_s_to_si(value: float) -> float:
    """Rate: deg/s -> rad/s."""
    return value * DEG


def deg_per_sqrt_h_to_si(value: float) -> float:
    """Angle random walk N: deg/sqrt(h) -> rad/sqrt(s) (= rad/s/sqrt(Hz))."""
    return value * DEG / 60.0


def deg_per_s_per_sqrt_hz_to_si(value: float) -> float:
    """Gyro rate noise density: deg/s/sqrt(Hz) -> rad/sqrt(s)."""
    return value * DEG


def deg_per_h_to_si(value: float) -> float:
    """Gyro bias / bias instability B / Markov sigma: deg/h -> rad/s."""
    return value * DEG / HOUR


def deg_per_h_per_sqrt_h_to_si(value: float) -> float:
    """Rate random walk K: deg/h/sqrt(h) -> rad/s/sqrt(s)."""
    return value * DEG / HOUR / 60.0


def deg_per_h2_to_si(value: float) -> float:
    """Gyro rate ramp R: deg/h^2 -> rad/s^2."""
    return value * DEG / HOUR**2


def ug_to_si(value: float) -> float:
    """Accel bias / bias instability B / Markov sigma: micro-g -> m/s^2."""
    return value * 1e-6 * STANDARD_GRAVITY


def ug_per_sqrt_hz_to_si(value: float) -> float:
    """Velocity random walk N: micro-g/sqrt(Hz) -> m/s^2/sqrt(Hz) (= m/s/sqrt(s))."""
    return value * 1e-6 * STANDARD_GRAVITY


def m_per_s_per_sqrt_h_to_si(value: float) -> float:
    """Velocity random walk N: m/s/sqrt(h) -> m/s/sqrt(s)."""
    return value / 60.0


def ug_per_sqrt_h_to_si(value: float) -> float:
    """Acceleration random walk K: micro-g/sqrt(h) -> m/s^2/sqrt(s)."""
    return value * 1e-6 * STANDARD_GRAVITY / 60.0


def ug_per_h_to_si(value: float) -> float:
    """Accel rate ramp R: micro-g/h -> m/s^3."""
    return value * 1e-6 * STANDARD_GRAVITY / HOUR


# --- parameters -----------------------------------------------------------------------------


def check_range(
    name: str, value: object, low: float, high: float = math.inf, *, low_open: bool = False
) -> None:
    """Raise ValueError naming the parameter unless value is a finite real in [low, high]."""
    bound = f"({low}, {high}]" if low_open else f"[{low}, {high}]"
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a real number; allowed {bound}") from None
    below = number <= low if low_open else number < low
    if not math.isfinite(number) or below or number > high:
        raise ValueError(f"{name} = {value!r} is out of range; allowed finite values in {bound}")


@dataclass(frozen=True)
class NoiseParams:
    """Allan-deviation noise terms of one triad, SI units (see the module table); 0 = off."""

    quantisation: float = 0.0  # Q: rad (gyro) or m/s (accel)
    random_walk: float = 0.0  # N: rad/sqrt(s) or m/s/sqrt(s)
    bias_instability: float = 0.0  # B: rad/s or m/s^2 (ADEV floor = 0.664 B)
    rate_random_walk: float = 0.0  # K: rad/s/sqrt(s) or m/s^2/sqrt(s)
    rate_ramp: float = 0.0  # R: rad/s^2 or m/s^3
    markov_sigma: float = 0.0  # stationary std of the correlated noise: rad/s or m/s^2
    markov_tau: float = 100.0  # its correlation time T, s
    # s, extent of the flat 0.664 B floor; keep the low end >= 10 sample intervals
    bias_instability_taus: tuple[float, float] = (1.0, 1000.0)

    def amplitude(self, term: str) -> float:
        """The amplitude that switches a term of TERMS on (> 0) or off (0)."""
        return self.markov_sigma if term == "markov" else getattr(self, term)

    def enabled_terms(self) -> tuple[str, ...]:
        """Terms with a non-zero amplitude, in TERMS order."""
        return tuple(term for term in TERMS if self.amplitude(term) > 0.0)

    def validate(self, name: str = "noise") -> None:
        """Raise ValueError naming the first parameter out of its allowed range."""
        for field in fields(self):
            if field.name != "bias_instability_taus":
                low_open = field.name == "markov_tau"
                check_range(
                    f"{name}.{field.name}", getattr(self, field.name), 0.0, low_open=low_open
                )
        taus = self.bias_instability_taus
        if not isinstance(taus, (tuple, list)) or len(taus) != 2:
            raise ValueError(f"{name}.bias_instability_taus = {taus!r}; expected (low, high) in s")
        check_range(f"{name}.bias_instability_taus[0]", taus[0], 0.0, low_open=True)
        check_range(f"{name}.bias_instability_taus[1]", taus[1], float(taus[0]), low_open=True)


def _si_already(value: float) -> float:
    """A datasheet figure stated in SI (accelerometer quantisation in m/s, times in s)."""
    return value


# How datasheets state each term: NoiseParams field -> (gyro keyword, its unit to SI), (accel
# keyword, its unit to SI); the order of gyro_noise's and accel_noise's figures, which end
# with markov_tau_s and bias_instability_taus_s (TIMES, s) for both kinds.
DATASHEET = {
    "quantisation": (("quantisation_arcsec", arcsec_to_si), ("quantisation_m_per_s", _si_already)),
    "random_walk": (("arw_deg_per_sqrt_h", deg_per_sqrt_h_to_si),
                    ("vrw_ug_per_sqrt_hz", ug_per_sqrt_hz_to_si)),
    "bias_instability": (("bias_instability_deg_per_h", deg_per_h_to_si),
                         ("bias_instability_ug", ug_to_si)),
    "rate_random_walk": (("rrw_deg_per_h_per_sqrt_h", deg_per_h_per_sqrt_h_to_si),
                         ("rrw_ug_per_sqrt_h", ug_per_sqrt_h_to_si)),
    "rate_ramp": (("rate_ramp_deg_per_h2", deg_per_h2_to_si),
                  ("rate_ramp_ug_per_h", ug_per_h_to_si)),
    "markov_sigma": (("markov_sigma_deg_per_h", deg_per_h_to_si), ("markov_sigma_ug", ug_to_si)),
}
TIMES = {"markov_tau": "markov_tau_s", "bias_instability_taus": "bias_instability_taus_s"}
GYRO, ACCEL = 0, 1  # DATASHEET's columns


def _figures(kind: int) -> dict[str, tuple[str, Callable[[float], float]]]:
    """Keyword -> (NoiseParams field, conversion to SI) of one DATASHEET column, in order."""
    figures = {row[kind][0]: (name, row[kind][1]) for name, row in DATASHEET.items()}
    return figures | {keyword: (name, _si_already) for name, keyword in TIMES.items()}


def _from_datasheet(kind: int, figures: tuple[Figure, ...], named: dict[str, Figure]
                   ) -> NoiseParams:
    """SI NoiseParams from datasheet figures given in DATASHEET order or by keyword; a term
    not given keeps NoiseParams' default (off; markov_tau 100 s, the taus 1 s to 1000 s)."""
    known = _figures(kind)
    if len(figures) > len(known):
        raise TypeError(f"{len(figures)} datasheet figures given: expected at most {len(known)} "
                        f"({', '.join(known)})")
    given = dict(zip(known, figures))
    for keyword, value in named.items():
        if keyword not in known:
            raise TypeError(f"unknown datasheet figure {keyword!r}{did_you_mean(keyword, known)}"
                            f"; known: {', '.join(known)}")
        if keyword in given:
            raise TypeError(f"datasheet figure {keyword!r} given twice")
        given[keyword] = value
    return NoiseParams(**{known[k][0]: known[k][1](v) for k, v in given.items()})


def gyro_noise(*figures: Figure, **named: Figure) -> NoiseParams:
    """Gyro noise from datasheet units (IEEE 952 Annex C names: DATASHEET's gyro column,
    quantisation_arcsec, arw_deg_per_sqrt_h, ..., then TIMES) to SI NoiseParams."""
    return _from_datasheet(GYRO, figures, named)


def accel_noise(*figures: Figure, **named: Figure) -> NoiseParams:
    """Accelerometer noise from datasheet units (IEEE 1293 names: DATASHEET's accel column,
    quantisation_m_per_s, vrw_ug_per_sqrt_hz, ..., then TIMES) to SI NoiseParams.

    A VRW given in m/s/sqrt(h) converts with m_per_s_per_sqrt_h_to_si; rrw_ug_per_sqrt_h is the
    acceleration random walk K (the accelerometer analogue of the gyro rate random walk).
    """
    return _from_datasheet(ACCEL, figures, named)


# --- expected Allan deviation ---------------------------------------------------------------


def gauss_markov_avar(sigma: float, corr_time: float, taus: ArrayLike) -> np.ndarray:
    """Exact AVAR of a first-order Gauss-Markov process (IEEE 952 Annex C, Markov noise).

    sigma^2(tau) = 2 s^2 T / tau [1 - T / (2 tau) (3 - 4 exp(-tau/T) + exp(-2 tau/T))], with s
    the stationary std and T the correlation time; a series is used for tau << T.
    """
    taus = np.asarray(taus, dtype=float)
    x = taus / corr_time
    with np.errstate(divide="ignore", invalid="ignore"):
        closed = 1.0 - (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x)) / (2.0 * x)
    series = x**2 / 3.0 - x**3 / 4.0 + 7.0 * x**4 / 60.0 - x**5 / 24.0
    return 2.0 * sigma**2 * corr_time / taus * np.where(x < 1e-2, series, closed)


def fit_bias_instability(
    bias_instability: float, taus_range: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """(sigmas, correlation times) of the Gauss-Markov sum whose ADEV is 0.664 B over taus_range.

    One process per decade, T log-spaced so that the ADEV peaks (tau = 1.89 T) cover the range
    with half a step beyond each end; variances by non-negative least squares on the relative
    AVAR error over a log tau grid (IEEE 952 Annex C flicker floor 0.664 B).
    """
    low, high = (float(t) for t in taus_range)
    count = math.ceil(math.log10(high / low) * _GM_PER_DECADE) + 2
    half_step = 0.5 / _GM_PER_DECADE
    corr_times = np.logspace(
        math.log10(low / _GM_PEAK) - half_step, math.log10(high / _GM_PEAK) + half_step, count
    )
    grid = np.geomspace(low, high, _FIT_POINTS)
    design = np.stack([gauss_markov_avar(1.0, t, grid) for t in corr_times], axis=1)
    from scipy.optimize import nnls  # here: scipy.optimize and .signal take ~0.7 s to
    # import, and an ideal sensor (and the runner's scenario check) needs neither

    variances, _ = nnls(design / BIAS_INSTABILITY_FLOOR**2, np.ones(grid.size))
    keep = variances > 0.0
    return bias_instability * np.sqrt(variances[keep]), corr_times[keep]


def term_avar(params: NoiseParams, term: str, taus: ArrayLike) -> np.ndarray:
    """Closed-form AVAR of one term of TERMS (IEEE 952 Annex C) at the given taus, SI."""
    taus = np.asarray(taus, dtype=float)
    if term == "quantisation":
        return 3.0 * params.quantisation**2 / taus**2
    if term == "random_walk":
        return params.random_walk**2 / taus
    if term == "bias_instability":
        sigmas, corr_times = fit_bias_instability(
            params.bias_instability, params.bias_instability_taus
        )
        return sum(gauss_markov_avar(s, t, taus) for s, t in zip(sigmas, corr_times))
    if term == "rate_random_walk":
        return params.rate_random_walk**2 * taus / 3.0
    if term == "rate_ramp":
        return params.rate_ramp**2 * taus**2 / 2.0
    if term == "markov":
        return gauss_markov_avar(params.markov_sigma, params.markov_tau, taus)
    raise ValueError(f"unknown noise term {term!r}; known: {', '.join(TERMS)}")


def sample_variance(params: NoiseParams, rate_hz: float) -> float:
    """Variance of one output sample at rate_hz due to the terms that are white at the
    sample level, as synthesised below (SI rate units squared):

    * random walk: white rate of std N / sqrt(dt): N^2 rate;
    * quantisation: (e_k - e_{k-1}) / dt with e_k ~ N(0, Q^2): 2 Q^2 rate^2 (IEEE 952's Q,
      AVAR 3 Q^2 / tau^2; an angle LSB q gives Q = q / sqrt(12)).

    The correlated terms (bias instability, Markov, rate random walk, rate ramp) are left
    out: they wander slowly like a bias rather than adding scatter from sample to sample.
    """
    check_range("rate_hz", rate_hz, 0.0, low_open=True)
    return params.random_walk**2 * rate_hz + 2.0 * (params.quantisation * rate_hz) ** 2


def expected_adev(params: NoiseParams, taus: ArrayLike) -> dict[str, np.ndarray]:
    """Expected Allan deviation of each enabled term at taus (their RSS is the total)."""
    return {term: np.sqrt(term_avar(params, term, taus)) for term in params.enabled_terms()}
