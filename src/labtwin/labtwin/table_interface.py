"""The /turntable/* contract (pure, no rclpy): the checks every table server makes of a
request before it acts, with one wording (the service names: labtwin.topics SRV_*). The twin's
turntable_node and acutrol_driver (the ACUTROL3000) both call these, so a client (the
calibration node, a bring-up script) reads the same reason from either (docs/topics-and-qos.md).

Every check returns why the request is refused, or None: a server answers success = False
with that reason and changes nothing."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any


def rate_text(rate: float) -> str:
    """'3.49066 rad/s (200 deg/s)'."""
    return f"{rate:.6g} rad/s ({math.degrees(rate):.6g} deg/s)"


def request_axes(axes: Sequence[str], joints: Sequence[str]) -> list[str]:
    """The axes a MoveAxes / StopAxes request names: an empty list means every joint."""
    return list(axes) or list(joints)


def unknown_axis(axis: str, joints: Sequence[str]) -> str | None:
    if axis not in joints:
        return f"unknown axis '{axis}': expected one of {', '.join(joints)}"
    return None


def move_refusal(axes: Sequence[str], positions: Sequence[float], joints: Sequence[str]
                 ) -> str | None:
    """A move of `axes` (request_axes) to `positions` (rad)."""
    if len(axes) != len(positions):
        return f"{len(axes)} axes but {len(positions)} positions"
    if not axes:
        return "move names no axis"
    for axis, target in zip(axes, positions):
        reason = unknown_axis(axis, joints)
        if reason is None and not math.isfinite(target):
            reason = f"position of axis '{axis}' is {target}: expected a finite angle (rad)"
        if reason is not None:
            return reason
    return None


def spin_refusal(axis: str, rate: float, limit: float | None, joints: Sequence[str]
                 ) -> str | None:
    """A spin of `axis` at `rate` (rad/s) on a table whose rate limit there is `limit`
    (rad/s; None: checked once the limit is known)."""
    reason = unknown_axis(axis, joints)
    if reason is None and limit is not None and not (math.isfinite(rate)
                                                     and abs(rate) <= limit):
        reason = (f"rate {rate} rad/s ({math.degrees(rate):.6g} deg/s) of axis '{axis}' "
                  f"exceeds the rate limit {rate_text(limit)}")
    return reason


def stop_refusal(axes: Sequence[str], joints: Sequence[str]) -> str | None:
    """A stop of `axes` (request_axes)."""
    return next((r for r in (unknown_axis(a, joints) for a in axes) if r), None)


def answer(response: Any, reason: str | None, what: str, logger: Any) -> Any:
    """`response` (MoveAxes / SpinAxis / StopAxes) filled: success unless `reason`, which
    goes to the client and, as 'refused <what>: <reason>', to `logger`'s warnings."""
    response.success = reason is None
    response.reason = reason or ""
    if reason:
        logger.warning(f"refused {what}: {reason}")
    return response
