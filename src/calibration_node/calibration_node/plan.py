"""The schedule of calibration_node parameters and its check before anything runs (pure).

`checked_steps(p)`: the built-in `schedule` or the `schedule_file` (schedule.load_schedule),
refused (ScheduleError, a ParameterError: one line) when its poses cannot determine the
unknowns to estimate. The check uses the schedule's design: the mean reference motion of
every pose for the nominal table (commanded positions and rates, the surveyed lab, the
assumed mount), i.e. what estimation.check_design will see in the run up to noise.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from labtwin.estimation import UnderdeterminedError, check_design
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.rotations import rot_zyx
from labtwin.schedule import AXES, Defaults, ScheduleError, Step, builtin, load_schedule
from labtwin.table_axes import check_axes_design

TURN_SAMPLES = 360  # evenly spaced phases of one turn: its mean is the whole-turns mean


def lab_and_mount(p: Mapping) -> tuple[Lab, Mount]:
    """The surveyed lab and the assumed UUT mount of the parameters."""
    lab = Lab(math.radians(p["survey.latitude_deg"]), p["survey.gravity"])
    roll, pitch, yaw = np.radians(p["uut.mount_rpy_deg"])
    return lab, Mount(rot_zyx(yaw, pitch, roll), np.array(p["uut.lever_arm_m"]))


def resolve_schedule_file(p: Mapping, scenario: str | Path | None) -> dict:
    """The parameters with a relative `schedule_file` made absolute: found in the current
    directory (as a node started with the scenario as --params-file finds it), else next
    to the scenario file (a run directory keeps its copy there). Unchanged when it is in
    neither (validate_extra then names the missing file)."""
    out = dict(p)
    name = out.get("schedule_file") or ""
    if name and not Path(name).is_absolute():
        for base in (Path.cwd(), None if scenario is None else Path(scenario).parent):
            if base is not None and (base / name).is_file():
                out["schedule_file"] = str((base / name).resolve())
                break
    return out


def steps_from_params(p: Mapping) -> list[Step]:
    """The built-in `schedule`, or the `schedule_file` when one is given."""
    if p["schedule_file"]:
        return load_schedule(p["schedule_file"], Defaults(p["rate_turns"],
                                                          p["static_window_s"]))
    return builtin(p["schedule"], math.radians(p["rate_deg_s"]), p["rate_turns"],
                   p["static_window_s"])


def pose_joints(step: Step) -> JointMotion:
    """Joint motion of a pose: one whole turn of evenly spaced phases for a rate pose (its
    mean is that of any whole number of turns), the one attitude of a static pose."""
    n = TURN_SAMPLES if step.spin_axis else 1
    position = np.zeros((n, 3))
    velocity = np.zeros((n, 3))
    for axis, angle in step.positions.items():
        position[:, AXES.index(axis)] = angle
    if step.spin_axis:
        i = AXES.index(step.spin_axis)
        position[:, i] = np.arange(n) * (2 * math.pi / n) * math.copysign(1.0, step.spin_rate)
        velocity[:, i] = step.spin_rate
    return JointMotion(position, velocity, np.zeros((n, 3)))


def nominal_mean(step: Step, lab: Lab, mount: Mount) -> tuple[np.ndarray, np.ndarray]:
    """Mean UUT rate and specific force of a pose on the nominal table (rad/s, m/s^2)."""
    omega, force = uut_motion(pose_joints(step), lab, mount)
    return omega.mean(0), force.mean(0)


def check_schedule(steps: list[Step], p: Mapping, source: str) -> None:
    """ScheduleError if the poses leave an unknown of a sensor they calibrate undetermined."""
    lab, mount = lab_and_mount(p)
    means = {kind: [nominal_mean(s, lab, mount) for s in steps if s.kind == kind]
             for kind in ("rate", "static")}
    g_sens = p["estimate_g_sensitivity"]
    if g_sens and not means["rate"]:
        raise ScheduleError(f"{source}: estimate_g_sensitivity = true but the schedule has no "
                            "rate pose: expected rate poses (e.g. the twelve_rate_g schedule)")
    try:
        if means["rate"]:
            omega = np.array([m[0] for m in means["rate"]])
            force = np.array([m[1] for m in means["rate"]]) if g_sens else None
            check_design(omega, force, "gyro")
        if means["static"]:
            check_design(np.array([m[1] for m in means["static"]]), None, "accelerometer")
        if p.get("estimate_table_axes", False):
            rate = [s for s in steps if s.kind == "rate"]
            force = np.array([m[1] for m in means["rate"]]) if g_sens else None
            check_axes_design(np.array([m[0] for m in means["rate"]]).reshape(-1, 3),
                              [pose_joints(s) for s in rate], lab, mount, force)
    except UnderdeterminedError as exc:
        raise ScheduleError(f"{source} is refused before it starts: {exc}") from exc


def checked_steps(p: Mapping) -> list[Step]:
    """steps_from_params, refused when underdetermined (check_schedule)."""
    steps = steps_from_params(p)
    source = (f"schedule file {p['schedule_file']}" if p["schedule_file"]
              else f"schedule '{p['schedule']}'")
    check_schedule(steps, p, source)
    return steps
