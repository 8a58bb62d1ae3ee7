"""The twin's lockstep rule (sim time only: the one place that knows the twin's sample rate).

In the twin the calibration node holds the clock's flow credit at a sample index computed
from a window's planned end (`lockstep_hold`), so every table command acts at a sample that
does not depend on machine speed; the offline replay of the twin's bag uses the same rule
(`lockstep_extend`) and reproduces the online windows. The sequencer never knows the rate.
"""

from __future__ import annotations

import math

from calibration_node.sequencer import Event
from labtwin.schedule import Step


def lockstep_slack(step: Step, rate_hz: float) -> int:
    """Samples the clock may run past a window's planned end: the window of a table whose
    rate is off by up to 0.1% still closes inside it."""
    return max(4, math.ceil(step.window_s * rate_hz * 1e-3))


def first_index_at(stamp_ns: float, rate_hz: float) -> int:
    """The twin's first sample index k with k / rate >= stamp (ns)."""
    k = math.ceil(stamp_ns * 1e-9 * rate_hz - 1e-6)
    return k if k * 1e9 / rate_hz >= stamp_ns - 0.5 else k + 1


def lockstep_hold(window: Event, step: Step, rate_hz: float) -> int:
    """The first hold of a window (its 'window' event): the clock produces samples below it
    until the node has the table's answer to the next command, which then acts at the hold."""
    return first_index_at(window.planned_end_ns, rate_hz) + lockstep_slack(step, rate_hz)


def lockstep_extend(step: Step, hold: int, reached: int, rate_hz: float) -> int:
    """The hold moved on by the slack until it lies past sample `reached`: online while a
    window is still open when every sample below the hold is in (calibration_node), and
    offline where the next command acts after a window whose last sample was `reached`
    (calibration_node.offline). One rule, so the replay places the commands where the node
    did."""
    slack = lockstep_slack(step, rate_hz)
    while reached >= hold:
        hold += slack
    return hold
