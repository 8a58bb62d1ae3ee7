"""Parameters -> error models of the turntable (pure, no rclpy; the runner validates with it).

Boundary units (arcsec, deg, ppm) are converted to SI/radians here and nowhere else. Every
error names the parameter (turntable_node.<name>). With every parameter at its default the
models are exactly the ideal ones: Lab(latitude, gravity), gimbals None, Imperfections().
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from labtwin import earth
from labtwin.axis_errors import AxisErrors, Gimbals, Wobble
from labtwin.gimbals import NAMES as AXES
from labtwin.lab_motion import BaseMotion, Lab, Mount
from labtwin.params import ParameterError
from labtwin.rotations import rot_zyx
from labtwin.units import ARCSEC, PPM
from turntable_node.imperfections import (
    AxisImperfections,
    Imperfections,
    RateStability,
    ResolverError,
    TrackingError,
)
from turntable_node.servo import AxisLimits, AxisServo
from turntable_node.unbalance import AxisCompliance, Unbalance

NODE = "turntable_node"


def _fail(name: str, message: str) -> ParameterError:
    return ParameterError(f"{NODE}.{name} {message}")


def _orders(p: Mapping[str, Any], name: str, minimum: int) -> tuple[int, ...]:
    """Harmonic orders: integers >= minimum (the schema holds them as float[])."""
    values = p[name]
    if any(v != round(v) or v < minimum for v in values):
        raise _fail(name, f"= {values!r}: expected integers >= {minimum} (harmonics of the "
                    "axis angle)")
    return tuple(int(v) for v in values)


def _same_length(p: Mapping[str, Any], names: tuple[str, ...], per_order: int = 1) -> None:
    """The amplitude/phase lists must hold `per_order` values per harmonic order."""
    n = len(p[names[0]])
    for name in names[1:]:
        if len(p[name]) != per_order * n:
            raise _fail(name, f"has {len(p[name])} values: expected {per_order} per order of "
                        f"{names[0]} ({per_order * n})")


def _seed(p: Mapping[str, Any], name: str) -> int:
    """-1 = the scenario's common `seed`."""
    return int(p["seed"]) if p[name] < 0 else int(p[name])


def true_lab(p: Mapping[str, Any]) -> Lab:
    """The TRUE lab via labtwin.earth (section 4): latitude, gravity, deflection of the
    vertical, and the base's levelling and north errors relative to the gravity-levelled
    frame (earth.Site.levelling / .north; earth.lab builds R_t0_l)."""
    xi, eta = (a * ARCSEC for a in p["lab.deflection_arcsec"])
    lev_e, lev_n = (a * ARCSEC for a in p["lab.levelling_error_arcsec"])
    try:
        site = earth.Site(latitude=math.radians(p["lab.latitude_deg"]), gravity=p["lab.gravity"],
                          xi=xi, eta=eta, levelling=(lev_e, lev_n),
                          north=p["lab.north_error_arcsec"] * ARCSEC)
    except ValueError as exc:
        raise _fail("lab.*", f"is refused: {exc}") from None
    return earth.lab(site)


def _wobble(p: Mapping[str, Any], axis: str) -> Wobble:
    pre = f"gimbals.{axis}.wobble."
    orders = _orders(p, pre + "orders", 0)
    _same_length(p, (pre + "orders", pre + "amplitude_arcsec", pre + "phase_deg"), 2)
    amp = np.reshape(np.asarray(p[pre + "amplitude_arcsec"], float) * ARCSEC, (-1, 2))
    phase = np.radians(np.reshape(np.asarray(p[pre + "phase_deg"], float), (-1, 2)))
    try:
        return Wobble(orders, tuple(map(tuple, amp)), tuple(map(tuple, phase)))
    except ValueError as exc:
        raise _fail(pre.rstrip("."), f"is refused: {exc}") from None


def gimbals(p: Mapping[str, Any]) -> Gimbals | None:
    """Axis non-orthogonality (Gimbals.pairwise, Figure 9a) and wobble (Figure 9b); None when
    ideal (the kinematics then takes the exact eq (3)/(4) path)."""
    pairwise = Gimbals.pairwise(*(a * ARCSEC for a in p["gimbals.non_orthogonality_arcsec"]))
    wobbles = [_wobble(p, axis) for axis in AXES]
    if all(w.is_ideal for w in wobbles) and not any(p["gimbals.non_orthogonality_arcsec"]):
        return None
    return Gimbals(*(AxisErrors(a.non_orthogonality, w) for a, w in zip(pairwise.axes, wobbles)))


def _resolver(p: Mapping[str, Any], pre: str) -> ResolverError:
    orders = _orders(p, pre + "orders", 0)
    _same_length(p, (pre + "orders", pre + "amplitude_arcsec", pre + "phase_deg"))
    return ResolverError(orders, tuple(a * ARCSEC for a in p[pre + "amplitude_arcsec"]),
                         tuple(math.radians(a) for a in p[pre + "phase_deg"]),
                         noise=p[pre + "noise_arcsec"] * ARCSEC,
                         resolution=p[pre + "resolution_arcsec"] * ARCSEC,
                         seed=_seed(p, pre + "seed"))


def _rate(p: Mapping[str, Any], pre: str) -> RateStability:
    orders = _orders(p, pre + "orders", 1)
    _same_length(p, (pre + "orders", pre + "ripple_ppm", pre + "phase_deg"))
    return RateStability(orders, tuple(r * PPM for r in p[pre + "ripple_ppm"]),
                         tuple(math.radians(a) for a in p[pre + "phase_deg"]),
                         mean_error=p[pre + "mean_error_ppm"] * PPM)


def _axis(p: Mapping[str, Any], axis: str) -> AxisImperfections:
    pre = f"imperfections.{axis}."
    try:
        tracking = TrackingError(rms=p[pre + "tracking.rms_arcsec"] * ARCSEC,
                                 bandwidth=p[pre + "tracking.bandwidth_hz"],
                                 seed=_seed(p, pre + "tracking.seed"))
        return AxisImperfections(_resolver(p, pre + "resolver."), tracking,
                                 _rate(p, pre + "rate."))
    except ValueError as exc:
        if isinstance(exc, ParameterError):
            raise
        raise _fail(pre.rstrip("."), f"is refused: {exc}") from None


def imperfections(p: Mapping[str, Any]) -> Imperfections:
    """Servo-side errors per axis (section 5): resolver, controller tracking, rate stability."""
    return Imperfections(*(_axis(p, axis) for axis in AXES))


def _stiffness(inertia: float, frequency: float) -> float:
    """J (2 pi f)^2, or math.inf (rigid) for f = 0."""
    return AxisCompliance.loop_stiffness(inertia, frequency) if frequency > 0.0 else math.inf


def unbalance(p: Mapping[str, Any]) -> Unbalance | None:
    """The acentric UUT's load on the servos and bearings (issue 17), or None when off
    (acentric.enabled false, no mechanism on, or a UUT on the centre of rotation)."""
    servo, bearing = p["acentric.servo"], p["acentric.bearing"]
    if not p["acentric.enabled"] or not (servo or bearing) or not any(p["uut.lever_arm_m"]):
        return None
    axes = []
    for j, f_bw, f_s, k_tilt, d in zip(p["acentric.inertia_kgm2"],
                                       p["acentric.servo_bandwidth_hz"],
                                       p["acentric.structural_mode_hz"],
                                       p["acentric.tilt_stiffness_nm_rad"],
                                       p["acentric.bearing_offset_m"]):
        axes.append(AxisCompliance(
            servo=_stiffness(j, f_bw) if servo else math.inf,
            structural=_stiffness(j, f_s) if servo else math.inf,
            tilt=k_tilt if bearing and k_tilt > 0.0 else math.inf, bearing_offset=d))
    try:
        return Unbalance(p["uut.mass_kg"], tuple(p["uut.lever_arm_m"]), tuple(axes))
    except ValueError as exc:
        raise _fail("acentric.*", f"is refused: {exc}") from None


FOUNDATION_FIELDS = (("attitude", "attitude"), ("angular_rate", "rate"),
                     ("angular_acceleration", "angular_acceleration"),
                     ("acceleration", "acceleration"))


def base_motion(channels: Mapping[str, np.ndarray], center_height: float
                ) -> BaseMotion | None:
    """lab_motion.BaseMotion of a /lab/foundation_state batch (frame l, at the mount point);
    the table's centre of rotation sits `center_height` (m) above it (lever arm [0, 0, h] in l,
    exact to first order in the foundation's tilt). None when every channel is exactly zero
    (the ideal path, bit-identical). position and velocity do not enter eq (3)/(4)."""
    fields = {attr: channels[name] for name, attr in FOUNDATION_FIELDS
              if name in channels and np.any(channels[name])}
    if not fields:
        return None
    return BaseMotion(**fields, lever_arm=np.array([0.0, 0.0, center_height]))


def servos_from_params(p: Mapping[str, Any]) -> dict[str, AxisServo]:
    """The table's servos from turntable_node parameters (max_rate_deg_s, max_accel_deg_s2),
    at rest at 0, as the node builds them."""
    rates, accels = np.radians(p["max_rate_deg_s"]), np.radians(p["max_accel_deg_s2"])
    return {name: AxisServo(AxisLimits(float(r), float(a)))
            for name, r, a in zip(AXES, rates, accels)}


def build(p: Mapping[str, Any]) -> tuple[Lab, Gimbals | None, Imperfections]:
    """All three models; raises ParameterError naming the parameter."""
    return true_lab(p), gimbals(p), imperfections(p)


def uut_mount(p: Mapping[str, Any]) -> Mount:
    """The UUT's true mount on the inner gimbal (uut.mount_rpy_deg, uut.lever_arm_m)."""
    roll, pitch, yaw = np.radians(p["uut.mount_rpy_deg"])
    return Mount(rot_zyx(yaw, pitch, roll), np.array(p["uut.lever_arm_m"]))
