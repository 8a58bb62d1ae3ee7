"""The ACUTROL3000's ACL state machine over the twin's servos: `AclController.handle(message)`
takes one program message and returns its reply line (None when it holds no query).

Pure (no rclpy, no sockets: turntable_node.acl_tcp serves it). Per axis: interlock, mode,
demands, per-mode limits (turntable_node.acl_axis); ESR / STB / error queue here. Every
command acts at the controller clock (`time.time()`) when its message arrives, on the shared
`AxisServo`s, under ONE threading.Lock that whoever else reads the servos (the node's
stepping thread) must take. The grammar it parses: turntable_node.acl_grammar.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from turntable_node.acl_axis import Axis, build_axes, check_axis_map, check_servoing
from turntable_node.acl_grammar import (
    AXIS_FAULT,
    COMMON,
    DEFAULT_AXIS_MAP,
    ERROR_QUEUE_DEPTH,
    ERROR_TEXTS,
    ESR_PROFILES_COMPLETE,
    IDN,
    INTERLOCK_WORDS,
    MODE_LETTERS,
    MODE_WORDS,
    NO_ERROR,
    PARAMETER,
    REPLY_SEPARATOR,
    STB_AXIS_FAULT,
    STB_ERROR_QUEUE,
    STB_SYSTEM_FAULT,
    SYSTEM_FAULT,
    UNKNOWN_QUERY_SLOT,
    Refused,
    check_nargs,
    clean_text,
    deg360,
    parse_axes,
    parse_error_code,
    parse_limit_mode,
    parse_mode,
    parse_number,
    reply_number,
    resolve,
    split_element,
    text_number,
    wrong_form,
)
from turntable_node.servo import AxisServo

Measure = Callable[[float], tuple[Sequence[float], Sequence[float]]]
"""Measured (position rad, rate rad/s) of every joint at wall time t, in the servos' order;
called with the servo lock held."""


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("labtwin")
    except Exception:  # noqa: BLE001 (sources on the path, not installed)
        return "unknown"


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
        axis_map = check_axis_map(names, DEFAULT_AXIS_MAP if axis_map is None else axis_map)
        if mode_reply not in ("letter", "word"):
            raise ValueError(f"mode_reply = {mode_reply!r}: expected 'letter' or 'word'")
        self.axes = build_axes(servos, axis_map, rate_limits_deg, accel_limits_deg,
                               self._motion_changed)
        self.lock = lock or threading.Lock()
        self.clock = clock
        self.mode_reply = mode_reply
        self._names = names
        self._servos = dict(servos)
        self._measure = measure or self._ideal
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
                axis.brake(t)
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
        header, args, is_query = split_element(element)
        if header.startswith("*"):
            name = COMMON.get(header)
            self._count(header if name else "unknown")
            self._run(name, header, args, t, slots, is_query)
            return path  # common commands do not change the path
        absolute = header.startswith(":") or not path
        resolved = resolve(header, [] if absolute else path)
        if isinstance(resolved, Refused):
            self._count("bad_header")
            self._refuse(resolved, slots, is_query)
            return path
        if resolved is None:
            self._count("unknown")
            self._run(None, header, args, t, slots, is_query)
            return path
        words, entry = resolved
        long = ":".join(words) + ("?" if is_query else "")
        name = entry[1] if is_query else entry[0]
        if name is None:
            self._count("bad_header")
            self._refuse(wrong_form(header, long, entry), slots, is_query)
            return words[:-1]
        self._count(long)
        self._run(name, long, args, t, slots, is_query)
        return words[:-1]

    def _run(self, name: str | None, long: str, args: list[str], t: float, slots: list[str],
             is_query: bool) -> None:
        if name is None:  # unknown: ignored (a query answers an empty slot)
            if is_query:
                slots.append(UNKNOWN_QUERY_SLOT)
            return
        try:
            reply = getattr(self, name)(long, args, t)
        except Refused as refused:
            self._refuse(refused, slots, is_query)
            return
        if is_query:
            slots.append(reply)

    def _refuse(self, refused: Refused, slots: list[str], is_query: bool) -> None:
        self._esr |= refused.bit
        self._push(refused.code, refused.text)
        if is_query:
            slots.append(UNKNOWN_QUERY_SLOT)

    def _count(self, key: str) -> None:
        self._counts[key] = self._counts.get(key, 0) + 1

    def _push(self, code: int, text: str) -> None:
        self._errors.append((code, clean_text(text)))

    # --- status -----------------------------------------------------------------------------
    def _update_events(self, t: float) -> None:
        """ESR bit 3 once the last profile started has ended (at or before t)."""
        if self._profiles_due is not None and t >= self._profiles_due:
            self._esr |= ESR_PROFILES_COMPLETE
            self._profiles_due = None

    def _motion_changed(self) -> None:
        self._profiles_due = max(a.servo.settle_time for a in self.axes.values())

    # --- arguments --------------------------------------------------------------------------
    def _axes(self, long: str, text: str, allow_all: bool = True) -> list[Axis]:
        return [self.axes[n] for n in parse_axes(long, text, sorted(self.axes), allow_all)]

    def _axis(self, long: str, text: str) -> Axis:
        return self._axes(long, text, allow_all=False)[0]

    # --- handlers: (long header, args, t) -> reply text for queries -------------------------
    def _common_idn(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args)
        return self._idn_reply

    def _common_esr(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args)
        self._update_events(t)
        value, self._esr = self._esr, 0
        return str(value)

    def _common_stb(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args)
        value = self._stb | (STB_ERROR_QUEUE if self._errors else 0)
        self._stb = 0
        return str(value)

    def _common_cls(self, long: str, args: list[str], t: float) -> None:
        check_nargs(long, args)
        self._update_events(t)
        self._esr, self._stb = 0, 0
        self._errors.clear()

    def _query_system(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args)
        numbers = sorted(self.axes)
        return f"{len(numbers)},{numbers[0]},{numbers[-1]}"

    def _query_error(self, long: str, args: list[str], t: float) -> str:
        if not args:
            code, text = self._errors.popleft() if self._errors else (NO_ERROR, "No error")
            return f'{code},"{text}"'
        check_nargs(long, args, "code")
        return f'"{ERROR_TEXTS[parse_error_code(long, args[0])]}"'

    def _interlock_reset(self, long: str, args: list[str], t: float) -> None:
        if args and not (len(args) == 1 and args[0].upper() == "ALL"):
            raise Refused(PARAMETER, f"{long} resets every axis: expected no argument or "
                          f"ALL, got {','.join(args)}")
        for axis in self.axes.values():
            if axis.interlock == "fault":
                axis.interlock, axis.fault = "open", ""
        self._stb &= ~(STB_SYSTEM_FAULT | STB_AXIS_FAULT)

    def _interlock_close(self, long: str, args: list[str], t: float) -> None:
        check_nargs(long, args, "axis")
        axes = self._axes(long, args[0])
        for axis in axes:
            if axis.interlock == "fault":
                raise Refused(AXIS_FAULT, f"axis {axis.number} interlock is latched in Fault "
                              f"({axis.fault}): {long} refused, clear it with "
                              ":INTERLOCK:RESET first")
        for axis in axes:
            if axis.interlock == "open":  # servo on: Position mode, holding where it stops
                axis.servo_mode = "position"
                axis.brake(t)
                axis.position_demand = deg360(axis.servo.target)
                axis.interlock, axis.mode = "closed", "position"

    def _interlock_open(self, long: str, args: list[str], t: float) -> None:
        check_nargs(long, args, "axis")
        for axis in self._axes(long, args[0]):
            if axis.interlock == "closed":  # ASSUMED: brakes to rest, then unpowered
                axis.off(t)
                axis.interlock = "open"

    def _interlock_query(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args, "axis")
        return INTERLOCK_WORDS[self._axis(long, args[0]).interlock]

    def _mode_axes(self, long: str, args: list[str]) -> list[Axis]:
        check_nargs(long, args, "axis")
        axes = self._axes(long, args[0])
        check_servoing(long, axes)
        return axes

    def _mode_position(self, long: str, args: list[str], t: float) -> None:
        for axis in self._mode_axes(long, args):
            axis.go("position", t)

    def _mode_rate(self, long: str, args: list[str], t: float) -> None:
        axes = self._mode_axes(long, args)
        for axis in axes:
            axis.check_rate(axis.rate_demand)  # a limit lowered since the demand
        for axis in axes:
            axis.go("rate", t)

    def _mode_off(self, long: str, args: list[str], t: float) -> None:
        for axis in self._mode_axes(long, args):
            axis.off(t)

    def _mode(self, long: str, args: list[str], t: float) -> None:
        check_nargs(long, args, "axis", "mode")
        handler = {"position": self._mode_position, "rate": self._mode_rate,
                   "off": self._mode_off}[parse_mode(long, args[1])]
        handler(long, args[:1], t)

    def _mode_query(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args, "axis")
        mode = self._axis(long, args[0]).mode
        return (MODE_LETTERS if self.mode_reply == "letter" else MODE_WORDS)[mode]

    def _demand(self, long: str, args: list[str], what: str, unit: str
                ) -> tuple[list[Axis], float]:
        """The servoing axes and the value of a demand command `<axis>,<value>`."""
        check_nargs(long, args, "axis", what)
        axes = self._axes(long, args[0])
        value = parse_number(long, args[1], what, unit)
        check_servoing(long, axes)
        return axes, value

    def _demand_position(self, long: str, args: list[str], t: float) -> None:
        axes, value = self._demand(long, args, "position", "deg")
        for axis in axes:
            axis.position_demand = value
            if axis.mode == "position":
                axis.go("position", t)

    def _demand_rate(self, long: str, args: list[str], t: float) -> None:
        axes, value = self._demand(long, args, "rate", "deg/s")
        for axis in axes:
            axis.check_rate(value)
        for axis in axes:
            axis.rate_demand = value
            if axis.mode == "rate":
                axis.go("rate", t)

    def _ideal(self, t: float) -> tuple[list[float], list[float]]:
        states = [self._servos[name].state(t) for name in self._names]
        return [s[0] for s in states], [s[1] for s in states]

    def _measured(self, axis: Axis, t: float) -> tuple[float, float]:
        """The measured (position deg in [0, 360), rate deg/s), one evaluation per frame."""
        if self._cache is None or self._cache[0] != t:
            self._cache = (t, self._measure(t))
        positions, rates = self._cache[1]
        k = self._names.index(axis.joint)
        return deg360(float(positions[k])), math.degrees(float(rates[k]))

    def _read_position(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args, "axis")
        return reply_number(self._measured(self._axis(long, args[0]), t)[0])

    def _read_rate(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args, "axis")
        return reply_number(self._measured(self._axis(long, args[0]), t)[1])

    def _read_acceleration(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args, "axis")
        return reply_number(math.degrees(self._axis(long, args[0]).servo.state(t)[2]))

    def _read_svector(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args, "axis")
        position, rate = self._measured(self._axis(long, args[0]), t)
        return f"{reply_number(position)},{reply_number(rate)}"  # ASSUMED format

    def _set_limit(self, long: str, args: list[str], kind: int, what: str, unit: str) -> None:
        check_nargs(long, args, "mode", "axis", "value")
        mode = parse_limit_mode(long, args[0])
        axes = self._axes(long, args[1])
        value = parse_number(long, args[2], what, unit)
        for axis in axes:
            absolute = axis.absolute[kind]
            label = (f"axis {axis.number} {MODE_WORDS[mode]}-mode {what} "
                     f"{text_number(value)} {unit}")
            if value <= 0.0:
                raise Refused(PARAMETER, f"{label} must be above 0 {unit}")
            if value > absolute:
                raise Refused(PARAMETER, f"{label} exceeds the absolute {what} "
                              f"{text_number(absolute)} {unit}")
        for axis in axes:  # acts on the next profile an axis starts
            axis.limits[mode][kind] = value

    def _limit_query(self, long: str, args: list[str], kind: int) -> str:
        check_nargs(long, args, "mode", "axis")
        mode = parse_limit_mode(long, args[0])
        return reply_number(self._axis(long, args[1]).limits[mode][kind])

    def _limit_rate(self, long: str, args: list[str], t: float) -> None:
        self._set_limit(long, args, 0, "rate limit", "deg/s")

    def _limit_accel(self, long: str, args: list[str], t: float) -> None:
        self._set_limit(long, args, 1, "acceleration limit", "deg/s^2")

    def _limit_rate_query(self, long: str, args: list[str], t: float) -> str:
        return self._limit_query(long, args, 0)

    def _limit_accel_query(self, long: str, args: list[str], t: float) -> str:
        return self._limit_query(long, args, 1)

    def _limit_absolute_query(self, long: str, args: list[str], t: float) -> str:
        check_nargs(long, args, "axis")
        rate, accel = self._axis(long, args[0]).absolute
        return f"{reply_number(rate)},{reply_number(accel)}"  # ASSUMED format
