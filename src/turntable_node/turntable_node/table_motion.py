"""The table's motion as turntable_node steps it, apart from rclpy: the servos' commanded
trajectory, the true and measured joint motion (error models, the acentric UUT's load) and
the UUT's motion by eq (3)/(4) with the part the foundation causes. The node and the
in-process study engine (labtwin_cli.engine) call the same functions."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from labtwin.axis_errors import AxisTilts, Gimbals
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import BaseMotion, JointMotion, Lab, Mount
from turntable_node.imperfections import Imperfections, apply
from turntable_node.servo import AxisServo
from turntable_node.unbalance import Unbalance


def commanded_motion(servos: Iterable[AxisServo], times: np.ndarray) -> JointMotion:
    """The servos' ideal trajectory at `times` (s), columns outer, middle, inner."""
    pva = [servo.evaluate(times) for servo in servos]
    return JointMotion(*(np.stack([axis[i] for axis in pva], -1) for i in range(3)))


def table_joints(servos: Iterable[AxisServo], imperfections: Imperfections,
                 unbalance: Unbalance | None, lab: Lab, times: np.ndarray, first: int
                 ) -> tuple[JointMotion, JointMotion, AxisTilts | None]:
    """(true, measured) joint motion at `times` (s; `first` = index of the first sample) and
    the bearings' tilts under the acentric UUT (None without: issue 17)."""
    servos = list(servos)
    ideal = commanded_motion(servos, times)
    load = (None if unbalance is None
            else unbalance.response(times, lambda t: commanded_motion(servos, t), lab))
    true, measured = apply(times, ideal, imperfections, first, load)
    return true, measured, None if load is None else load.tilts


def uut_motion_parts(true: JointMotion, lab: Lab, mount: Mount, gimbals: Gimbals | None,
                     base: BaseMotion | None, tilts: AxisTilts | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """UUT rate and specific force (eq (3)/(4), true lab, gimbals, base), and the part of
    each due to the foundation's motion (with base minus without; zeros without base)."""
    omega, force = uut_motion(true, lab, mount, base=base, gimbals=gimbals, tilts=tilts)
    if base is None:
        return omega, force, np.zeros_like(omega), np.zeros_like(force)
    still_omega, still_force = uut_motion(true, lab, mount, gimbals=gimbals, tilts=tilts)
    return omega, force, omega - still_omega, force - still_force
