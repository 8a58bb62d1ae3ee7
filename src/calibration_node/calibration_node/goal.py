"""A /calibration/run goal as calibration_node parameters, and what the action's result says
of a finished run (pure, no rclpy; the glue: run_action).

A goal names its schedule as a built-in name, as a schedule file's YAML content (written to
`GOAL_SCHEDULE_FILE` beside the results, so `run.schedule` names a file that the offline
replay can read again), or '' for the node's own; each option that is not 0 replaces the
node's parameter of the same name (`GOAL_OPTIONS`, checked against its schema range)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from calibration_node.schema import SCHEMA
from labtwin.estimation import SENSORS
from labtwin.params import ParameterError, check_value, did_you_mean
from labtwin.schedule import BUILTIN_SCHEDULES

GOAL_OPTIONS = ("rate_deg_s", "rate_turns", "static_window_s", "settle_hold_s",
                "settle_timeout_s")
GOAL_SCHEDULE_FILE = "goal_schedule.yaml"
# results.yaml run.status -> the action result's status (a failed run writes no results)
RESULT_STATUS = {"ok": "complete", "partial": "partial", "cancelled": "cancelled"}


def goal_parameters(p: Mapping, schedule: str, options: Mapping[str, float],
                    schedule_dir: Path) -> dict:
    """The parameters of a goal's run: the node's `p` with the goal's schedule and each
    option of GOAL_OPTIONS that is not 0. ParameterError (one line) for an option out of
    its range or a word that is no built-in schedule; a schedule's content is checked when
    the run is set up (plan.checked_steps: ScheduleError names the step and key)."""
    out = dict(p)
    for name in GOAL_OPTIONS:
        if options[name]:
            out[name] = check_value("goal", name, SCHEMA[name], options[name])
    text = schedule.strip()
    if text in BUILTIN_SCHEDULES:
        out.update(schedule=text, schedule_file="")
    elif text and ":" not in text:  # one word: meant as a name
        hint = did_you_mean(text, BUILTIN_SCHEDULES)
        raise ParameterError(f"goal schedule {text!r}: expected a built-in schedule (one of "
                             f"{', '.join(BUILTIN_SCHEDULES)}){hint} or a schedule file's "
                             "content ('steps: ...')")
    elif text:
        schedule_dir.mkdir(parents=True, exist_ok=True)
        path = schedule_dir / GOAL_SCHEDULE_FILE
        path.write_text(schedule if schedule.endswith("\n") else schedule + "\n")
        out["schedule_file"] = str(path)
    return out


def goal_options(goal: object) -> dict[str, float]:
    """The options of a RunCalibration goal message by name (GOAL_OPTIONS)."""
    return {name: getattr(goal, name) for name in GOAL_OPTIONS}


def result_figures(doc: Mapping) -> dict[str, float]:
    """The result's main figures of a results document: per sensor the largest |bias| and
    the largest 1-sigma of its bias (NaN for a sensor not estimated)."""
    out = {}
    for sensor in SENSORS:
        bias = doc.get(sensor, {}).get("bias")
        sigma = doc.get("sigma", {}).get(sensor, {}).get("bias")
        out[f"{sensor}_bias_max_abs"] = max(abs(b) for b in bias) if bias else math.nan
        out[f"{sensor}_bias_sigma_max"] = max(sigma) if sigma else math.nan
    return out
