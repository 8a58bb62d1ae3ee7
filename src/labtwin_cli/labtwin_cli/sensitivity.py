"""Schedule check (issue 7): the linearised influence of each table and levelling error on
each estimated parameter, for a schedule, through the pure cores (no graph, no noise).

For one small error d at a time (1 arcsec), every pose of the schedule is simulated: the true
UUT motion from eq (3)/(4) with that error (labtwin.kinematics; labtwin.axis_errors' Gimbals
for the axes' non-orthogonality and wobble, labtwin.lab_motion's Lab.base_misalignment for
levelling and north), an ideal sensor (measured = true), and the reference motion from the same
joint angles with the ideal table and lab, as the calibration node computes it. The
least-squares estimate from those pose means is the influence of d; divided by d it is the
sensitivity. A rate pose averages one whole turn (whole turns give the same mean), a static
pose its one attitude (calibration_node.plan.pose_joints, as the design check of a schedule
uses them).

With `table_axes` the estimate is labtwin.table_axes.estimate_with_axes (the three
non-orthogonality angles fitted with the gyro's errors, calibration_node.estimate_table_axes):
each error's result then has a `table` block, the change of the estimated angles.
"""

from __future__ import annotations

import math

from calibration_node.plan import pose_joints
from labtwin.axis_errors import AxisErrors, Gimbals, Wobble
from labtwin.estimation import estimate_triad
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import Lab, Mount
from labtwin.schedule import Step
from labtwin.table_axes import estimate_with_axes
from labtwin.units import ARCSEC

DELTA = 1.0 * ARCSEC  # the size of each error: small enough for the linear regime


def _errors(delta: float) -> dict[str, tuple[Gimbals | None, tuple[float, float, float]]]:
    """error name -> (gimbals, base misalignment) with that one error of size delta."""
    none = (0.0, 0.0, 0.0)
    coning = AxisErrors(wobble=Wobble.coning(delta))
    return {
        "non_orthogonality outer-middle": (Gimbals.pairwise(outer_middle=delta), none),
        "non_orthogonality middle-inner": (Gimbals.pairwise(middle_inner=delta), none),
        "non_orthogonality inner-outer": (Gimbals.pairwise(inner_outer=delta), none),
        "wobble outer": (Gimbals(outer=coning), none),
        "wobble middle": (Gimbals(middle=coning), none),
        "wobble inner": (Gimbals(inner=coning), none),
        "levelling about east": (None, (delta, 0.0, 0.0)),
        "levelling about north": (None, (0.0, delta, 0.0)),
        "north alignment": (None, (0.0, 0.0, delta)),
    }


def _calibrate(steps: list[Step], lab: Lab, true_lab: Lab, gimbals: Gimbals | None,
               table_axes: bool = False) -> dict:
    mount = Mount()
    means = {"rate": ([], []), "static": ([], [])}
    joints_of = {"rate": [], "static": []}
    for step in steps:
        joints = pose_joints(step)
        pick = 0 if step.kind == "rate" else 1
        true = uut_motion(joints, true_lab, mount, gimbals=gimbals)[pick].mean(0)
        ref = uut_motion(joints, lab, mount)[pick].mean(0)
        means[step.kind][0].append(true)
        means[step.kind][1].append(ref)
        joints_of[step.kind].append(joints)
    if table_axes:
        return _calibrate_with_axes(means, joints_of, lab, mount)
    out = {}
    for sensor, kind in (("gyro", "rate"), ("accel", "static")):
        if means[kind][0]:
            est = estimate_triad(*means[kind], sensor)
            out[sensor] = {"bias": est.bias, "scale_factor": est.scale_factor,
                           "misalignment": est.misalignment}
    return out


def _calibrate_with_axes(means: dict, joints_of: dict, lab: Lab, mount: Mount) -> dict:
    """The estimate of table_axes.estimate_with_axes, as _calibrate's blocks + `table`."""
    static = means["static"]
    est = estimate_with_axes(*means["rate"], joints_of["rate"], lab, mount,
                             static[0] if static[0] else None, static[1] if static[1] else None,
                             joints_of["static"])
    out = {"table": {"non_orthogonality": est.non_orthogonality}}
    for sensor, triad in (("gyro", est.gyro), ("accel", est.accel)):
        if triad is not None:
            out[sensor] = {"bias": triad.bias, "scale_factor": triad.scale_factor,
                           "misalignment": triad.misalignment}
    return out


def sensitivity(steps: list[Step], latitude: float = math.radians(48.26675),
                gravity: float = 9.80745, delta: float = DELTA, table_axes: bool = False
                ) -> dict[str, dict]:
    """error -> sensor -> block -> d(estimate)/d(error) (SI per rad), the ideal-lab estimate
    subtracted (it is zero to rounding); with `table_axes` also error -> 'table' ->
    'non_orthogonality' (3, rad per rad, Gimbals.pairwise order)."""
    lab = Lab(latitude, gravity)
    ideal = _calibrate(steps, lab, lab, None, table_axes)
    out = {}
    for name, (gimbals, base) in _errors(delta).items():
        true_lab = Lab(latitude, gravity, base_misalignment=base)
        est = _calibrate(steps, lab, true_lab, gimbals, table_axes)
        out[name] = {sensor: {b: (est[sensor][b] - ideal[sensor][b]) / delta
                              for b in est[sensor]} for sensor in est}
    return out
