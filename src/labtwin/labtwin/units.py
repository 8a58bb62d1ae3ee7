"""Units and physical constants, one home: SI inside (rad, rad/s, m/s^2), and the factors to
and from what an inertial lab reads (arc seconds, deg/h, micro-g, ppm). Every module imports
them from here; the tests check them against published numbers (tests/unit/test_units.py)."""

from __future__ import annotations

import math

DEG = math.pi / 180.0  # rad per degree
ARCSEC = math.pi / (180.0 * 3600.0)  # rad per arc second
ARCSEC_PER_RAD = 180.0 / math.pi * 3600.0  # arc seconds per rad (1 / ARCSEC)
DEG_H = ARCSEC  # rad/s per deg/h: 1 deg/h = 1 arcsec/s
DEG_H_PER_RAD_S = ARCSEC_PER_RAD  # (deg/h) per (rad/s): multiply rad/s to read deg/h
PPM = 1e-6  # parts per million
HOUR = 3600.0  # s per hour (datasheet noise terms: per hour, per root hour)
# standard gravity, the "g" of mg and micro-g in datasheets (3rd CGPM 1901, ISO 80000-3)
STANDARD_GRAVITY = 9.80665  # m/s^2
UG = 1e-6 * STANDARD_GRAVITY  # m/s^2 per micro-g
MG = 1e-3 * STANDARD_GRAVITY  # m/s^2 per milli-g
EARTH_RATE = 7.292115e-5  # rad/s, WGS84 (NIMA TR8350.2)
