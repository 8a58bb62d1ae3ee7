"""The deviation `labtwin allan` reports: its tau grid (ten per decade up to a quarter of the
record, Stable32's stop ratio for oadev), and per sensor the measured ADEV pooled over the
segments (imu_node.allan.pooled_adev) beside the model's curves (imu_node.noise.expected_adev)
in the sensor's display unit, with the fitted noise coefficients."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from labtwin.units import DEG_H_PER_RAD_S, UG
from labtwin_cli.commands.allan import AllanError

TAUS_PER_DECADE = 10


def tau_grid(rate_hz: float, samples: int) -> np.ndarray:
    """Taus (s, multiples of 1/rate) at 10**(k/10) s from 1/rate to samples/rate/STOP_RATIO."""
    from imu_node.allan import STOP_RATIO

    low = math.ceil(TAUS_PER_DECADE * math.log10(1.0 / rate_hz) - 1e-9)
    high = math.floor(TAUS_PER_DECADE * math.log10(samples / rate_hz / STOP_RATIO) + 1e-9)
    taus = 10.0 ** (np.arange(low, high + 1) / TAUS_PER_DECADE)
    m = np.unique(np.round(taus * rate_hz))
    m = m[(m >= 1) & (m <= samples // STOP_RATIO)]
    if m.size == 0:
        raise AllanError(f"{samples} samples are too few for an Allan deviation")
    return m / rate_hz


def accel_unit(adev_si: np.ndarray) -> tuple[str, float]:
    """('ug', m/s^2 per ug) for ADEV below 10 mg, else ('m/s^2', 1)."""
    return ("ug", UG) if float(np.nanmax(adev_si)) < 1e4 * UG else ("m/s^2", 1.0)


def sensor_block(sensor: str, data: np.ndarray | list[np.ndarray], rate_hz: float,
                 taus: np.ndarray, noise: Any) -> dict[str, Any]:
    """Measured ADEV per axis (pooled over segments when data is a list of (N_s, 3)), its
    relative 1-sigma, the model's expected ADEV per term (+ RSS total; none without a model)
    in the display unit of the sensor (deg/h for the gyro, accel_unit for the accelerometer),
    and the noise coefficients in SI (imu_node.allan.noise_coefficients)."""
    from imu_node.allan import AXIS_LABELS, noise_coefficients, pooled_adev
    from imu_node.noise import expected_adev

    segments = data if isinstance(data, list) else [data]
    used, adev, rel = pooled_adev(segments, rate_hz, taus)
    unit, scale = ("deg/h", 1.0 / DEG_H_PER_RAD_S) if sensor == "gyro" else accel_unit(adev)
    terms = expected_adev(noise, used) if noise is not None else {}
    expected = {t: (c / scale).tolist() for t, c in terms.items()}
    if terms:
        expected["total"] = (np.sqrt(sum(c**2 for c in terms.values())) / scale).tolist()
    fits = noise_coefficients(used, adev, rel, rate_hz)
    return {"unit": unit, "taus_s": used.tolist(),
            "adev": {a: (adev[:, i] / scale).tolist() for i, a in enumerate(AXIS_LABELS)},
            "rel_error": rel.tolist(), "expected": expected, "fits": fits}
