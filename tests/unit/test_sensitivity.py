"""The schedule check (issue 7): linearised influence of table and levelling errors, pure."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from labtwin.schedule import builtin
from labtwin_cli.cli import main
from labtwin_cli.sensitivity import sensitivity

RATE = math.radians(40.0)


@pytest.fixture(scope="module")
def six() -> dict:
    return sensitivity(builtin("six_rate_six_position", RATE, 1, 1.0))


def test_an_axis_tilt_shows_one_to_one_in_the_gyro_misalignment(six):
    # a rate axis tilted by d is read as a cross-axis coupling of d: d(misalignment)/d(d) = 1
    for pair in ("outer-middle", "middle-inner", "inner-outer"):
        m = six[f"non_orthogonality {pair}"]["gyro"]["misalignment"]
        assert np.abs(m).max() == pytest.approx(1.0, rel=1e-4), pair
        assert np.abs(six[f"non_orthogonality {pair}"]["gyro"]["scale_factor"]).max() < 1e-4


def test_levelling_reaches_the_accelerometer_only_and_north_nothing(six):
    level = six["levelling about east"]
    assert np.abs(level["accel"]["misalignment"]).max() == pytest.approx(1.0, rel=1e-4)
    assert np.abs(level["gyro"]["misalignment"]).max() < 1e-6  # Earth rate averages out
    north = six["north alignment"]
    assert all(np.abs(v).max() == 0.0 for v in north["accel"].values())  # gravity is vertical


def test_the_24_position_schedule_cancels_the_levelling_error(six):
    four_headings = sensitivity(builtin("twenty_four_position", RATE, 1, 1.0))
    for axis in ("east", "north"):
        got = four_headings[f"levelling about {axis}"]["accel"]
        assert np.abs(got["misalignment"]).max() < 1e-9
        assert np.abs(got["bias"]).max() < 1e-9
        assert np.abs(six[f"levelling about {axis}"]["accel"]["bias"]).max() > 1.0  # per rad


def test_the_command_prints_a_table_per_arcsec(capsys):
    assert main(["study", "sensitivity", "--schedule", "six_position", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    row = doc["sensitivity"]["levelling about north"]
    assert row["accel misalignment [arcsec/arcsec]"] == pytest.approx(1.0, rel=1e-4)
    assert main(["study", "sensitivity", "--schedule", "no_such_schedule.yaml"]) == 2
