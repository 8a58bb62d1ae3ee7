"""Laboratory survey and Earth model (paper section 4, Table 1; WGS84 from NIMA TR8350.2 [7]).

Two parameter sets of the same type describe the lab:

* the TRUE site (what the twin simulates): position, local gravity, deflection of the vertical
  and the real alignment of the table base (residual levelling tilt, north offset);
* the site AS SURVEYED (what the calibration node is told): `surveyed(true_site, survey)`.

Every `Survey` error is TRUE minus SURVEYED, so `surveyed()` subtracts it:

    true = Site(levelling=(ARCSEC, 0.0))                  # real table: 1" residual tilt about E
    told = surveyed(true, Survey(levelling=(ARCSEC, 0.0),  # the survey believes it is level
                                 position=(110.0, 0.0, 0.0), ignore_deflection=True))
    lab(true), lab(told)                                  # lab_motion.Lab for each side

Frames: l = ellipsoidal ENU at the geodetic latitude/longitude (the kinematics' l frame).
Levelling devices use local gravity as reference, so a perfectly levelled base is the
gravity-levelled frame g, tilted from l by the deflection of the vertical (xi, eta); the base
t0 then deviates from g by the levelling error (rotation about E, N) and the north error
(rotation about the plumb line): R_t0_l = R_align R_g_l.

Height: the normal-gravity formula wants the height above the WGS84 ellipsoid; Table 1's 476 m
is used as given (the geoid undulation near Munich, ~47 m, would change normal gravity by
~1.5e-4 m/s^2).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from labtwin.lab_motion import Lab, earth_rate_enu
from labtwin.rotations import SMALL_ANGLE_LIMIT, rot_vec, rot_z, rotation_vector
from labtwin.units import ARCSEC, ARCSEC_PER_RAD, DEG, EARTH_RATE, STANDARD_GRAVITY

__all__ = [
    "INCLINOMETER",
    "SPIRIT_LEVEL",
    "Site",
    "Survey",
    "base_rotation",
    "lab",
    "latitude_error",
    "levelled_frame",
    "normal_gravity",
    "normal_gravity_gradient",
    "parse_dms",
    "radii",
    "site_gravity",
    "somigliana",
    "survey_report",
    "surveyed",
]

# WGS84 defining and derived constants, NIMA TR8350.2 (3rd ed., 1997), Tables 3.1-3.4.
WGS84_A = 6378137.0  # semi-major axis (m)
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_E2 = 6.69437999014e-3  # first eccentricity squared
WGS84_GAMMA_E = 9.7803253359  # normal gravity at the equator (m/s^2)
WGS84_GAMMA_P = 9.8321849378  # normal gravity at the poles (m/s^2)
WGS84_K = 0.00193185265241  # Somigliana's constant k = b gamma_p / (a gamma_e) - 1
WGS84_M = 0.00344978650684  # m = w^2 a^2 b / GM

SPIRIT_LEVEL = 1.0 * ARCSEC  # levelling accuracy of a precision spirit level (section 4)
INCLINOMETER = 0.1 * ARCSEC  # levelling accuracy of a digital inclinometer (section 4)

TABLE1_LATITUDE = "48°16'00.3\"N"
TABLE1_LONGITUDE = "11°40'07.2\"E"
TABLE1_HEIGHT = 476.0  # m
TABLE1_GRAVITY = 9.80745  # m/s^2, measured (Table 1)
EGM2008_XI = -2.70 * ARCSEC  # meridional deflection at the lab (section 4)
EGM2008_ETA = -0.97 * ARCSEC  # prime-vertical deflection at the lab (section 4)

_DMS_ALLOWED = re.compile(r"^[\s\d.°º'′\"″:dms]*$")


def parse_dms(text: str) -> float:
    """Degrees (signed float) from degrees-minutes-seconds text, e.g. 48°16'00.3"N, 11 40 07.2 E,
    -48:16:00.3, 11d40m07.2sE, 48.2667. Hemisphere letters are upper case (first or last); S and
    W (or a leading minus) give negative values."""
    s = text.strip()
    hemisphere = ""
    if s and s[-1] in "NSEW":
        hemisphere, s = s[-1], s[:-1]
    elif s and s[0] in "NSEW":
        hemisphere, s = s[0], s[1:]
    s = s.strip()
    sign = 1.0
    if s.startswith(("-", "+")):
        sign, s = (-1.0 if s[0] == "-" else 1.0), s[1:]
    numbers = re.findall(r"\d+(?:\.\d*)?|\.\d+", s)
    if not numbers or len(numbers) > 3 or not _DMS_ALLOWED.match(s):
        raise ValueError(f"angle {text!r}: expected degrees [minutes [seconds]] [N|S|E|W]")
    if sign < 0 and hemisphere:
        raise ValueError(f"angle {text!r}: give either a sign or a hemisphere, not both")
    parts = [float(x) for x in numbers]
    if any("." in x for x in numbers[:-1]) or any(p >= 60.0 for p in parts[1:]):
        raise ValueError(f"angle {text!r}: minutes and seconds must be in [0, 60), only the "
                         "last field may have decimals")
    value = sum(p / 60.0 ** i for i, p in enumerate(parts))
    return sign * (-value if hemisphere in ("S", "W") else value)


def _check_range(name: str, value: float, low: float, high: float, unit: str,
                 scale: float = 1.0, shown: str = "") -> float:
    """ValueError naming the parameter, its value and the range unless low <= value <= high."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number") from None
    if not (low <= v <= high):  # also catches NaN
        unit_s = shown or unit
        raise ValueError(f"{name} = {v * scale:.9g} {unit_s} is outside "
                         f"[{low * scale:.9g}, {high * scale:.9g}] {unit_s}")
    return v


_DEFLECTION_LIMIT = 600.0 * ARCSEC  # EGM2008 deflections stay below ~120" even in the Alps


@dataclass(frozen=True)
class Site:
    """A laboratory site: TRUE (simulated) or AS SURVEYED (told to the calibration), SI/rad.

    latitude, longitude: geodetic WGS84 (rad, east positive); height: above the ellipsoid (m).
    gravity: measured local gravity magnitude (m/s^2); None = normal gravity (Somigliana with
        free-air correction, TR8350.2 eq 4-1, 4-3) at the site.
    xi, eta: deflection of the vertical (rad), xi = Phi - phi, eta = (Lambda - lambda) cos phi.
    levelling: tilt of the table base relative to the gravity-levelled frame (rad, rotation
        vector components about E and N); a tilt e about E gives a specific force g sin(e)
        along the base's y axis.
    north: rotation of the base about the plumb line (rad, counter-clockwise seen from above).
    astronomic_north: True if north is defined astronomically (e.g. gyrocompassing with a
        levelled IMU): adds the Laplace azimuth term eta tan(phi) about the vertical.
    Defaults: Table 1 location and measured gravity, EGM2008 deflection, perfect alignment.
    """

    latitude: float = parse_dms(TABLE1_LATITUDE) * DEG
    longitude: float = parse_dms(TABLE1_LONGITUDE) * DEG
    height: float = TABLE1_HEIGHT
    gravity: float | None = TABLE1_GRAVITY
    xi: float = EGM2008_XI
    eta: float = EGM2008_ETA
    levelling: tuple[float, float] = (0.0, 0.0)
    north: float = 0.0
    astronomic_north: bool = False

    def __post_init__(self) -> None:
        deg, asec = 1.0 / DEG, 1.0 / ARCSEC
        _check_range("latitude", self.latitude, -math.pi / 2, math.pi / 2, "rad", deg, "deg")
        _check_range("longitude", self.longitude, -math.pi, 2 * math.pi, "rad", deg, "deg")
        _check_range("height", self.height, -1000.0, 20000.0, "m")
        if self.gravity is not None:
            _check_range("gravity", self.gravity, 9.7, 9.9, "m/s^2")
        _check_range("xi", self.xi, -_DEFLECTION_LIMIT, _DEFLECTION_LIMIT, "rad", asec, "arcsec")
        _check_range("eta", self.eta, -_DEFLECTION_LIMIT, _DEFLECTION_LIMIT, "rad", asec,
                     "arcsec")
        lev = tuple(np.asarray(self.levelling, dtype=float).reshape(-1))
        if len(lev) != 2:
            raise ValueError(f"levelling = {self.levelling!r}: expected (about E, about N) rad")
        for name, v in zip(("levelling[0]", "levelling[1]"), lev):
            _check_range(name, v, -SMALL_ANGLE_LIMIT, SMALL_ANGLE_LIMIT, "rad", asec, "arcsec")
        _check_range("north", self.north, -math.pi, math.pi, "rad", deg, "deg")
        for name in ("latitude", "longitude", "height", "xi", "eta", "north"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "levelling", (float(lev[0]), float(lev[1])))
        if self.gravity is not None:
            object.__setattr__(self, "gravity", float(self.gravity))

    @classmethod
    def from_dms(cls, latitude: str, longitude: str, height: float, **kwargs: object) -> Site:
        """Site from DMS text (see parse_dms), e.g. Site.from_dms(TABLE1_LATITUDE, ...)."""
        return cls(latitude=parse_dms(latitude) * DEG, longitude=parse_dms(longitude) * DEG,
                   height=height, **kwargs)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Survey:
    """Errors of a laboratory survey (section 4), each TRUE minus SURVEYED value.

    levelling: residual base tilt (rad, about E, N) the survey does not know: spirit level
        ~1" (SPIRIT_LEVEL), inclinometer ~0.1" (INCLINOMETER).
    north: north alignment error (rad, about the vertical).
    position: position error (m, north, east, up); north -> latitude error, about 1/1000 deg
        per 110 m (latitude_error), which tilts the computed Earth rate by the same angle.
    gravity: gravity magnitude error (m/s^2); DHSN96/BKG values are better than 10 ppm.
    deflection: (xi, eta) error (rad); ignore_deflection: the surveyed site assumes none
        (Table 1: "no deflection considered").
    Survey() is a perfect survey: surveyed(site, Survey()) == site.
    """

    levelling: tuple[float, float] = (0.0, 0.0)
    north: float = 0.0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity: float = 0.0
    deflection: tuple[float, float] = (0.0, 0.0)
    ignore_deflection: bool = False

    def __post_init__(self) -> None:
        asec = 1.0 / ARCSEC
        for name, size in (("levelling", 2), ("position", 3), ("deflection", 2)):
            arr = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if arr.shape != (size,):
                raise ValueError(f"Survey.{name} = {getattr(self, name)!r}: expected {size} "
                                 "values")
            object.__setattr__(self, name, tuple(float(x) for x in arr))
        for i, v in enumerate(self.levelling):
            _check_range(f"Survey.levelling[{i}]", v, -SMALL_ANGLE_LIMIT, SMALL_ANGLE_LIMIT,
                         "rad", asec, "arcsec")
        for i, v in enumerate(self.deflection):
            _check_range(f"Survey.deflection[{i}]", v, -_DEFLECTION_LIMIT, _DEFLECTION_LIMIT,
                         "rad", asec, "arcsec")
        for i, v in enumerate(self.position):
            _check_range(f"Survey.position[{i}]", v, -1.0e5, 1.0e5, "m")
        _check_range("Survey.north", self.north, -math.pi, math.pi, "rad", 1 / DEG, "deg")
        _check_range("Survey.gravity", self.gravity, -0.1, 0.1, "m/s^2")
        object.__setattr__(self, "north", float(self.north))
        object.__setattr__(self, "gravity", float(self.gravity))


def somigliana(latitude: float | np.ndarray) -> float | np.ndarray:
    """Normal gravity on the WGS84 ellipsoid (m/s^2), Somigliana's closed formula, TR8350.2
    eq 4-1: gamma = gamma_e (1 + k sin^2 phi) / sqrt(1 - e^2 sin^2 phi)."""
    s2 = np.sin(latitude) ** 2
    return WGS84_GAMMA_E * (1.0 + WGS84_K * s2) / np.sqrt(1.0 - WGS84_E2 * s2)


def normal_gravity(latitude: float | np.ndarray, height: float | np.ndarray = 0.0
                   ) -> float | np.ndarray:
    """Normal gravity at ellipsoidal height h (m/s^2), TR8350.2 eq 4-3 (second-order free air):
    gamma_h = gamma [1 - 2/a (1 + f + m - 2 f sin^2 phi) h + 3 h^2 / a^2]."""
    s2 = np.sin(latitude) ** 2
    c1 = 2.0 / WGS84_A * (1.0 + WGS84_F + WGS84_M - 2.0 * WGS84_F * s2)
    return somigliana(latitude) * (1.0 - c1 * height + 3.0 * height * height / WGS84_A ** 2)


def normal_gravity_gradient(latitude: float | np.ndarray, height: float | np.ndarray = 0.0
                            ) -> float | np.ndarray:
    """d gamma / d h (1/s^2) of eq 4-3: gamma [-2/a (1 + f + m - 2 f sin^2 phi) + 6 h / a^2].

    Paper eq (2): -3.14e-4 mg/m at the lab. The unit is milli-g per metre (g = 9.80665 m/s^2):
    the formula gives -3.085e-6 s^-2 = -3.145e-4 mg/m (= -0.3085 mGal/m, the classic free-air
    gradient); the paper truncates to -3.14. Read as mGal/m it would be 1000 times too small.
    """
    s2 = np.sin(latitude) ** 2
    c1 = 2.0 / WGS84_A * (1.0 + WGS84_F + WGS84_M - 2.0 * WGS84_F * s2)
    return somigliana(latitude) * (-c1 + 6.0 * height / WGS84_A ** 2)


def radii(latitude: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature (m) of WGS84: M = a (1-e^2)/W^3,
    N = a/W, W = sqrt(1 - e^2 sin^2 phi)."""
    w = math.sqrt(1.0 - WGS84_E2 * math.sin(latitude) ** 2)
    return WGS84_A * (1.0 - WGS84_E2) / w ** 3, WGS84_A / w


def latitude_error(north_error: float, latitude: float, height: float = 0.0) -> float:
    """Latitude error (rad) of a north position error (m): d phi = dn / (M + h). About 1/1000
    deg per 110 m at the lab (section 4); the Earth rate direction tilts by the same angle."""
    return north_error / (radii(latitude)[0] + height)


def site_gravity(site: Site) -> float:
    """Gravity magnitude used for the site: measured, else normal gravity at its position."""
    if site.gravity is not None:
        return site.gravity
    return float(normal_gravity(site.latitude, site.height))


def levelled_frame(xi: float, eta: float, latitude: float = 0.0,
                   astronomic_north: bool = False) -> np.ndarray:
    """Passive R_g_l from ellipsoidal ENU l to the gravity-levelled frame g (section 4).

    Tilt rot_vec([-xi, eta, 0]): its z axis is the plumb line, ~[eta, xi, 1] in l (the same
    plumb line as lab_motion.Lab.gravity_enu). With astronomic_north a rotation by the Laplace
    term eta tan(phi) about the plumb line follows; the Earth rate in g is then
    W [0, cos Phi, sin Phi] (first order), Phi = phi + xi the astronomic latitude.
    """
    tilt = rot_vec(np.array([-xi, eta, 0.0]))
    if not astronomic_north:
        return tilt
    return rot_z(eta * math.tan(latitude)) @ tilt


def base_rotation(site: Site) -> np.ndarray:
    """Passive R_t0_l of the table base: R_align R_g_l, with R_align = rot_vec([levelling_E,
    levelling_N, north]) relative to the gravity-levelled frame."""
    r_g_l = levelled_frame(site.xi, site.eta, site.latitude, site.astronomic_north)
    align = np.array([site.levelling[0], site.levelling[1], site.north])
    if not np.any(align):
        return r_g_l
    return rot_vec(align) @ r_g_l


def surveyed(true_site: Site, survey: Survey) -> Site:
    """The site as surveyed: every quantity is TRUE minus the `survey` error (see Survey)."""
    dn, de, du = survey.position
    m, n = radii(true_site.latitude)
    latitude = true_site.latitude - dn / (m + true_site.height)
    longitude = true_site.longitude - de / ((n + true_site.height) * math.cos(true_site.latitude))
    if true_site.gravity is None and survey.gravity == 0.0:
        gravity = None  # the survey uses the normal-gravity model at its (surveyed) position
    else:
        gravity = site_gravity(true_site) - survey.gravity
    if survey.ignore_deflection:
        xi, eta = 0.0, 0.0
    else:
        xi, eta = true_site.xi - survey.deflection[0], true_site.eta - survey.deflection[1]
    levelling = (true_site.levelling[0] - survey.levelling[0],
                 true_site.levelling[1] - survey.levelling[1])
    return Site(latitude=latitude, longitude=longitude, height=true_site.height - du,
                gravity=gravity, xi=xi, eta=eta, levelling=levelling,
                north=true_site.north - survey.north, astronomic_north=true_site.astronomic_north)


def lab(site: Site) -> Lab:
    """lab_motion.Lab of a site: latitude, gravity, deflection and R_t0_l as a rotation vector.
    A site with no deflection and perfect alignment gives the plain ideal Lab(latitude, g)."""
    gravity = site_gravity(site)
    if (site.xi, site.eta, site.levelling, site.north) == (0.0, 0.0, (0.0, 0.0), 0.0):
        return Lab(latitude=site.latitude, gravity=gravity)
    misalignment = tuple(float(x) for x in rotation_vector(base_rotation(site)))
    return Lab(latitude=site.latitude, gravity=gravity, deflection=(site.xi, site.eta),
               base_misalignment=misalignment)  # type: ignore[arg-type]


def _deg_h(v: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(v) * ARCSEC_PER_RAD]


def survey_report(site: Site) -> dict:
    """JSON-serialisable summary of a site for `labtwin survey --json`: position, gravity
    (measured, normal eq 4-1/4-3, gradient eq (2)), deflection, Earth rate (l and base)."""
    normal = float(normal_gravity(site.latitude, site.height))
    gradient = float(normal_gravity_gradient(site.latitude, site.height))
    r_t0_l = base_rotation(site)
    w_l = earth_rate_enu(site.latitude)
    w_g = levelled_frame(site.xi, site.eta, site.latitude, site.astronomic_north) @ w_l
    plumb = rot_vec(np.array([-site.xi, site.eta, 0.0]))[2]
    asec = 1.0 / ARCSEC
    return {
        "site": {
            "latitude_deg": site.latitude / DEG,
            "longitude_deg": site.longitude / DEG,
            "height_m": site.height,
        },
        "gravity": {
            "measured_mps2": site.gravity,
            "normal_mps2": normal,
            "used_mps2": site_gravity(site),
            "measured_minus_normal_ppm": (None if site.gravity is None
                                          else (site.gravity - normal) / normal * 1e6),
            "gradient_per_s2": gradient,
            "gradient_mg_per_m": gradient / (1e-3 * STANDARD_GRAVITY),
            "gradient_mgal_per_m": gradient * 1e5,
            "model": "WGS84 Somigliana + second-order free air (NIMA TR8350.2 eq 4-1, 4-3)",
        },
        "deflection": {
            "xi_arcsec": site.xi * asec,
            "eta_arcsec": site.eta * asec,
            "total_arcsec": math.hypot(site.xi, site.eta) * asec,
            "plumb_line_enu": [float(x) for x in plumb],
        },
        "alignment": {
            "levelling_arcsec": [site.levelling[0] * asec, site.levelling[1] * asec],
            "north_arcsec": site.north * asec,
            "astronomic_north": site.astronomic_north,
            "base_rotation_vector_arcsec": [float(x) * asec for x in rotation_vector(r_t0_l)],
        },
        "earth_rate": {
            "magnitude_radps": EARTH_RATE,
            "enu_radps": [float(x) for x in w_l],
            "enu_degph": _deg_h(w_l),
            "levelled_degph": _deg_h(w_g),
            "base_degph": _deg_h(r_t0_l @ w_l),
            "direction_error_deg_per_110m": latitude_error(110.0, site.latitude, site.height)
            / DEG,
        },
    }
