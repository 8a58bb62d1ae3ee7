"""The per-sample noise variance that /imu/data states as its covariance diagonal: the total of
the model's white terms (random walk, quantisation, LSB rounding), checked against a hand
calculation for the navigation grade and against numpy's variance of synthesised samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imu_node.grades import preset
from imu_node.ieee647 import ImuModel
from imu_node.uut import noise_variance

RATE = 400.0
G0 = 9.80665
ARCSEC = math.pi / 180 / 3600
N_SAMPLES = 2**17  # var of a sample variance (MA(1), rho = -1/2): 3 / n -> 0.5 % 1-sigma
REL = 0.03  # ~6 sigma


def nav_by_hand() -> tuple[float, float]:
    """navigation_rlg at 400 Hz from its datasheet figures (grades.py)."""
    q = 0.05 * ARCSEC  # gyro quantisation Q 0.05 arcsec
    arw = 0.0015 * math.pi / 180 / 60  # 0.0015 deg/sqrt(h) -> rad/sqrt(s)
    # the angle error e_k ~ N(0, Q^2) differenced: var((e_k - e_k-1) / dt) = 2 Q^2 / dt^2
    gyro = 2 * q**2 * RATE**2 + arw**2 * RATE  # 1.8804e-8 + 7.615e-11 (rad/s)^2
    vrw = 8e-6 * G0  # 8 ug/sqrt(Hz)
    lsb = 1e-6 * G0  # 1 ug output LSB: uniform rounding error lsb^2 / 12
    accel = vrw**2 * RATE + lsb**2 / 12  # 2.46196e-6 + 8.0e-12 (m/s^2)^2
    return gyro, accel


def static_run(params, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Measured rate and specific force of the UUT at rest, z up (ideal motion)."""
    still = np.zeros((N_SAMPLES, 3))
    gravity = np.tile([0.0, 0.0, G0], (N_SAMPLES, 1))
    return ImuModel(params, RATE, seed).apply(still, gravity)


def test_navigation_grade_covariance_is_the_hand_computed_total():
    gyro, accel = nav_by_hand()
    assert gyro == pytest.approx(1.88803e-8, rel=1e-5)  # the figures above, evaluated
    assert accel == pytest.approx(2.461968e-6, rel=1e-6)
    assert noise_variance(preset("navigation_rlg"), RATE) == pytest.approx((gyro, accel),
                                                                            rel=1e-12)
    white_only = (0.0015 * math.pi / 180 / 60) ** 2 * RATE  # what /imu/data stated before
    assert 240 < gyro / white_only < 255  # quantisation dominates: the issue's ~250x
    assert noise_variance(None, RATE) == (0.0, 0.0)  # the ideal sensor


@pytest.mark.parametrize("grade, overrides", [
    ("navigation_rlg", {}),  # quantisation-dominated gyro; accel: white + a 1 ug LSB
    # an LSB near the white std: rounding adds 1/12 of the white variance (8 %)
    ("navigation_rlg", {"accel.resolution": 8e-6 * G0 * math.sqrt(RATE)}),
    # white noise and output LSB only; the random walks would grow with the run length
    ("consumer_mems", {"gyro.noise.rate_random_walk": 0.0, "gyro.noise.bias_instability": 0.0,
                       "accel.noise.rate_random_walk": 0.0,
                       "accel.noise.bias_instability": 0.0}),
])
def test_covariance_is_the_sample_variance_of_a_static_run(grade, overrides):
    params = preset(grade, overrides)
    omega, force = static_run(params)
    stated = noise_variance(params, RATE)
    for name, samples, var in (("gyro", omega, stated[0]), ("accel", force, stated[1])):
        np.testing.assert_allclose(np.var(samples, axis=0), var, rtol=REL, err_msg=name)


def test_the_white_noise_alone_misses_the_navigation_gyro_by_far():
    """The check above can fail: the old covariance (random walk only) is off 250x."""
    omega, _ = static_run(preset("navigation_rlg"))
    white_only = preset("navigation_rlg").gyro.noise.random_walk ** 2 * RATE
    assert np.var(omega, axis=0).min() > 200 * white_only
