"""The covariance of pose means of one sensor axis under the noise model of imu_node.noise:
what `labtwin plan` (labtwin_cli.planning) propagates through the least-squares estimator.

Why not just the Allan variance: the Allan variance of IEEE Std 952-1997 Annex C (IEEE Std
647 for accelerometers, IEEE Std 1293) is half the mean square difference of two ADJACENT
window means of length tau, sigma_A^2(tau) = E[(y_2 - y_1)^2] / 2. For white noise
(random walk N) it is also the variance of one window mean, N^2 / T, and the pose means are
uncorrelated: Cov(estimate) = (A^T A)^-1 N^2 / T exactly. For the correlated terms (bias
instability, Markov, rate random walk, rate ramp) the variance of a window mean is NOT its
Allan variance: a Gauss-Markov process of correlation time Tc >> the whole schedule shifts
every pose mean alike, which the contrasts (scale factor, misalignment) never see but the
bias estimate takes in full (its stationary sigma: no averaging reduces it), and the
Allan variance (a contrast of adjacent windows) misses it. So here every term gives the
exact covariance of the window means over the schedule's real windows [a_p, b_p] (s from
the first command, when the generator state is taken as the bias):

| term             | Cov(y_p, y_q), p before q (y_p: mean over [a_p, b_p], T_p = b_p - a_p)    |
|------------------|---------------------------------------------------------------------------|
| random_walk N    | N^2 / T_p on the diagonal, 0 off it                                       |
| quantisation Q   | 2 Q^2 / T_p^2 (the mean telescopes to (e_b - e_a) / T), -Q^2/(T_p T_q) when |
|                  | q starts where p ends (the shared angle error), else 0                    |
| Gauss-Markov s,Tc| 2 s^2 Tc^2 / T^2 (T/Tc - 1 + e^(-T/Tc)) on the diagonal; off it          |
|                  | s^2 Tc^2 (1 - e^(-T_p/Tc)) (1 - e^(-T_q/Tc)) e^(-(a_q - b_p)/Tc) / (T_p T_q) |
| bias_instability | the sum over its Gauss-Markov components (noise.fit_bias_instability)     |
| rate_random_walk | K^2 (a_p + T_p / 3) on the diagonal, K^2 (a_p + b_p) / 2 off it (W(0) = 0)|
| rate_ramp R      | R^2 m_p m_q with m_p = (a_p + b_p) / 2: a deterministic error, not scatter |

Each reproduces its term's Allan variance for two adjacent windows, (C_11 + C_22 - 2 C_12) / 2
= noise.term_avar(T) (tests/unit/test_planning.py), and a window from t = 0 has the variance
term_avar(T) for the white and the rate-random-walk terms (N^2 / T, K^2 T / 3).
Approximations: the continuous-time mean (the node's trapezoid mean over samples differs by
O(dt / T)); the three axes of a triad independent with the same model.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from imu_node.noise import NoiseParams, fit_bias_instability


@lru_cache(maxsize=32)
def _bias_instability_components(value: float, taus: tuple[float, float]
                                 ) -> tuple[np.ndarray, np.ndarray]:
    """(sigmas, correlation times) of the bias instability's Gauss-Markov sum (fitted once:
    the planner evaluates the same model thousands of times)."""
    return fit_bias_instability(value, taus)


def _x_minus_one_plus_exp(x: np.ndarray) -> np.ndarray:
    """x - 1 + exp(-x), without the cancellation at small x."""
    series = x**2 / 2.0 - x**3 / 6.0 + x**4 / 24.0
    return np.where(x < 1e-3, series, x + np.expm1(-np.maximum(x, 1e-3)))


def gauss_markov_covariance(sigma: float, corr_time: float, starts: np.ndarray,
                            ends: np.ndarray) -> np.ndarray:
    """Covariance of the window means of a first-order Gauss-Markov process (stationary std
    sigma, correlation time corr_time) over disjoint windows (module table)."""
    length = ends - starts
    x = length / corr_time
    diag = 2.0 * sigma**2 * _x_minus_one_plus_exp(x) / x**2
    edge = -np.expm1(-x) / x  # (1 - e^-x) / x: each window's "reach" outside itself
    later = starts[None, :] >= ends[:, None]
    gap = np.where(later, starts[None, :] - ends[:, None], starts[:, None] - ends[None, :])
    off = sigma**2 * np.outer(edge, edge) * np.exp(-np.maximum(gap, 0.0) / corr_time)
    out = off.copy()
    np.fill_diagonal(out, diag)
    return out


def rate_random_walk_covariance(k: float, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Window means of K W(t), W a Wiener process with W(0) = 0 (module table)."""
    mid = (starts + ends) / 2.0
    earlier = np.where(starts[:, None] <= starts[None, :], mid[:, None], mid[None, :])
    out = k**2 * earlier
    np.fill_diagonal(out, k**2 * (starts + (ends - starts) / 3.0))
    return out


def quantisation_covariance(q: float, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Window means of (e_k - e_(k-1)) / dt, e ~ N(0, Q^2) (module table)."""
    length = ends - starts
    shared = np.isclose(ends[:, None], starts[None, :], rtol=0.0, atol=1e-9)
    shared = shared | shared.T
    out = np.where(shared, -q**2 / np.outer(length, length), 0.0)
    np.fill_diagonal(out, 2.0 * q**2 / length**2)
    return out


def window_covariance(params: NoiseParams, starts: np.ndarray, ends: np.ndarray
                      ) -> dict[str, np.ndarray]:
    """noise term -> the (n, n) covariance of the n window means [starts, ends] (s) of one
    axis, SI rate units squared; only the enabled terms. Their sum is the total."""
    starts, ends = np.asarray(starts, dtype=float), np.asarray(ends, dtype=float)
    out = {}
    for term in params.enabled_terms():
        if term == "random_walk":
            out[term] = np.diag(params.random_walk**2 / (ends - starts))
        elif term == "quantisation":
            out[term] = quantisation_covariance(params.quantisation, starts, ends)
        elif term == "rate_random_walk":
            out[term] = rate_random_walk_covariance(params.rate_random_walk, starts, ends)
        elif term == "rate_ramp":
            mid = params.rate_ramp * (starts + ends) / 2.0
            out[term] = np.outer(mid, mid)
        elif term == "markov":
            out[term] = gauss_markov_covariance(params.markov_sigma, params.markov_tau,
                                                starts, ends)
        else:  # bias_instability
            sigmas, times = _bias_instability_components(
                params.bias_instability, tuple(params.bias_instability_taus))
            out[term] = sum(gauss_markov_covariance(s, t, starts, ends)
                            for s, t in zip(sigmas, times))
    return out
