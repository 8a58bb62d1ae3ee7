"""Laboratory survey / Earth model against published and hand-computed numbers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from labtwin import earth
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount, earth_rate_enu
from labtwin.units import EARTH_RATE, STANDARD_GRAVITY

DEG = math.pi / 180.0
ARCSEC = DEG / 3600.0
DEG_H = DEG / 3600.0


def _at_rest(lab: Lab) -> tuple[np.ndarray, np.ndarray]:
    joints = JointMotion(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    w, f = uut_motion(joints, lab, Mount())
    return w[0], f[0]


def test_parse_dms() -> None:
    assert earth.parse_dms("48°16'00.3\"N") == pytest.approx(48 + 16 / 60 + 0.3 / 3600, abs=1e-12)
    assert earth.parse_dms("11°40'07.2\"E") == pytest.approx(11 + 40 / 60 + 7.2 / 3600, abs=1e-12)
    assert earth.parse_dms("48 16 00.3 S") == pytest.approx(-48.26675, abs=1e-12)
    assert earth.parse_dms("-11:40:07.2") == pytest.approx(-11.6686667, abs=1e-7)
    assert earth.parse_dms("W 11d40m07.2s") == pytest.approx(-11.6686667, abs=1e-7)
    assert earth.parse_dms("48.26675") == 48.26675
    for bad in ("48°61'00\"N", "abc", "", "-48 16 S", "48.5 16", "1 2 3 4"):
        with pytest.raises(ValueError, match="angle"):
            earth.parse_dms(bad)


def test_default_site_is_table_1() -> None:
    site = earth.Site()
    assert site.latitude / DEG == pytest.approx(48.266750, abs=1e-9)
    assert site.longitude / DEG == pytest.approx(11.668667, abs=1e-6)
    assert site.height == 476.0 and site.gravity == 9.80745
    assert (site.xi / ARCSEC, site.eta / ARCSEC) == pytest.approx((-2.70, -0.97), abs=1e-12)
    assert earth.Site.from_dms(earth.TABLE1_LATITUDE, earth.TABLE1_LONGITUDE, 476.0) == site


def test_somigliana_matches_published_normal_gravity() -> None:
    # WGS84 normal gravity (TR8350.2 Table 3.4, and at 45 deg from eq 4-1)
    assert earth.somigliana(0.0) == pytest.approx(9.7803253, abs=1e-7)
    assert earth.somigliana(45 * DEG) == pytest.approx(9.8061978, abs=1e-7)
    assert earth.somigliana(90 * DEG) == pytest.approx(9.8321849, abs=1e-7)
    assert earth.normal_gravity(45 * DEG, 0.0) == earth.somigliana(45 * DEG)


def test_free_air_gradient_at_the_site() -> None:
    site = earth.Site()
    grad = earth.normal_gravity_gradient(site.latitude, site.height)
    # paper eq (2): -3.14e-4 mg/m, mg = 1e-3 * 9.80665 m/s^2 -> -3.08e-6 s^-2 (0.3085 mGal/m)
    assert grad / (1e-3 * STANDARD_GRAVITY) == pytest.approx(-3.14e-4, abs=0.01e-4)
    assert grad == pytest.approx(-3.0846e-6, rel=1e-4)
    # the gradient is the derivative of eq 4-3 (central difference over +/- 10 m)
    fd = (earth.normal_gravity(site.latitude, 486.0)
          - earth.normal_gravity(site.latitude, 466.0)) / 20.0
    assert grad == pytest.approx(fd, rel=1e-9)
    # free-air reduction to 476 m: about -0.3086 mGal/m * 476 m = -1.47e-3 m/s^2
    drop = earth.normal_gravity(site.latitude, 476.0) - earth.somigliana(site.latitude)
    assert drop == pytest.approx(-1.468e-3, rel=1e-3)
    # the measured Table 1 value lies 23 ppm below the normal value at 476 m
    assert earth.normal_gravity(site.latitude, 476.0) == pytest.approx(9.807680, abs=1e-6)


def test_latitude_error_from_position_error() -> None:
    site = earth.Site()
    # section 4: about 1/1000 deg per 110 m
    assert earth.latitude_error(110.0, site.latitude, site.height) / DEG == pytest.approx(
        1e-3, rel=0.02)
    told = earth.surveyed(site, earth.Survey(position=(110.0, 0.0, 0.0)))
    assert (site.latitude - told.latitude) / DEG == pytest.approx(9.89e-4, rel=1e-3)
    # the Earth rate computed by the calibration tilts by the same angle
    w_true, w_told = earth_rate_enu(site.latitude), earth_rate_enu(told.latitude)
    angle = math.acos(np.dot(w_true, w_told) / (np.linalg.norm(w_true) ** 2))
    assert angle == pytest.approx(site.latitude - told.latitude, rel=1e-4)


def test_site_on_a_level_table_reads_earth_rate_and_local_gravity() -> None:
    site = earth.Site(xi=0.0, eta=0.0)
    lab = earth.lab(site)
    assert lab == Lab(site.latitude, 9.80745)
    w, f = _at_rest(lab)
    assert w / DEG_H == pytest.approx([0.0, 10.012, 11.224], abs=1e-3)
    assert f == pytest.approx([0.0, 0.0, 9.80745], abs=1e-15)
    normal = earth.lab(earth.Site(gravity=None))
    assert normal.gravity == pytest.approx(9.807680, abs=1e-6)


def test_levelling_to_gravity_under_deflection_of_the_vertical() -> None:
    site = earth.Site()  # EGM2008 deflection -2.70", -0.97", perfectly levelled to gravity
    lab = earth.lab(site)
    w, f = _at_rest(lab)
    # levelled to gravity: the UUT sees no horizontal gravity ...
    assert np.hypot(f[0], f[1]) < 1e-14
    assert f[2] == pytest.approx(site.gravity, rel=1e-15)
    # ... but the Earth rate is tilted: the base is at astronomic latitude phi + xi (N, U) and
    # sees -eta W sin(phi) toward east (first order)
    wx = -site.eta * EARTH_RATE * math.sin(site.latitude)
    phi_a = site.latitude + site.xi
    assert w == pytest.approx(EARTH_RATE * np.array(
        [wx / EARTH_RATE, math.cos(phi_a), math.sin(phi_a)]), abs=1e-14)  # 2nd order
    # the same gravity seen by a base aligned to the ellipsoid normal is tilted by 2.869"
    _, f_ell = _at_rest(Lab(site.latitude, site.gravity, deflection=(site.xi, site.eta)))
    tilt = math.atan2(math.hypot(f_ell[0], f_ell[1]), f_ell[2])
    assert tilt / ARCSEC == pytest.approx(math.hypot(2.70, 0.97), rel=1e-9)
    assert (f_ell[0] / f_ell[2], f_ell[1] / f_ell[2]) == pytest.approx((site.eta, site.xi),
                                                                       rel=1e-9)


def test_astronomic_north_gives_the_astronomic_earth_rate() -> None:
    site = earth.Site(astronomic_north=True)
    r = earth.levelled_frame(site.xi, site.eta, site.latitude, astronomic_north=True)
    w = r @ earth_rate_enu(site.latitude)
    phi_a = site.latitude + site.xi
    assert w == pytest.approx(EARTH_RATE * np.array([0.0, math.cos(phi_a),
                                                           math.sin(phi_a)]), abs=1e-14)
    # the Laplace rotation is about the plumb line: gravity stays vertical
    _, f = _at_rest(earth.lab(site))
    assert np.hypot(f[0], f[1]) < 1e-14


def test_levelling_error_of_one_arcsec() -> None:
    true = earth.Site(levelling=(earth.SPIRIT_LEVEL, 0.0))  # 1" about E, plus deflection
    _, f = _at_rest(earth.lab(true))
    # by hand: g * 1" = 9.80745 * 4.8481e-6 = 4.7548e-5 m/s^2 on the base's north axis
    assert f[1] == pytest.approx(4.7548e-5, rel=1e-4)
    assert abs(f[0]) < 1e-14
    _, f = _at_rest(earth.lab(earth.Site(levelling=(0.0, earth.INCLINOMETER))))
    assert f[0] == pytest.approx(-4.7548e-6, rel=1e-4)


def test_true_and_surveyed_site() -> None:
    true = earth.Site(levelling=(earth.SPIRIT_LEVEL, -0.5 * ARCSEC), north=20 * ARCSEC)
    assert earth.surveyed(true, earth.Survey()) == true
    survey = earth.Survey(levelling=true.levelling, north=true.north, gravity=5e-5,
                          position=(110.0, -50.0, 3.0), ignore_deflection=True)
    told = earth.surveyed(true, survey)
    assert told.levelling == (0.0, 0.0) and told.north == 0.0
    assert (told.xi, told.eta) == (0.0, 0.0)
    assert told.gravity == pytest.approx(9.80745 - 5e-5, abs=1e-15)
    assert told.height == 473.0
    assert told.longitude > true.longitude  # 50 m west error -> surveyed east of the truth
    lab_told = earth.lab(told)
    assert lab_told == Lab(told.latitude, told.gravity)  # the plain ideal lab
    lab_true = earth.lab(true)
    assert lab_true.deflection == (true.xi, true.eta) and any(lab_true.base_misalignment)
    # normal-gravity sites stay model based unless a gravity error is given
    assert earth.surveyed(earth.Site(gravity=None), earth.Survey()).gravity is None
    told = earth.surveyed(earth.Site(gravity=None), earth.Survey(gravity=1e-4))
    assert told.gravity == pytest.approx(9.807680 - 1e-4, abs=1e-6)
    # a deflection error instead of ignoring it
    told = earth.surveyed(true, earth.Survey(deflection=(0.5 * ARCSEC, 0.0)))
    assert told.xi == pytest.approx(true.xi - 0.5 * ARCSEC, abs=1e-20)


@pytest.mark.parametrize("kwargs, name, shown", [
    ({"latitude": 91 * DEG}, "latitude", "[-90, 90] deg"),
    ({"latitude": float("nan")}, "latitude", "[-90, 90] deg"),
    ({"gravity": -9.81}, "gravity", "[9.7, 9.9] m/s^2"),
    ({"gravity": float("nan")}, "gravity", "m/s^2"),
    ({"height": 1e6}, "height", "m"),
    ({"xi": 1e-2}, "xi", "arcsec"),
    ({"levelling": (1.0, 0.0)}, "levelling", "arcsec"),
    ({"longitude": "east"}, "longitude", "not a number"),
])
def test_site_validation_names_parameter_value_and_range(kwargs: dict, name: str,
                                                         shown: str) -> None:
    with pytest.raises(ValueError) as err:
        earth.Site(**kwargs)
    assert name in str(err.value) and shown in str(err.value)
    if kwargs.get("latitude") == 91 * DEG:
        assert "latitude = 91 deg" in str(err.value)


def test_survey_validation() -> None:
    with pytest.raises(ValueError, match="Survey.gravity"):
        earth.Survey(gravity=float("nan"))
    with pytest.raises(ValueError, match="Survey.levelling"):
        earth.Survey(levelling=(0.0,))


def test_survey_report_is_json_serialisable() -> None:
    report = earth.survey_report(earth.Site())
    text = json.dumps(report)
    back = json.loads(text)
    assert back["gravity"]["measured_mps2"] == 9.80745
    assert back["gravity"]["normal_mps2"] == pytest.approx(9.807680, abs=1e-6)
    assert back["gravity"]["gradient_mg_per_m"] == pytest.approx(-3.145e-4, abs=1e-7)
    assert back["deflection"]["xi_arcsec"] == pytest.approx(-2.70)
    assert back["earth_rate"]["enu_degph"] == pytest.approx([0.0, 10.0123, 11.2244], abs=1e-4)
    assert back["earth_rate"]["direction_error_deg_per_110m"] == pytest.approx(1e-3, rel=0.02)
    assert json.loads(json.dumps(earth.survey_report(earth.Site(gravity=None))))["gravity"][
        "measured_mps2"] is None
