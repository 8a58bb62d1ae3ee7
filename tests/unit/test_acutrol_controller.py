"""acutrol_driver.controller against the ACL emulator (turntable_node.acl_tcp) in-process:
real sockets through pyvisa-py, a fast table (200 deg/s, 2000 deg/s^2) so moves take < 1 s."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest

import slowness
from acutrol_driver.controller import (
    Acutrol3000,
    CommandRefused,
    ControllerError,
    TableState,
    TransportError,
)
from acutrol_driver.transport import Transport
from labtwin.gimbals import NAMES as JOINT_NAMES
from turntable_node.acl_controller import AclController
from turntable_node.acl_tcp import AclServer
from turntable_node.servo import AxisLimits, AxisServo

RATE_DEG, ACCEL_DEG = 200.0, 2000.0
TIMEOUT_S = 0.4


def emulator(axis_map: dict[str, int] | None = None, mode_reply: str = "letter"
             ) -> tuple[AclServer, dict[str, AxisServo]]:
    servos = {n: AxisServo(AxisLimits(math.radians(RATE_DEG), math.radians(ACCEL_DEG)))
              for n in JOINT_NAMES}
    server = AclServer(AclController(servos, axis_map=axis_map, mode_reply=mode_reply), port=0)
    server.start()
    return server, servos


def resource(server: AclServer) -> str:
    return f"TCPIP0::127.0.0.1::{server.port}::SOCKET"


@pytest.fixture
def table() -> Iterator[tuple[AclServer, Acutrol3000]]:
    server, _ = emulator()
    ctl = Acutrol3000(Transport(resource(server), TIMEOUT_S))
    try:
        yield server, ctl
    finally:
        ctl.close()
        server.stop()


def wait_settled(ctl: Acutrol3000, timeout: float = 3.0) -> TableState:
    deadline = time.monotonic() + timeout
    while True:
        state = ctl.read_state()
        if all(ctl.settled(state).values()):
            return state
        assert time.monotonic() < deadline, f"not settled: {state}"
        time.sleep(0.01)


def servoing(ctl: Acutrol3000) -> Acutrol3000:
    ctl.connect()
    ctl.reset_interlocks()
    ctl.servo()
    return ctl


def test_connect_identifies_and_reads_the_limits(table):
    server, ctl = table
    identity = ctl.connect()
    assert identity.idn.startswith("ACUTRONIC,ACUTROL3000")
    assert identity.system == (3, 1, 3) and identity.stale_errors == []
    for joint in JOINT_NAMES:
        limits = identity.limits[joint]
        assert limits.rate_rate == pytest.approx(math.radians(RATE_DEG))
        assert limits.accel_position == pytest.approx(math.radians(ACCEL_DEG))
        assert limits.rate_absolute == pytest.approx(math.radians(RATE_DEG))
    assert ctl.interlocks() == dict.fromkeys(JOINT_NAMES, "open")  # the emulator starts unpowered
    servoing(ctl)
    assert ctl.interlocks() == dict.fromkeys(JOINT_NAMES, "closed")
    assert ctl.read_state().modes == dict.fromkeys(JOINT_NAMES, "position")


def test_move_spin_and_stop_reach_their_targets(table):
    server, ctl = table
    servoing(ctl)
    before = server.command_counts["messages"]
    ctl.move({"outer": 1.0, "middle": -2.0, "inner": 3.0})
    assert server.command_counts["messages"] - before == 2  # the move in ONE message + status
    state = wait_settled(ctl)
    assert [state.position[j] for j in JOINT_NAMES] == pytest.approx([1.0, -2.0, 3.0], abs=1e-6)
    ctl.move({"outer": -math.pi / 2 - 2 * math.pi})  # any turn: least path, wrapped read back
    state = wait_settled(ctl)
    assert state.position["outer"] == pytest.approx(-math.pi / 2, abs=1e-6)
    assert state.position["middle"] == pytest.approx(-2.0, abs=1e-6)

    ctl.spin("inner", -1.5)
    state = wait_settled(ctl)
    assert state.modes["inner"] == "rate" and state.velocity["inner"] == pytest.approx(-1.5)
    assert ctl.settled(state) == dict.fromkeys(JOINT_NAMES, True)
    ctl.stop(["inner"])
    state = wait_settled(ctl)
    assert state.modes == {"outer": "position", "middle": "position", "inner": "off"}
    assert state.velocity["inner"] == 0.0

    ctl.spin("outer", 2.0)
    ctl.spin("middle", -2.0)
    assert not all(ctl.settled(ctl.read_state()).values())  # ramping up
    rest = ctl.stop_all_and_wait_for_rest(3.0)
    assert rest.velocity == dict.fromkeys(JOINT_NAMES, 0.0)
    assert ctl.read_state().modes == dict.fromkeys(JOINT_NAMES, "off")
    ctl.open_interlocks()
    assert ctl.interlocks() == dict.fromkeys(JOINT_NAMES, "open")


def test_a_reconnection_keeps_the_motion_and_the_demands(table):
    """What the node does after a lost link: connect, reset, servo again. An axis already
    servoing keeps turning, and 'settled' still knows the rate it was sent."""
    server, ctl = table
    servoing(ctl)
    ctl.spin("inner", 1.0)
    ctl.move({"outer": 0.75})
    wait_settled(ctl)
    ctl.close()
    servoing(ctl)
    state = wait_settled(ctl, timeout=0.5)
    assert state.modes["inner"] == "rate" and state.velocity["inner"] == pytest.approx(1.0)
    assert ctl.demands["inner"] == ("rate", 1.0) and ctl.demands["outer"][1] == pytest.approx(
        0.75)


def test_a_command_over_the_limits_is_refused_before_sending(table):
    server, ctl = table
    servoing(ctl)
    counts = server.command_counts
    with pytest.raises(CommandRefused, match=r"rate 4\.5 rad/s \(257\.831 deg/s\) of axis "
                                             r"'inner' exceeds the rate limit 3\.49066 rad/s "
                                             r"\(200 deg/s\)"):
        ctl.spin("inner", 4.5)
    with pytest.raises(CommandRefused, match=r"rate nan rad/s"):
        ctl.spin("outer", math.nan)
    with pytest.raises(CommandRefused, match=r"unknown axis 'roll': expected one of outer, "
                                             r"middle, inner"):
        ctl.spin("roll", 0.1)
    with pytest.raises(CommandRefused, match=r"position of axis 'middle' is inf"):
        ctl.move({"outer": 0.1, "middle": math.inf})
    with pytest.raises(CommandRefused, match=r"unknown axis 'x'"):
        ctl.stop(["inner", "x"])
    assert server.command_counts == counts  # nothing reached the controller
    ctl.spin("inner", -math.radians(RATE_DEG))  # at the limit: allowed
    assert server.command_counts["DEMAND:RATE"] == counts.get("DEMAND:RATE", 0) + 1


def test_a_tripped_interlock_refuses_with_the_controllers_report(table):
    server, ctl = table
    servoing(ctl)
    server.trip(2, "drive 2 overtemperature")
    with pytest.raises(CommandRefused) as refused:
        ctl.move({"middle": 0.5})
    text = str(refused.value)
    assert "error 202: axis 2 interlock fault: drive 2 overtemperature" in text
    assert "error 201: axis 2 is not servoing" in text and "axis process fault" in text
    assert ctl.interlocks()["middle"] == "fault"
    state = ctl.read_state(interlocks=True)
    assert state.interlocks == {"outer": "closed", "middle": "fault", "inner": "closed"}
    assert ctl.settled(state) == {"outer": True, "middle": False, "inner": True}
    cleared = ctl.reset_interlocks()  # the queue was drained with the refusal
    assert cleared == []
    ctl.servo()
    ctl.move({"middle": 0.5})
    assert wait_settled(ctl).position["middle"] == pytest.approx(0.5, abs=1e-6)


def test_a_stopped_emulator_is_a_transport_error_naming_the_resource(table):
    server, ctl = table
    servoing(ctl)
    name = resource(server)
    server.stop()
    t0 = time.monotonic()
    with pytest.raises(TransportError, match=rf"^{name}: connection closed by the controller"):
        ctl.read_state()
    assert time.monotonic() - t0 < min(slowness.scaled(0.1), TIMEOUT_S)  # at once, not timed out
    with pytest.raises(TransportError, match=rf"^{name}: not connected"):
        ctl.read_state()
    with pytest.raises(TransportError, match=rf"^{name}: cannot open: Connection refused"):
        ctl.connect()


def test_a_frozen_reply_times_out_within_the_reply_timeout(table):
    server, ctl = table
    servoing(ctl)
    server.freeze(TIMEOUT_S + 0.3)
    t0 = time.monotonic()
    with pytest.raises(TransportError, match=r"no reply to ':READ:SVECTOR\? 1;.*' within 0.4 s "
                                             r"\(timeout\)") as lost:
        ctl.read_state()
    # not the late reply: that comes after the freeze, TIMEOUT_S + 0.3
    assert TIMEOUT_S <= time.monotonic() - t0 < TIMEOUT_S + min(slowness.scaled(0.2), 0.3)
    assert lost.value.timeout and lost.value.resource == resource(server)
    assert not ctl.transport.is_open  # the late reply must not answer the next query
    time.sleep(0.35)
    assert ctl.connect().system == (3, 1, 3)  # a fresh link, in step again
    assert ctl.read_state().modes == dict.fromkeys(JOINT_NAMES, "position")


def test_a_non_default_axis_map_routes_to_the_right_axis():
    axis_map = {"outer": 3, "middle": 1, "inner": 2}
    server, servos = emulator(axis_map, mode_reply="word")
    ctl = Acutrol3000(Transport(resource(server), TIMEOUT_S), axis_map)
    try:
        servoing(ctl)
        ctl.move({"outer": 1.25})
        ctl.spin("inner", 0.5)
        axes = server.controller.axes
        assert axes[3].joint == "outer" and axes[3].position_demand == pytest.approx(
            math.degrees(1.25))
        assert axes[2].joint == "inner" and axes[2].mode == "rate"
        assert axes[1].mode == "position" and axes[1].position_demand == 0.0
        state = wait_settled(ctl)  # modes answered as words
        assert state.position["outer"] == pytest.approx(1.25, abs=1e-6)
        assert servos["outer"].state(time.time())[0] == pytest.approx(1.25, abs=1e-6)
        assert state.modes == {"outer": "position", "middle": "position", "inner": "rate"}
    finally:
        ctl.close()
    missing = Acutrol3000(Transport(resource(server), TIMEOUT_S),
                          {"outer": 4, "middle": 1, "inner": 2})
    try:
        with pytest.raises(ControllerError, match=r"names axes \{'outer': 4\} the controller "
                                                  r"does not have \(axes 1\.\.3\)"):
            missing.connect()
    finally:
        missing.close()
        server.stop()


def test_the_labs_own_rate_limit_lowers_the_controllers_and_refuses_before_sending():
    """max_rate_deg_s of a scenario: 50 deg/s on the inner axis below the table's 200."""
    server, _ = emulator()
    ctl = Acutrol3000(Transport(resource(server), TIMEOUT_S),
                      rate_caps={"inner": math.radians(50.0), "outer": 0.0})
    try:
        servoing(ctl)
        assert ctl.limits["inner"].rate_rate == pytest.approx(math.radians(50.0))
        assert ctl.limits["outer"].rate_rate == pytest.approx(math.radians(RATE_DEG))
        # the controller itself now holds the lower limit, in both modes (hand-written query)
        reply = ctl.transport.query(":LIM:RATE? P,3;:LIM:RATE? R,3;:LIM:RATE? R,1")
        assert [float(v) for v in reply.split(";")] == [50.0, 50.0, RATE_DEG]
        before = dict(server.controller.command_counts)
        with pytest.raises(CommandRefused, match=r"deg/s.*rate limit .*50 deg/s"):
            ctl.spin("inner", math.radians(60.0))
        assert dict(server.controller.command_counts) == before  # nothing sent
    finally:
        ctl.close()
        server.stop()
