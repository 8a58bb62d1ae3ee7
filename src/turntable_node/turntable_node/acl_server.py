"""A protocol-level emulator of the AC3350's ACUTROL3000 controller: ACL (Acutrol Command
Language) over TCP on 127.0.0.1, driving the twin's own servo profiles at wall time.

Pure (no rclpy): turntable_node's ACL mode and `labtwin acutrol-emulator` both use it, so an
ACL driver can be tested against the twin exactly as it would talk to the real controller.

- `AclController`: the parser and the controller state (per axis: interlock, mode, demands,
  per-mode limits; ESR / STB / error queue). `handle(message)` takes one program message
  and returns its reply line (None when it holds no query). Every command acts at the
  controller clock (`time.time()`) when its message arrives, on the shared `AxisServo`s
  (turntable_node.servo: `move` = least path braking first, `spin`, `stop`), under ONE
  threading.Lock that whoever else reads the servos (the node's stepping thread) must take.
- `AclServer`: an asyncio TCP server on 127.0.0.1 ONLY (the emulator has no access
  control), in a daemon thread with its own event loop; several clients; an optional reply
  delay (a slow controller) and `freeze(seconds)` (a stuck reply) hold replies, never the
  commands.

Facts: the ACL reference (shared/reference/acutrol3000-acl.md). Everything it does not state is
the dialect's (docs/acl-dialect.md) and marked `# ASSUMED` in the constants below:
the one place to change for a real controller's manual.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import math
import os
import re
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from labtwin.kinematics import JointMotion
from labtwin.topics import JOINT_NAMES
from turntable_node.imperfections import Imperfections, apply
from turntable_node.servo import AxisLimits, AxisServo

__all__ = [
    "DEFAULT_AXIS_MAP",
    "DEFAULT_PORT",
    "HOST",
    "AclController",
    "AclServer",
    "AclServerError",
    "resolver_view",
    "server_from_params",
    "servos_from_params",
]

_log = logging.getLogger(__name__)

# --- the dialect: every ASSUMED item of docs/acl-dialect.md, in one place ----------
HOST = "127.0.0.1"  # the emulator's only address: it has no access control
DEFAULT_PORT = 9878  # reference: the controller's real-time computer listens on 9878
TERMINATOR = "\n"  # ASSUMED framing: one program message per line ("\r\n" accepted)
REPLY_SEPARATOR = ";"  # reference: several queries in one message answer ';'-separated
UNKNOWN_QUERY_SLOT = ""  # ASSUMED: an unknown or refused query answers an empty slot
DEFAULT_AXIS_MAP = {"outer": 1, "middle": 2, "inner": 3}  # ASSUMED AC3350 axis numbering

ESR_PROFILES_COMPLETE = 8  # reference: bit 3, all motion profiles complete
ESR_PARAMETER = 16  # ASSUMED: bit 4, parameter out of range
ESR_BAD_MESSAGE = 32  # ASSUMED: bit 5, bad device dependent message
STB_SYSTEM_FAULT = 1  # reference: bit 0, system interlocks
STB_AXIS_FAULT = 2  # reference: bit 1, axis processes
STB_ERROR_QUEUE = 128  # reference: bit 7, error message queue (a summary, not latched)

NO_ERROR, PARAMETER, BAD_MESSAGE = 0, 101, 102  # ASSUMED error codes ...
NOT_SERVOING, AXIS_FAULT, SYSTEM_FAULT = 201, 202, 301  # ... (contract)
ERROR_TEXTS = {  # ASSUMED: `:QUERY:ERROR? <code>` answers these
    NO_ERROR: "No error",
    PARAMETER: "Parameter out of range",
    BAD_MESSAGE: "Bad device dependent message",
    NOT_SERVOING: "Axis not servoing (interlock open)",
    AXIS_FAULT: "Axis interlock fault",
    SYSTEM_FAULT: "System interlock fault",
}
ERROR_QUEUE_DEPTH = 32  # ASSUMED: the oldest entries are dropped beyond this

IDN = "ACUTRONIC,ACUTROL3000 labtwin emulator,0,{version}"  # contract
MODE_LETTERS = {"position": "P", "rate": "R", "off": "O"}  # the manual's mode replies
MODE_WORDS = {"position": "Position", "rate": "Rate", "off": "Off"}  # the public driver's
INTERLOCK_WORDS = {"closed": "Closed", "open": "Open", "fault": "Fault"}
# ASSUMED: every stop (:MODE:OFF, :INTERLOCK:OPEN, a trip) brakes at the acceleration limit
# of the mode the axis last servoed in (Position or Rate); limits are per mode P and R.
LIMIT_MODES = ("position", "rate")
# ASSUMED: :LIMIT:* settings need no closed interlock (configuration before power-up); mode
# and demand commands do (contract: error 201); a message with no query gets no reply.

Measure = Callable[[float], tuple[Sequence[float], Sequence[float]]]
"""Measured (position rad, rate rad/s) of every joint at wall time t, in the servos' order;
called with the servo lock held."""

# The command tree: word -> (command handler, query handler, children); handlers are
# AclController method names. Short forms are unique prefixes at each level.
_Tree = dict[str, tuple[str | None, str | None, "_Tree"]]
TREE: _Tree = {
    "DEMAND": (None, None, {"POSITION": ("_demand_position", None, {}),
                            "RATE": ("_demand_rate", None, {})}),
    "MODE": ("_mode", "_mode_query", {"POSITION": ("_mode_position", None, {}),
                                      "RATE": ("_mode_rate", None, {}),
                                      "OFF": ("_mode_off", None, {})}),
    "INTERLOCK": (None, "_interlock_query", {"RESET": ("_interlock_reset", None, {}),
                                             "CLOSE": ("_interlock_close", None, {}),
                                             "OPEN": ("_interlock_open", None, {})}),
    "READ": (None, None, {"POSITION": (None, "_read_position", {}),
                          "RATE": (None, "_read_rate", {}),
                          "ACCELERATION": (None, "_read_acceleration", {}),
                          "SVECTOR": (None, "_read_svector", {})}),
    "LIMIT": (None, None, {"RATE": ("_limit_rate", "_limit_rate_query", {}),
                           "ACCELERATION": ("_limit_accel", "_limit_accel_query", {}),
                           "ABSOLUTE": (None, "_limit_absolute_query", {})}),
    "QUERY": (None, None, {"SYSTEM": (None, "_query_system", {}),
                           "ERROR": (None, "_query_error", {})}),
}
COMMON = {"*IDN?": "_common_idn", "*ESR?": "_common_esr", "*STB?": "_common_stb",
          "*CLS": "_common_cls"}  # IEEE-488.2

_WORD = re.compile(r"[A-Z][A-Z0-9_]*")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_AXIS = re.compile(r"\+?\d+")
_SPLIT = re.compile(r"(\S+)\s*(.*)", re.DOTALL)  # header, then its arguments


class AclServerError(OSError):
    """The server cannot listen (port busy, no permission) or was used wrongly."""


class _Refused(Exception):
    """A command refused: its ESR bit, error code and queued text (naming value and limit)."""

    def __init__(self, code: int, text: str, bit: int = ESR_PARAMETER) -> None:
        super().__init__(text)
        self.code, self.text, self.bit = code, text, bit


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("labtwin")
    except Exception:  # noqa: BLE001 (sources on the path, not installed)
        return "unknown"


def _num(x: float) -> str:
    """A reply number: the shortest text that reads back to the same double (never -0)."""
    return repr(float(x) + 0.0)


def _g(x: float) -> str:
    """A number in an error text."""
    return f"{x:g}"


def _deg360(rad: float) -> float:
    """An angle in degrees in [0, 360) (ASSUMED reply range; -1e-17 % 360 is 360.0)."""
    deg = math.degrees(rad) % 360.0
    return 0.0 if deg >= 360.0 else deg + 0.0


def _from_rad(limit: float) -> float:
    """A servo limit (rad) in degrees to 12 digits: the degrees it was made from."""
    return float(f"{math.degrees(limit):.12g}")


def _clean(text: str) -> str:
    """An error text that cannot break the reply: no quotes, ';' or line ends."""
    return text.replace('"', "'").replace(";", ",").replace("\r", " ").replace("\n", " ")


@dataclass
class _Axis:
    """One axis of the controller: interlock closed/open/fault, mode position/rate/off,
    demands (deg, deg/s) and limits (deg/s, deg/s^2) per mode and absolute."""

    number: int
    joint: str
    servo: AxisServo
    absolute: tuple[float, float]
    limits: dict[str, list[float]] = field(default_factory=dict)
    interlock: str = "open"
    mode: str = "off"
    servo_mode: str = "position"  # the mode whose limits a stop brakes at
    position_demand: float = 0.0
    rate_demand: float = 0.0
    fault: str = ""

    def __post_init__(self) -> None:
        self.limits = {mode: list(self.absolute) for mode in LIMIT_MODES}


class AclController:
    """The ACUTROL3000's ACL state machine over the twin's servos (no sockets: AclServer
    serves it). Initial state: every interlock Open (unpowered), mode Off, at rest.

    servos: joint name -> AxisServo (shared with whoever steps them; `lock` guards both).
    rate_limits_deg / accel_limits_deg: the absolute (factory) limits per joint in the
    servos' order (deg/s, deg/s^2); default: the servos' own limits.
    measure: the measured (resolver) view, see `Measure`; default the ideal servo state.
    axis_map: joint name -> ACL axis number (ASSUMED default outer 1, middle 2, inner 3).
    mode_reply: `:MODE?` answers a 'letter' (P/R/O, the manual) or a 'word' (Position...).
    clock: wall time (s) at which a message takes effect; lock: the servos' lock.
    """

    def __init__(self, servos: Mapping[str, AxisServo], *,
                 rate_limits_deg: Sequence[float] | None = None,
                 accel_limits_deg: Sequence[float] | None = None,
                 measure: Measure | None = None,
                 axis_map: Mapping[str, int] | None = None,
                 mode_reply: str = "letter",
                 clock: Callable[[], float] = time.time,
                 lock: threading.Lock | None = None) -> None:
        names = list(servos)
        axis_map = dict(DEFAULT_AXIS_MAP if axis_map is None else axis_map)
        if set(axis_map) != set(names):
            raise ValueError(f"axis_map names {sorted(axis_map)}, expected the joints "
                             f"{names}")
        numbers = sorted(axis_map.values())
        if numbers != list(range(1, len(names) + 1)):
            raise ValueError(f"axis_map {axis_map}: expected the axis numbers 1..{len(names)} "
                             "once each")
        if mode_reply not in ("letter", "word"):
            raise ValueError(f"mode_reply = {mode_reply!r}: expected 'letter' or 'word'")
        rates = ([_from_rad(s.limits.max_rate) for s in servos.values()]
                 if rate_limits_deg is None else [float(r) for r in rate_limits_deg])
        accels = ([_from_rad(s.limits.max_accel) for s in servos.values()]
                  if accel_limits_deg is None else [float(a) for a in accel_limits_deg])
        if len(rates) != len(names) or len(accels) != len(names):
            raise ValueError(f"{len(rates)} rate and {len(accels)} acceleration limits for "
                             f"{len(names)} axes")
        self.lock = lock or threading.Lock()
        self.clock = clock
        self.mode_reply = mode_reply
        self._names = names
        self._servos = dict(servos)
        self._measure = measure or self._ideal
        self.axes = {axis_map[name]: _Axis(axis_map[name], name, servos[name], (r, a))
                     for name, r, a in zip(names, rates, accels)}
        self._esr = 0
        self._stb = 0
        self._errors: deque[tuple[int, str]] = deque(maxlen=ERROR_QUEUE_DEPTH)
        self._profiles_due: float | None = None  # when the last profile ends (ESR bit 3)
        self._counts: dict[str, int] = {"messages": 0}
        self._idn_reply = IDN.format(version=_version())
        self._cache: tuple[float, Any] | None = None

    # --- public hooks -----------------------------------------------------------------------
    @property
    def command_counts(self) -> dict[str, int]:
        """Long header (e.g. 'DEMAND:POSITION', 'READ:SVECTOR?', '*IDN?') -> times received,
        'messages' -> program messages; 'unknown' / 'bad_header' when any came."""
        with self.lock:
            return dict(self._counts)

    def trip(self, axis_number: int | None, reason: str) -> None:
        """Test hook: the axis' interlock trips (Fault, brakes to rest, STB bit 1, error 202
        with the reason); None trips the system interlock (every axis, STB bit 0, 301)."""
        with self.lock:
            t = self.clock()
            self._update_events(t)
            if axis_number is None:
                targets, bit = list(self.axes.values()), STB_SYSTEM_FAULT
                self._push(SYSTEM_FAULT, f"system interlock fault: {reason}")
            elif axis_number in self.axes:
                targets, bit = [self.axes[axis_number]], STB_AXIS_FAULT
                self._push(AXIS_FAULT, f"axis {axis_number} interlock fault: {reason}")
            else:
                raise ValueError(f"axis {axis_number} is not one of {sorted(self.axes)}")
            for axis in targets:
                self._brake(axis, t)
                axis.interlock, axis.mode, axis.fault = "fault", "off", reason
            self._stb |= bit

    # --- one program message ----------------------------------------------------------------
    def handle(self, message: str) -> str | None:
        """Execute one program message (without its terminator) at clock() now, every
        command in it in the same frame; the reply line, or None when it has no query."""
        text = message.strip()
        if not text:
            return None
        with self.lock:
            t = self.clock()
            self._cache = None
            self._counts["messages"] += 1
            self._update_events(t)
            slots: list[str] = []
            path: list[str] = []
            for element in text.split(";"):
                element = element.strip()
                if element:
                    path = self._element(element, path, t, slots)
            self._cache = None
        return REPLY_SEPARATOR.join(slots) if slots else None

    def _element(self, element: str, path: list[str], t: float, slots: list[str]) -> list[str]:
        """One command or query of a chain; returns the subsystem path for the next one."""
        header, rest = _SPLIT.fullmatch(element).groups()  # type: ignore[union-attr]
        header, rest = header.upper(), rest.strip()
        args = [a.strip() for a in rest.split(",")] if rest else []
        is_query = header.endswith("?")
        if header.startswith("*"):
            name = COMMON.get(header)
            self._count(header if name else "unknown")
            self._run(name, header, args, t, slots, is_query)
            return path  # common commands do not change the path
        absolute = header.startswith(":") or not path
        resolved = self._resolve(header, [] if absolute else path)
        if isinstance(resolved, _Refused):
            self._count("bad_header")
            self._refuse(resolved, slots, is_query)
            return path
        if resolved is None:
            self._count("unknown")
            self._run(None, header, args, t, slots, is_query)
            return path
        words, (command, query, _) = resolved
        long = ":".join(words) + ("?" if is_query else "")
        name = query if is_query else command
        if name is None:
            forms = "a query only: add '?'" if query else "a command only: no '?'"
            if command is None and query is None:
                forms = "a subsystem, not a command"
            self._count("bad_header")
            self._refuse(_Refused(BAD_MESSAGE, f"header '{header}' ({long}) is {forms}",
                                  ESR_BAD_MESSAGE), slots, is_query)
            return words[:-1]
        self._count(long)
        self._run(name, long, args, t, slots, is_query)
        return words[:-1]

    def _resolve(self, header: str, path: list[str]
                 ) -> tuple[list[str], tuple[str | None, str | None, _Tree]] | _Refused | None:
        """Canonical words and the tree entry of a header relative to `path`; None if
        unknown; _Refused (bit 5) if malformed or ambiguous."""
        body = header[1:] if header.startswith(":") else header
        body = body[:-1] if body.endswith("?") else body
        words = body.split(":")
        if not all(_WORD.fullmatch(w) for w in words):
            return _Refused(BAD_MESSAGE, f"header '{header}' is malformed: expected "
                            "[:]WORD[:WORD...][?]", ESR_BAD_MESSAGE)
        level = TREE
        for word in path:
            level = level[word][2]
        canonical: list[str] = list(path)
        entry = None
        for word in words:
            if word in level:
                match = [word]
            else:
                match = [k for k in level if k.startswith(word)]
            if not match:
                return None
            if len(match) > 1:
                return _Refused(BAD_MESSAGE, f"header '{header}': '{word}' is ambiguous "
                                f"({', '.join(sorted(match))})", ESR_BAD_MESSAGE)
            canonical.append(match[0])
            entry = level[match[0]]
            level = entry[2]
        assert entry is not None
        return canonical, entry

    def _run(self, name: str | None, long: str, args: list[str], t: float, slots: list[str],
             is_query: bool) -> None:
        if name is None:  # unknown: ignored (a query answers an empty slot)
            if is_query:
                slots.append(UNKNOWN_QUERY_SLOT)
            return
        try:
            reply = getattr(self, name)(long, args, t)
        except _Refused as refused:
            self._refuse(refused, slots, is_query)
            return
        if is_query:
            slots.append(reply)

    def _refuse(self, refused: _Refused, slots: list[str], is_query: bool) -> None:
        self._esr |= refused.bit
        self._push(refused.code, refused.text)
        if is_query:
            slots.append(UNKNOWN_QUERY_SLOT)

    def _count(self, key: str) -> None:
        self._counts[key] = self._counts.get(key, 0) + 1

    def _push(self, code: int, text: str) -> None:
        self._errors.append((code, _clean(text)))

    # --- status -----------------------------------------------------------------------------
    def _update_events(self, t: float) -> None:
        """ESR bit 3 once the last profile started has ended (at or before t)."""
        if self._profiles_due is not None and t >= self._profiles_due:
            self._esr |= ESR_PROFILES_COMPLETE
            self._profiles_due = None

    def _motion_changed(self) -> None:
        self._profiles_due = max(a.servo.settle_time for a in self.axes.values())

    # --- arguments --------------------------------------------------------------------------
    def _nargs(self, long: str, args: list[str], *names: str) -> None:
        if len(args) != len(names):
            want = ",".join(names) if names else "no arguments"
            got = ",".join(args) if args else "none"
            raise _Refused(PARAMETER, f"{long} takes {len(names)} argument(s) ({want}), "
                           f"got {len(args)} ({got})")

    def _axes(self, long: str, text: str, allow_all: bool = True) -> list[_Axis]:
        numbers = sorted(self.axes)
        if text.upper() == "ALL":
            if not allow_all:
                raise _Refused(PARAMETER, f"{long} takes one axis number "
                               f"{numbers[0]}..{numbers[-1]}: ALL is for commands only")
            return [self.axes[n] for n in numbers]
        if not _AXIS.fullmatch(text) or int(text) not in self.axes:
            raise _Refused(PARAMETER, f"{long}: axis '{text}' is out of range: expected "
                           f"{numbers[0]}..{numbers[-1]}" + (" or ALL" if allow_all else ""))
        return [self.axes[int(text)]]

    def _axis(self, long: str, text: str) -> _Axis:
        return self._axes(long, text, allow_all=False)[0]

    @staticmethod
    def _number(long: str, text: str, what: str, unit: str) -> float:
        if not _NUMBER.fullmatch(text):
            raise _Refused(PARAMETER, f"{long}: {what} '{text}' is not a number ({unit})")
        value = float(text)
        if not math.isfinite(value):
            raise _Refused(PARAMETER, f"{long}: {what} {text} is not finite ({unit})")
        return value

    @staticmethod
    def _limit_mode(long: str, text: str) -> str:
        word = text.upper()
        match = [m for m in LIMIT_MODES if word and m.upper().startswith(word)]
        if len(match) != 1:
            raise _Refused(PARAMETER, f"{long}: mode '{text}' has no limits: expected P "
                           "(Position) or R (Rate)")
        return match[0]

    @staticmethod
    def _servoing(long: str, axes: list[_Axis]) -> None:
        """Mode and demand commands need a closed interlock on every axis they name."""
        for axis in axes:
            if axis.interlock != "closed":
                why = f"interlock {INTERLOCK_WORDS[axis.interlock]}"
                fix = f"close it with :INTERLOCK:CLOSE {axis.number}"
                if axis.interlock == "fault":
                    why += f": {axis.fault}"
                    fix = f"clear it with :INTERLOCK:RESET, then {fix}"
                raise _Refused(NOT_SERVOING, f"axis {axis.number} is not servoing ({why}): "
                               f"{long} refused, {fix}")

    # --- motion -----------------------------------------------------------------------------
    def _use(self, axis: _Axis, mode: str) -> None:
        rate, accel = axis.limits[mode]
        axis.servo.limits = AxisLimits(math.radians(rate), math.radians(accel))

    def _brake(self, axis: _Axis, t: float) -> None:
        self._use(axis, axis.servo_mode)
        axis.servo.stop(t)
        self._motion_changed()

    def _go_position(self, axis: _Axis, t: float) -> None:
        self._use(axis, "position")
        axis.servo.move(t, math.radians(axis.position_demand))
        axis.mode = axis.servo_mode = "position"
        self._motion_changed()

    def _check_rate(self, axis: _Axis, rate: float) -> None:
        limit = axis.limits["rate"][0]
        if abs(rate) > limit:
            raise _Refused(PARAMETER, f"axis {axis.number} rate demand {_g(rate)} deg/s "
                           f"exceeds the rate limit {_g(limit)} deg/s")

    def _go_rate(self, axis: _Axis, t: float) -> None:
        self._use(axis, "rate")
        axis.servo.spin(t, math.radians(axis.rate_demand))
        axis.mode = axis.servo_mode = "rate"
        self._motion_changed()

    def _off(self, axis: _Axis, t: float) -> None:
        self._brake(axis, t)
        axis.mode = "off"

    # --- handlers: (long header, args, t) -> reply text for queries -------------------------
    def _common_idn(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args)
        return self._idn_reply

    def _common_esr(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args)
        self._update_events(t)
        value, self._esr = self._esr, 0
        return str(value)

    def _common_stb(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args)
        value = self._stb | (STB_ERROR_QUEUE if self._errors else 0)
        self._stb = 0
        return str(value)

    def _common_cls(self, long: str, args: list[str], t: float) -> None:
        self._nargs(long, args)
        self._update_events(t)
        self._esr, self._stb = 0, 0
        self._errors.clear()

    def _query_system(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args)
        numbers = sorted(self.axes)
        return f"{len(numbers)},{numbers[0]},{numbers[-1]}"

    def _query_error(self, long: str, args: list[str], t: float) -> str:
        if not args:
            code, text = self._errors.popleft() if self._errors else (NO_ERROR, "No error")
            return f'{code},"{text}"'
        self._nargs(long, args, "code")
        if not _AXIS.fullmatch(args[0]) or int(args[0]) not in ERROR_TEXTS:
            raise _Refused(PARAMETER, f"{long}: error code '{args[0]}' is unknown: expected "
                           f"one of {', '.join(map(str, ERROR_TEXTS))}")
        return f'"{ERROR_TEXTS[int(args[0])]}"'

    def _interlock_reset(self, long: str, args: list[str], t: float) -> None:
        if args and not (len(args) == 1 and args[0].upper() == "ALL"):
            raise _Refused(PARAMETER, f"{long} resets every axis: expected no argument or "
                           f"ALL, got {','.join(args)}")
        for axis in self.axes.values():
            if axis.interlock == "fault":
                axis.interlock, axis.fault = "open", ""
        self._stb &= ~(STB_SYSTEM_FAULT | STB_AXIS_FAULT)

    def _interlock_close(self, long: str, args: list[str], t: float) -> None:
        self._nargs(long, args, "axis")
        axes = self._axes(long, args[0])
        for axis in axes:
            if axis.interlock == "fault":
                raise _Refused(AXIS_FAULT, f"axis {axis.number} interlock is latched in Fault "
                               f"({axis.fault}): {long} refused, clear it with "
                               ":INTERLOCK:RESET first")
        for axis in axes:
            if axis.interlock == "open":  # servo on: Position mode, holding where it stops
                axis.servo_mode = "position"
                self._brake(axis, t)
                axis.position_demand = _deg360(axis.servo.target)
                axis.interlock, axis.mode = "closed", "position"

    def _interlock_open(self, long: str, args: list[str], t: float) -> None:
        self._nargs(long, args, "axis")
        for axis in self._axes(long, args[0]):
            if axis.interlock == "closed":  # ASSUMED: brakes to rest, then unpowered
                self._off(axis, t)
                axis.interlock = "open"

    def _interlock_query(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args, "axis")
        return INTERLOCK_WORDS[self._axis(long, args[0]).interlock]

    def _mode_axes(self, long: str, args: list[str]) -> list[_Axis]:
        self._nargs(long, args, "axis")
        axes = self._axes(long, args[0])
        self._servoing(long, axes)
        return axes

    def _mode_position(self, long: str, args: list[str], t: float) -> None:
        for axis in self._mode_axes(long, args):
            self._go_position(axis, t)

    def _mode_rate(self, long: str, args: list[str], t: float) -> None:
        axes = self._mode_axes(long, args)
        for axis in axes:
            self._check_rate(axis, axis.rate_demand)  # a limit lowered since the demand
        for axis in axes:
            self._go_rate(axis, t)

    def _mode_off(self, long: str, args: list[str], t: float) -> None:
        for axis in self._mode_axes(long, args):
            self._off(axis, t)

    def _mode(self, long: str, args: list[str], t: float) -> None:
        self._nargs(long, args, "axis", "mode")
        word = args[1].upper()
        match = [m for m in MODE_WORDS if word and m.upper().startswith(word)]
        if len(match) != 1:
            raise _Refused(PARAMETER, f"{long}: mode '{args[1]}' is unknown: expected "
                           "Position, Rate or Off")
        handler = {"position": self._mode_position, "rate": self._mode_rate,
                   "off": self._mode_off}[match[0]]
        handler(long, args[:1], t)

    def _mode_query(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args, "axis")
        mode = self._axis(long, args[0]).mode
        return (MODE_LETTERS if self.mode_reply == "letter" else MODE_WORDS)[mode]

    def _demand_position(self, long: str, args: list[str], t: float) -> None:
        self._nargs(long, args, "axis", "position")
        axes = self._axes(long, args[0])
        value = self._number(long, args[1], "position", "deg")
        self._servoing(long, axes)
        for axis in axes:
            axis.position_demand = value
            if axis.mode == "position":
                self._go_position(axis, t)

    def _demand_rate(self, long: str, args: list[str], t: float) -> None:
        self._nargs(long, args, "axis", "rate")
        axes = self._axes(long, args[0])
        value = self._number(long, args[1], "rate", "deg/s")
        self._servoing(long, axes)
        for axis in axes:
            self._check_rate(axis, value)
        for axis in axes:
            axis.rate_demand = value
            if axis.mode == "rate":
                self._go_rate(axis, t)

    def _ideal(self, t: float) -> tuple[list[float], list[float]]:
        states = [self._servos[name].state(t) for name in self._names]
        return [s[0] for s in states], [s[1] for s in states]

    def _measured(self, axis: _Axis, t: float) -> tuple[float, float]:
        """The measured (position deg in [0, 360), rate deg/s), one evaluation per frame."""
        if self._cache is None or self._cache[0] != t:
            self._cache = (t, self._measure(t))
        positions, rates = self._cache[1]
        k = self._names.index(axis.joint)
        return _deg360(float(positions[k])), math.degrees(float(rates[k]))

    def _read_position(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args, "axis")
        return _num(self._measured(self._axis(long, args[0]), t)[0])

    def _read_rate(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args, "axis")
        return _num(self._measured(self._axis(long, args[0]), t)[1])

    def _read_acceleration(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args, "axis")
        return _num(math.degrees(self._axis(long, args[0]).servo.state(t)[2]))

    def _read_svector(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args, "axis")
        position, rate = self._measured(self._axis(long, args[0]), t)
        return f"{_num(position)},{_num(rate)}"  # ASSUMED format

    def _set_limit(self, long: str, args: list[str], kind: int, what: str, unit: str) -> None:
        self._nargs(long, args, "mode", "axis", "value")
        mode = self._limit_mode(long, args[0])
        axes = self._axes(long, args[1])
        value = self._number(long, args[2], what, unit)
        for axis in axes:
            absolute = axis.absolute[kind]
            label = f"axis {axis.number} {MODE_WORDS[mode]}-mode {what} {_g(value)} {unit}"
            if value <= 0.0:
                raise _Refused(PARAMETER, f"{label} must be above 0 {unit}")
            if value > absolute:
                raise _Refused(PARAMETER, f"{label} exceeds the absolute {what} "
                               f"{_g(absolute)} {unit}")
        for axis in axes:  # acts on the next profile an axis starts
            axis.limits[mode][kind] = value

    def _limit_query(self, long: str, args: list[str], kind: int) -> str:
        self._nargs(long, args, "mode", "axis")
        mode = self._limit_mode(long, args[0])
        return _num(self._axis(long, args[1]).limits[mode][kind])

    def _limit_rate(self, long: str, args: list[str], t: float) -> None:
        self._set_limit(long, args, 0, "rate limit", "deg/s")

    def _limit_accel(self, long: str, args: list[str], t: float) -> None:
        self._set_limit(long, args, 1, "acceleration limit", "deg/s^2")

    def _limit_rate_query(self, long: str, args: list[str], t: float) -> str:
        return self._limit_query(long, args, 0)

    def _limit_accel_query(self, long: str, args: list[str], t: float) -> str:
        return self._limit_query(long, args, 1)

    def _limit_absolute_query(self, long: str, args: list[str], t: float) -> str:
        self._nargs(long, args, "axis")
        rate, accel = self._axis(long, args[0]).absolute
        return f"{_num(rate)},{_num(accel)}"  # ASSUMED format


class AclServer:
    """ACL over TCP on 127.0.0.1 for an AclController, in a daemon thread with its own
    asyncio loop. `start()` binds (port 0 = ephemeral) and returns the port; `stop()` closes
    every connection. Replies go out `reply_delay_s` after their message arrived (a slow
    controller), or later while frozen; the commands always act at arrival."""

    def __init__(self, controller: AclController, host: str = HOST, port: int = DEFAULT_PORT,
                 reply_delay_s: float = 0.0) -> None:
        if host != HOST:
            raise ValueError(f"the ACL emulator listens on {HOST} only (it has no access "
                             f"control), got host {host!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port = {port!r}: expected an integer in 0..65535 (0 = ephemeral)")
        if not (math.isfinite(reply_delay_s) and reply_delay_s >= 0.0):
            raise ValueError(f"reply_delay_s = {reply_delay_s!r}: expected a finite value >= 0")
        self.controller = controller
        self.requested_port = port
        self.reply_delay_s = float(reply_delay_s)
        self._port: int | None = None
        self._frozen_until = 0.0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: asyncio.base_events.Server | None = None
        self._clients: set[asyncio.Task] = set()
        self._stopping = False

    # --- hooks ------------------------------------------------------------------------------
    @property
    def port(self) -> int | None:
        """The bound port while serving (None before start and after stop)."""
        return self._port

    @property
    def command_counts(self) -> dict[str, int]:
        return self.controller.command_counts

    def trip(self, axis_number: int | None, reason: str) -> None:
        self.controller.trip(axis_number, reason)

    def freeze(self, seconds: float) -> None:
        """Hold every reply until `seconds` from now (a stuck controller); commands still act
        when they arrive, replies keep their order."""
        self._frozen_until = max(self._frozen_until, time.monotonic() + float(seconds))

    # --- lifecycle --------------------------------------------------------------------------
    def start(self) -> int:
        """Listen; returns the bound port. AclServerError (one clear line) if it cannot."""
        if self._loop is not None:
            raise AclServerError(f"the ACL server is already listening on {HOST}:{self._port}")
        self._stopping = False
        loop = asyncio.new_event_loop()
        thread = threading.Thread(target=loop.run_forever, name="acl-server", daemon=True)
        thread.start()
        self._loop, self._thread = loop, thread
        future = asyncio.run_coroutine_threadsafe(self._listen(), loop)
        try:
            self._server = future.result(timeout=10.0)
        except OSError as exc:
            self._close_loop()
            reason = os.strerror(exc.errno) if exc.errno else str(exc)  # not asyncio's wrap
            hint = " (another server holds it)" if exc.errno == errno.EADDRINUSE else ""
            raise AclServerError(f"cannot listen on {HOST}:{self.requested_port}: "
                                 f"{reason}{hint}") from None
        self._port = self._server.sockets[0].getsockname()[1]
        return self._port

    def stop(self) -> None:
        """Close the listener and every connection, end the thread (idempotent)."""
        if self._loop is None:
            return
        with contextlib.suppress(Exception):
            asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop).result(timeout=5.0)
        self._close_loop()
        self._port = None

    def __enter__(self) -> AclServer:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    def _close_loop(self) -> None:
        loop, thread = self._loop, self._thread
        self._loop = self._thread = None
        if loop is None:
            return
        loop.call_soon_threadsafe(loop.stop)
        if thread is not None:
            thread.join(timeout=5.0)
        if not loop.is_running():
            loop.close()

    async def _listen(self) -> asyncio.base_events.Server:
        return await asyncio.start_server(self._client, HOST, self.requested_port)

    async def _shutdown(self) -> None:
        self._stopping = True
        if self._server is not None:
            # Stop accepting first and let accepts in flight make their transports: closing
            # the server between an accept and its transport leaks the socket (Python 3.11).
            loop = asyncio.get_running_loop()
            for sock in self._server.sockets:
                loop.remove_reader(sock.fileno())
            for _ in range(3):
                await asyncio.sleep(0)
            self._server.close()
        for _ in range(5):  # connections whose handler has yet to start
            await asyncio.sleep(0.005)
            if not self._clients:
                break
            for task in list(self._clients):
                task.cancel()
            await asyncio.gather(*self._clients, return_exceptions=True)
        if self._server is not None:
            await self._server.wait_closed()
            self._server = None

    # --- one connection ---------------------------------------------------------------------
    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._clients.add(task)
        replies: asyncio.Queue[tuple[float, str] | None] = asyncio.Queue()
        sender = asyncio.create_task(self._send(writer, replies))
        try:
            while True:
                try:
                    line = await reader.readline()
                except (ConnectionError, ValueError):  # reset, or a line over 64 KiB
                    break
                if not line:
                    break
                arrived = time.monotonic()
                try:
                    reply = self.controller.handle(line.decode("latin-1").rstrip("\r\n"))
                except Exception:  # a bug must not take the controller down
                    _log.exception("ACL message %r failed", line)
                    reply = None
                if reply is not None:
                    replies.put_nowait((arrived + self.reply_delay_s, reply))
                if not line.endswith(TERMINATOR.encode()):
                    break  # end of stream after an unterminated last message
            replies.put_nowait(None)
            await sender
        except asyncio.CancelledError:
            pass
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender  # no task left pending when the loop closes
            with contextlib.suppress(asyncio.CancelledError, Exception):
                writer.transport.abort() if self._stopping else writer.close()
                await asyncio.wait_for(writer.wait_closed(), 1.0)  # closed before the loop
            self._clients.discard(task)

    async def _send(self, writer: asyncio.StreamWriter,
                    replies: asyncio.Queue[tuple[float, str] | None]) -> None:
        while (item := await replies.get()) is not None:
            due, reply = item
            while (wait := max(due, self._frozen_until) - time.monotonic()) > 0.0:
                await asyncio.sleep(wait)
            try:
                writer.write((reply + TERMINATOR).encode("ascii", "replace"))
                await writer.drain()
            except ConnectionError:
                return


# --- building one from a turntable_node parameter set -------------------------------------
def resolver_view(servos: Mapping[str, AxisServo], imperfections: Imperfections,
                  rate_hz: float) -> Measure:
    """The measured view the node publishes (turntable_node.imperfections.apply: the true
    motion, then the resolvers; noise indexed by the sample nearest t), as a Measure."""
    names = list(servos)

    def measure(t: float) -> tuple[np.ndarray, np.ndarray]:
        times = np.array([t])
        pva = [servos[name].evaluate(times) for name in names]
        ideal = JointMotion(*(np.stack([axis[i] for axis in pva], -1) for i in range(3)))
        _, measured = apply(times, ideal, imperfections, round(t * rate_hz))
        return measured.position[0], measured.velocity[0]

    return measure


def servos_from_params(p: Mapping[str, Any]) -> dict[str, AxisServo]:
    """The table's servos from turntable_node parameters (max_rate_deg_s, max_accel_deg_s2),
    at rest at 0, as the node builds them."""
    rates, accels = np.radians(p["max_rate_deg_s"]), np.radians(p["max_accel_deg_s2"])
    return {name: AxisServo(AxisLimits(float(r), float(a)))
            for name, r, a in zip(JOINT_NAMES, rates, accels)}


def server_from_params(p: Mapping[str, Any], servos: Mapping[str, AxisServo],
                       imperfections: Imperfections, lock: threading.Lock | None = None,
                       port: int | None = None) -> AclServer:
    """The emulator of a validated turntable_node parameter set (schema.SCHEMA): absolute
    limits from max_rate_deg_s / max_accel_deg_s2, the resolver view of the imperfections,
    acl_server.axis_map / mode_reply / reply_delay_s / port (`port` overrides it)."""
    controller = AclController(
        servos, rate_limits_deg=p["max_rate_deg_s"], accel_limits_deg=p["max_accel_deg_s2"],
        measure=resolver_view(servos, imperfections, p["sample_rate_hz"]),
        axis_map=dict(zip(JOINT_NAMES, (int(n) for n in p["acl_server.axis_map"]))),
        mode_reply=p["acl_server.mode_reply"], lock=lock)
    return AclServer(controller, port=int(p["acl_server.port"] if port is None else port),
                     reply_delay_s=p["acl_server.reply_delay_s"])
