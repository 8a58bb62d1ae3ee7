"""The ACUTROL3000 as the driver sees it (pure: no rclpy, I/O only through a Transport).

Joints (outer, middle, inner) map to controller axis numbers by `axis_map`; the driver speaks
radians, the wire degrees (acutrol_driver.acl). A command the controller's limits forbid is
refused BEFORE anything is sent; after each command the status registers are read, and an
error bit or an interlock fault becomes CommandRefused carrying the controller's own report
(its error queue). A broken link is a TransportError (acutrol_driver.transport).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

from acutrol_driver import acl
from acutrol_driver.acl import AxisLimits, ProtocolError
from acutrol_driver.transport import Transport, TransportError
from labtwin.table_interface import (
    move_refusal,
    rate_text,
    request_axes,
    spin_refusal,
    stop_refusal,
    unknown_axis,
)

__all__ = ["Acutrol3000", "AxisLimits", "CommandRefused", "ControllerError", "Identity",
           "TableState", "TransportError", "targets_from_request"]


class ControllerError(Exception):
    """The controller answered, but not as the driver needs (wrong device, axes missing,
    axes that do not come to rest)."""


class CommandRefused(ControllerError):
    """A command refused, by the driver (over a limit, unknown axis) before sending, or by
    the controller (error bits / interlock fault) with its report."""


@dataclass(frozen=True)
class Identity:
    idn: str
    system: tuple[int, int, int]  # number of axes, first, last axis number
    limits: dict[str, AxisLimits]  # by joint, SI
    stale_errors: list[str]  # what the error queue held at connect (then cleared)


@dataclass(frozen=True)
class TableState:
    stamp_ns: int  # host clock (time.time_ns()) when the reply arrived
    position: dict[str, float]  # rad in (-pi, pi]
    velocity: dict[str, float]  # rad/s
    modes: dict[str, str] | None  # position / rate / off, when read
    interlocks: dict[str, str] | None = None  # closed / open / fault, when read


def targets_from_request(joints: Sequence[str], axes: Sequence[str],
                         positions: Sequence[float]) -> dict[str, float]:
    """A MoveAxes request (empty axes = all joints) -> {joint: rad}; CommandRefused on a
    length mismatch (labtwin.table_interface)."""
    axes = request_axes(axes, joints)
    if len(axes) != len(positions):
        raise CommandRefused(move_refusal(axes, positions, joints))
    return dict(zip(axes, (float(p) for p in positions)))


class Acutrol3000:
    """Connect, servo, command and read one ACUTROL3000 through `transport`."""

    def __init__(self, transport: Transport, axis_map: Mapping[str, int] | None = None,
                 position_tol: float = math.radians(0.01), rate_tol: float = math.radians(0.01),
                 rate_caps: Mapping[str, float] | None = None) -> None:
        """position_tol (rad), rate_tol (rad/s): what counts as settled / at rest;
        rate_caps (rad/s per joint, 0 = none): the lab's own rate limits, below the
        controller's (a fixture or a cable wrap may allow less than the table)."""
        self.transport = transport
        self.axis_map = dict(acl.DEFAULT_AXIS_MAP if axis_map is None else axis_map)
        numbers = list(self.axis_map.values())
        if len(set(numbers)) != len(numbers) or any(n < 1 for n in numbers):
            raise ValueError(f"axis map {self.axis_map}: expected distinct axis numbers >= 1")
        self.joints = list(self.axis_map)
        self.position_tol, self.rate_tol = position_tol, rate_tol
        self.limits: dict[str, AxisLimits] = {}
        self.rate_caps = {j: c for j, c in (rate_caps or {}).items() if c > 0.0}
        # what the driver last demanded per joint: (mode, position rad | rate rad/s)
        self.demands: dict[str, tuple[str, float]] = {j: ("off", 0.0) for j in self.joints}

    @property
    def resource(self) -> str:
        return self.transport.resource

    def _numbers(self, joints: Sequence[str]) -> list[int]:
        return [self.axis_map[j] for j in joints]

    # --- link ---------------------------------------------------------------------------
    def _ask(self, message: str, parse: Callable[[str], object]) -> object:
        """query + parse; a malformed reply means the stream cannot be trusted: the link is
        dropped like any other transport fault."""
        reply = self.transport.query(message)
        try:
            return parse(reply)
        except ProtocolError as exc:
            self.transport.close()
            raise TransportError(self.resource, f"malformed reply: {exc}") from exc

    def connect(self) -> Identity:
        """Open the link, identify the controller, check the axes of the axis map are
        present, read the limits per axis and mode, clear stale status."""
        self.transport.open()
        try:
            idn = acl.parse_identity(self.transport.query(acl.IDENTIFY))
        except ProtocolError as exc:
            self.transport.close()
            raise ControllerError(f"{self.resource}: {exc}") from exc
        system = self._ask(acl.SYSTEM, acl.parse_system)
        _, first, last = system
        missing = {j: n for j, n in self.axis_map.items() if not first <= n <= last}
        if missing:
            self.transport.close()
            raise ControllerError(f"{self.resource}: axis map {self.axis_map} names axes "
                                  f"{missing} the controller does not have (axes {first}.."
                                  f"{last})")
        numbers = self._numbers(self.joints)
        by_number = self._ask(acl.limits_query(numbers),
                              lambda r: acl.parse_limits(r, numbers))
        caps = {self.axis_map[j]: math.degrees(c) for j, c in self.rate_caps.items()
                if c < by_number[self.axis_map[j]].rate_rate}
        if caps:  # the controller's own limits enforce the lab's in every mode
            self._command(acl.lower_rate_limits(caps))
        self.limits = {j: self._capped(j, by_number[n]) for j, n in self.axis_map.items()}
        stale = self.drain_errors()
        self.transport.write(acl.CLEAR_STATUS)
        return Identity(idn, system, dict(self.limits), stale)

    def _capped(self, joint: str, limits: AxisLimits) -> AxisLimits:
        cap = self.rate_caps.get(joint, math.inf)
        return replace(limits, rate_position=min(limits.rate_position, cap),
                       rate_rate=min(limits.rate_rate, cap))

    def close(self) -> None:
        self.transport.close()

    # --- status -------------------------------------------------------------------------
    def drain_errors(self) -> list[str]:
        """Pop the controller's error queue: ['error 202: axis 1 interlock fault ...']."""
        errors = []
        for _ in range(acl.MAX_ERRORS):
            code, text = self._ask(acl.NEXT_ERROR, acl.parse_error)
            if code == 0:
                break
            errors.append(f"error {code}: {text}")
        return errors

    def check_status(self, what: str) -> None:
        """Read `*ESR?;*STB?`; an error bit or fault -> CommandRefused with the queue."""
        esr, stb = self._ask(acl.STATUS, acl.parse_status)
        if acl.is_error(esr, stb):
            errors = self.drain_errors()
            report = "; ".join(errors) or "no error text queued"
            raise CommandRefused(f"controller refused {what}: {report} "
                                 f"[{acl.status_text(esr, stb)}]")

    def _command(self, message: str) -> None:
        self.transport.write(message)
        self.check_status(repr(message))

    # --- interlocks ---------------------------------------------------------------------
    def interlocks(self) -> dict[str, str]:
        """{joint: 'closed' | 'open' | 'fault'}."""
        states = self._ask(acl.interlock_query(self._numbers(self.joints)),
                           lambda r: acl.parse_interlocks(r, len(self.joints)))
        return dict(zip(self.joints, states))

    def reset_interlocks(self) -> list[str]:
        """Clear latched faults (all axes); returns the errors they had queued."""
        self.transport.write(acl.INTERLOCK_RESET)
        cleared = self.drain_errors()
        self.transport.write(acl.CLEAR_STATUS)
        self.check_status(repr(acl.INTERLOCK_RESET))
        return cleared

    def servo(self) -> None:
        """Close every axis' interlock string: an open axis servos on holding where it is;
        one already servoing (after a reconnection) keeps its motion and the demand the
        driver last sent it, if its mode still matches."""
        before = self.interlocks()
        self._command(acl.interlock_close(self._numbers(self.joints)))
        states = self.interlocks()
        bad = {j: s for j, s in states.items() if s != "closed"}
        if bad:
            raise CommandRefused(f"servo: interlocks not closed after :INTERLOCK:CLOSE: {bad}")
        state = self.read_state(modes=True)
        for joint in self.joints:
            mode = state.modes[joint]
            if before[joint] != "closed" or self.demands[joint][0] != mode:
                self.demands[joint] = ((mode, state.position[joint]) if mode == "position"
                                       else (mode, 0.0 if mode == "off"
                                             else state.velocity[joint]))

    def open_interlocks(self) -> None:
        """Shut down every servoing axis (the controller brakes it to rest, then unpowers)."""
        closed = [j for j, s in self.interlocks().items() if s == "closed"]
        if closed:
            self._command(acl.interlock_open(self._numbers(closed)))
        self.demands = {j: ("off", 0.0) for j in self.joints}

    # --- commands -----------------------------------------------------------------------
    def move(self, targets: Mapping[str, float]) -> None:
        """Move each joint to its angle (rad; least path), all in one message."""
        reason = move_refusal(list(targets), list(targets.values()), self.joints)
        if reason is not None:
            raise CommandRefused(reason)
        self._command(acl.move({self.axis_map[j]: acl.demand_deg(t) for j, t in targets.items()}))
        for joint, target in targets.items():
            self.demands[joint] = ("position", acl.position_rad(math.degrees(target)))

    def spin(self, joint: str, rate: float) -> None:
        """Spin one joint at `rate` (rad/s), within the controller's Rate-mode limit."""
        reason = unknown_axis(joint, self.joints)
        if reason is None and joint not in self.limits:
            raise TransportError(self.resource, "not connected (limits not read yet)")
        reason = reason or spin_refusal(joint, rate, self.limits[joint].rate_rate, self.joints)
        if reason is not None:
            raise CommandRefused(reason)
        self._command(acl.spin(self.axis_map[joint], math.degrees(rate)))
        self.demands[joint] = ("rate", rate)

    def stop(self, joints: Sequence[str]) -> None:
        """Controlled stop to zero rate (:MODE:OFF), servo kept on."""
        joints = request_axes(joints, self.joints)
        reason = stop_refusal(joints, self.joints)
        if reason is not None:
            raise CommandRefused(reason)
        self._command(acl.mode_off(self._numbers(joints)))
        for joint in joints:
            self.demands[joint] = ("off", 0.0)

    # --- state --------------------------------------------------------------------------
    def read_state(self, modes: bool = True, interlocks: bool = False) -> TableState:
        """Positions and rates (and modes, interlocks) of every joint in one message,
        stamped with the host clock when the reply arrived."""
        numbers, n = self._numbers(self.joints), len(self.joints)
        vectors, mode_list, states = self._ask(
            acl.state_query(numbers, modes, interlocks),
            lambda r: acl.parse_state(r, n, modes, interlocks))
        stamp = time.time_ns()

        def by_joint(values: list | None) -> dict | None:
            return None if values is None else dict(zip(self.joints, values))

        return TableState(stamp, {j: v[0] for j, v in zip(self.joints, vectors)},
                          {j: v[1] for j, v in zip(self.joints, vectors)},
                          by_joint(mode_list), by_joint(states))

    def settled(self, state: TableState) -> dict[str, bool]:
        """Position mode: at the demand within tolerance and at rest; rate mode: at the rate
        demand; off: at rest. An axis whose interlock is read as not closed is not."""
        out = {}
        for joint in self.joints:
            if state.interlocks and state.interlocks[joint] != "closed":
                out[joint] = False
                continue
            kind, value = self.demands[joint]
            mode = state.modes[joint] if state.modes else kind
            pos, vel = state.position[joint], state.velocity[joint]
            if mode == "rate":
                out[joint] = kind == "rate" and abs(vel - value) <= self.rate_tol
            else:
                at_rest = abs(vel) <= self.rate_tol
                off = math.remainder(pos - value, 2.0 * math.pi)
                out[joint] = at_rest and (mode != "position" or kind != "position"
                                          or abs(off) <= self.position_tol)
        return out

    def stop_all_and_wait_for_rest(self, timeout_s: float, poll_s: float = 0.01,
                                   on_state: Callable[[TableState], None] | None = None,
                                   abort: Callable[[], bool] | None = None) -> TableState:
        """Controlled stop of every servoing axis (a faulted or open one brakes by itself),
        then poll until all are at rest; ControllerError if not within timeout_s or when
        abort() says so. A report of the controller (CommandRefused, e.g. an earlier trip)
        is raised after the wait."""
        closed = [j for j, s in self.interlocks().items() if s == "closed"]
        refused = None
        if closed:
            try:
                self._command(acl.mode_off(self._numbers(closed)))
            except CommandRefused as exc:  # the other axes stop anyway: wait for them
                refused = exc
        self.demands = {j: ("off", 0.0) for j in self.joints}
        deadline = time.monotonic() + timeout_s
        while True:
            state = self.read_state(modes=False)
            if on_state is not None:
                on_state(state)
            turning = {j: v for j, v in state.velocity.items() if abs(v) > self.rate_tol}
            if not turning:
                if refused is not None:
                    raise refused
                return state
            if abort is not None and abort():
                raise ControllerError(f"{self.resource}: waiting for rest abandoned")
            if time.monotonic() > deadline:
                rates = ", ".join(f"{j} {rate_text(v)}" for j, v in turning.items())
                raise ControllerError(f"{self.resource}: not at rest {timeout_s:g} s after "
                                      f":MODE:OFF: {rates}")
            time.sleep(poll_s)
