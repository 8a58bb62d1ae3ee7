"""Laboratory environment: ground waves + direct loads + floating foundation (no ROS).

``LabEnvironment(config, dt).step(n)`` returns a dict of (n, 3) float64 arrays
(lab ENU frame, SI units) for the samples t = k dt, k counting from 0 over all
calls: ``ground_displacement``, ``ground_velocity``, ``ground_acceleration``
(free-field surface motion at the foundation, see ground.py) and, at the motion
simulator's mount point (see foundation.py), ``attitude`` [rad],
``angular_rate`` [rad/s], ``angular_acceleration`` [rad/s^2], ``position`` [m,
displacement from rest], ``velocity`` [m/s], ``acceleration`` [m/s^2].
With every source and load disabled every output is exactly zero.

Internally the foundation is integrated at dt / substeps with first-order hold
(exact for piecewise-linear inputs); ``substeps = 0`` picks the smallest number
with f_max * dt / substeps <= 0.01 (highest source / load line f_max), which keeps
the hold's amplitude error (pi f dt)^2 / 3 below 3.3e-4.  Gimbal joint states
given at the output samples are propagated inside a step with their rates and
accelerations (accelerations default to the backward difference of the rates).

Config keys (flat, dotted: they map 1:1 onto ROS 2 parameters; unknown keys are
refused, values are type- and range-checked)::

  key                                default            unit    notes
  seed                               0                  -       band phases / machinery
  substeps                           0                  -       0 = automatic
  soil.shear_modulus                 10e6               Pa      Gd (Table 1)
  soil.poisson_ratio                 0.3                -       (0, 0.5)
  soil.density                       1900.0             kg/m^3
  foundation.length_x                4.5                m       edge along East
  foundation.length_y                3.5                m       edge along North
  foundation.height                  2.0                m
  foundation.density                 2400.0             kg/m^3  concrete, ASSUMED
  foundation.embedment_depth         0.0                m       0 = not embedded
  foundation.stiffness_model         "gazetas"          -       "gazetas" | "lysmer"
  table.mount_offset                 [1.5, 1.0]         m       dx, dy on the top face
  table.mass                         1500.0             kg      ASSUMED
  table.inertia                      [500, 500, 400]    kg m^2  about its CG, ASSUMED
  table.cg_height                    0.6                m       above mount, ASSUMED
  ground.r0                          1.0                m       eq (1) reference
  ground.vh_ratio                    1.468              -       vertical / horizontal
  ground.band_lines                  5                  -       lines per band
  ground.road.enabled                True               -
  ground.road.amplitude              4e-5               m/s     U0 (truck, paper)
  ground.road.band                   [5.0, 15.0]        Hz
  ground.road.closest_point          [0.0, 40.0]        m       bearing ASSUMED (north)
  ground.road.velocity               [10.0, 0.0]        m/s     36 km/h along East
  ground.road.t_closest              10.0               s       time of closest pass
  ground.road.repeat_period          0.0                s       0 = a single truck
  ground.subway.enabled              True               -
  ground.subway.amplitude            3e-4               m/s     paper
  ground.subway.band                 [40.0, 60.0]       Hz
  ground.subway.position             [-250.0, 0.0]      m       bearing ASSUMED (west)
  ground.wind_tunnel.enabled         False              -
  ground.wind_tunnel.amplitude       1e-4               m/s     ASSUMED
  ground.wind_tunnel.band            [10.0, 30.0]       Hz      ASSUMED
  ground.wind_tunnel.position        [0.0, -50.0]       m       50 m (paper), bearing ASSUMED
  ground.machinery.enabled           False              -
  ground.machinery.count             6                  -       ASSUMED
  ground.machinery.amplitude         5e-5               m/s     per machine, ASSUMED
  ground.machinery.band              [20.0, 50.0]       Hz      ASSUMED
  ground.machinery.distance          [30.0, 200.0]      m       ASSUMED
  loads.walking.enabled              False              -
  loads.walking.weight               800.0              N       paper
  loads.walking.step_frequency       2.2                Hz      paper
  loads.walking.speed                1.5                m/s     ASSUMED
  loads.walking.path_start           [-2.25, -1.45]     m       top face, long edge
  loads.walking.path_end             [2.25, -1.45]      m
  loads.walking.vertical_factors     [0.4, 0.1, 0.1]    -       Bachmann & Ammann 1987
  loads.walking.vertical_phases      [0, pi/2, pi/2]    rad
  loads.walking.lateral_factor       0.1                -       at f_s / 2
  loads.walking.longitudinal_factor  0.2                -       at f_s
  loads.unbalance.enabled            False              -       needs gimbal states
  loads.unbalance.mass               16.0               kg      paper worst case
  loads.unbalance.offset             [0.2, 0.0, 0.0]    m       inner-gimbal frame
  loads.reaction.enabled             False              -       drive reaction moments
  loads.reaction.inertia             [50, 20, 5]        kg m^2  outer, middle, inner axis
                                                               (what each drive turns), ASSUMED
  loads.unbalance.center_height      1.0                m       gimbal centre above mount,
                                                               ASSUMED (= turntable_node
                                                               table.center_height_m)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .foundation import Foundation, FoundationParams
from .ground import GroundField, RayleighSource, machinery
from .loads import WalkingPerson, drive_reaction_moment, unbalance_force

DEFAULTS: dict[str, Any] = {
    "seed": 0, "substeps": 0,
    "soil.shear_modulus": 10e6, "soil.poisson_ratio": 0.3, "soil.density": 1900.0,
    "foundation.length_x": 4.5, "foundation.length_y": 3.5, "foundation.height": 2.0,
    "foundation.density": 2400.0, "foundation.embedment_depth": 0.0,
    "foundation.stiffness_model": "gazetas",
    "table.mount_offset": [1.5, 1.0], "table.mass": 1500.0,
    "table.inertia": [500.0, 500.0, 400.0], "table.cg_height": 0.6,
    "ground.r0": 1.0, "ground.vh_ratio": 1.468, "ground.band_lines": 5,
    "ground.road.enabled": True, "ground.road.amplitude": 4e-5,
    "ground.road.band": [5.0, 15.0], "ground.road.closest_point": [0.0, 40.0],
    "ground.road.velocity": [10.0, 0.0], "ground.road.t_closest": 10.0,
    "ground.road.repeat_period": 0.0,
    "ground.subway.enabled": True, "ground.subway.amplitude": 3e-4,
    "ground.subway.band": [40.0, 60.0], "ground.subway.position": [-250.0, 0.0],
    "ground.wind_tunnel.enabled": False, "ground.wind_tunnel.amplitude": 1e-4,
    "ground.wind_tunnel.band": [10.0, 30.0], "ground.wind_tunnel.position": [0.0, -50.0],
    "ground.machinery.enabled": False, "ground.machinery.count": 6,
    "ground.machinery.amplitude": 5e-5, "ground.machinery.band": [20.0, 50.0],
    "ground.machinery.distance": [30.0, 200.0],
    "loads.walking.enabled": False, "loads.walking.weight": 800.0,
    "loads.walking.step_frequency": 2.2, "loads.walking.speed": 1.5,
    "loads.walking.path_start": [-2.25, -1.45], "loads.walking.path_end": [2.25, -1.45],
    "loads.walking.vertical_factors": [0.4, 0.1, 0.1],
    "loads.walking.vertical_phases": [0.0, math.pi / 2, math.pi / 2],
    "loads.walking.lateral_factor": 0.1, "loads.walking.longitudinal_factor": 0.2,
    "loads.unbalance.enabled": False, "loads.unbalance.mass": 16.0,
    "loads.unbalance.offset": [0.2, 0.0, 0.0], "loads.unbalance.center_height": 1.0,
    "loads.reaction.enabled": False, "loads.reaction.inertia": [50.0, 20.0, 5.0],
}

# (low, high, low_inclusive): range checks done here so errors name the config key
_RANGES: dict[str, tuple[float, float, bool]] = {
    "seed": (0, math.inf, True),
    "substeps": (0, math.inf, True), "ground.band_lines": (1, math.inf, True),
    "ground.machinery.count": (0, math.inf, True), "ground.r0": (0, math.inf, False),
    "ground.vh_ratio": (0, math.inf, False), "soil.poisson_ratio": (0, 0.5, False),
    "ground.road.repeat_period": (0, math.inf, True),
    "foundation.embedment_depth": (0, math.inf, True),
    "table.cg_height": (0, math.inf, True), "loads.unbalance.mass": (0, math.inf, True),
    "loads.unbalance.center_height": (0, math.inf, True),
    "loads.walking.lateral_factor": (0, math.inf, True),
    "loads.walking.longitudinal_factor": (0, math.inf, True),
}
_POSITIVE = ("soil.shear_modulus", "soil.density", "foundation.length_x",
             "foundation.length_y", "foundation.height", "foundation.density", "table.mass",
             "loads.walking.weight", "loads.walking.step_frequency", "loads.walking.speed")
_NONNEG_LISTS = ("table.inertia", "loads.reaction.inertia", "ground.road.band",
                 "ground.subway.band", "ground.wind_tunnel.band", "ground.machinery.band",
                 "ground.machinery.distance", "loads.walking.vertical_factors")
_NONNEG = ("ground.road.amplitude", "ground.subway.amplitude",
           "ground.wind_tunnel.amplitude", "ground.machinery.amplitude")
_CHOICES = {"foundation.stiffness_model": ("gazetas", "lysmer")}
_VAR_LENGTH = ("loads.walking.vertical_factors", "loads.walking.vertical_phases")
HOLD_RESOLUTION = 0.01  # max f * dt_internal
OUTPUT_KEYS = ("ground_displacement", "ground_velocity", "ground_acceleration", "attitude",
               "angular_rate", "angular_acceleration", "position", "velocity", "acceleration")


def _bad(key: str, value: Any, allowed: str) -> ValueError:
    return ValueError(f"config key {key!r}: value {value!r} not allowed, expected {allowed}")


def _check_type(key: str, value: Any) -> Any:
    """Return value coerced to the default's type, or raise naming the key."""
    default = DEFAULTS[key]
    if isinstance(default, bool):
        if not isinstance(value, (bool, np.bool_)):
            raise _bad(key, value, "a bool")
        return bool(value)
    if isinstance(default, int):
        if not (_is_num(value) and math.isfinite(float(value)) and float(value).is_integer()):
            raise _bad(key, value, "an integer")
        return int(value)
    if isinstance(default, float):
        if not _is_num(value) or not math.isfinite(float(value)):
            raise _bad(key, value, "a finite number")
        return float(value)
    if isinstance(default, str):
        if value not in _CHOICES[key]:
            raise _bad(key, value, f"one of {_CHOICES[key]}")
        return value
    return _check_list(key, value, len(default))


def _is_num(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def _check_list(key: str, value: Any, length: int) -> list[float]:
    ok = isinstance(value, (list, tuple, np.ndarray)) and all(_is_num(v) for v in value)
    if ok and key not in _VAR_LENGTH:
        ok = len(value) == length
    if not ok or not all(math.isfinite(float(v)) for v in value) or len(value) == 0:
        size = "a non-empty list" if key in _VAR_LENGTH else f"a list of {length}"
        raise _bad(key, value, f"{size} of finite numbers")
    return [float(v) for v in value]


def _check_range(key: str, value: Any) -> None:
    if key in _RANGES:
        lo, hi, inclusive = _RANGES[key]
        if not ((lo <= value if inclusive else lo < value) and value <= hi):
            raise _bad(key, value, f"{'[' if inclusive else '('}{lo}, {hi}]")
    if key in _POSITIVE and not value > 0:
        raise _bad(key, value, "(0, inf)")
    if key in _NONNEG and not value >= 0:
        raise _bad(key, value, "[0, inf)")
    if key in _NONNEG_LISTS and not all(v >= 0 for v in value):
        raise _bad(key, value, "values >= 0")


def validate_config(config: dict[str, Any] | None) -> dict[str, Any]:
    """Full config (defaults filled in) after type / range checks; ValueError names the key."""
    config = dict(config or {})
    unknown = sorted(set(config) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown}; allowed keys: {sorted(DEFAULTS)}")
    full = dict(DEFAULTS)
    for key, value in config.items():
        full[key] = _check_type(key, value)
        _check_range(key, full[key])
    _check_cross(full)
    return full


def _check_cross(c: dict[str, Any]) -> None:
    if len(c["loads.walking.vertical_phases"]) != len(c["loads.walking.vertical_factors"]):
        raise _bad("loads.walking.vertical_phases", c["loads.walking.vertical_phases"],
                   "one phase per vertical factor")
    for key in ("ground.road.band", "ground.subway.band", "ground.wind_tunnel.band",
                "ground.machinery.band", "ground.machinery.distance"):
        if not 0 < c[key][0] <= c[key][1]:
            raise _bad(key, c[key], "[lo, hi] with 0 < lo <= hi")
    half = (c["foundation.length_x"] / 2, c["foundation.length_y"] / 2)
    for key in ("table.mount_offset", "loads.walking.path_start", "loads.walking.path_end"):
        if abs(c[key][0]) > half[0] or abs(c[key][1]) > half[1]:
            raise _bad(key, c[key], f"a point on the top face |x| <= {half[0]}, "
                       f"|y| <= {half[1]}")
    if c["foundation.embedment_depth"] > c["foundation.height"]:
        raise _bad("foundation.embedment_depth", c["foundation.embedment_depth"],
                   f"[0, foundation.height={c['foundation.height']}]")


def foundation_params(c: dict[str, Any]) -> FoundationParams:
    """FoundationParams from a validated config."""
    return FoundationParams(
        length_x=c["foundation.length_x"], length_y=c["foundation.length_y"],
        height=c["foundation.height"], density=c["foundation.density"],
        shear_modulus=c["soil.shear_modulus"], poisson_ratio=c["soil.poisson_ratio"],
        soil_density=c["soil.density"], embedment_depth=c["foundation.embedment_depth"],
        mount_x=c["table.mount_offset"][0], mount_y=c["table.mount_offset"][1],
        table_mass=c["table.mass"], table_inertia=tuple(c["table.inertia"]),
        table_cg_height=c["table.cg_height"], stiffness_model=c["foundation.stiffness_model"])


def build_sources(c: dict[str, Any]) -> list[RayleighSource]:
    """Enabled Garching sources from a validated config."""
    common = {"vh_ratio": c["ground.vh_ratio"], "r0": c["ground.r0"],
              "n_harmonics": c["ground.band_lines"]}
    seed, out = c["seed"], []
    if c["ground.road.enabled"]:
        out.append(RayleighSource(
            "road", c["ground.road.amplitude"], tuple(c["ground.road.band"]),
            tuple(c["ground.road.closest_point"]), tuple(c["ground.road.velocity"]),
            c["ground.road.t_closest"], c["ground.road.repeat_period"], seed=seed, **common))
    for i, name in enumerate(("subway", "wind_tunnel"), start=1):
        if c[f"ground.{name}.enabled"]:
            out.append(RayleighSource(
                name, c[f"ground.{name}.amplitude"], tuple(c[f"ground.{name}.band"]),
                tuple(c[f"ground.{name}.position"]), seed=seed + i, **common))
    if c["ground.machinery.enabled"]:
        out += machinery(c["ground.machinery.count"], c["ground.machinery.amplitude"],
                         tuple(c["ground.machinery.band"]),
                         tuple(c["ground.machinery.distance"]), seed=seed + 3,
                         vh_ratio=common["vh_ratio"], r0=common["r0"])
    return out


def build_walker(c: dict[str, Any]) -> WalkingPerson | None:
    """Walking person on the top face, or None when disabled."""
    if not c["loads.walking.enabled"]:
        return None
    top = c["foundation.height"]
    return WalkingPerson(
        weight=c["loads.walking.weight"], step_frequency=c["loads.walking.step_frequency"],
        speed=c["loads.walking.speed"], path_start=(*c["loads.walking.path_start"], top),
        path_end=(*c["loads.walking.path_end"], top),
        vertical_factors=tuple(c["loads.walking.vertical_factors"]),
        vertical_phases=tuple(c["loads.walking.vertical_phases"]),
        lateral_factor=c["loads.walking.lateral_factor"],
        longitudinal_factor=c["loads.walking.longitudinal_factor"])


class LabEnvironment:
    """Streaming environment model; see the module docstring for config and outputs."""

    def __init__(self, config: dict[str, Any] | None = None, dt: float = 1 / 400) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} not allowed, expected a time step in (0, inf) s")
        self.config = validate_config(config)
        self.dt = float(dt)
        self.ground = GroundField(build_sources(self.config))
        self.walker = build_walker(self.config)
        self.substeps = self.config["substeps"] or self._auto_substeps()
        self.foundation = Foundation(foundation_params(self.config), self.dt / self.substeps)
        mount = self.foundation.mount
        self.unbalance_point = mount + [0.0, 0.0, self.config["loads.unbalance.center_height"]]
        self.needs_gimbals = bool(self.config["loads.unbalance.enabled"]
                                  or self.config["loads.reaction.enabled"])
        self._k = 0  # index of the next output sample
        self._prev_rates: np.ndarray | None = None

    @classmethod
    def from_config(cls, config: dict[str, Any] | None, dt: float = 1 / 400
                    ) -> LabEnvironment:
        """Validated construction (ValueError names the offending key and value)."""
        return cls(config, dt)

    @property
    def time(self) -> float:
        """Time [s] of the next output sample."""
        return self._k * self.dt

    def _auto_substeps(self) -> int:
        f_max = self.ground.max_frequency
        if self.walker is not None:
            f_max = max(f_max, self.walker.step_frequency * len(self.walker.vertical_factors))
        return max(1, math.ceil(f_max * self.dt / HOLD_RESOLUTION - 1e-9))

    def step(self, n: int, gimbal_angles: np.ndarray | None = None,
             gimbal_rates: np.ndarray | None = None,
             gimbal_accelerations: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Advance n output samples and return the outputs (module docstring).

        gimbal_*: TRUE joint states [outer, middle, inner] at the n output samples, (n,) or
        (n, k<=3), rad, rad/s, rad/s^2; they drive the unbalance load and the drives'
        reaction moments (zero when not given).
        """
        n, sub = int(n), self.substeps
        if n <= 0:
            return {key: np.zeros((0, 3)) for key in OUTPUT_KEYS}
        t = (self._k * sub + np.arange(n * sub)) * (self.dt / sub)
        disp, vel, acc = self.ground.motion(t)
        loads = []
        if self.walker is not None:
            loads.append(self.walker.load(t))
        moment = None
        if self.needs_gimbals and gimbal_angles is not None:
            forces, moment = self._gimbal_loads(n, gimbal_angles, gimbal_rates,
                                                gimbal_accelerations)
            loads += forces
        u = self.foundation.inputs(n * sub, disp, vel, loads, moment)
        if self._k == 0 and loads:  # the loads were there before t = 0: start in equilibrium
            self.foundation.settle(u[0])
        out = self.foundation.step_inputs(u)
        self._k += n
        result = {"ground_displacement": disp, "ground_velocity": vel,
                  "ground_acceleration": acc, **out}
        return {key: np.ascontiguousarray(value[::sub]) for key, value in result.items()}

    def _gimbal_grid(self, n: int, angles: np.ndarray, rates: np.ndarray | None,
                     accels: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles, rates, accelerations on the internal grid, (n * substeps, k) each:
        the output-sample states propagated within a step at constant acceleration."""
        ang = np.asarray(angles, dtype=float).reshape(n, -1)
        rate = (np.zeros_like(ang) if rates is None
                else np.asarray(rates, dtype=float).reshape(n, -1))
        if accels is None:
            prev = rate[:1] if self._prev_rates is None else self._prev_rates
            acc = np.diff(np.vstack([prev, rate]), axis=0) / self.dt
        else:
            acc = np.asarray(accels, dtype=float).reshape(n, -1)
        self._prev_rates = rate[-1:].copy()
        s = (np.arange(self.substeps) * (self.dt / self.substeps))[None, :, None]
        ang_i = (ang[:, None] + rate[:, None] * s + 0.5 * acc[:, None] * s**2)
        rate_i = rate[:, None] + acc[:, None] * s
        acc_i = np.broadcast_to(acc[:, None], rate_i.shape)
        m = n * self.substeps
        return ang_i.reshape(m, -1), rate_i.reshape(m, -1), acc_i.reshape(m, -1)

    def _gimbal_loads(self, n: int, angles: np.ndarray, rates: np.ndarray | None,
                      accels: np.ndarray | None) -> tuple[list, np.ndarray | None]:
        """Unbalance force (at its point) and drive reaction moment of the gimbals."""
        ang, rate, acc = self._gimbal_grid(n, angles, rates, accels)
        c = self.config
        forces = []
        if c["loads.unbalance.enabled"]:
            forces.append((unbalance_force(c["loads.unbalance.mass"], c["loads.unbalance.offset"],
                                           ang, rate, acc), self.unbalance_point))
        moment = (drive_reaction_moment(c["loads.reaction.inertia"], ang, acc)
                  if c["loads.reaction.enabled"] else None)
        return forces, moment
