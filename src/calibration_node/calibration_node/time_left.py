"""The time a /calibration/run goal has left (pure): the schedule's planned durations, scaled
by how long the part already done took on the wall clock (which also absorbs the twin's
real-time factor and the real table's own speed, which this node does not know).

Per step the plan is (reach, window): reaching and settling at the pose (the largest axis
move at ASSUMED_SLEW_DEG_S, the spin-up at ASSUMED_ACCEL_DEG_S2, the settle hold), then its
averaging window (whole turns at the step's rate, or a static window)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from labtwin.angles import wrap_angle
from labtwin.schedule import Step

ASSUMED_SLEW_DEG_S = 100.0  # a move's mean speed, until the steps done tell better
ASSUMED_ACCEL_DEG_S2 = 500.0
UNKNOWN_OFFSET = math.pi / 2  # the mean distance to a pose from where a spin left the axis

Plan = list[tuple[float, float]]


def planned_seconds(steps: Sequence[Step], hold_s: float) -> Plan:
    """(reach, window) per step (s; module docstring); `hold_s`: the node's settle hold
    where a step does not set its own."""
    previous: dict[str, float | None] = {}
    plan = []
    for step in steps:
        offsets = [UNKNOWN_OFFSET if previous.get(axis, 0.0) is None
                   else abs(float(wrap_angle(angle - previous.get(axis, 0.0))))
                   for axis, angle in step.positions.items()]
        hold = step.settle.hold_s if step.settle.hold_s is not None else hold_s
        reach = (math.degrees(max(offsets, default=0.0)) / ASSUMED_SLEW_DEG_S
                 + math.degrees(abs(step.spin_rate)) / ASSUMED_ACCEL_DEG_S2 + hold)
        plan.append((reach, step.window_s))
        previous = {**step.positions, **({step.spin_axis: None} if step.spin_axis else {})}
    return plan


def seconds_left(plan: Plan, step_index: int, phase: str, elapsed_s: float) -> float:
    """Wall seconds left at `phase` of step `step_index` (0-based) after `elapsed_s` wall
    seconds: the planned time left, times elapsed / planned time done (1 before anything
    is done). Nothing left once the run is stopping."""
    if phase == "stopping":
        return 0.0
    done = sum(reach + window for reach, window in plan[:step_index])
    if phase == "window":
        done += plan[step_index][0]
    left = sum(reach + window for reach, window in plan) - done
    return left * (elapsed_s / done if done > 0.0 else 1.0)
