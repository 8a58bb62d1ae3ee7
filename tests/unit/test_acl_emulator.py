"""The ACUTROL3000 emulator (turntable_node.acl_*) over real TCP sockets, driven by hand
written ACL strings (not the driver): the parsing rules, status registers and error queue of
the dialect (docs/acl-dialect.md), interlocks, trips, and servo motion against
hand-computed profiles. Also `labtwin acutrol-emulator` as a process of its own."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import slowness
from labtwin.units import ARCSEC
from labtwin_cli.cli import main as labtwin
from turntable_node.acl_controller import AclController
from turntable_node.acl_params import resolver_view
from turntable_node.acl_tcp import AclServer
from turntable_node.imperfections import AxisImperfections, Imperfections, ResolverError
from turntable_node.servo import AxisLimits, AxisServo

JOINTS = ("outer", "middle", "inner")
RATE, ACCEL = 100.0, 500.0  # deg/s, deg/s^2: every axis of the test table
IDN = "ACUTRONIC,ACUTROL3000 labtwin emulator,0,"
NO_ERROR = '0,"No error"'
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


class Client:
    """A raw ACL client: one line per program message, one reply line per message with a
    query (the contract's framing)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.buffer = b""

    def send(self, message: str) -> None:
        self.sock.sendall(message.encode() + b"\n")

    def line(self) -> str:
        while b"\n" not in self.buffer:
            chunk = self.sock.recv(65536)
            assert chunk, "the emulator closed the connection"
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def query(self, message: str) -> str:
        self.send(message)
        return self.line()

    def silent(self, message: str) -> None:
        """Send a message that must get no reply: the next line answers a *IDN? after it."""
        self.send(message)
        assert self.query("*IDN?").startswith(IDN)

    def error(self) -> str:
        return self.query(":QUERY:ERROR?")

    def close(self) -> None:
        self.sock.close()


def servos() -> dict[str, AxisServo]:
    return {name: AxisServo(AxisLimits(math.radians(RATE), math.radians(ACCEL)))
            for name in JOINTS}


@contextlib.contextmanager
def serve(reply_delay_s: float = 0.0, **options) -> Iterator[tuple[AclServer, Client]]:
    table = options.pop("servos", None) or servos()
    controller = AclController(table, rate_limits_deg=[RATE] * 3,
                               accel_limits_deg=[ACCEL] * 3, **options)
    server = AclServer(controller, port=0, reply_delay_s=reply_delay_s)
    server.start()
    client = Client(server.port)
    try:
        yield server, client
    finally:
        client.close()
        server.stop()


@pytest.fixture
def acl() -> Iterator[tuple[AclServer, Client]]:
    with serve() as pair:
        yield pair


def svector(reply: str) -> tuple[float, float]:
    position, rate = reply.split(",")
    return float(position), float(rate)


# --- framing, identity ----------------------------------------------------------------------
def test_identity_system_and_one_reply_line_per_message_with_queries(acl):
    _, c = acl
    assert c.query("*IDN?").startswith(IDN)
    assert c.query(":QUERY:SYSTEM?") == "3,1,3"
    c.silent(":INTERLOCK:CLOSE 1")  # commands without a query: no reply
    # several queries: ONE line, the results in order joined by ';'
    assert c.query(":INTERLOCK? 1;:INTERLOCK? 2;:QUERY:SYSTEM?") == "Closed;Open;3,1,3"
    c.sock.sendall(b"*IDN?\r\n")  # "\r\n" accepted
    assert c.line().startswith(IDN)


# --- parsing rules --------------------------------------------------------------------------
def test_short_forms_any_case_and_an_optional_leading_colon(acl):
    _, c = acl
    for form in (":LIMIT:RATE? P,1", "LIMIT:RATE? P,1", ":lim:rat? p,1", ":L:R? P,1",
                 ":LiMiT:rAtE? Position,1", "  :LIMIT:RATE?   P , 1  "):
        assert c.query(form) == "100.0", form
    c.silent(":l:r p,1,50")  # a command in short form
    assert c.query(":LIMIT:RATE? P,1") == "50.0"
    assert c.query("*ESR?") == "0"
    # an ambiguous prefix: bad device dependent message (bit 5), an empty slot, queued error
    assert c.query(":LIMIT:A? P,1;:QUERY:SYSTEM?") == ";3,1,3"
    assert c.query("*ESR?") == "32"
    assert c.error() == """102,"header ':LIMIT:A?': 'A' is ambiguous (ABSOLUTE, ACCELERATION)\""""
    # longer than any word: unknown, ignored (no bit)
    assert c.query(":LIMITS:RATE? P,1") == ""
    assert c.query("*ESR?") == "0"


def test_chains_are_relative_to_the_previous_subsystem_and_common_commands_go_anywhere(acl):
    _, c = acl
    c.silent(":LIMIT:RATE P,1,50;RATE R,2,60;ACCELERATION P,3,400")  # all under LIMIT
    assert c.query(":LIMIT:RATE? P,1;RATE? R,2;ACC? P,3") == "50.0;60.0;400.0"
    # a common query in the chain leaves the path alone
    reply = c.query(":LIMIT:RATE? P,1;*IDN?;RATE? R,2").split(";")
    assert reply[0] == "50.0" and reply[1].startswith(IDN) and reply[2] == "60.0"
    # without a colon SYSTEM is looked up under READ (unknown: empty slot); with one, at root
    assert c.query(":READ:POSITION? 1;SYSTEM?") == "0.0;"
    assert c.query(":READ:POSITION? 1;:QUERY:SYSTEM?") == "0.0;3,1,3"
    c.silent(":INTERLOCK:CLOSE 1;CLOSE 2")
    assert c.query(":INTERLOCK? 1;:INTERLOCK? 2;:INTERLOCK? 3") == "Closed;Closed;Open"
    assert c.query("*ESR?;*STB?") == "8;0"  # bit 3: closing holds where it is (done at once)


def test_all_is_for_commands_never_for_queries(acl):
    _, c = acl
    c.silent(":INTERLOCK:CLOSE ALL")
    assert c.query(":INTERLOCK? 1;:INTERLOCK? 2;:INTERLOCK? 3") == "Closed;Closed;Closed"
    assert c.query(":INTERLOCK? ALL") == ""
    assert c.query("*ESR?") == str(16 | 8)
    assert c.error() == '101,"INTERLOCK? takes one axis number 1..3: ALL is for commands only"'
    c.silent(":DEM:RATE ALL,20;:MODE:RATE ALL")
    time.sleep(0.1)  # ramps of 20 / 500 = 0.04 s
    assert c.query(":READ:RATE? 1;:READ:RATE? 2;:READ:RATE? 3") == "20.0;20.0;20.0"
    assert c.query(":MODE? 1;:MODE? 2;:MODE? 3") == "R;R;R"


def test_unknown_commands_are_ignored(acl):
    server, c = acl
    for message in (":FOO:BAR 1", "*RST", ":DEMAND:SPEED 1,5", ":LIMITS:RATE P,1,5"):
        c.silent(message)
    assert c.query(":FOO?;*IDN?").startswith(";" + IDN)  # an unknown query: empty slot
    assert c.query("*ESR?;*STB?") == "0;0"
    assert c.error() == NO_ERROR
    assert server.command_counts["unknown"] == 5


def test_bad_arguments_do_nothing_set_bit_4_and_queue_texts_naming_value_and_limit(acl):
    _, c = acl
    assert c.query(":INTERLOCK:CLOSE ALL;*ESR?") == "8"
    bad = {
        ":DEM:RATE 2,1200": "101,\"axis 2 rate demand 1200 deg/s exceeds the rate limit "
                            "100 deg/s\"",
        ":DEM:POS 5,10": "101,\"DEMAND:POSITION: axis '5' is out of range: expected 1..3 or "
                         "ALL\"",
        ":DEM:POS 1,abc": "101,\"DEMAND:POSITION: position 'abc' is not a number (deg)\"",
        ":DEM:POS 1,nan": "101,\"DEMAND:POSITION: position 'nan' is not a number (deg)\"",
        ":MODE:POS": "101,\"MODE:POSITION takes 1 argument(s) (axis), got 0 (none)\"",
        ":LIMIT:RATE P,1,1500": "101,\"axis 1 Position-mode rate limit 1500 deg/s exceeds the "
                                "absolute rate limit 100 deg/s\"",
        ":LIMIT:ACC R,2,-5": "101,\"axis 2 Rate-mode acceleration limit -5 deg/s^2 must be "
                             "above 0 deg/s^2\"",
        ":MODE 3,Spin": "101,\"MODE: mode 'Spin' is unknown: expected Position, Rate or Off\"",
        ":LIMIT:RATE? O,1": "101,\"LIMIT:RATE?: mode 'O' has no limits: expected P (Position) "
                            "or R (Rate)\"",
    }
    for message in bad:
        if "?" in message:
            assert c.query(message) == "", message  # a refused query: an empty slot
        else:
            c.send(message)
        assert c.query("*ESR?") == "16", message
    for message, text in bad.items():  # oldest first
        assert c.error() == text, message
    assert c.error() == NO_ERROR
    assert c.query(":QUERY:ERROR? 101") == '"Parameter out of range"'
    # nothing was done: limits as they were, axis 2 not spinning in Rate mode
    assert c.query(":LIMIT:RATE? P,1;:LIMIT:ACC? R,2") == "100.0;500.0"
    c.silent(":MODE:RATE 2")
    time.sleep(0.05)
    assert c.query(":READ:RATE? 2;:MODE? 2;:MODE? 3") == "0.0;R;P"


def test_esr_and_stb_are_cleared_by_reading_and_by_cls(acl):
    server, c = acl
    assert c.query("*ESR?;*STB?") == "0;0"
    c.send(":MODE:POS 1")  # interlock open: bit 4, error 201
    assert c.query("*ESR?") == "16"
    assert c.query("*ESR?") == "0"  # read and cleared
    assert c.query("*STB?") == "128"  # bit 7: the error queue holds an entry ...
    assert c.error().startswith("201,")
    assert c.query("*STB?") == "0"  # ... until it is read
    server.trip(2, "encoder cable")
    assert c.query("*STB?") == str(2 | 128)  # bit 1: an axis process fault, latched
    assert c.query("*STB?") == "128"  # bit 1 cleared by the read
    c.send(":DEM:POS 1,abc")
    c.send("*CLS")
    assert c.query("*ESR?;*STB?;:QUERY:ERROR?") == "0;0;" + NO_ERROR
    assert c.query(":INTERLOCK? 2") == "Fault"  # *CLS clears status, not the interlock


def test_mode_and_demand_commands_need_a_closed_interlock(acl):
    _, c = acl
    assert c.query(":INTERLOCK? 1;:MODE? 1;:READ:SVECTOR? 1") == "Open;O;0.0,0.0"
    for message in (":MODE:POS 1", ":DEM:RATE 2,10", ":MODE:RATE ALL", ":MODE 3,R"):
        c.send(message)
        assert c.query("*ESR?") == "16", message
    assert c.error() == ('201,"axis 1 is not servoing (interlock Open): MODE:POSITION refused, '
                         'close it with :INTERLOCK:CLOSE 1"')
    assert c.error().startswith('201,"axis 2 is not servoing (interlock Open): DEMAND:RATE')
    assert c.error().startswith('201,"axis 1 is not servoing')
    assert c.error().startswith('201,"axis 3 is not servoing (interlock Open): MODE refused')
    c.silent(":INTERLOCK:CLOSE 1")
    assert c.query(":INTERLOCK? 1;:MODE? 1") == "Closed;P"
    # ALL is all or nothing: axes 2 and 3 are open, so axis 1's demand is not set either
    c.send(":DEM:RATE ALL,10")
    assert c.query("*ESR?") == str(16 | 8)
    c.silent(":MODE:RATE 1")
    time.sleep(0.05)
    assert c.query(":READ:RATE? 1;:MODE? 1") == "0.0;R"


def test_a_trip_brakes_the_axis_latches_fault_and_reset_clears_it(acl):
    server, c = acl
    c.silent(":INTERLOCK:CLOSE ALL;:DEM:RATE 3,100;:MODE:RATE 3")
    time.sleep(0.25)  # ramp 100 / 500 = 0.2 s
    assert c.query(":READ:RATE? 3") == "100.0"
    c.query("*CLS;*ESR?")
    server.trip(3, "inner drive overtemperature")
    tripped = time.time()
    assert float(c.query(":READ:ACCELERATION? 3")) == pytest.approx(-500.0)  # Rate limit
    assert c.query(":INTERLOCK? 3;:MODE? 3;*STB?") == "Fault;O;130"
    assert c.error() == '202,"axis 3 interlock fault: inner drive overtemperature"'
    c.send(":MODE:RATE 3")
    c.send(":INTERLOCK:CLOSE 3")
    assert c.query("*ESR?") == "16"
    assert c.error() == ('201,"axis 3 is not servoing (interlock Fault: inner drive '
                         'overtemperature): MODE:RATE refused, clear it with :INTERLOCK:RESET, '
                         'then close it with :INTERLOCK:CLOSE 3"')
    assert c.error() == ('202,"axis 3 interlock is latched in Fault (inner drive '
                         'overtemperature): INTERLOCK:CLOSE refused, clear it with '
                         ':INTERLOCK:RESET first"')
    time.sleep(max(0.0, tripped + 0.25 - time.time()))
    first = svector(c.query(":READ:SVECTOR? 3"))
    time.sleep(0.05)
    assert first[1] == 0.0 and svector(c.query(":READ:SVECTOR? 3")) == first  # at rest
    # braking 0.2 s from 100 deg/s covers 10 deg beyond where it was when tripped
    assert c.query(":INTERLOCK? 1;:INTERLOCK? 2;*STB?") == "Closed;Closed;0"
    c.silent(":INTERLOCK:RESET")
    assert c.query(":INTERLOCK? 3;:MODE? 3") == "Open;O"
    c.silent(":INTERLOCK:CLOSE 3")
    assert c.query(":INTERLOCK? 3;:MODE? 3;:READ:SVECTOR? 3") == f"Closed;P;{first[0]!r},0.0"
    server.trip(None, "emergency stop button")  # the system interlock: every axis
    assert c.query("*STB?;:INTERLOCK? 1;:INTERLOCK? 2;:INTERLOCK? 3") == "129;Fault;Fault;Fault"
    assert c.error() == '301,"system interlock fault: emergency stop button"'


# --- motion ---------------------------------------------------------------------------------
def trapezoid(tau: float, distance: float, vmax: float, amax: float) -> float:
    """Hand formula of a rest-to-rest move: position (deg) tau s after it started."""
    ramp = min(vmax / amax, math.sqrt(distance / amax))
    peak = amax * ramp
    cruise = (distance - peak * ramp) / peak
    total = 2 * ramp + cruise
    tau = min(max(tau, 0.0), total)
    if tau < ramp:
        return 0.5 * amax * tau**2
    if tau < ramp + cruise:
        return 0.5 * peak * ramp + peak * (tau - ramp)
    return distance - 0.5 * amax * (total - tau) ** 2


def watch(c: Client, start: str, axis: int, seconds: float) -> tuple[float, float, list]:
    """Send `start` (a command plus a query), then poll `axis` for `seconds`: (a, b, polls)
    with the command's arrival between a and b, each poll (sent, received, position, rate,
    esr) answered by the emulator between sent and received. The last poll is sent after
    `seconds` (on a loaded host one poll can take longer than what is left of them), so it
    reads the state after what ends by then."""
    a = time.time()
    c.query(start)
    b = time.time()
    polls: list = []
    while not polls or polls[-1][0] < a + seconds:
        sent = time.time()
        reply = c.query(f":READ:SVECTOR? {axis};*ESR?")
        received = time.time()
        vector, esr = reply.split(";")
        polls.append((sent, received, *svector(vector), int(esr)))
    return a, b, polls


def test_a_trapezoidal_move_follows_the_hand_computed_profile_and_duration(acl):
    """90 deg at 100 deg/s, 500 deg/s^2: 0.2 s ramps of 10 deg each, 70 deg cruising for
    0.7 s, 1.1 s in all; ESR bit 3 when it is over."""
    _, c = acl
    c.query(":INTERLOCK:CLOSE 1;*ESR?")
    a, b, polls = watch(c, ":DEM:POS 1,90;:MODE:POS 1;*ESR?", 1, 1.4)
    duration = 1.1
    for sent, received, p, v, _ in polls:
        assert trapezoid(sent - b, 90, 100, 500) - 1e-9 <= p
        assert p <= trapezoid(received - a, 90, 100, 500) + 1e-9
        if p < 10.0:  # accelerating at 500 deg/s^2: v^2 = 2 a p
            assert v == pytest.approx(math.sqrt(1000.0 * p), abs=1e-6)
        elif p < 80.0:
            assert v == pytest.approx(100.0, abs=1e-9)
        else:
            assert v == pytest.approx(math.sqrt(1000.0 * (90.0 - p)), abs=1e-6)
    assert any(10.0 < p < 80.0 for *_, p, _, _ in polls)  # saw the cruise
    done = [(sent, received) for sent, received, *_, esr in polls if esr & 8]
    assert len(done) == 1  # reported once (read and clear)
    assert done[0][1] >= a + duration  # not before the hand-computed end
    late = [(sent, p, v) for sent, _, p, v, _ in polls if sent > b + duration]
    assert late and all(p == pytest.approx(90.0, abs=1e-9) and v == 0.0 for _, p, v in late)
    assert done[0][0] <= late[0][0]  # reported by the first poll after the end at the latest


def test_a_short_move_is_a_triangle(acl):
    """10 deg at 500 deg/s^2 never reaches 100 deg/s: peak sqrt(10 * 500) = 70.7 deg/s,
    2 sqrt(10 / 500) = 0.283 s."""
    _, c = acl
    c.query(":INTERLOCK:CLOSE 2;*ESR?")
    a, b, polls = watch(c, ":DEM:POS 2,10;:MODE:POS 2;*ESR?", 2, 0.5)
    assert max(v for *_, v, _ in polls) <= math.sqrt(5000.0) + 1e-9
    assert max(v for *_, v, _ in polls) > 60.0
    done = [received for _, received, *_, esr in polls if esr & 8]
    assert len(done) == 1 and done[0] >= a + 2 * math.sqrt(10 / 500)
    assert polls[-1][2] == pytest.approx(10.0, abs=1e-9)


def poll_positions(c: Client, seconds: float) -> list[float]:
    end, seen = time.monotonic() + seconds, []
    while time.monotonic() < end:
        seen.append(float(c.query(":READ:POSITION? 1")))
    return seen


def test_positions_are_in_0_360_across_a_wrap(acl):
    _, c = acl
    c.silent(":INTERLOCK:CLOSE 1;:DEM:POS 1,350;:MODE:POS 1")  # least path: -10 deg via 0
    seen = poll_positions(c, 0.4)  # 2 sqrt(10 / 500) = 0.28 s
    assert all(0.0 <= p < 360.0 for p in seen)
    assert all(p == 0.0 or p > 350.0 - 1e-9 for p in seen), "went the long way round"
    assert sum(350.0 < p < 359.9 for p in seen) >= 3 and seen[-1] == pytest.approx(350.0)
    c.silent(":DEM:POS 1,10")  # +20 deg forward across 0 again
    seen = poll_positions(c, 0.5)  # 2 sqrt(20 / 500) = 0.4 s
    assert all(0.0 <= p < 360.0 for p in seen)
    assert all(p >= 350.0 - 1e-9 or p <= 10.0 + 1e-9 for p in seen)
    assert any(0.0 < p < 9.9 for p in seen) and seen[-1] == pytest.approx(10.0)


def test_a_spin_ramps_to_its_rate_and_mode_off_brakes_it(acl):
    """-80 deg/s at 500 deg/s^2: 0.16 s of ramp (6.4 deg), then -80 deg/s, positions
    wrapping to [0, 360) below 0."""
    _, c = acl
    c.query(":INTERLOCK:CLOSE 2;*ESR?")
    c.query("*ESR?")
    a, b, polls = watch(c, ":DEM:RATE 2,-80;:MODE:RATE 2;*ESR?", 2, 0.6)
    for sent, received, p, v, _ in polls:
        assert 0.0 <= p < 360.0
        lo, hi = max(sent - b, 0.0), received - a  # the emulator's time since the command
        assert -500.0 * hi - 1e-9 <= v <= max(-500.0 * lo, -80.0) + 1e-9
        expect = [-(0.5 * 500 * tau**2 if tau < 0.16 else 6.4 + 80 * (tau - 0.16))
                  for tau in (lo, hi)]
        assert expect[1] - 1e-9 <= (p - 360.0 if p > 180.0 else p) <= expect[0] + 1e-9
    settled = [(p, v) for sent, _, p, v, _ in polls if sent > b + 0.16]
    assert settled and all(v == -80.0 for _, v in settled)
    done = [received for _, received, *_, esr in polls if esr & 8]
    assert len(done) == 1 and done[0] >= a + 0.16
    assert c.query(":MODE? 2;:READ:ACCELERATION? 2") == "R;0.0"
    c.silent(":MODE:OFF 2")  # controlled stop at the Rate-mode limit: 0.16 s
    accel, mode, interlock = c.query(":READ:ACCELERATION? 2;:MODE? 2;:INTERLOCK? 2").split(";")
    assert float(accel) == pytest.approx(500.0) and (mode, interlock) == ("O", "Closed")
    time.sleep(0.2)
    assert c.query(":READ:RATE? 2;:READ:ACCELERATION? 2") == "0.0;0.0"
    c.silent(":DEM:RATE 2,50;:MODE:RATE 2")
    time.sleep(0.15)
    c.silent(":INTERLOCK:OPEN 2")  # brakes to rest, then unpowered
    interlock, mode, accel = c.query(":INTERLOCK? 2;:MODE? 2;:READ:ACCELERATION? 2").split(";")
    assert (interlock, mode) == ("Open", "O") and float(accel) == pytest.approx(-500.0)
    time.sleep(0.15)
    assert c.query(":READ:RATE? 2") == "0.0"


def test_lowered_limits_shape_the_next_profile(acl):
    """30 deg at 50 deg/s, 250 deg/s^2 (Position mode): 0.2 s ramps of 5 deg, 20 deg of
    cruise in 0.4 s, 0.8 s in all; the Rate-mode and absolute limits stay."""
    _, c = acl
    c.silent(":LIMIT:RATE P,1,50;ACC P,1,250")
    assert c.query(":LIMIT:RATE? P,1;RATE? R,1;ACC? P,1;ABS? 1") == "50.0;100.0;250.0;100.0,500.0"
    c.query(":INTERLOCK:CLOSE 1;*ESR?")
    a, b, polls = watch(c, ":DEM:POS 1,30;:MODE:POS 1;*ESR?", 1, 1.0)
    assert max(v for *_, v, _ in polls) == pytest.approx(50.0, abs=1e-9)
    for sent, received, p, _, _ in polls:
        assert trapezoid(sent - b, 30, 50, 250) - 1e-9 <= p <= trapezoid(received - a, 30, 50,
                                                                          250) + 1e-9
    done = [received for _, received, *_, esr in polls if esr & 8]
    assert len(done) == 1 and done[0] >= a + 0.8
    c.silent(":DEM:RATE 1,60")  # within the Rate-mode limit
    c.silent(":LIMIT:RATE R,1,50;:DEM:RATE 1,60")
    assert c.query("*ESR?") == "16"
    assert c.error() == '101,"axis 1 rate demand 60 deg/s exceeds the rate limit 50 deg/s"'


def test_mode_words_and_another_axis_numbering():
    table = servos()
    with serve(servos=table, mode_reply="word",
               axis_map={"outer": 3, "middle": 2, "inner": 1}) as (_, c):
        c.silent(":INTERLOCK:CLOSE 1;:DEM:POS 1,45;:MODE:POS 1")
        assert c.query(":MODE? 1;:MODE? 3;:QUERY:SYSTEM?") == "Position;Off;3,1,3"
        time.sleep(0.8)  # 45 deg: 0.2 s ramps of 10 deg, 25 deg cruise in 0.25 s: 0.65 s
        assert math.degrees(table["inner"].state(time.time())[0]) == pytest.approx(45.0)
        assert table["outer"].state(time.time())[0] == 0.0
        c.silent(":INTERLOCK:CLOSE 3;:DEM:RATE 3,30;:MODE:RATE 3")
        assert c.query(":MODE? 3") == "Rate"
        assert table["outer"].mode == "rate" and table["outer"].target == math.radians(30.0)


def test_reads_are_the_resolver_view_of_the_imperfection_models():
    """A constant resolver offset of -180" on the inner axis (order 0, phase 90 deg): at
    rest at 0 it reads 360 - 0.05 = 359.95 deg; the other axes read true."""
    table = servos()
    offset = AxisImperfections(resolver=ResolverError((0,), (-180.0 * ARCSEC,),
                                                      (math.pi / 2,)))
    measure = resolver_view(table, Imperfections(inner=offset), 400.0)
    with serve(servos=table, measure=measure) as (_, c):
        inner, outer = c.query(":READ:POSITION? 3;:READ:POSITION? 1").split(";")
        assert float(inner) == pytest.approx(359.95, abs=1e-9) and outer == "0.0"


# --- the server -----------------------------------------------------------------------------
def test_listens_on_127_0_0_1_only():
    controller = AclController(servos())
    for host in ("0.0.0.0", "localhost", "::1", "192.168.53.1"):
        with pytest.raises(ValueError, match=r"listens on 127.0.0.1 only"):
            AclServer(controller, host=host, port=0)
    with serve() as (server, c):
        assert c.sock.getpeername() == ("127.0.0.1", server.port)
        others = {info[4][0] for info in socket.getaddrinfo(socket.gethostname(), None,
                                                             socket.AF_INET)}
        for address in others - {a for a in others if a.startswith("127.")}:
            with pytest.raises(OSError):
                socket.create_connection((address, server.port), timeout=1.0).close()


def test_a_busy_port_is_one_clear_error():
    with serve() as (server, _):
        busy = AclServer(AclController(servos()), port=server.port)
        with pytest.raises(OSError, match=rf"cannot listen on 127.0.0.1:{server.port}: "
                                          r"Address already in use"):
            busy.start()
        assert busy.port is None


def test_freeze_holds_replies_but_commands_act_on_arrival(acl):
    server, c = acl
    c.silent(":INTERLOCK:CLOSE 1")
    server.freeze(0.5)
    start = time.monotonic()
    c.send(":DEM:RATE 1,100;:MODE:RATE 1;:READ:RATE? 1")
    c.send("*ESR?")
    assert c.line() == "0.0"  # the rate when the message arrived
    assert time.monotonic() - start >= 0.5
    assert c.line() == "8"  # in order; the 0.2 s ramp ended during the freeze
    assert c.query(":READ:RATE? 1") == "100.0"  # it ramped from arrival, not from the reply
    start = time.monotonic()
    c.query("*IDN?")
    assert time.monotonic() - start < slowness.scaled(0.2)  # thawed


def test_a_slow_controller_answers_late_without_queueing_the_delays():
    with serve(reply_delay_s=0.3) as (_, c):
        start = time.monotonic()
        for _ in range(3):
            c.send("*IDN?")
        replies = [c.line() for _ in range(3)]
        elapsed = time.monotonic() - start
        assert all(r.startswith(IDN) for r in replies)
        # each 0.3 s after its own arrival, not 0.9 s in all (queued: at least 0.9 s)
        assert 0.3 <= elapsed < min(0.3 + slowness.scaled(0.5), 0.9)


def test_several_clients_share_one_controller(acl):
    server, c = acl
    other = Client(server.port)
    try:
        c.silent(":INTERLOCK:CLOSE 2")
        assert other.query(":INTERLOCK? 2") == "Closed"
        results: list[str] = []

        def ask(axis: int) -> None:
            client = Client(server.port)
            results.append(client.query(f":LIMIT:ABSOLUTE? {axis}"))
            client.close()

        threads = [threading.Thread(target=ask, args=(k,)) for k in (1, 2, 3)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(5.0)
        assert results == ["100.0,500.0"] * 3
    finally:
        other.close()


def test_stop_closes_every_connection_and_the_port():
    with serve() as (server, c):
        port = server.port
        c.send("*IDN?")
        assert c.line().startswith(IDN)
        server.freeze(10.0)
        c.send("*IDN?")  # a reply held at the stop: dropped, not left pending
        start = time.monotonic()
        server.stop()
        assert time.monotonic() - start < slowness.scaled(1.0) and server.port is None
        assert c.sock.recv(100) == b""  # closed by the emulator
        with pytest.raises(ConnectionRefusedError):
            socket.create_connection(("127.0.0.1", port), timeout=1.0)


def test_command_counts_by_long_header():
    with serve() as (server, c):
        c.send("*IDN?")
        c.send(":DEMAND:POSITION 1,1;POSITION 2,2;:d:p 3,3")  # counted though refused
        c.send("")  # an empty line is no message
        c.send(":READ:SVECTOR? 1;:read:sv? 2")
        c.send(":FOO 1")
        c.send(":QUERY:ERROR?")
        for _ in range(3):
            c.line()
        assert server.command_counts == {"messages": 5, "*IDN?": 1, "DEMAND:POSITION": 3,
                                         "READ:SVECTOR?": 2, "unknown": 1, "QUERY:ERROR?": 1}


# --- labtwin acutrol-emulator ---------------------------------------------------------------
def read_line(proc: subprocess.Popen, timeout: float = 10.0) -> str:
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, "no output from labtwin acutrol-emulator"
    return proc.stdout.readline()


def test_the_standalone_emulator_serves_a_scenarios_table_until_sigint(tmp_path):
    scenario = tmp_path / "table.yaml"
    scenario.write_text(
        "/**:\n  ros__parameters:\n    use_sim_time: false\n"
        "turntable_node:\n  ros__parameters:\n    max_rate_deg_s: [123.0, 200.0, 300.0]\n"
        "    acl_server: {enabled: true, mode_reply: word}\n")
    proc = subprocess.Popen(
        [sys.executable, "-m", "labtwin_cli.cli", "acutrol-emulator", str(scenario), "--port",
         "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        match = re.fullmatch(r"ACL_SERVER listening on 127\.0\.0\.1:(\d+)\n", read_line(proc))
        assert match
        c = Client(int(match.group(1)))
        assert c.query("*IDN?").startswith(IDN)
        assert c.query(":LIMIT:ABSOLUTE? 1;:MODE? 2") == "123.0,500.0;Off"  # the scenario's
        c.close()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=5.0) == 0
        stats = read_line(proc)
        assert stats.startswith("ACL_STATS ")
        assert json.loads(stats[len("ACL_STATS "):]) == {
            "*IDN?": 1, "LIMIT:ABSOLUTE?": 1, "MODE?": 1, "messages": 2}
        assert proc.stderr.read() == ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()


def test_the_standalone_emulator_refuses_a_bad_scenario_or_a_busy_port(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("turntable_node:\n  ros__parameters:\n    max_rate_deg_s: [1.0, 2.0]\n")
    assert labtwin(["acutrol-emulator", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err == ("labtwin acutrol-emulator: turntable_node.max_rate_deg_s has 2 values: "
                   "expected float[] of length 3 in [0, 100000]\n")
    assert labtwin(["acutrol-emulator", str(SCENARIOS / "missing.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        assert labtwin(["acutrol-emulator", str(SCENARIOS / "ideal.yaml"), "--port",
                        str(port)]) == 2
    err = capsys.readouterr().err
    assert err == (f"labtwin acutrol-emulator: cannot listen on 127.0.0.1:{port}: Address "
                   "already in use (another server holds it)\n")
