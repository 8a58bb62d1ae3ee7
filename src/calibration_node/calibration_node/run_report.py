"""results.yaml's `run` block of a finished calibration (pure), online and offline alike:
durations from the run's first stamp, the streams as labtwin.streams judged them (rates,
jitter, losses) and the IMU clock's drift (docs/results.md); and the node's whole document
(`online_document`)."""

from __future__ import annotations

from collections.abc import Mapping

from calibration_node import procedure
from calibration_node.sequencer import Sequencer
from labtwin import results_schema
from labtwin.estimation import TriadEstimate, UnderdeterminedError
from labtwin.topics import IMU_DATA, JOINT_STATES


def stream_report(seq: Sequencer) -> dict:
    """`run.streams`: per stream what StreamStats found."""
    return {topic: s.stats.report() for topic, s in seq.streams.items()}


def imu_clock_drift_ppm(seq: Sequencer) -> float | None:
    """The IMU clock's rate relative to the joint-state clock (ppm), where both streams'
    receive times tell it (at wall time and from a bag's log times)."""
    imu = seq.streams[IMU_DATA].stats.clock_drift_ppm()
    js = seq.streams[JOINT_STATES].stats.clock_drift_ppm()
    return None if imu is None or js is None else float(f"{imu - js:.6g}")


def run_block(p: Mapping, seq: Sequencer) -> dict:
    """results.yaml `run` block of a finished calibration (online and offline alike:
    labtwin.results_schema.run_block) from the node's parameters and its sequencer."""
    return results_schema.run_block(
        p["schedule_file"] or p["schedule"], p["sample_rate_hz"], seq.seconds(seq.closed_ns),
        stream_report(seq), imu_clock_drift_ppm(seq), seq.retries_used, seq.refusals,
        p["estimate_g_sensitivity"])


def online_document(p: Mapping, seq: Sequencer, table_requests: Mapping[str, int],
                    cancelled: str = "") -> tuple[dict, dict[str, TriadEstimate], dict | None,
                                                  list[str]]:
    """results.yaml of the node's run: (document, estimates, `table` block, warnings).
    UnderdeterminedError when the poses averaged give no estimate, unless the run was
    `cancelled` (its reason, first of the warnings): then the poses alone."""
    warnings = [cancelled] if cancelled else []
    try:
        estimates, table = procedure.estimate_from_params(seq.poses, warnings, p, seq.steps)
    except UnderdeterminedError as exc:
        if not cancelled:
            raise
        estimates, table = {}, None
        warnings.append(f"no estimate from the poses averaged: {exc}")
    origin = seq.origin_ns or 0
    doc = results_schema.calibration(estimates, seq.poses, origin, table)
    doc["run"] = run_block(p, seq)
    results_schema.identify(doc, p, origin)
    results_schema.online_run(doc["run"], table_requests, warnings,
                              complete=len(seq.poses) == len(seq.steps),
                              cancelled=bool(cancelled))
    return doc, estimates, table, warnings
