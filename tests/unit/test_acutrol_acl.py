"""acutrol_driver.acl: the strings the driver sends and the parsing of every reply, against
hand-written expectations (the dialect of docs/acl-dialect.md, the reference's syntax)."""

from __future__ import annotations

import math

import pytest

from acutrol_driver import acl
from acutrol_driver.acl import ProtocolError


def test_commands_chain_one_subsystem_and_restart_at_the_root():
    assert acl.interlock_close([1, 2, 3]) == ":INTERLOCK:CLOSE 1;CLOSE 2;CLOSE 3"
    assert acl.interlock_open([2]) == ":INTERLOCK:OPEN 2"
    assert acl.mode_off([3, 1]) == ":MODE:OFF 3;OFF 1"
    # demands first, then the mode: one message, one controller frame
    assert acl.move({1: 10.5, 3: 359.25}) == (
        ":DEMAND:POSITION 1,10.5;POSITION 3,359.25;:MODE:POSITION 1;POSITION 3")
    assert acl.spin(2, -12.5) == ":DEMAND:RATE 2,-12.5;:MODE:RATE 2"
    assert acl.fmt(-0.0) == "0" and acl.fmt(1e-13) == "1e-13" and acl.fmt(1 / 3) == "0.333333333333"
    with pytest.raises(ValueError, match="at least one axis"):
        acl.mode_off([])


def test_queries_and_the_combined_poll():
    assert acl.IDENTIFY == "*IDN?" and acl.SYSTEM == ":QUERY:SYSTEM?"
    assert acl.STATUS == "*ESR?;*STB?" and acl.NEXT_ERROR == ":QUERY:ERROR?"
    assert acl.INTERLOCK_RESET == ":INTERLOCK:RESET"
    assert acl.interlock_query([1, 2]) == ":INTERLOCK? 1;:INTERLOCK? 2"
    assert acl.mode_query([1, 2, 3]) == ":MODE? 1;:MODE? 2;:MODE? 3"
    # all three axes' positions and rates in ONE message
    assert acl.poll([1, 2, 3]) == ":READ:SVECTOR? 1;:READ:SVECTOR? 2;:READ:SVECTOR? 3"
    assert acl.state_query([2, 1]) == (":READ:SVECTOR? 2;:READ:SVECTOR? 1;:MODE? 2;:MODE? 1;"
                                       ":INTERLOCK? 2;:INTERLOCK? 1")
    assert acl.state_query([3], modes=False) == ":READ:SVECTOR? 3;:INTERLOCK? 3"
    assert acl.state_query([3], interlocks=False) == ":READ:SVECTOR? 3;:MODE? 3"
    assert acl.limits_query([3]) == (":LIMIT:RATE? P,3;:LIMIT:RATE? R,3;:LIMIT:ACCELERATION? "
                                     "P,3;:LIMIT:ACCELERATION? R,3;:LIMIT:ABSOLUTE? 3")


def test_positions_wrap_to_minus_pi_pi_at_the_180_360_boundary():
    cases = {0.0: 0.0, 90.0: math.pi / 2, 180.0: math.pi, 180.5: math.radians(180.5) - 2 * math.pi,
             270.0: -math.pi / 2, 359.999: math.radians(-0.001), 360.0: 0.0, -180.0: math.pi,
             -90.0: -math.pi / 2, 720.0 + 45.0: math.pi / 4}
    for deg, rad in cases.items():
        assert acl.position_rad(deg) == pytest.approx(rad, abs=1e-12), deg
        assert -math.pi < acl.position_rad(deg) <= math.pi
    assert acl.position_rad(180.0) == math.pi  # the boundary itself stays +pi
    assert acl.position_rad(-1e-20) == 0.0
    assert acl.demand_deg(-math.pi / 2) == pytest.approx(270.0)
    assert acl.demand_deg(math.radians(370.0)) == pytest.approx(10.0)
    assert acl.demand_deg(-1e-20) == 0.0  # never 360


def test_poll_and_state_replies():
    got = acl.parse_poll("0.0,10.0;270.0,-5.5;180.0,0.0\r\n", 3)
    flat = [v for pair in got for v in pair]
    assert flat == pytest.approx([0.0, math.radians(10.0), -math.pi / 2, math.radians(-5.5),
                                  math.pi, 0.0])
    vectors, modes, interlocks = acl.parse_state("90,0;0,1;45,0;P;Rate;off;Closed;Fault;Open", 3)
    assert modes == ["position", "rate", "off"] and interlocks == ["closed", "fault", "open"]
    assert vectors[0] == pytest.approx((math.pi / 2, 0.0))
    assert acl.parse_state("90,0;Open", 1, modes=False) == ([(math.pi / 2, 0.0)], None, ["open"])
    assert acl.parse_state("90,0;R", 1, interlocks=False) == ([(math.pi / 2, 0.0)], ["rate"], None)
    with pytest.raises(ProtocolError, match=r"expected 9 reply value\(s\), got 6"):
        acl.parse_state("90,0;0,1;45,0;P;Rate;off", 3)
    with pytest.raises(ProtocolError, match=r"expected 3 reply value\(s\), got 2"):
        acl.parse_poll("0,0;0,0", 3)
    with pytest.raises(ProtocolError, match="expected 'position,rate'"):
        acl.parse_poll("0;0,0;0,0", 3)
    with pytest.raises(ProtocolError, match="'abc' is not a number"):
        acl.parse_poll("abc,0;0,0;0,0", 3)
    with pytest.raises(ProtocolError, match="not a finite number"):
        acl.parse_poll("nan,0;0,0;0,0", 3)


def test_modes_accept_letters_and_words():
    for text, mode in {"P": "position", "p": "position", "Position": "position",
                       "POSITION": "position", "R": "rate", "Rate": "rate", " O ": "off",
                       "Off": "off"}.items():
        assert acl.parse_mode(text) == mode
    assert acl.parse_modes("P;R;Off", 3) == ["position", "rate", "off"]
    with pytest.raises(ProtocolError, match="unknown mode 'S'"):
        acl.parse_mode("S")
    with pytest.raises(ProtocolError, match="unknown mode ''"):
        acl.parse_mode("")  # an unknown query's empty slot


def test_status_registers_decode_to_their_meaning():
    assert acl.parse_status("16;130") == (16, 130)
    assert not acl.is_error(8, 0)  # profiles complete: not an error
    assert acl.is_error(16, 0) and acl.is_error(32, 0)  # parameter out of range, bad message
    assert acl.is_error(0, 2) and acl.is_error(0, 1) and acl.is_error(0, 128)
    assert not acl.is_error(1 | 2 | 4 | 64 | 128, 4 | 8 | 16 | 32 | 64)  # bits without meaning
    assert acl.bit_names(48, acl.ESR_ERRORS) == ["parameter out of range",
                                                 "bad device dependent message"]
    assert acl.status_text(24, 130) == ("ESR 24 (parameter out of range, profiles complete), "
                                        "STB 130 (axis process fault, error message queue not "
                                        "empty)")
    assert acl.status_text(0, 0) == "ESR 0, STB 0"
    with pytest.raises(ProtocolError, match="'x' is not a number"):
        acl.parse_status("x;0")


def test_errors_identity_system_interlocks_and_limits():
    assert acl.parse_error('0,"No error"') == (0, "No error")
    assert acl.parse_error('101,"axis 2 rate demand 1200 deg/s exceeds the rate limit 1000 '
                           'deg/s"\n') == (101, "axis 2 rate demand 1200 deg/s exceeds the "
                                                "rate limit 1000 deg/s")
    assert acl.parse_error('202,"axis 1: a, b"') == (202, "axis 1: a, b")
    with pytest.raises(ProtocolError):
        acl.parse_error("garbage")
    idn = "ACUTRONIC,ACUTROL3000 labtwin emulator,0,0.1.0"
    assert acl.parse_identity(idn + "\n") == idn
    assert acl.parse_identity("Acutronic,Acutrol3000,123,4.5")
    with pytest.raises(ProtocolError, match="not an ACUTROL controller"):
        acl.parse_identity("KEYSIGHT,34461A,0,1")
    assert acl.parse_system("3,1,3") == (3, 1, 3)
    with pytest.raises(ProtocolError, match="not an integer"):
        acl.parse_system("3,1.5,3")
    assert acl.parse_interlocks("Closed;Open;Fault", 3) == ["closed", "open", "fault"]
    with pytest.raises(ProtocolError, match="unknown state 'shut'"):
        acl.parse_interlocks("Closed;shut;Open", 3)
    limits = acl.parse_limits("100;200;50;60;1000,500;1;2;3;4;5,6", [1, 3])
    assert limits[1] == acl.AxisLimits(*(math.radians(v) for v in (100, 200, 50, 60, 1000, 500)))
    assert limits[3].rate_rate == pytest.approx(math.radians(2.0))
    with pytest.raises(ProtocolError, match="ABSOLUTE"):
        acl.parse_limits("1;2;3;4;5", [1])
