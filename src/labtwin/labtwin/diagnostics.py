"""/diagnostics (diagnostic_msgs/DiagnosticArray), the ROS convention for drivers and
long-running nodes: one DiagnosticStatus per node, once a second of wall time.

A node hands `Diagnostics` a function that returns its `Report` (level, one-line message,
key/values, and cumulative sample counts per stream); the helper adds each count's
wall-time rate and publishes. The timer is steady, so the status keeps coming in sim time
while /clock stands still: a stalled run is exactly when one wants to see who waits for whom.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from labtwin.ros_common import control_qos, steady_timer
from labtwin.topics import DIAGNOSTICS

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
PERIOD_S = 1.0


@dataclass
class Report:
    """What a node says about itself now. `counts`: cumulative samples per stream (topic ->
    count; a per-sample topic's messages, a SampleBatch topic's samples); each becomes
    '<topic> samples' and '<topic> rate_hz' (samples per second of wall time)."""

    level: bytes
    message: str
    values: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)


def text(value: Any) -> str:
    """A KeyValue value: numbers to 6 significant digits, booleans as true/false, lists
    comma-separated, None as ''."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(text(v) for v in value)
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {text(v)}" for k, v in value.items())
    return str(value)


class RateMeter:
    """Rates (Hz) of cumulative counters between two reads, on the monotonic clock; the
    first read counts from the meter's creation."""

    def __init__(self) -> None:
        self.start = time.monotonic()
        self.last: dict[str, tuple[float, int]] = {}

    def __call__(self, counts: Mapping[str, int]) -> dict[str, float]:
        now = time.monotonic()
        rates = {}
        for name, count in counts.items():
            then, before = self.last.get(name, (self.start, 0))
            rates[name] = (count - before) / (now - then) if now > then else 0.0
            self.last[name] = (now, count)
        return rates


class Diagnostics:
    """Publishes `report()` on /diagnostics every `period_s` of wall time as
    '<node name>: <task>' (hardware_id: what the node talks to, '' for the twin)."""

    def __init__(self, node: Node, report: Callable[[], Report], task: str = "status",
                 hardware_id: str = "", period_s: float = PERIOD_S) -> None:
        self.node, self.report = node, report
        self.name = f"{node.get_name()}: {task}"
        self.hardware_id = hardware_id
        self.rates = RateMeter()
        self.publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS, control_qos())
        self.timer = steady_timer(node, period_s, self.publish)

    def status(self) -> DiagnosticStatus:
        try:
            report = self.report()
        except Exception as exc:  # noqa: BLE001 (a diagnostics bug must not stop the node)
            self.node.get_logger().debug(traceback.format_exc())
            report = Report(ERROR, f"diagnostics failed: {type(exc).__name__}: {exc}")
        values = [KeyValue(key=k, value=text(v)) for k, v in report.values.items()]
        for topic, rate in self.rates(report.counts).items():
            values += [KeyValue(key=f"{topic} samples", value=str(report.counts[topic])),
                       KeyValue(key=f"{topic} rate_hz", value=text(rate))]
        return DiagnosticStatus(level=report.level, name=self.name, message=report.message,
                                hardware_id=self.hardware_id, values=values)

    def publish(self) -> None:
        msg = DiagnosticArray(status=[self.status()])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(msg)
