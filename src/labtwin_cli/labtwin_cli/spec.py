"""The spec a calibration certificate judges a unit against (docs/certificates.md): a YAML
file with a limit per term, and the decision rule of its pass / fail.

A term is `<sensor>.<block>` (gyro.bias, accel.scale_factor, gyro.g_sensitivity, ...); its
limit bounds |estimate| of every component (the misalignment's off-diagonal ones), e.g.

    gyro.bias: 10 deg/h
    accel.bias: {limit: 3 mg, uncertainty: 0.2 mg}   # also a bound on U (k = 2)

A bare number is SI (rad/s, m/s^2, 1, rad). Without a spec file the limits come from the
scenario's grade (`grade_spec`). The decision rule is ILAC-G8:2019's guarded acceptance with
the guard band w = U: pass when |x| + U <= L, fail when |x| - U > L, else conditional.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labtwin.params import ParameterError, load_yaml
from labtwin.units import ARCSEC, DEG, DEG_H, MG, PPM, STANDARD_GRAVITY, UG

PASS, CONDITIONAL, FAIL, NO_LIMIT = "pass", "conditional", "fail", "no limit"
_WORST = (NO_LIMIT, PASS, CONDITIONAL, FAIL)  # a term's verdict: its worst component's

RATE = {"rad/s": 1.0, "deg/h": DEG_H, "deg/s": DEG}
ACCELERATION = {"m/s^2": 1.0, "ug": UG, "mg": MG, "g": STANDARD_GRAVITY}
RATIO = {"": 1.0, "ppm": PPM, "%": 0.01}
ANGLE = {"rad": 1.0, "mrad": 1e-3, "urad": 1e-6, "arcsec": ARCSEC, "deg": DEG}
G_SENSITIVITY = {"rad/s/(m/s^2)": 1.0, "deg/h/g": DEG_H / STANDARD_GRAVITY}
# The units a spec may write per block (factor to SI); the first one is SI.
TERM_UNITS: dict[str, dict[str, float]] = {
    "gyro.bias": RATE, "accel.bias": ACCELERATION,
    "gyro.scale_factor": RATIO, "accel.scale_factor": RATIO,
    "gyro.misalignment": ANGLE, "accel.misalignment": ANGLE,
    "gyro.g_sensitivity": G_SENSITIVITY}
_QUANTITY = re.compile(r"^\s*([-+0-9.eE]+)\s*(.*?)\s*$")
NICE = (1.0, 2.0, 5.0)  # a data sheet's round numbers (grade_spec)


class SpecError(ParameterError):
    """A spec file or value that cannot be read (one line naming the term and value)."""


@dataclass(frozen=True)
class Limit:
    """A term's bound on |estimate| (SI) and, where the spec states it, on U (k = 2)."""

    limit: float
    uncertainty: float | None = None


def quantity(term: str, value: object) -> float:
    """A spec value in SI: '10 deg/h', '3mg', 1e-5 (a bare number is SI)."""
    units = TERM_UNITS[term]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number, unit = float(value), ""
    else:
        match = _QUANTITY.match(str(value))
        if not match:
            raise SpecError(f"{term}: {value!r} is not a number with a unit: expected e.g. "
                            f"'1.5 {list(units)[1]}'")
        try:
            number = float(match.group(1))
        except ValueError:
            raise SpecError(f"{term}: {value!r} does not start with a number") from None
        unit = match.group(2)
    if unit and unit not in units:
        raise SpecError(f"{term}: unit {unit!r} unknown: expected one of "
                        f"{', '.join(u or '(none: SI)' for u in units)}")
    si = number * units.get(unit, 1.0)
    if not math.isfinite(si) or si < 0:
        raise SpecError(f"{term}: {value!r}: expected a finite limit >= 0")
    return si


def parse_spec(doc: object, source: str = "spec") -> dict[str, Limit]:
    """term -> Limit from a spec document (a mapping term -> value or {limit, uncertainty})."""
    if not isinstance(doc, Mapping):
        raise SpecError(f"{source}: expected a mapping of terms to limits, e.g. "
                        "'gyro.bias: 10 deg/h'")
    out = {}
    for term, value in doc.items():
        if term not in TERM_UNITS:
            raise SpecError(f"{source}: term {term!r} unknown: expected one of "
                            f"{', '.join(TERM_UNITS)}")
        if isinstance(value, Mapping):
            extra = set(value) - {"limit", "uncertainty"}
            if extra or "limit" not in value:
                raise SpecError(f"{source}: {term}: expected {{limit: ..., uncertainty: ...}}"
                                f" (limit required), got keys {sorted(map(str, value))}")
            u = value.get("uncertainty")
            out[term] = Limit(quantity(term, value["limit"]),
                              None if u is None else quantity(term, u))
        else:
            out[term] = Limit(quantity(term, value))
    return out


def load_spec(path: str | Path) -> dict[str, Limit]:
    """parse_spec of a YAML file (labtwin.params.load_yaml: SpecError in one line for a file
    that is missing or not YAML)."""
    return parse_spec(load_yaml(path, "spec", error=SpecError), f"spec {path}")


def nice_above(value: float) -> float:
    """The smallest 1-2-5 round number strictly above `value` (> 0)."""
    decade = 10.0 ** math.floor(math.log10(value))
    for step in (*NICE, 10.0):
        if step * decade > value * (1 + 1e-12):
            return step * decade
    raise AssertionError("unreachable")


def grade_spec(params: object, display: Mapping[str, tuple[float, str]]) -> dict[str, Limit]:
    """The data-sheet limits of a grade (imu_node.grades preset with the scenario's model.*):
    bias: the largest |nominal| plus 3 x turn_on_bias_sigma; scale factor, misalignment
    (off-diagonal) and g-sensitivity: the largest |nominal|; each rounded up, in its display
    unit (`display`: term -> (factor from SI, unit)), to the 1-2-5 number strictly above (a
    data sheet's bound sits above its class's typical unit). Zero terms get no limit."""
    out = {}
    for sensor in ("gyro", "accel"):
        triad = getattr(params, sensor)
        values = {"bias": np.max(np.abs(triad.bias)) + 3.0 * triad.turn_on_bias_sigma,
                  "scale_factor": np.max(np.abs(triad.scale_factor)),
                  "misalignment": np.max(np.abs(triad.misalignment))}
        if sensor == "gyro":
            values["g_sensitivity"] = np.max(np.abs(params.g_sensitivity))
        for block, value in values.items():
            term = f"{sensor}.{block}"
            factor = display[term][0]
            if value > 0:
                out[term] = Limit(nice_above(float(value) * factor) / factor)
    return out


def verdict(value: float, expanded: float, limit: Limit | None) -> str:
    """pass / conditional / fail of one component (ILAC-G8 guarded acceptance, w = U), and
    fail where U itself exceeds the spec's bound on it; `no limit` without a limit."""
    if limit is None:
        return NO_LIMIT
    if limit.uncertainty is not None and expanded > limit.uncertainty:
        return FAIL
    if abs(value) + expanded <= limit.limit:
        return PASS
    return FAIL if abs(value) - expanded > limit.limit else CONDITIONAL


def worst(verdicts: list[str]) -> str:
    """A term's verdict: the worst of its components'."""
    return max(verdicts, key=_WORST.index, default=NO_LIMIT)
