"""Discrete-time synthesis of the Allan-deviation noise terms of imu_node.noise (the noise
term nu of eq (7)/(8) of the paper, as its Figure 10 illustrates; IEEE Std 952-1997 Annex C):
a streaming generator of one triad's (n, 3) noise, SI rate units.

Discretisation, exact for any sample interval dt (no Euler step, nothing tuned to a rate):

* quantisation: y_k = (e_k - e_{k-1}) / dt with white angle (velocity) error e_k ~ N(0, Q^2);
  its AVAR is 3 Q^2 / tau^2 exactly at every tau = m dt.
* random walk: white rate, the mean of the continuous white noise over dt, std N / sqrt(dt).
* rate random walk: the continuous Wiener process sampled at t_k, increments N(0, K^2 dt)
  (cumsum); the sample AVAR is K^2 tau / 3 (1 + 1 / (2 m^2)), i.e. exact to O((dt/tau)^2).
* Gauss-Markov (bias instability components and the markov term): the exact AR(1)
  x_k = phi x_{k-1} + w_k, phi = exp(-dt/T), var(w) = sigma^2 (1 - exp(-2 dt/T)), started from
  its stationary distribution; the sampled process has exactly the continuous autocorrelation.
* bias instability: a sum of such processes with log-spaced T (one per decade) whose variances
  are fitted (non-negative least squares) so that the ADEV is flat at 0.664 B over a
  configurable tau range, ripple about +-1.2 %.
* rate ramp: R t_k, a deterministic trend (IEEE 952 Annex C).

Reproducibility: every (term, component, axis) has its own numpy Generator from a SeedSequence
child keyed by its position, so streams are independent, switching one term on or off does not
change the others, and generate(n) twice equals generate(2 n) once.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from imu_node.noise import TERMS, NoiseParams, check_range, fit_bias_instability


def as_seed_sequence(seed: int | np.random.SeedSequence | None) -> np.random.SeedSequence:
    """A SeedSequence from an int (reproducible), None (fresh entropy) or a SeedSequence."""
    return seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)


def child_seed(parent: np.random.SeedSequence, index: int) -> np.random.SeedSequence:
    """The index-th child of parent, what parent.spawn would give, without spawn's counter."""
    return np.random.SeedSequence(
        parent.entropy, spawn_key=(*parent.spawn_key, index), pool_size=parent.pool_size
    )


class _AxisStreams:
    """Three independent standard-normal streams, one numpy Generator per axis."""

    def __init__(self, seed: np.random.SeedSequence) -> None:
        self._rngs = [np.random.default_rng(child_seed(seed, axis)) for axis in range(3)]

    def normal(self, n: int, std: float) -> np.ndarray:
        """(3, n) normals of the given std, axis-major."""
        out = np.empty((3, n))
        for rng, row in zip(self._rngs, out):
            rng.standard_normal(out=row)
        out *= std
        return out


class _Term(Protocol):
    def generate(self, n: int) -> np.ndarray: ...


class _Quantisation:
    """y_k = (e_k - e_{k-1}) / dt, e_k ~ N(0, Q^2): AVAR 3 Q^2 / tau^2 (IEEE 952 Annex C)."""

    def __init__(self, q: float, dt: float, seed: np.random.SeedSequence) -> None:
        self._q, self._dt, self._streams = q, dt, _AxisStreams(seed)
        self._last = self._streams.normal(1, q)[:, 0]

    def generate(self, n: int) -> np.ndarray:
        angle = np.empty((3, n + 1))
        angle[:, 0] = self._last
        angle[:, 1:] = self._streams.normal(n, self._q)
        self._last = angle[:, -1].copy()
        return np.diff(angle, axis=1) / self._dt


class _WhiteRate:
    """Angle/velocity random walk: white rate of std N / sqrt(dt), AVAR N^2 / tau."""

    def __init__(self, n_density: float, dt: float, seed: np.random.SeedSequence) -> None:
        self._std, self._streams = n_density / math.sqrt(dt), _AxisStreams(seed)

    def generate(self, n: int) -> np.ndarray:
        return self._streams.normal(n, self._std)


class _RateRandomWalk:
    """Wiener rate K W(t_k), increments N(0, K^2 dt) by cumsum: AVAR K^2 tau / 3."""

    def __init__(self, k: float, dt: float, seed: np.random.SeedSequence) -> None:
        self._step, self._streams = k * math.sqrt(dt), _AxisStreams(seed)
        self._state = np.zeros(3)

    def generate(self, n: int) -> np.ndarray:
        walk = np.empty((3, n + 1))
        walk[:, 0] = self._state
        walk[:, 1:] = self._streams.normal(n, self._step)
        np.cumsum(walk, axis=1, out=walk)  # sequential sum: chunked == one-shot bit for bit
        self._state = walk[:, -1].copy()
        return walk[:, 1:]


class _RateRamp:
    """Deterministic ramp R t_k from the first sample (IEEE 952 Annex C): AVAR R^2 tau^2 / 2."""

    def __init__(self, r: float, dt: float) -> None:
        self._r, self._dt, self._count = r, dt, 0

    def generate(self, n: int) -> np.ndarray:
        t = (self._count + np.arange(n)) * self._dt
        self._count += n
        return np.broadcast_to(self._r * t, (3, n))


class _GaussMarkovSum:
    """Sum of first-order Gauss-Markov processes, each the exact AR(1) of its continuous model.

    x_k = phi x_{k-1} + w_k, phi = exp(-dt/T), var(w) = s^2 (1 - exp(-2 dt/T)), filtered with
    scipy.signal.lfilter carrying the filter state zi between calls; stationary start.
    """

    def __init__(
        self, sigmas: np.ndarray, corr_times: np.ndarray, dt: float, seed: np.random.SeedSequence
    ) -> None:
        self._phis = np.exp(-dt / corr_times)
        self._drives = sigmas * np.sqrt(-np.expm1(-2.0 * dt / corr_times))
        self._streams = [_AxisStreams(child_seed(seed, i)) for i in range(len(sigmas))]
        self._states = [
            phi * streams.normal(1, sigma)
            for phi, sigma, streams in zip(self._phis, sigmas, self._streams)
        ]

    def generate(self, n: int) -> np.ndarray:
        from scipy.signal import lfilter  # imported on first use (see noise.fit_bias_instability)

        total = np.zeros((3, n))
        for i, (phi, drive, streams) in enumerate(zip(self._phis, self._drives, self._streams)):
            x, self._states[i] = lfilter(
                [1.0], [1.0, -phi], streams.normal(n, drive), axis=1, zi=self._states[i]
            )
            total += x
        return total


def _make_term(params: NoiseParams, term: str, dt: float, seed: np.random.SeedSequence) -> _Term:
    if term == "quantisation":
        return _Quantisation(params.quantisation, dt, seed)
    if term == "random_walk":
        return _WhiteRate(params.random_walk, dt, seed)
    if term == "bias_instability":
        sigmas, corr_times = fit_bias_instability(
            params.bias_instability, params.bias_instability_taus
        )
        return _GaussMarkovSum(sigmas, corr_times, dt, seed)
    if term == "rate_random_walk":
        return _RateRandomWalk(params.rate_random_walk, dt, seed)
    if term == "rate_ramp":
        return _RateRamp(params.rate_ramp, dt)
    return _GaussMarkovSum(np.array([params.markov_sigma]), np.array([params.markov_tau]), dt, seed)


class NoiseGenerator:
    """Streaming (n, 3) noise of one triad: generate(a) then generate(b) == generate(a + b)."""

    def __init__(
        self, params: NoiseParams, rate_hz: float, seed: int | np.random.SeedSequence | None = None
    ) -> None:
        params.validate()
        check_range("rate_hz", rate_hz, 0.0, low_open=True)
        root = as_seed_sequence(seed)
        dt = 1.0 / float(rate_hz)
        self._terms = [
            _make_term(params, term, dt, child_seed(root, TERMS.index(term)))
            for term in params.enabled_terms()
        ]

    def generate(self, n: int) -> np.ndarray:
        """The next n samples, (n, 3) float64, SI rate units."""
        if n < 0:
            raise ValueError(f"n = {n} samples; must be >= 0")
        if n == 0:  # scipy's lfilter returns a garbage final state for empty input
            return np.zeros((0, 3))
        total = np.zeros((3, n))
        for term in self._terms:
            total += term.generate(n)
        return np.ascontiguousarray(total.T)
