"""The environment block of results.yaml (issue 3): peaks in deg/h and mg."""

from __future__ import annotations

import math

import numpy as np

from labtwin_cli.environment_report import MG_PER_M_S2, environment_block, plot


def test_accelerations_are_reported_in_milli_standard_gravity():
    assert math.isclose(MG_PER_M_S2 * 9.80665e-3, 1.0)  # the CGPM's g: 9.80665 m/s^2


def test_peaks_are_of_the_magnitude_and_per_axis():
    rate = np.array([[3.0, -4.0, 0.0], [1.0, 1.0, -6.0]])  # |.| = 5, 6.16
    accel = np.array([[0.0, 0.0, -0.05], [0.03, 0.0, 0.04]])  # |.| = 0.05, 0.05
    block = environment_block(rate, accel)
    assert math.isclose(block["peak_angular_rate_dph"], math.sqrt(38.0))
    assert math.isclose(block["peak_acceleration_mg"], 0.05)
    assert block["peak_angular_rate_dph_axes"] == [3.0, 4.0, 6.0]
    assert block["peak_acceleration_mg_axes"] == [0.03, 0.0, 0.05]


def test_the_figure_is_a_png(tmp_path):
    t = np.arange(400) / 400.0
    wave = np.stack([np.sin(t), np.cos(t), t], -1)
    path = plot(t, wave, 0.01 * wave, tmp_path / "environment.png", "test")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
