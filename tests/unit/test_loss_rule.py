"""calibration_node.loss_rule against independent numbers: the shift a hole can cause in a
trapezoid window mean, by hand and by a seeded Monte Carlo of white noise, and the two
limits' verdicts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from calibration_node.loss_rule import LossRule, shift_sigma, span_reference_s
from calibration_node.procedure import time_mean
from labtwin.schedule import rate_step, static_step
from labtwin.streams import Gap
from labtwin.topics import IMU_DATA, JOINT_STATES


def test_shift_sigma_by_hand():
    assert shift_sigma([20], 800) == pytest.approx(math.sqrt(20 * 22 / 1600))  # 0.5244
    assert shift_sigma([1, 1, 1], 400) == pytest.approx(math.sqrt(9 / 800))
    assert shift_sigma([], 400) == 0.0


def test_shift_sigma_is_what_white_noise_does_to_a_trapezoid_mean():
    """4000 seeded windows of 400 samples of white noise: the standard deviation of (mean
    without 10 samples - mean with all), over that of the mean with all, is
    sqrt(10 x 12 / 800) = 0.387 (statistical error ~1.1%)."""
    rng = np.random.default_rng(7)
    t = np.arange(401) / 400.0
    keep = np.ones(401, bool)
    keep[195:205] = False
    x = rng.normal(0.0, 1.0, (4000, 401, 1))
    full = np.array([time_mean(t, v, 0.0, 1.0)[0] for v in x])
    holed = np.array([time_mean(t[keep], v[keep], 0.0, 1.0)[0] for v in x])
    ratio = np.std(holed - full) / np.std(full)
    assert ratio == pytest.approx(shift_sigma([10], 400), rel=0.05)


STATIC = static_step("+z up", {"outer": 0.0}, 1.0)
RATE = rate_step("+z rate", {"outer": 0.0}, "inner", math.radians(90.0), 2)  # 8 s, 4 s/turn


def seconds(stamp_ns: float) -> float:
    return stamp_ns * 1e-9


def hole(start_s: float, span_s: float, missing: int) -> Gap:
    return Gap(round(start_s * 1e9), round((start_s + span_s) * 1e9), missing)


def test_the_span_limit_is_a_fraction_of_the_window_or_of_one_turn():
    rule = LossRule(max_shift_sigma=0.25, max_gap_fraction=0.1)
    assert span_reference_s(RATE) == pytest.approx(4.0)
    assert rule.problems(STATIC, {JOINT_STATES: [hole(0.4, 0.09, 8)]}, 200, seconds) == []
    (line,) = rule.problems(STATIC, {JOINT_STATES: [hole(0.4, 0.11, 10)]}, 200, seconds)
    assert line == ("pose '+z up': /joint_states has no samples for 110.0 ms inside the "
                    "averaging window (t = 0.4000 .. 0.5100 s, ~10 samples lost), more than "
                    "max_gap_fraction = 0.1 of the window (100.0 ms): not averaged")
    assert rule.problems(RATE, {JOINT_STATES: [hole(2.0, 0.39, 38)]}, 1600, seconds) == []
    (line,) = rule.problems(RATE, {JOINT_STATES: [hole(2.0, 0.41, 40)]}, 1600, seconds)
    assert "more than max_gap_fraction = 0.1 of one turn (400.0 ms)" in line


def test_the_noise_limit_counts_the_imu_losses_only():
    rule = LossRule(max_shift_sigma=0.25, max_gap_fraction=1.0)
    few = [hole(0.1 * k, 0.01, 1) for k in range(5)]  # sqrt(15 / 400) = 0.19
    assert rule.problems(STATIC, {IMU_DATA: few}, 200, seconds) == []
    assert rule.problems(STATIC, {JOINT_STATES: few * 4}, 200, seconds) == []
    (line,) = rule.problems(STATIC, {IMU_DATA: few * 2}, 200, seconds)  # sqrt(30 / 400)
    assert line == ("pose '+z up': /imu/data lost 10 of 200 samples in 10 hole(s) inside "
                    "the averaging window: they could move its mean by 0.27 of its 1-sigma, "
                    "more than max_loss_shift_sigma = 0.25: not averaged")
