"""labtwin.table_interface: the reasons every table server gives for a request it refuses,
written out by hand (the twin and acutrol_driver both answer with these)."""

from __future__ import annotations

import math
from types import SimpleNamespace

from labtwin.table_interface import (
    answer,
    move_refusal,
    request_axes,
    spin_refusal,
    stop_refusal,
)

JOINTS = ("outer", "middle", "inner")


def test_an_empty_axis_list_means_every_joint():
    assert request_axes([], JOINTS) == ["outer", "middle", "inner"]
    assert request_axes(["inner"], JOINTS) == ["inner"]


def test_move_reasons():
    assert move_refusal(["outer", "inner"], [0.0, 1.0], JOINTS) is None
    assert move_refusal(["outer", "inner"], [0.0], JOINTS) == "2 axes but 1 positions"
    assert move_refusal([], [], JOINTS) == "move names no axis"
    assert move_refusal(["roll"], [0.0], JOINTS) == (
        "unknown axis 'roll': expected one of outer, middle, inner")
    assert move_refusal(["middle"], [math.nan], JOINTS) == (
        "position of axis 'middle' is nan: expected a finite angle (rad)")


def test_spin_reasons():
    limit = math.radians(200.0)  # 3.49066 rad/s
    assert spin_refusal("inner", -limit, limit, JOINTS) is None  # the limit itself is allowed
    assert spin_refusal("inner", 4.0, limit, JOINTS) == (
        "rate 4.0 rad/s (229.183 deg/s) of axis 'inner' exceeds the rate limit "
        "3.49066 rad/s (200 deg/s)")
    assert spin_refusal("inner", math.inf, limit, JOINTS).startswith("rate inf rad/s")
    assert spin_refusal("yaw", 0.1, None, JOINTS) == (
        "unknown axis 'yaw': expected one of outer, middle, inner")


def test_stop_reasons():
    assert stop_refusal(["inner", "outer"], JOINTS) is None
    assert stop_refusal(["inner", "yaw"], JOINTS) == (
        "unknown axis 'yaw': expected one of outer, middle, inner")


class Warnings(list):
    """A logger that keeps its warnings."""

    def warning(self, text: str) -> None:
        self.append(text)


def test_an_answer_carries_the_reason_and_logs_a_refusal_only():
    logger = Warnings()
    served = answer(SimpleNamespace(), None, "stop ['inner']", logger)
    assert (served.success, served.reason, logger) == (True, "", [])
    refused = answer(SimpleNamespace(), "move names no axis", "move {}", logger)
    assert (refused.success, refused.reason) == (False, "move names no axis")
    assert logger == ["refused move {}: move names no axis"]
