"""The pure parts of the /calibration/run action: a goal as calibration_node parameters
(calibration_node.goal), the time left (calibration_node.time_left), the result's figures."""

from __future__ import annotations

import math

import pytest

from calibration_node.goal import GOAL_OPTIONS, goal_parameters, result_figures
from calibration_node.plan import checked_steps
from calibration_node.schema import SCHEMA
from calibration_node.time_left import planned_seconds, seconds_left
from labtwin.params import ParameterError
from labtwin.schedule import builtin

DEFAULTS = {name: param.default for name, param in SCHEMA.items()}
NO_OPTIONS = dict.fromkeys(GOAL_OPTIONS, 0)
FILE = """steps:
  - {label: up, move: {outer: 0, middle: 0, inner: 0}, average: {seconds: 2}}
"""


def test_a_builtin_name_replaces_the_nodes_schedule_and_options_their_parameters(tmp_path):
    p = goal_parameters({**DEFAULTS, "schedule_file": "mine.yaml"}, " six_position ",
                        {**NO_OPTIONS, "static_window_s": 0.5, "rate_turns": 3}, tmp_path)
    assert (p["schedule"], p["schedule_file"]) == ("six_position", "")
    assert (p["static_window_s"], p["rate_turns"]) == (0.5, 3)
    assert p["rate_deg_s"] == DEFAULTS["rate_deg_s"]  # 0: the node's
    assert goal_parameters(DEFAULTS, "", NO_OPTIONS, tmp_path) == DEFAULTS
    assert not list(tmp_path.iterdir())  # nothing written for a name


def test_a_schedule_content_becomes_a_file_the_run_names(tmp_path):
    p = goal_parameters(DEFAULTS, FILE, NO_OPTIONS, tmp_path / "run")
    path = tmp_path / "run" / "goal_schedule.yaml"
    assert p["schedule_file"] == str(path) and path.read_text() == FILE
    with pytest.raises(ParameterError, match="goal_schedule.yaml is refused before it starts"):
        checked_steps(p)  # one static pose determines nothing: refused with the file's name


def test_a_bad_name_or_option_is_one_line(tmp_path):
    with pytest.raises(ParameterError, match=r"goal schedule 'six_positon': expected a "
                       r"built-in schedule .*did you mean 'six_position'"):
        goal_parameters(DEFAULTS, "six_positon", NO_OPTIONS, tmp_path)
    with pytest.raises(ParameterError, match=r"goal.rate_deg_s = 5000.0"):
        goal_parameters(DEFAULTS, "", {**NO_OPTIONS, "rate_deg_s": 5000.0}, tmp_path)


def test_the_time_left_counts_down_and_scales_with_the_part_done():
    steps = builtin("six_rate_six_position", math.radians(40.0), 10, 10.0)
    plan = planned_seconds(steps, 0.5)
    assert [window for _, window in plan] == pytest.approx([90.0] * 6 + [10.0] * 6)
    total = sum(reach + window for reach, window in plan)
    assert seconds_left(plan, 0, "command", 0.0) == pytest.approx(total)
    done = sum(reach + window for reach, window in plan[:6])
    # half the planned speed so far: twice the planned time left
    assert seconds_left(plan, 6, "settle", 2 * done) == pytest.approx(2 * (total - done))
    assert seconds_left(plan, 6, "window", 2 * done) < seconds_left(plan, 6, "settle", 2 * done)
    assert seconds_left(plan, 11, "stopping", 100.0) == 0.0


def test_the_figures_are_the_largest_bias_and_sigma_or_nan():
    doc = {"accel": {"bias": [1e-3, -4e-3, 2e-3]},
           "sigma": {"accel": {"bias": [1e-6, 3e-6, 2e-6]}}}
    figures = result_figures(doc)
    assert (figures["accel_bias_max_abs"], figures["accel_bias_sigma_max"]) == (4e-3, 3e-6)
    assert math.isnan(figures["gyro_bias_max_abs"]) and math.isnan(figures["gyro_bias_sigma_max"])
