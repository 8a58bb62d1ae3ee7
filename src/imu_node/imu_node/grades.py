"""Sensor-grade presets of the IEEE 647 model (ImuModelParams), by name.

Every figure cites its source; "assumed" marks a figure chosen by us within the cited class
range (or, where no source is cited, an engineering assumption). Sources:

[MPU]     InvenSense MPU-6000/MPU-6050 Product Specification PS-MPU-6000A-00 rev 3.4 (2013),
          tables 6.1 (gyro) and 6.2 (accelerometer).
[GRE]     D. R. Greenheck, "Design and Characterization of a Low Cost MEMS IMU Cluster for
          Precision Navigation", MS thesis, Marquette University 2009, sec 2.2 (Allan-variance
          figures of the MPU-6000, as quoted in microsoft/AirSim ImuSimpleParams.hpp).
[GRO]     P. D. Groves, "Principles of GNSS, Inertial, and Multisensor Integrated Navigation
          Systems", 2nd ed., Artech House 2013, sec 4.4: Table 4.1 accelerometer biases and
          Table 4.2 gyro biases by grade (tactical: 1-10 mg, 1-100 deg/h; aviation: 0.03-0.1 mg,
          0.01 deg/h; marine: 0.01 mg, 0.001 deg/h).
[T&W]     D. Titterton, J. Weston, "Strapdown Inertial Navigation Technology", 2nd ed., IET 2004,
          optical gyroscopes: a ring-laser gyro has no significant g-sensitivity.

"tactical" stands for the class of the Northrop Grumman LITEF (NGL) uIMU and
"navigation_rlg" for the class of the iMAR iNAV-RQH RLG INS: their datasheets were not at hand,
so those presets are class figures from [GRO] and assumptions, not the products' specifications.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields, is_dataclass, replace
from typing import TypeVar

import numpy as np

from imu_node.ieee647 import ImuModelParams, SensorParams, quadratic_from_nonlinearity
from imu_node.noise import (
    accel_noise,
    arcsec_to_si,
    deg_per_h_to_si,
    deg_per_s_to_si,
    gyro_noise,
    ug_to_si,
)
from labtwin.units import PPM, STANDARD_GRAVITY

MRAD = 1e-3
_T = TypeVar("_T")


def _mg(value: float) -> float:
    return ug_to_si(1e3 * value)


def _consumer_mems() -> ImuModelParams:
    """InvenSense MPU-6000 class, FS_SEL=1 (+-500 deg/s) and AFS_SEL=1 (+-4 g) [MPU]."""
    gyro_range = deg_per_s_to_si(500.0)  # [MPU] 6.1 full-scale range FS_SEL=1
    accel_range = 4.0 * STANDARD_GRAVITY  # [MPU] 6.2 full-scale range AFS_SEL=1
    gyro = SensorParams(
        bias=deg_per_s_to_si(np.array([0.8, -1.5, 0.4])),  # assumed, within [MPU] ZRO +-20 deg/s
        turn_on_bias_sigma=deg_per_s_to_si(0.05),  # assumed (no run-to-run figure in [MPU])
        scale_factor=np.array([0.012, -0.018, 0.009]),  # assumed, within [MPU] tolerance +-3 %
        misalignment=np.array(  # assumed, within [MPU] cross-axis sensitivity +-2 %
            [[0.0, 0.006, -0.011], [0.009, 0.0, 0.004], [-0.007, 0.013, 0.0]]
        ),
        nonlinearity=np.full(3, quadratic_from_nonlinearity(0.002, gyro_range)),  # [MPU] 0.2 %
        measurement_range=gyro_range,
        resolution=deg_per_s_to_si(1.0 / 65.5),  # [MPU] 65.5 LSB/(deg/s) at FS_SEL=1
        noise=gyro_noise(
            arw_deg_per_sqrt_h=0.005 * 60.0,  # [MPU] rate noise density 0.005 deg/s/sqrt(Hz)
            bias_instability_deg_per_h=4.6,  # [GRE] bias stability 4.6 deg/h
            bias_instability_taus_s=(10.0, 1000.0),  # assumed, around [GRE]'s 500 s minimum
            rrw_deg_per_h_per_sqrt_h=10.0,  # assumed
        ),
    )
    accel = SensorParams(
        bias=np.array([_mg(25.0), _mg(-35.0), _mg(60.0)]),  # assumed, within [MPU] +-50/+-80 mg
        turn_on_bias_sigma=_mg(3.0),  # assumed
        scale_factor=np.array([-0.011, 0.007, 0.016]),  # assumed, within [MPU] tolerance +-3 %
        misalignment=np.array(  # assumed, within [MPU] cross-axis sensitivity +-2 %
            [[0.0, -0.008, 0.005], [0.012, 0.0, -0.006], [0.004, 0.010, 0.0]]
        ),
        nonlinearity=np.full(3, quadratic_from_nonlinearity(0.005, accel_range)),  # [MPU] 0.5 %
        measurement_range=accel_range,
        resolution=STANDARD_GRAVITY / 8192.0,  # [MPU] 8192 LSB/g at AFS_SEL=1
        noise=accel_noise(
            vrw_ug_per_sqrt_hz=400.0,  # [MPU] power spectral density 400 ug/sqrt(Hz)
            bias_instability_ug=36.0,  # [GRE] bias stability 36 ug
            bias_instability_taus_s=(10.0, 1000.0),  # assumed, around [GRE]'s 800 s minimum
            rrw_ug_per_sqrt_h=20.0,  # assumed acceleration random walk
        ),
    )
    # [MPU] 0.1 deg/s/g; diagonal assumed
    g_sensitivity = np.eye(3) * deg_per_s_to_si(0.1) / STANDARD_GRAVITY
    return ImuModelParams(gyro=gyro, accel=accel, g_sensitivity=g_sensitivity)


def _tactical() -> ImuModelParams:
    """Tactical-grade MEMS IMU, class of the NGL uIMU: [GRO] grade ranges, rest assumed (no
    non-linearity: SensorParams' default, assumed negligible)."""
    gyro = SensorParams(
        bias=deg_per_h_to_si(np.array([4.0, -2.5, 3.0])),  # [GRO] Table 4.2 tactical 1-100 deg/h
        turn_on_bias_sigma=deg_per_h_to_si(3.0),  # assumed, [GRO] tactical range
        scale_factor=PPM * np.array([300.0, -200.0, 250.0]),  # assumed
        misalignment=MRAD * np.array([[0.0, 0.4, -0.3], [0.2, 0.0, 0.5], [-0.4, 0.3, 0.0]]),
        measurement_range=deg_per_s_to_si(490.0),  # assumed
        resolution=deg_per_s_to_si(1e-4),  # assumed output LSB
        noise=gyro_noise(
            arw_deg_per_sqrt_h=0.1,  # assumed
            bias_instability_deg_per_h=0.5,  # assumed
            rrw_deg_per_h_per_sqrt_h=0.5,  # assumed
            bias_instability_taus_s=(10.0, 1000.0),  # assumed
        ),
    )
    accel = SensorParams(
        bias=np.array([_mg(1.5), _mg(-1.0), _mg(2.0)]),  # [GRO] Table 4.1 tactical 1-10 mg
        turn_on_bias_sigma=_mg(1.0),  # assumed, [GRO] tactical range
        scale_factor=PPM * np.array([-400.0, 300.0, 500.0]),  # assumed
        misalignment=MRAD * np.array([[0.0, -0.3, 0.2], [0.4, 0.0, -0.2], [0.3, -0.5, 0.0]]),
        measurement_range=15.0 * STANDARD_GRAVITY,  # assumed
        resolution=ug_to_si(10.0),  # assumed output LSB
        noise=accel_noise(
            vrw_ug_per_sqrt_hz=50.0,  # assumed
            bias_instability_ug=20.0,  # assumed
            rrw_ug_per_sqrt_h=20.0,  # assumed acceleration random walk
            bias_instability_taus_s=(10.0, 1000.0),  # assumed
        ),
    )
    # assumed 1 deg/h/g, diagonal
    g_sensitivity = np.eye(3) * deg_per_h_to_si(1.0) / STANDARD_GRAVITY
    return ImuModelParams(gyro=gyro, accel=accel, g_sensitivity=g_sensitivity)


def _navigation_rlg() -> ImuModelParams:
    """Navigation-grade RLG INS, class of the iMAR iNAV-RQH: [GRO] grade ranges, rest assumed
    (no non-linearity: SensorParams' default, assumed negligible)."""
    gyro = SensorParams(
        bias=deg_per_h_to_si(np.array([0.004, -0.003, 0.002])),  # [GRO] Table 4.2 0.001-0.01
        turn_on_bias_sigma=deg_per_h_to_si(0.002),  # assumed, [GRO] aviation/marine range
        scale_factor=PPM * np.array([5.0, -3.0, 4.0]),  # assumed
        misalignment=arcsec_to_si(
            np.array([[0.0, 10.0, -8.0], [6.0, 0.0, 12.0], [-9.0, 7.0, 0.0]])
        ),
        measurement_range=deg_per_s_to_si(450.0),  # assumed
        resolution=None,  # pulse quantisation modelled by the Q noise term below
        noise=gyro_noise(
            quantisation_arcsec=0.05,  # assumed, RLG pulse count with interpolation
            arw_deg_per_sqrt_h=0.0015,  # assumed
            bias_instability_deg_per_h=0.001,  # assumed
            bias_instability_taus_s=(10.0, 3000.0),  # assumed
        ),
    )
    accel = SensorParams(
        bias=np.array([ug_to_si(40.0), ug_to_si(-30.0), ug_to_si(50.0)]),  # [GRO] Table 4.1
        turn_on_bias_sigma=ug_to_si(10.0),  # assumed, [GRO] aviation range
        scale_factor=PPM * np.array([60.0, -40.0, 50.0]),  # assumed
        misalignment=arcsec_to_si(
            np.array([[0.0, -8.0, 10.0], [12.0, 0.0, -6.0], [5.0, 9.0, 0.0]])
        ),
        measurement_range=20.0 * STANDARD_GRAVITY,  # assumed
        resolution=ug_to_si(1.0),  # assumed output LSB
        noise=accel_noise(
            vrw_ug_per_sqrt_hz=8.0,  # assumed
            bias_instability_ug=3.0,  # assumed
            bias_instability_taus_s=(10.0, 3000.0),  # assumed
        ),
    )
    return ImuModelParams(gyro=gyro, accel=accel, g_sensitivity=np.zeros((3, 3)))  # [T&W]


_PRESETS: dict[str, Callable[[], ImuModelParams]] = {
    "consumer_mems": _consumer_mems,
    "tactical": _tactical,
    "navigation_rlg": _navigation_rlg,
}
PRESET_NAMES = tuple(_PRESETS)


def _override(obj: _T, path: list[str], value: object, key: str) -> _T:
    """dataclasses.replace along a dotted path, refusing a name that is not a field."""
    names = [f.name for f in fields(obj)]  # type: ignore[arg-type]
    if path[0] not in names:
        raise ValueError(
            f"unknown override key {key!r}: {type(obj).__name__} has no field {path[0]!r}; "
            f"fields: {', '.join(names)}"
        )
    if len(path) == 1:
        return replace(obj, **{path[0]: value})  # type: ignore[type-var]
    child = getattr(obj, path[0])
    if not is_dataclass(child):
        raise ValueError(f"unknown override key {key!r}: {path[0]!r} has no sub-fields")
    return replace(obj, **{path[0]: _override(child, path[1:], value, key)})  # type: ignore


def preset(name: str, overrides: dict[str, object] | None = None) -> ImuModelParams:
    """ImuModelParams of a named grade, with dotted overrides in SI, e.g.
    {"gyro.noise.random_walk": 1e-4, "accel.measurement_range": 80.0}; validated."""
    if name not in _PRESETS:
        raise ValueError(f"unknown IMU grade {name!r}; known: {', '.join(PRESET_NAMES)}")
    params = _PRESETS[name]()
    for key, value in (overrides or {}).items():
        params = _override(params, key.split("."), value, key)
    params.validate()
    return params
