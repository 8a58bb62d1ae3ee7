"""Every ACL string the driver sends and the parsing of every reply (one module, no I/O).

Facts are from the ACUTROL3000 reference (shared/reference/acutrol3000-acl.md); what it does
not state is marked `# ASSUMED` here (and framing in transport.py) so a real controller's
manual replaces it in one place. Angles on the wire are degrees, rates deg/s; this module
converts to radians for the driver.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass


class ProtocolError(ValueError):
    """A reply that does not parse as the dialect says (wrong slot count, not a number)."""


# --- axis numbering -------------------------------------------------------------------------
DEFAULT_AXIS_MAP = {"outer": 1, "middle": 2, "inner": 3}  # ASSUMED: AC3350 axis numbering

# --- common commands and queries ------------------------------------------------------------
IDENTIFY = "*IDN?"
IDENTITY_MARK = "ACUTROL"  # ASSUMED: the *IDN? reply of an ACUTROL controller names it
SYSTEM = ":QUERY:SYSTEM?"
STATUS = "*ESR?;*STB?"
CLEAR_STATUS = "*CLS"
NEXT_ERROR = ":QUERY:ERROR?"  # ASSUMED: without a code it pops the oldest queued error
INTERLOCK_RESET = ":INTERLOCK:RESET"
MAX_ERRORS = 32  # drain at most this many queued errors per report

# --- status registers -----------------------------------------------------------------------
ESR_PROFILES_COMPLETE = 8  # bit 3: all motion profiles complete (reference)
ESR_ERRORS = {16: "parameter out of range",  # ASSUMED bit 4
              32: "bad device dependent message"}  # ASSUMED bit 5
ESR_ERROR_MASK = 16 | 32
STB_BITS = {1: "system interlock fault", 2: "axis process fault",
            128: "error message queue not empty"}  # reference
STB_FAULTS = 1 | 2 | 128  # any of these after a command: the controller has something to report

# --- modes and interlock states -------------------------------------------------------------
MODES = {"p": "position", "position": "position", "r": "rate", "rate": "rate",
         "o": "off", "off": "off"}  # the manual's letters and the public driver's words
INTERLOCK_STATES = ("closed", "open", "fault")


def fmt(value: float) -> str:
    """A number as ACL decimal text (12 significant digits: far below a resolver count)."""
    text = f"{value:.12g}"
    return "0" if text == "-0" else text


def _chain(subsystem: str, word: str, args: Sequence[str]) -> str:
    """`:SUB:WORD a;WORD b`: one message, same subsystem, same controller frame."""
    if not args:
        raise ValueError(f"{subsystem}:{word} needs at least one axis")
    return f":{subsystem}:{word} " + f";{word} ".join(args)


def _queries(header: str, args: Iterable[str]) -> str:
    """`:A:B? x;:A:B? y`: each query restarts at the root (no relative-path ambiguity)."""
    return ";".join(f"{header} {a}" for a in args)


# --- commands -------------------------------------------------------------------------------
def interlock_close(axes: Sequence[int]) -> str:
    return _chain("INTERLOCK", "CLOSE", [str(n) for n in axes])


def interlock_open(axes: Sequence[int]) -> str:
    return _chain("INTERLOCK", "OPEN", [str(n) for n in axes])


def mode_off(axes: Sequence[int]) -> str:
    """Controlled stop to zero rate; the servo stays on."""
    return _chain("MODE", "OFF", [str(n) for n in axes])


def move(demands_deg: Mapping[int, float]) -> str:
    """Position demands then Position mode for every axis, in one message (one frame)."""
    axes = list(demands_deg)
    demand = _chain("DEMAND", "POSITION", [f"{n},{fmt(d)}" for n, d in demands_deg.items()])
    return demand + ";" + _chain("MODE", "POSITION", [str(n) for n in axes])


def spin(axis: int, rate_deg_s: float) -> str:
    """Rate demand then Rate mode, in one message."""
    return (_chain("DEMAND", "RATE", [f"{axis},{fmt(rate_deg_s)}"]) + ";"
            + _chain("MODE", "RATE", [str(axis)]))


def lower_rate_limits(caps_deg_s: Mapping[int, float]) -> str:
    """Lower the Position- and Rate-mode rate limits of each axis (deg/s), one message."""
    return _chain("LIMIT", "RATE", [f"{mode},{n},{fmt(cap)}" for n, cap in caps_deg_s.items()
                                    for mode in "PR"])


# --- queries --------------------------------------------------------------------------------
def interlock_query(axes: Sequence[int]) -> str:
    return _queries(":INTERLOCK?", (str(n) for n in axes))


def mode_query(axes: Sequence[int]) -> str:
    return _queries(":MODE?", (str(n) for n in axes))


def poll(axes: Sequence[int]) -> str:
    """Position and rate of every axis in ONE message (reply: `p,r;p,r;p,r`)."""
    return _queries(":READ:SVECTOR?", (str(n) for n in axes))


def state_query(axes: Sequence[int], modes: bool = True, interlocks: bool = True) -> str:
    """Position and rate, and optionally mode and interlock, of every axis in ONE message."""
    return ";".join([poll(axes)] + ([mode_query(axes)] if modes else [])
                    + ([interlock_query(axes)] if interlocks else []))


LIMIT_SLOTS = 5  # per axis: rate P, rate R, acceleration P, acceleration R, absolute


def limits_query(axes: Sequence[int]) -> str:
    parts = []
    for n in axes:
        parts += [f":LIMIT:RATE? P,{n}", f":LIMIT:RATE? R,{n}", f":LIMIT:ACCELERATION? P,{n}",
                  f":LIMIT:ACCELERATION? R,{n}", f":LIMIT:ABSOLUTE? {n}"]
    return ";".join(parts)


# --- reply parsing --------------------------------------------------------------------------
def split_reply(reply: str, count: int, what: str) -> list[str]:
    """The `;`-separated slots of a reply; exactly `count` of them."""
    slots = [s.strip() for s in reply.strip().split(";")]
    if len(slots) != count:
        raise ProtocolError(f"{what}: expected {count} reply value(s), got {len(slots)} "
                            f"in {reply!r}")
    return slots


def number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ProtocolError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ProtocolError(f"{what}: {text!r} is not a finite number")
    return value


def integer(text: str, what: str) -> int:
    value = number(text, what)
    if value != int(value):
        raise ProtocolError(f"{what}: {text!r} is not an integer")
    return int(value)


def parse_identity(reply: str) -> str:
    """The *IDN? reply, refused unless it names an ACUTROL controller."""
    text = reply.strip()
    if IDENTITY_MARK not in text.upper():
        raise ProtocolError(f"*IDN? answered {text!r}: not an {IDENTITY_MARK} controller")
    return text


def parse_system(reply: str) -> tuple[int, int, int]:
    """:QUERY:SYSTEM? -> (number of axes, first axis number, last axis number)."""
    slots = reply.strip().split(",")
    if len(slots) != 3:
        raise ProtocolError(f":QUERY:SYSTEM?: expected 'count,first,last', got {reply!r}")
    count, first, last = (integer(s, ":QUERY:SYSTEM?") for s in slots)
    return count, first, last


def parse_status(reply: str) -> tuple[int, int]:
    """`*ESR?;*STB?` -> (esr, stb)."""
    esr, stb = split_reply(reply, 2, STATUS)
    return integer(esr, "*ESR?"), integer(stb, "*STB?")


def bit_names(value: int, names: Mapping[int, str]) -> list[str]:
    return [name for bit, name in names.items() if value & bit]


def status_text(esr: int, stb: int) -> str:
    """'ESR 16 (parameter out of range), STB 130 (axis process fault, ...)'."""
    esr_names = bit_names(esr, {**ESR_ERRORS, ESR_PROFILES_COMPLETE: "profiles complete"})
    stb_names = bit_names(stb, STB_BITS)
    return (f"ESR {esr}" + (f" ({', '.join(esr_names)})" if esr_names else "")
            + f", STB {stb}" + (f" ({', '.join(stb_names)})" if stb_names else ""))


def is_error(esr: int, stb: int) -> bool:
    """An error bit in the ESR or a fault / queued error in the STB."""
    return bool(esr & ESR_ERROR_MASK) or bool(stb & STB_FAULTS)


def parse_error(reply: str) -> tuple[int, str]:
    """`:QUERY:ERROR?` -> (code, text); code 0 = queue empty."""
    code, sep, text = reply.strip().partition(",")
    if not sep:
        raise ProtocolError(f"{NEXT_ERROR}: expected 'code,\"text\"', got {reply!r}")
    return integer(code, NEXT_ERROR), text.strip().strip('"')


def parse_mode(text: str) -> str:
    """A mode reply, letter (P/R/O, the manual) or word (Position/Rate/Off, the public
    driver's firmware) -> 'position' / 'rate' / 'off'."""
    mode = MODES.get(text.strip().lower())
    if mode is None:
        raise ProtocolError(f":MODE?: unknown mode {text!r}: expected one of P, R, O, "
                            "Position, Rate, Off")
    return mode


def parse_modes(reply: str, count: int) -> list[str]:
    return [parse_mode(s) for s in split_reply(reply, count, ":MODE?")]


def parse_interlocks(reply: str, count: int) -> list[str]:
    """`:INTERLOCK? n` replies -> 'closed' / 'open' / 'fault' each."""
    states = [s.lower() for s in split_reply(reply, count, ":INTERLOCK?")]
    for state in states:
        if state not in INTERLOCK_STATES:
            raise ProtocolError(f":INTERLOCK?: unknown state {state!r}: expected Closed, Open "
                                "or Fault")
    return states


def parse_svectors(slots: Sequence[str]) -> list[tuple[float, float]]:
    """`position,rate` slots (deg, deg/s) -> [(position rad in (-pi, pi], rate rad/s)]."""
    out = []
    for slot in slots:
        parts = slot.split(",")  # ASSUMED: SVECTOR answers `<position>,<rate>`
        if len(parts) != 2:
            raise ProtocolError(f":READ:SVECTOR?: expected 'position,rate', got {slot!r}")
        out.append((position_rad(number(parts[0], ":READ:SVECTOR? position")),
                    math.radians(number(parts[1], ":READ:SVECTOR? rate"))))
    return out


def parse_poll(reply: str, count: int) -> list[tuple[float, float]]:
    return parse_svectors(split_reply(reply, count, ":READ:SVECTOR?"))


def parse_state(reply: str, count: int, modes: bool = True, interlocks: bool = True
                ) -> tuple[list[tuple[float, float]], list[str] | None, list[str] | None]:
    """The state_query reply -> ([(position rad, rate rad/s)], [mode] | None,
    [interlock] | None)."""
    slots = split_reply(reply, (1 + modes + interlocks) * count, "state query")
    vectors, rest = parse_svectors(slots[:count]), slots[count:]
    mode_list = [parse_mode(s) for s in rest[:count]] if modes else None
    rest = rest[count:] if modes else rest
    states = parse_interlocks(";".join(rest), count) if interlocks else None
    return vectors, mode_list, states


@dataclass(frozen=True)
class AxisLimits:
    """One axis' limits, SI (rad/s, rad/s^2): per mode (Position, Rate) and the factory's."""

    rate_position: float
    rate_rate: float
    accel_position: float
    accel_rate: float
    rate_absolute: float
    accel_absolute: float


def parse_limits(reply: str, axes: Sequence[int]) -> dict[int, AxisLimits]:
    """The limits_query reply -> {axis number: AxisLimits}."""
    slots = split_reply(reply, LIMIT_SLOTS * len(axes), "limits query")
    out = {}
    for k, n in enumerate(axes):
        rp, rr, ap, ar, absolute = slots[LIMIT_SLOTS * k:LIMIT_SLOTS * (k + 1)]
        parts = absolute.split(",")  # ASSUMED: :LIMIT:ABSOLUTE? answers `<rate>,<accel>`
        if len(parts) != 2:
            raise ProtocolError(f":LIMIT:ABSOLUTE? {n}: expected 'rate,acceleration', got "
                                f"{absolute!r}")
        values = [number(s, f"limits of axis {n}") for s in (rp, rr, ap, ar, *parts)]
        out[n] = AxisLimits(*(math.radians(v) for v in values))
    return out


# --- units ----------------------------------------------------------------------------------
def position_rad(deg: float) -> float:
    """A controller angle (deg, reported in [0, 360): ASSUMED range) -> rad in (-pi, pi]."""
    angle = math.radians(deg) % (2.0 * math.pi)
    return angle - 2.0 * math.pi if angle > math.pi else angle


def demand_deg(rad: float) -> float:
    """A position demand (rad, any turn) -> deg in [0, 360), the range the controller reports
    (ASSUMED it accepts that range; the axis takes the least path anyway)."""
    deg = math.degrees(rad) % 360.0
    return 0.0 if deg >= 360.0 else deg
