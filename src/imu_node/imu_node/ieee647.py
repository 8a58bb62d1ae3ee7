"""Full IEEE Std 647 sensor model of eq (5)/(6) of the paper, built on eq (7)/(8).

Per triad, in the lead's TRUE-side convention (error_model.py):

    gyro:  omega_meas = b_w + (I + S_w + M_w) omega + A_w f + K2_w omega**2 + nu_w   (eq 5)
    accel: f_meas     = b_f + (I + S_f + M_f) f     +         K2_f f**2     + nu_f   (eq 6)

then rounding to the LSB (resolution) and clipping to the measurement range. omega and f are
the TRUE body rate (rad/s) and specific force (m/s^2), (N, 3). b = fixed bias + turn-on bias
(drawn once per run from the seed), A_w the gyro g-sensitivity (rad/s per m/s^2), K2 the
quadratic scale-factor non-linearity per axis (the f() term of eq 5/6, 1/(rad/s) or
1/(m/s^2)) and nu the noise of noise.py (synthesised by noise_synthesis.py). With A_w, K2,
noise, range and resolution off the model is exactly apply_simplified.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from imu_node.error_model import apply_simplified
from imu_node.noise import NoiseParams, check_range, sample_variance
from imu_node.noise_synthesis import NoiseGenerator, as_seed_sequence, child_seed
from labtwin.estimation import SENSORS
from labtwin.rotations import rows_times


def _zeros3() -> np.ndarray:
    return np.zeros(3)


def _zeros33() -> np.ndarray:
    return np.zeros((3, 3))


def _check_array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    """Return value as a float array, or raise ValueError naming a wrong shape or non-finite."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not numeric; expected shape {shape}") from None
    if array.shape != shape:
        raise ValueError(f"{name} has shape {array.shape}; expected {shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} = {array.tolist()} has NaN/inf; allowed finite values")
    return array


@dataclass(frozen=True, eq=False)
class SensorParams:
    """Deterministic errors, limits and noise of one triad, SI units (rad/s or m/s^2)."""

    bias: ArrayLike = field(default_factory=_zeros3)  # fixed bias b, (3,)
    turn_on_bias_sigma: float = 0.0  # 1-sigma run-to-run bias, drawn per ImuModel
    scale_factor: ArrayLike = field(default_factory=_zeros3)  # diag of S, dimensionless
    misalignment: ArrayLike = field(default_factory=_zeros33)  # M, zero diagonal
    nonlinearity: ArrayLike = field(default_factory=_zeros3)  # K2 per axis, 1/(rate unit)
    measurement_range: float | None = None  # +-full scale; None = no saturation
    resolution: float | None = None  # LSB; None = no rounding
    noise: NoiseParams = field(default_factory=NoiseParams)

    def validate(self, name: str) -> None:
        """Raise ValueError naming the parameter, its value and the allowed range."""
        _check_array(f"{name}.bias", self.bias, (3,))
        check_range(f"{name}.turn_on_bias_sigma", self.turn_on_bias_sigma, 0.0)
        scale = _check_array(f"{name}.scale_factor", self.scale_factor, (3,))
        if np.any(scale <= -1.0):
            raise ValueError(f"{name}.scale_factor = {scale.tolist()}; allowed values > -1")
        misalignment = _check_array(f"{name}.misalignment", self.misalignment, (3, 3))
        if np.any(np.diag(misalignment) != 0.0):
            raise ValueError(
                f"{name}.misalignment diagonal = {np.diag(misalignment).tolist()}; must be 0"
            )
        _check_array(f"{name}.nonlinearity", self.nonlinearity, (3,))
        for limit in ("measurement_range", "resolution"):
            if getattr(self, limit) is not None:
                check_range(f"{name}.{limit}", getattr(self, limit), 0.0, low_open=True)
        if not isinstance(self.noise, NoiseParams):
            raise TypeError(f"{name}.noise = {self.noise!r}; expected a NoiseParams")
        self.noise.validate(f"{name}.noise")

    def sample_variance(self, rate_hz: float) -> float:
        """Per-sample noise variance of the output at rate_hz: the white noise terms
        (noise.sample_variance) plus the rounding to the LSB, resolution^2 / 12 (uniform
        rounding error, independent of the signal once the noise spans a few LSB)."""
        rounding = 0.0 if self.resolution is None else self.resolution**2 / 12.0
        return sample_variance(self.noise, rate_hz) + rounding


@dataclass(frozen=True, eq=False)
class ImuModelParams:
    """Gyro and accelerometer blocks plus the gyro g-sensitivity A_w of eq (5)."""

    gyro: SensorParams = field(default_factory=SensorParams)
    accel: SensorParams = field(default_factory=SensorParams)
    g_sensitivity: ArrayLike = field(default_factory=_zeros33)  # A_w, rad/s per m/s^2

    def validate(self) -> None:
        """Raise ValueError naming the first parameter out of its allowed range."""
        for name in SENSORS:
            block = getattr(self, name)
            if not isinstance(block, SensorParams):
                raise TypeError(f"{name} = {block!r}; expected a SensorParams")
            block.validate(name)
        _check_array("g_sensitivity", self.g_sensitivity, (3, 3))


def quadratic_from_nonlinearity(fraction_of_full_scale: float, full_scale: float) -> float:
    """K2 such that K2 x^2 deviates from its minimax straight line by fraction * FS over +-FS.

    On [-FS, FS] the minimax line of K2 x^2 is the constant K2 FS^2 / 2, leaving a peak
    deviation K2 FS^2 / 2; a datasheet non-linearity (peak deviation / FS) is read that way.
    """
    return 2.0 * fraction_of_full_scale / full_scale


def digitise(
    values: np.ndarray, measurement_range: float | None, resolution: float | None
) -> np.ndarray:
    """Round to the LSB, then clip to +-range (saturated outputs are exactly +-range)."""
    if resolution is not None:
        values = np.round(values / resolution) * resolution
    if measurement_range is not None:
        values = np.clip(values, -measurement_range, measurement_range)
    return values


class SensorModel:
    """One triad of eq (5)/(6), streaming: the noise state carries over between apply calls."""

    def __init__(
        self, params: SensorParams, rate_hz: float, seed: int | np.random.SeedSequence | None
    ) -> None:
        params.validate("sensor")
        root = as_seed_sequence(seed)
        turn_on = np.random.default_rng(child_seed(root, 0)).standard_normal(3)
        self.bias = np.asarray(params.bias, dtype=float) + params.turn_on_bias_sigma * turn_on
        self._params = params
        self._nonlinearity = np.asarray(params.nonlinearity, dtype=float)
        self._noise = None
        if params.noise.enabled_terms():
            self._noise = NoiseGenerator(params.noise, rate_hz, child_seed(root, 1))

    def apply(self, true: ArrayLike, coupling: np.ndarray | None = None) -> np.ndarray:
        """Measured (N, 3) from true (N, 3); coupling is an extra (N, 3) term (A_w f)."""
        true = np.asarray(true, dtype=float)
        p = self._params
        measured = apply_simplified(true, self.bias, p.scale_factor, p.misalignment)
        if coupling is not None:
            measured += coupling
        if np.any(self._nonlinearity):
            measured += self._nonlinearity * true**2
        if self._noise is not None:
            measured += self._noise.generate(len(true))
        return digitise(measured, p.measurement_range, p.resolution)


def _check_samples(name: str, value: ArrayLike) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} has shape {array.shape}; expected (N, 3)")
    return array


class ImuModel:
    """Gyro + accelerometer triads of eq (5)/(6) at rate_hz, reproducible from seed."""

    def __init__(
        self,
        params: ImuModelParams,
        rate_hz: float,
        seed: int | np.random.SeedSequence | None = None,
    ) -> None:
        params.validate()
        check_range("rate_hz", rate_hz, 0.0, low_open=True)
        root = as_seed_sequence(seed)
        self.gyro = SensorModel(params.gyro, rate_hz, child_seed(root, 0))
        self.accel = SensorModel(params.accel, rate_hz, child_seed(root, 1))
        self._g_sensitivity = np.asarray(params.g_sensitivity, dtype=float)

    def apply(self, omega_true: ArrayLike, f_true: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(omega_meas, f_meas), each (N, 3), from true rate (rad/s) and specific force (m/s^2)."""
        omega_true = _check_samples("omega_true", omega_true)
        f_true = _check_samples("f_true", f_true)
        if len(omega_true) != len(f_true):
            raise ValueError(f"omega_true has {len(omega_true)} samples, f_true {len(f_true)}")
        coupling = rows_times(f_true, self._g_sensitivity) if np.any(self._g_sensitivity) else None
        return self.gyro.apply(omega_true, coupling), self.accel.apply(f_true)
