"""Overlapping Allan deviation of rate data and the measured-vs-model plot (paper Figure 10).

The overlapping estimator is allantools.oadev (NIST SP 1065 eq 11) on rate samples given as
data_type "freq"; the plot draws each axis beside the expected curve of each noise term
(noise.expected_adev) and their root-sum-square, on log-log axes, to a PNG with matplotlib's
Agg canvas (no pyplot, no GUI).

For a recording with table moves (its static segments: imu_node.allan_segments),
`pooled_adev` pools the ADEV of several segments without a difference across a move, and
`noise_coefficients` reads kalibr's white-noise density N (the -1/2 slope line at tau = 1 s)
and random walk K (the +1/2 line at tau = 3 s) off the curve, each with its confidence
(IEEE Std 952-1997 Annex C; kalibr wiki "IMU Noise Model").
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import allantools
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

AXIS_LABELS = ("x", "y", "z")


def overlapping_adev(
    x: ArrayLike, rate_hz: float, taus: ArrayLike | str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(taus, adev) of rate samples x, (N,) or (N, 3): allantools.oadev, data_type 'freq'.

    taus in s (rounded by allantools to multiples of 1/rate_hz and returned as used), or an
    allantools keyword ("octave", "decade", "all"); None means "octave". adev has x's shape
    after the first axis: (M,) or (M, 3), in x's units.
    """
    data = np.asarray(x, dtype=float)
    columns = data.reshape(len(data), -1)
    chosen = "octave" if taus is None else taus
    if not isinstance(chosen, str):
        chosen = np.asarray(chosen, dtype=float)
    results = [
        allantools.oadev(column, rate=rate_hz, data_type="freq", taus=chosen)
        for column in columns.T
    ]
    adev = np.stack([result[1] for result in results], axis=1)
    return results[0][0], adev if data.ndim == 2 else adev[:, 0]


def plot_allan(
    taus: ArrayLike,
    adev_by_axis: ArrayLike,
    expected_terms: dict[str, ArrayLike],
    path: str | Path,
    title: str,
    unit_label: str,
) -> Path:
    """Log-log PNG of measured ADEV per axis (columns of adev_by_axis) vs expected terms.

    expected_terms maps a term name to its ADEV at the same taus; their RSS is drawn as the
    model total. Returns the written path.
    """
    taus = np.asarray(taus, dtype=float)
    measured = np.asarray(adev_by_axis, dtype=float).reshape(len(taus), -1)
    figure = Figure(figsize=(8.0, 5.5))
    FigureCanvasAgg(figure)  # Agg canvas, no pyplot state: safe inside a ROS process
    axes = figure.subplots()
    for column, label in zip(measured.T, AXIS_LABELS):
        axes.loglog(taus, column, linewidth=1.8, label=f"measured {label}")
    curves = {name: np.asarray(curve, dtype=float) for name, curve in expected_terms.items()}
    for name, curve in curves.items():
        axes.loglog(taus, curve, linestyle="--", linewidth=1.0, label=f"model: {name}")
    if curves:
        total = np.sqrt(sum(curve**2 for curve in curves.values()))
        axes.loglog(taus, total, color="black", linestyle=":", linewidth=2.0, label="model total")
    axes.set_ylim(bottom=0.1 * np.nanmin(measured))  # show the decades the data occupies
    axes.set_title(title)
    axes.set_xlabel("averaging time tau [s]")
    axes.set_ylabel(f"Allan deviation [{unit_label}]")
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize="small")
    path = Path(path)
    figure.savefig(path, dpi=120, bbox_inches="tight")
    return path


# --- pooled ADEV, slope-line coefficients (kalibr) -----------------------------------------

STOP_RATIO = 4  # largest tau = segment / 4 (Stable32's stop ratio for oadev)
POWERS = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])  # AVAR ~ tau^n: Q, N, B (flat), K, R
DOMINANCE = 0.9  # a term's region: where it carries >= this share of the fitted AVAR
MIN_REGION_POINTS = 2  # grid points (0.1 decade apart) a slope region needs
FIT_ITERATIONS = 4  # reweightings of the power-law fit
FIT_MIN_PERIODS = 10  # below 10 sample intervals anti-alias filters and LSBs shape the curve


def pooled_adev(segments: list[np.ndarray], rate_hz: float, taus: ArrayLike
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(taus, adev, rel_error) of rate data in separate segments, (N_s, 3) each.

    At each tau the overlapping AVAR (allantools.oadev, NIST SP 1065 eq 11) of every segment
    of at least STOP_RATIO tau is pooled over all its N - 2m second differences, so no
    difference straddles a gap or a move. rel_error is the 1-sigma relative error of the ADEV,
    1 / sqrt(2 (sum_s n_s / m - 1)) (IEEE Std 952-1997 Annex C.2 for the non-overlapping
    estimator: conservative for the overlapping one). Taus no segment can take are left out.
    """
    m_grid = np.unique(np.round(np.asarray(taus, dtype=float) * rate_hz)).astype(int)
    m_grid = m_grid[m_grid >= 1]
    width = segments[0].shape[1] if segments[0].ndim == 2 else 1
    sums = np.zeros((m_grid.size, width))
    terms = np.zeros(m_grid.size)
    clusters = np.zeros(m_grid.size)
    for segment in segments:
        data = np.asarray(segment, dtype=float).reshape(len(segment), -1)
        fits = m_grid <= len(data) // STOP_RATIO
        if not fits.any():
            continue
        data = data - data.mean(axis=0)  # ADEV ignores offsets; smaller phase sums
        for column in range(width):
            used, adev, _, count = allantools.oadev(data[:, column], rate=rate_hz,
                                                   data_type="freq", taus=m_grid[fits] / rate_hz)
            at = np.searchsorted(m_grid, np.round(used * rate_hz).astype(int))
            sums[at, column] += count * adev**2
            if column == 0:
                terms[at] += count
                clusters[at] += len(data) / m_grid[at] - 1.0
    keep = terms > 0
    adev = np.sqrt(sums[keep] / terms[keep, None])
    rel = 1.0 / np.sqrt(2.0 * clusters[keep])
    return m_grid[keep] / rate_hz, adev if segments[0].ndim == 2 else adev[:, 0], rel


@dataclass(frozen=True)
class SlopeFit:
    """A noise coefficient read off a fixed-slope line of the ADEV (IEEE 952 Annex C).

    value: the line's ADEV at `at_tau` (N at 1 s for slope -1/2, K at 3 s for +1/2), SI.
    rel_sigma: its 1-sigma relative error, that of the region's central point (log tau):
    the overlapping estimates at neighbouring taus share their data, so the fit over the
    region is taken to be no better than a typical point of it.
    resolved: the term dominates a region of the curve; otherwise `value` is an upper
    bound, the line through the lowest point (every other term only adds AVAR).
    region: (first, last) tau of the points used, s.
    """

    value: float
    rel_sigma: float
    resolved: bool
    region: tuple[float, float]


def _nnls_fit(taus: np.ndarray, avar: np.ndarray, rel: np.ndarray, terms: tuple[int, ...]
              ) -> tuple[np.ndarray, float]:
    """NNLS coefficients (over all POWERS, 0 outside `terms`) and the residual sum, the
    residuals relative to the fitted AVAR (iterated from the measured one: weighting by the
    measurement would pull the fit towards the points that came out low)."""
    from scipy.optimize import nnls

    basis = taus[:, None] ** POWERS[list(terms)]
    scale = avar
    for _ in range(FIT_ITERATIONS):
        weight = 1.0 / (2.0 * rel * scale)
        design = basis * weight[:, None]
        norms = np.linalg.norm(design, axis=0)
        solved, _ = nnls(design / norms, avar * weight)
        fitted = basis @ (solved / norms)
        if not np.all(fitted > 0):
            break
        scale = fitted
    coeffs = np.zeros(POWERS.size)
    coeffs[list(terms)] = solved / norms
    return coeffs, float(np.sum(((basis @ coeffs[list(terms)]) - avar) ** 2 * weight**2))


def power_law_fit(taus: ArrayLike, adev: ArrayLike, rel_error: ArrayLike) -> np.ndarray:
    """A_n >= 0 of sigma^2(tau) = sum_n A_n tau^n, n = POWERS (IEEE Std 952-1997 Annex C,
    the least-squares fit of the combined terms), NNLS on the relative AVAR residuals.

    Over a short span a slope -1 and a flat term together mimic a -1/2 slope, and the
    overlapping estimates at neighbouring taus share their data (their errors are not
    independent), so every subset of terms is fitted and the one of least BIC kept, counting
    one independent point per decade of tau (Schwarz 1978): a term the curve does not need
    stays out."""
    taus, avar = np.asarray(taus, dtype=float), np.asarray(adev, dtype=float) ** 2
    rel = np.asarray(rel_error, dtype=float)
    decades = max(math.log10(taus[-1] / taus[0]), 1.0) if taus.size > 1 else 1.0
    best: tuple[float, np.ndarray] | None = None
    for size in range(1, POWERS.size + 1):
        for terms in itertools.combinations(range(POWERS.size), size):
            coeffs, residual = _nnls_fit(taus, avar, rel, terms)
            score = (residual * decades / taus.size
                     + math.log(max(decades, 2.0)) * np.count_nonzero(coeffs))
            if best is None or score < best[0]:
                best = (score, coeffs)
    return best[1]


def slope_fit(taus: ArrayLike, adev: ArrayLike, rel_error: ArrayLike, slope: float,
              at_tau: float) -> SlopeFit:
    """The coefficient of the ADEV term of `slope` (-1/2: white noise N read at tau = 1 s;
    +1/2: random walk K read at tau = 3 s; IEEE 952 Annex C, kalibr's IMU noise model).

    The region is where that term carries >= DOMINANCE of the power-law fit's AVAR; there
    the line sigma = C tau^slope is fitted to the measured points with weights
    1 / rel_error^2 (log scale) and read at at_tau. The other terms raise it by at most
    1 / sqrt(DOMINANCE) (+5.4 %). Without a region of MIN_REGION_POINTS: the upper bound
    (SlopeFit.resolved).
    """
    taus, adev = np.asarray(taus, dtype=float), np.asarray(adev, dtype=float)
    rel = np.asarray(rel_error, dtype=float)
    ok = np.isfinite(adev) & (adev > 0)
    taus, adev, rel = taus[ok], adev[ok], rel[ok]
    if taus.size == 0:
        return SlopeFit(0.0, math.inf, False, (math.nan, math.nan))
    parts = power_law_fit(taus, adev, rel) * taus[:, None] ** POWERS
    own = parts[:, int(np.flatnonzero(POWERS == 2 * slope)[0])]
    region = own >= DOMINANCE * parts.sum(axis=1)
    if region.sum() < MIN_REGION_POINTS:
        line = adev * (at_tau / taus) ** slope  # each point's line, read at at_tau
        low = int(np.argmin(line))
        return SlopeFit(float(line[low]), float(rel[low]), False,
                        (float(taus[low]), float(taus[low])))
    line = adev[region] * (at_tau / taus[region]) ** slope
    w = 1.0 / rel[region] ** 2
    value = math.exp(float(np.sum(w * np.log(line)) / np.sum(w)))
    inside = np.flatnonzero(region)
    centre = inside[np.argmin(np.abs(np.log(taus[inside] / math.sqrt(taus[inside[0]]
                                                                     * taus[inside[-1]]))))]
    return SlopeFit(value, float(rel[centre]), True,
                    (float(taus[inside[0]]), float(taus[inside[-1]])))


def noise_coefficients(taus: ArrayLike, adev: ArrayLike, rel_error: ArrayLike,
                       rate_hz: float) -> dict[str, list[SlopeFit]]:
    """Per axis (columns of adev): 'noise_density' N (rad/s/sqrt(Hz) or m/s^2/sqrt(Hz)) and
    'random_walk' K (rad/s^2/sqrt(Hz) or m/s^3/sqrt(Hz)), kalibr's imu.yaml quantities,
    fitted over taus >= FIT_MIN_PERIODS sample intervals."""
    taus = np.asarray(taus, dtype=float)
    adev = np.asarray(adev, dtype=float).reshape(len(taus), -1)
    use = taus >= FIT_MIN_PERIODS / rate_hz - 1e-12
    if use.sum() < MIN_REGION_POINTS:
        use = np.ones_like(use)
    rel = np.asarray(rel_error, dtype=float)[use]
    return {"noise_density": [slope_fit(taus[use], a[use], rel, -0.5, 1.0) for a in adev.T],
            "random_walk": [slope_fit(taus[use], a[use], rel, 0.5, 3.0) for a in adev.T]}


CONFIDENCE_Z = 3.0  # a model coefficient outside the estimate's 3-sigma band is flagged


def model_white_density(random_walk: float, resolution: float | None, rate_hz: float) -> float:
    """The model's white rate noise density, rad/s/sqrt(Hz) or m/s^2/sqrt(Hz): its random
    walk N and the rounding to the LSB q, white noise of q^2/12 per sample (Widrow's
    quantisation model, white once the noise spans many LSBs): sqrt(N^2 + q^2 / (12 rate))."""
    q = resolution or 0.0
    return math.sqrt(random_walk**2 + q**2 / (12.0 * rate_hz))


def consistency(fit: SlopeFit, model: float) -> tuple[bool, float, float]:
    """(consistent, low, high): is the model coefficient within what the estimate allows?

    The ratio estimate / model may lie in [exp(-Z s), exp(Z s) / sqrt(DOMINANCE)], s the
    estimate's rel_sigma, Z = CONFIDENCE_Z, the upper end widened by the other terms' share
    in the region; an upper bound (unresolved) only needs the model below it (high = inf).
    A model without the term (0) is consistent unless the data resolve one."""
    low = math.exp(-CONFIDENCE_Z * fit.rel_sigma) if math.isfinite(fit.rel_sigma) else 0.0
    high = (math.exp(CONFIDENCE_Z * fit.rel_sigma) / math.sqrt(DOMINANCE)
            if fit.resolved else math.inf)
    if model <= 0.0:
        return not (fit.resolved and fit.value > 0.0), low, high
    ratio = fit.value / model
    return low <= ratio <= high, low, high


KALIBR_KEYS = (("accel", "noise_density", "accelerometer_noise_density", "m/s^2/sqrt(Hz)"),
               ("accel", "random_walk", "accelerometer_random_walk", "m/s^3/sqrt(Hz)"),
               ("gyro", "noise_density", "gyroscope_noise_density", "rad/s/sqrt(Hz)"),
               ("gyro", "random_walk", "gyroscope_random_walk", "rad/s^2/sqrt(Hz)"))


def kalibr_yaml(fits: dict[str, dict[str, list[SlopeFit]]], rostopic: str, update_rate: float,
                header: list[str]) -> str:
    """kalibr's imu.yaml (wiki "YAML formats" / "IMU Noise Model"): one value per sensor and
    quantity, the largest of the three axes (kalibr gives every axis the same noise; the
    noisiest keeps the others from being over-trusted), each with its unit and, for an upper
    bound, a comment saying so."""
    lines = [f"# {line}" for line in header]
    for sensor, quantity, key, unit in KALIBR_KEYS:
        per_axis = fits[sensor][quantity]
        worst = max(range(len(per_axis)), key=lambda i: per_axis[i].value)
        fit = per_axis[worst]
        note = "" if fit.resolved else ", upper bound: no slope region in the record"
        lines.append(f"{key}: {fit.value:.6e}  # {unit}, axis {AXIS_LABELS[worst]}{note}")
    rate = float(f"{update_rate:.6g}")
    lines += [f"rostopic: {rostopic}", f"update_rate: {rate!r}  # Hz", ""]
    return "\n".join(lines)
