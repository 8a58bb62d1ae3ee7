"""labtwin.units and labtwin.gimbals against published numbers and the URDF."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from labtwin import gimbals, units

URDF = Path(__file__).resolve().parents[2] / "src" / "turntable_node" / "urdf" / "ac3350.urdf"


def test_angle_units_are_the_published_values():
    assert units.DEG == pytest.approx(1.7453292519943295e-2, rel=1e-15)
    assert units.ARCSEC == pytest.approx(4.84813681109536e-6, rel=1e-14)  # 1" in rad
    assert units.ARCSEC * units.ARCSEC_PER_RAD == pytest.approx(1.0, rel=1e-15)
    assert units.ARCSEC_PER_RAD == pytest.approx(206264.80624709636, rel=1e-15)


def test_rate_units_read_the_earth_rate_of_table_1():
    """1 deg/h = 1 arcsec/s = 4.8481e-6 rad/s; WGS84's Earth rate is 15.041067 deg/h."""
    assert units.DEG_H == pytest.approx(4.84813681109536e-6, rel=1e-14)
    assert units.EARTH_RATE == 7.292115e-5  # WGS84, NIMA TR8350.2
    assert units.EARTH_RATE * units.DEG_H_PER_RAD_S == pytest.approx(15.041067, abs=1e-6)
    assert units.EARTH_RATE / units.DEG_H == pytest.approx(15.041067, abs=1e-6)
    assert units.HOUR == 60 * 60  # s
    assert units.DEG / units.HOUR == pytest.approx(units.ARCSEC, rel=1e-15)  # deg/h = "/s


def test_gravity_units_are_the_cgpm_standard_gravity():
    assert units.STANDARD_GRAVITY == 9.80665  # m/s^2, exact by definition (3rd CGPM, 1901)
    assert units.UG == pytest.approx(9.80665e-6, rel=1e-15)
    assert units.MG == pytest.approx(9.80665e-3, rel=1e-15)
    assert units.PPM == 1e-6


def test_the_urdf_turns_the_gimbals_in_this_order_about_these_axes():
    root = ET.parse(URDF).getroot()
    moving = [j for j in root.iter("joint") if j.get("type") == "continuous"]
    assert tuple(j.get("name") for j in moving) == gimbals.NAMES == ("outer", "middle", "inner")
    for joint, axis in zip(moving, gimbals.UNIT_AXES, strict=True):
        assert tuple(float(v) for v in joint.find("axis").get("xyz").split()) == axis
    # outer about z, middle about x, inner about z (paper Figure 2)
    assert gimbals.AXIS_INDEX == (2, 0, 2)
    for k, tilt in zip(gimbals.AXIS_INDEX, gimbals.TILT_AXES, strict=True):
        assert len(tilt) == 2 and k not in tilt  # a wobble tilts the axis, never about it
        assert math.isclose(sum(gimbals.UNIT_AXES[gimbals.AXIS_INDEX.index(k)]), 1.0)


def test_a_value_per_gimbal_is_in_the_gimbal_order_and_fills_in_the_ideal_axis():
    class Counts(gimbals.PerGimbal[int]):
        ideal = int

    assert tuple(f.name for f in dataclasses.fields(Counts)) == gimbals.NAMES
    assert Counts(1, inner=3).axes == (1, 0, 3)
    assert Counts() == Counts(0, 0, 0) != Counts(0, 0, 1)
