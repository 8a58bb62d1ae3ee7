"""Pose schedules of a calibration: which table command, how to settle, what to average.

A schedule is data: a list of `Step`s, built in (below) or read from a YAML file
(`load_schedule`, format in `parse_schedule`). Degrees and deg/s at the file boundary,
radians inside. Every step commands every axis (a position, or a rate for at most one axis):
an axis left out would keep whatever the previous step did to it.

Axes are set so that, with the UUT mounted aligned to the inner gimbal (R_b_t1 = I), the UUT
axis of a pose is the rotation axis (rates) or a chosen direction points up (static). With
outer = gamma, middle = beta, inner = alpha the up direction in the UUT frame is
    u = [sin(alpha) sin(beta), cos(alpha) sin(beta), cos(beta)]
(passive Rx(beta) then Rz(alpha) of [0, 0, 1]); the outer axis is vertical, so it never
changes u. Built in:
  six_rate: +/- x (middle spins, inner 0, outer 0), y (outer spins, middle 90), z (inner
    spins, outer 0, middle 0) at `rate`, whole turns averaged (paper section 7).
  twelve_rate_g: each of the six_position orientations spun about the vertical (outer) axis
    at +/- `rate`: omega and f lie along the same UUT axis but with independent signs, so
    [1, omega, f] has rank 7 and the gyro g-sensitivity separates from bias, scale factor
    and misalignment (the six-rate schedule cannot: its mean f has no x component).
  six_position: each UUT axis up and down. Design [1, f]: D^T D = diag(6, 2g^2, 2g^2, 2g^2).
  twelve_position: the 12 cube edges, every pair of UUT axes tilted 45 deg from the vertical
    with the four sign combinations (u = (+/-1, +/-1, 0)/sqrt 2 and permutations). Every pose
    excites two axes at once; sum f = 0 and sum f f^T = 4 g^2 I, so D^T D = diag(12, 4g^2,
    4g^2, 4g^2): rank 4, bias and every coefficient uncorrelated.
  twenty_four_position: the 24 orientations of the cube's rotation group: each six_position
    orientation at the four headings outer = 0, 90, 180, 270 deg. Gravity sees the six
    +/- axes four times each (D^T D = diag(24, 8g^2, 8g^2, 8g^2), rank 4); the headings
    turn a tilt of the table base and the outer axis' errors through the UUT frame, so their
    first-order effect on the accelerometer estimate averages out.
  six_rate_six_position (the default), twelve_rate_g_twenty_four_position: combined.
  axis_compensating (issue 17): the middle axis spun at +/- `rate` with the inner axis at
    0, 90, 180, -90 deg (UUT +/-x, +/-y along it), the outer axis spun at +/- `rate` with
    the middle axis at 0 and the inner axis at the same four angles (UUT z along it), then
    six_position. A table axis tilt is fixed in its gimbal and turns with the inner angle in
    the UUT frame, a UUT misalignment does not: with calibration_node.estimate_table_axes the
    three non-orthogonality angles separate from the gyro errors (labtwin.table_axes);
    sigma of each angle 0.5, 0.35, 0.35 x (pose noise / rate), of the misalignment 0.5 x.
    Without the estimator the four inner angles already cancel the tilts in the gyro
    estimate to first order (symmetry: sum cos = sum sin = 0); the accelerometer's six static
    positions keep them 1:1, which only the estimator removes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from labtwin.gimbals import NAMES as AXES
from labtwin.params import ParameterError, did_you_mean, load_yaml

MAX_RATE_DEG_S = 1000.0  # the calibration_node's rate_deg_s bound; the table has its own limit
MAX_WINDOW_S = 1e5
MAX_TURNS = 100000


class ScheduleError(ParameterError):
    """A schedule file or step that cannot run (one line: step, key, value, expectation)."""


@dataclass(frozen=True)
class Settle:
    """Settle condition of one step; None = the calibration_node parameter (settle_*)."""

    position_tol: float | None = None  # rad
    rate_tol: float | None = None  # rad/s
    hold_s: float | None = None
    timeout_s: float | None = None


@dataclass(frozen=True)
class Step:
    """One pose: axes moved to positions (rad) and at most one axis spun (rad/s), then the
    averaging window once the table has settled. Rate windows are whole turns (`turns`)."""

    label: str
    kind: str  # "rate" (gyro) or "static" (accelerometer)
    positions: dict[str, float] = field(default_factory=dict)
    spin_axis: str | None = None
    spin_rate: float = 0.0
    window_s: float = 1.0
    turns: int | None = None
    settle: Settle = field(default_factory=Settle)

    def window_samples(self, rate_hz: float) -> int:
        """Samples averaged; a rate window is rounded to whole samples of whole turns."""
        return max(1, round(self.window_s * rate_hz))


def rate_window(rate: float, turns: int) -> float:
    """Duration (s) of `turns` whole turns at `rate` rad/s: the rotating Earth-rate and
    gravity components then average out."""
    return turns * 2.0 * math.pi / abs(rate)


def rate_step(label: str, positions: dict[str, float], axis: str, rate: float, turns: int
              ) -> Step:
    return Step(label, "rate", positions, axis, rate, rate_window(rate, turns), turns)


def static_step(label: str, positions: dict[str, float], window_s: float) -> Step:
    return Step(label, "static", positions, None, 0.0, window_s)


def six_rate(rate: float, turns: int) -> list[Step]:
    """Symmetric six-rate gyro schedule: +/- x, y, z of the UUT at `rate` rad/s."""
    half = math.pi / 2
    poses = [("x", "middle", {"outer": 0.0, "inner": 0.0}),
             ("y", "outer", {"middle": half, "inner": 0.0}),
             ("z", "inner", {"outer": 0.0, "middle": 0.0})]
    return [rate_step(f"{'+' if sign > 0 else '-'}{name} rate", positions, spin, sign * rate,
                      turns)
            for name, spin, positions in poses for sign in (+1, -1)]


# middle, inner (rad) putting a UUT axis up: u = [sin a sin b, cos a sin b, cos b]
_HALF, _PI, _QUARTER = math.pi / 2, math.pi, math.pi / 4
FACES = {"+z up": (0.0, 0.0), "-z up": (_PI, 0.0), "+x up": (_HALF, _HALF),
         "-x up": (_HALF, -_HALF), "+y up": (_HALF, 0.0), "-y up": (_HALF, _PI)}
EDGES = {"+x+y up": (_HALF, _QUARTER), "-x+y up": (_HALF, -_QUARTER),
         "+x-y up": (_HALF, 3 * _QUARTER), "-x-y up": (_HALF, -3 * _QUARTER),
         "+x+z up": (_QUARTER, _HALF), "+x-z up": (3 * _QUARTER, _HALF),
         "-x+z up": (_QUARTER, -_HALF), "-x-z up": (3 * _QUARTER, -_HALF),
         "+y+z up": (_QUARTER, 0.0), "+y-z up": (3 * _QUARTER, 0.0),
         "-y+z up": (_QUARTER, _PI), "-y-z up": (3 * _QUARTER, _PI)}


def _static_set(poses: Mapping[str, tuple[float, float]], window_s: float,
                outer: float = 0.0, suffix: str = "") -> list[Step]:
    return [static_step(label + suffix, {"outer": outer, "middle": middle, "inner": inner},
                        window_s) for label, (middle, inner) in poses.items()]


def six_position(window_s: float) -> list[Step]:
    """Six-position static accelerometer schedule: each UUT axis up and down."""
    return _static_set(FACES, window_s)


def twelve_position(window_s: float) -> list[Step]:
    """The 12 cube edges: two UUT axes at 45 deg from the vertical (module docstring)."""
    return _static_set(EDGES, window_s)


def twenty_four_position(window_s: float) -> list[Step]:
    """The six faces at four headings of the outer axis (module docstring)."""
    steps = []
    for heading in (0, 90, 180, 270):
        steps += _static_set(FACES, window_s, math.radians(heading) if heading else 0.0,
                             f" @{heading}")
    return steps


def twelve_rate(rate: float, turns: int) -> list[Step]:
    """Each face up, spun about the vertical outer axis at +/- `rate` (excites g-sensitivity)."""
    return [rate_step(f"{label} {'+' if sign > 0 else '-'}rate",
                      {"middle": middle, "inner": inner}, "outer", sign * rate, turns)
            for label, (middle, inner) in FACES.items() for sign in (+1, -1)]


INNER_ANGLES_DEG = (0, 90, 180, -90)


def _uut_axis(vector: tuple[int, int, int]) -> str:
    """'+x', '-y', ... of a UUT unit vector along a frame axis."""
    i = max(range(3), key=lambda k: abs(vector[k]))
    return f"{'+' if vector[i] > 0 else '-'}{'xyz'[i]}"


def axis_compensating(rate: float, turns: int, static_window_s: float) -> list[Step]:
    """Middle and outer axis spun at four inner angles each, then six_position (module
    docstring): makes the table's non-orthogonality observable."""
    steps = []
    for deg in INNER_ANGLES_DEG:
        alpha = math.radians(deg)
        # the middle axis x_t2 in the UUT frame: Rz(alpha) e_x = [cos, -sin, 0]
        along = (round(math.cos(alpha)), -round(math.sin(alpha)), 0)
        for sign in (+1, -1):
            name = _uut_axis(tuple(sign * a for a in along))
            steps.append(rate_step(f"{name} rate, middle, inner {deg}",
                                   {"outer": 0.0, "inner": alpha}, "middle", sign * rate, turns))
    for deg in INNER_ANGLES_DEG:
        for sign in (+1, -1):
            steps.append(rate_step(f"{'+' if sign > 0 else '-'}z rate, outer, inner {deg}",
                                   {"middle": 0.0, "inner": math.radians(deg)}, "outer",
                                   sign * rate, turns))
    return steps + six_position(static_window_s)


def builtin(name: str, rate: float, turns: int, static_window_s: float) -> list[Step]:
    """A named built-in schedule."""
    schedules = {
        "six_rate_six_position": lambda: six_rate(rate, turns) + six_position(static_window_s),
        "six_rate": lambda: six_rate(rate, turns),
        "six_position": lambda: six_position(static_window_s),
        "twelve_position": lambda: twelve_position(static_window_s),
        "twenty_four_position": lambda: twenty_four_position(static_window_s),
        "twelve_rate_g": lambda: twelve_rate(rate, turns),
        "twelve_rate_g_twenty_four_position":
            lambda: twelve_rate(rate, turns) + twenty_four_position(static_window_s),
        "axis_compensating": lambda: axis_compensating(rate, turns, static_window_s),
    }
    if name not in schedules:
        raise ValueError(f"unknown schedule '{name}': expected one of {', '.join(schedules)}")
    return schedules[name]()


BUILTIN_SCHEDULES = ("six_rate_six_position", "six_rate", "six_position", "twelve_position",
                     "twenty_four_position", "twelve_rate_g", "twelve_rate_g_twenty_four_position",
                     "axis_compensating")


# --- schedule files ------------------------------------------------------------------------
STEP_KEYS = ("label", "move", "spin", "settle", "average")
SETTLE_KEYS = {"position_tol_deg": (0.0, 10.0), "rate_tol_deg_s": (0.0, 10.0),
               "hold_s": (0.0, 600.0), "timeout_s": (0.1, 1e5)}


@dataclass(frozen=True)
class Defaults:
    """What a step may leave out: the averaging window of the node parameters."""

    turns: int = 10
    static_window_s: float = 10.0


def _closest(word: str, known: tuple[str, ...] | list[str]) -> str:
    return did_you_mean(word, known)


class _Where:
    """Prefix of every error of one step: 'schedule F, step 3 ('+x rate')'."""

    def __init__(self, source: str, number: int, label: object = None) -> None:
        self.text = f"{source}, step {number}" + (f" ({label!r})" if label else "")

    def error(self, key: str, value: object, expected: str) -> ScheduleError:
        return ScheduleError(f"{self.text}: {key} = {value!r}: expected {expected}")


def _number(where: _Where, key: str, value: object, low: float, high: float,
            unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise where.error(key, value, f"a finite number in [{low:g}, {high:g}] {unit}")
    if not low <= value <= high:
        raise where.error(key, value, f"a number in [{low:g}, {high:g}] {unit}")
    return float(value)


def _mapping(where: _Where, key: str, value: object, what: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise where.error(key, value, what)
    return value


def _axes_block(where: _Where, key: str, block: object, unit: str, limit: float
                ) -> dict[str, float]:
    block = _mapping(where, key, block, f"a mapping of axis name ({', '.join(AXES)}) to {unit}")
    out = {}
    for axis, value in block.items():
        if axis not in AXES:
            raise where.error(f"{key}.{axis}", value,
                              f"an axis name, one of {', '.join(AXES)}{_closest(axis, AXES)}")
        out[axis] = _number(where, f"{key}.{axis}", value, -limit, limit, unit)
    return out


def _settle(where: _Where, block: object) -> Settle:
    if block is None:
        return Settle()
    block = _mapping(where, "settle", block, f"a mapping with keys {', '.join(SETTLE_KEYS)}")
    values = {}
    for key, value in block.items():
        if key not in SETTLE_KEYS:
            raise where.error(f"settle.{key}", value, "one of the keys "
                              f"{', '.join(SETTLE_KEYS)}{_closest(key, tuple(SETTLE_KEYS))}")
        low, high = SETTLE_KEYS[key]
        values[key] = _number(where, f"settle.{key}", value, low, high,
                              "deg" if key.endswith("deg") else "deg/s" if "deg_s" in key
                              else "s")
    tol = values.get("position_tol_deg")
    rate = values.get("rate_tol_deg_s")
    return Settle(None if tol is None else math.radians(tol),
                  None if rate is None else math.radians(rate), values.get("hold_s"),
                  values.get("timeout_s"))


def _window(where: _Where, block: object, spinning: bool, defaults: Defaults
            ) -> tuple[int | None, float | None]:
    """(turns, seconds): whole turns for a rate pose, seconds for a static one."""
    want, other = ("turns", "seconds") if spinning else ("seconds", "turns")
    why = ("a rate pose averages whole turns so the rotating Earth-rate component cancels"
           if spinning else "a static pose averages a duration")
    if block is None:
        return (defaults.turns, None) if spinning else (None, defaults.static_window_s)
    block = _mapping(where, "average", block, f"a mapping {{{want}: ...}}")
    if other in block or set(block) - {want}:
        key = other if other in block else sorted(set(block) - {want}, key=str)[0]
        raise where.error(f"average.{key}", block[key], f"only average.{want} ({why})")
    if want not in block:
        return _window(where, None, spinning, defaults)
    value = block[want]
    if spinning:
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_TURNS:
            raise where.error("average.turns", value, f"a whole number of turns in "
                              f"[1, {MAX_TURNS}] ({why})")
        return value, None
    return None, _number(where, "average.seconds", value, 1e-3, MAX_WINDOW_S, "s")


def parse_step(raw: object, number: int, source: str, defaults: Defaults) -> Step:
    """One step of a schedule file (see parse_schedule); ScheduleError names what is wrong."""
    where = _Where(source, number)
    raw = _mapping(where, "step", raw, f"a mapping with keys {', '.join(STEP_KEYS)}")
    label = raw.get("label", f"step {number}")
    where = _Where(source, number, label)
    if not isinstance(label, str) or not label:
        raise where.error("label", label, "a non-empty string")
    for key in raw:
        if key not in STEP_KEYS:
            raise where.error(key, raw[key], f"one of the keys {', '.join(STEP_KEYS)}"
                              + _closest(key, STEP_KEYS))
    positions = _axes_block(where, "move", raw.get("move", {}), "deg", 360.0)
    spin = _axes_block(where, "spin", raw.get("spin", {}), "deg/s", MAX_RATE_DEG_S)
    if len(spin) > 1:
        raise where.error("spin", raw["spin"], "at most one spinning axis")
    for axis, rate in spin.items():
        if rate == 0.0:
            raise where.error(f"spin.{axis}", rate, "a non-zero rate (deg/s); move the axis "
                              "to hold it still")
        if axis in positions:
            raise where.error(f"move.{axis}", raw["move"][axis],
                              f"no position for axis '{axis}': it spins")
    missing = [a for a in AXES if a not in positions and a not in spin]
    if missing:
        raise where.error("move", raw.get("move", {}), f"a position (deg) for {missing[0]!r} "
                          "(or spin it): every axis needs a command, an axis left out would "
                          "keep its previous motion")
    turns, seconds = _window(where, raw.get("average"), bool(spin), defaults)
    settle = _settle(where, raw.get("settle"))
    rad = {a: math.radians(v) for a in AXES if a in positions for v in [positions[a]]}
    if spin:
        (axis, rate), = spin.items()
        return Step(label, "rate", rad, axis, math.radians(rate),
                    rate_window(math.radians(rate), turns), turns, settle)
    return Step(label, "static", rad, None, 0.0, seconds, None, settle)


def parse_schedule(doc: object, source: str = "schedule", defaults: Defaults = Defaults()
                   ) -> list[Step]:
    """Steps of a schedule document:

        steps:                       # required, at least one
          - label: "+x rate"         # optional (default 'step N'), names the pose
            move: {outer: 0, inner: 0}       # deg, every axis that does not spin
            spin: {middle: 40.0}     # deg/s, at most one axis; a spinning step is a rate pose
            average: {turns: 10}     # rate pose: whole turns; static: {seconds: 10}
            settle: {position_tol_deg: 1e-3, rate_tol_deg_s: 1e-3, hold_s: 0.5,
                     timeout_s: 120} # each optional: default the calibration_node parameter
    """
    where = _Where(source, 0)
    if not isinstance(doc, Mapping):
        raise ScheduleError(f"{source}: {doc!r:.60}: expected a mapping with a 'steps' list")
    extra = sorted(set(doc) - {"steps", "description"}, key=str)
    if extra:
        raise ScheduleError(f"{source}: unknown key {extra[0]!r}: expected 'steps' (and "
                            f"optionally 'description'){_closest(extra[0], ('steps',))}")
    if "steps" not in doc:
        raise ScheduleError(f"{source}: no 'steps': expected a mapping with a 'steps' list")
    steps = doc["steps"]
    if not isinstance(steps, list) or not steps:
        raise where.error("steps", steps, "a non-empty list of steps")
    parsed = [parse_step(raw, i + 1, source, defaults) for i, raw in enumerate(steps)]
    labels = [s.label for s in parsed]
    for i, label in enumerate(labels):
        if label in labels[:i]:
            raise ScheduleError(f"{source}, step {i + 1}: label {label!r} is used by step "
                                f"{labels.index(label) + 1} too: expected unique labels")
    return parsed


def load_schedule(path: str | Path, defaults: Defaults = Defaults()) -> list[Step]:
    """Steps of a schedule YAML file; ScheduleError (one line) for any problem."""
    path = Path(path)
    if not path.is_file():
        raise ScheduleError(f"schedule file {path} does not exist: expected a YAML file with "
                            "a 'steps' list")
    doc: Any = load_yaml(path, "schedule file", error=ScheduleError)  # bounded, one line
    return parse_schedule(doc, f"schedule file {path}", defaults)
