"""The axis model of the emulated ACUTROL3000: per axis its state (interlock, mode, demands,
per-mode limits) and its motion on the twin's shared AxisServo (turntable_node.servo: `move` =
least path braking first, `spin`, `stop`) at the limits of the mode it runs in; the axes of a
set of servos and an axis map."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from turntable_node.acl_grammar import (
    INTERLOCK_WORDS,
    LIMIT_MODES,
    NOT_SERVOING,
    PARAMETER,
    Refused,
    deg_from_rad,
    text_number,
)
from turntable_node.servo import AxisLimits, AxisServo


@dataclass
class Axis:
    """One axis of the controller: interlock closed/open/fault, mode position/rate/off,
    demands (deg, deg/s) and limits (deg/s, deg/s^2) per mode and absolute. `on_motion` is
    called whenever a motion profile starts (the controller's ESR bit 3)."""

    number: int
    joint: str
    servo: AxisServo
    absolute: tuple[float, float]
    on_motion: Callable[[], None] = field(repr=False, compare=False)
    limits: dict[str, list[float]] = field(default_factory=dict)
    interlock: str = "open"
    mode: str = "off"
    servo_mode: str = "position"  # the mode whose limits a stop brakes at
    position_demand: float = 0.0
    rate_demand: float = 0.0
    fault: str = ""

    def __post_init__(self) -> None:
        self.limits = {mode: list(self.absolute) for mode in LIMIT_MODES}

    def use(self, mode: str) -> None:
        rate, accel = self.limits[mode]
        self.servo.limits = AxisLimits(math.radians(rate), math.radians(accel))

    def brake(self, t: float) -> None:
        self.use(self.servo_mode)
        self.servo.stop(t)
        self.on_motion()

    def go(self, mode: str, t: float) -> None:
        """Servo in `mode` at its limits: position = least path to the position demand
        (braking first if turning), rate = ramp to the rate demand."""
        self.use(mode)
        if mode == "position":
            self.servo.move(t, math.radians(self.position_demand))
        else:
            self.servo.spin(t, math.radians(self.rate_demand))
        self.mode = self.servo_mode = mode
        self.on_motion()

    def check_rate(self, rate: float) -> None:
        limit = self.limits["rate"][0]
        if abs(rate) > limit:
            raise Refused(PARAMETER, f"axis {self.number} rate demand {text_number(rate)} "
                          f"deg/s exceeds the rate limit {text_number(limit)} deg/s")

    def off(self, t: float) -> None:
        self.brake(t)
        self.mode = "off"


def check_axis_map(names: list[str], axis_map: Mapping[str, int]) -> dict[str, int]:
    """joint name -> ACL axis number, every joint of `names` once, numbered 1..n; else
    ValueError."""
    axis_map = dict(axis_map)
    if set(axis_map) != set(names):
        raise ValueError(f"axis_map names {sorted(axis_map)}, expected the joints "
                         f"{names}")
    numbers = sorted(axis_map.values())
    if numbers != list(range(1, len(names) + 1)):
        raise ValueError(f"axis_map {axis_map}: expected the axis numbers 1..{len(names)} "
                         "once each")
    return axis_map


def build_axes(servos: Mapping[str, AxisServo], axis_map: Mapping[str, int],
               rate_limits_deg: Sequence[float] | None,
               accel_limits_deg: Sequence[float] | None,
               on_motion: Callable[[], None]) -> dict[int, Axis]:
    """ACL axis number -> Axis of each servo (a checked `axis_map`), with its absolute
    limits (deg/s, deg/s^2, in the servos' order; None: the servos' own); else ValueError."""
    names = list(servos)
    rates = ([deg_from_rad(s.limits.max_rate) for s in servos.values()]
             if rate_limits_deg is None else [float(r) for r in rate_limits_deg])
    accels = ([deg_from_rad(s.limits.max_accel) for s in servos.values()]
              if accel_limits_deg is None else [float(a) for a in accel_limits_deg])
    if len(rates) != len(names) or len(accels) != len(names):
        raise ValueError(f"{len(rates)} rate and {len(accels)} acceleration limits for "
                         f"{len(names)} axes")
    return {axis_map[name]: Axis(axis_map[name], name, servos[name], (r, a), on_motion)
            for name, r, a in zip(names, rates, accels)}


def check_servoing(long: str, axes: list[Axis]) -> None:
    """Mode and demand commands need a closed interlock on every axis they name."""
    for axis in axes:
        if axis.interlock != "closed":
            why = f"interlock {INTERLOCK_WORDS[axis.interlock]}"
            fix = f"close it with :INTERLOCK:CLOSE {axis.number}"
            if axis.interlock == "fault":
                why += f": {axis.fault}"
                fix = f"clear it with :INTERLOCK:RESET, then {fix}"
            raise Refused(NOT_SERVOING, f"axis {axis.number} is not servoing ({why}): "
                          f"{long} refused, {fix}")
