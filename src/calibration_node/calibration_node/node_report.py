"""calibration_node's /diagnostics report: phase and pose, per stream what its stamps say
(rate, lost, gaps, duplicates, late) and its QoS, DDS's incompatible-QoS reports, the
lockstep credit and the table commands sent."""

from __future__ import annotations

from typing import TYPE_CHECKING

from labtwin import ros_common as rc
from labtwin.diagnostics import ERROR, OK, WARN, Report

if TYPE_CHECKING:
    from calibration_node.node import CalibrationNode


def node_report(node: CalibrationNode) -> Report:
    """The node's report now (labtwin.diagnostics.Diagnostics calls it once a second)."""
    step = node.seq.step
    values = {"phase": node.phase, "step": f"{node.seq.step_index + 1}/{len(node.steps)}",
              "pose": step.label, "lockstep": node.lockstep}
    if node.lockstep:
        values.update(credit=node.credit, processed=max(0, node.processed()),
                      hold=node.hold if node.phase == "window" else None)
    trouble = 0
    for topic, stream in node.seq.streams.items():
        stats = stream.stats
        qos = node.stream_qos.get(topic)
        values.update({f"{topic} stamp_rate_hz": stats.rate_hz(),
                       f"{topic} lost_samples": stats.lost, f"{topic} gaps": stats.gaps,
                       f"{topic} duplicates": stats.duplicates, f"{topic} late": stats.late,
                       f"{topic} qos": rc.qos_text(qos) if qos else "not subscribed yet"})
        trouble += stats.lost + stats.gaps
    values["qos_mismatches"] = dict(node.qos_events) or "none"
    values["table_requests"] = dict(node.table_requests)
    if node.failed:
        return Report(ERROR, f"failed: {node.failure}", values, dict(node.arrived))
    level = WARN if trouble or node.qos_events else OK
    return Report(level, f"step {values['step']} '{step.label}': {node.phase}", values,
                  dict(node.arrived))
