"""results.yaml's `run` block of a finished calibration (pure), online and offline alike:
durations from the run's first stamp, the streams as labtwin.streams judged them (rates,
jitter, losses) and the IMU clock's drift (docs/results.md)."""

from __future__ import annotations

from collections.abc import Mapping

from calibration_node.sequencer import Sequencer
from labtwin import results_schema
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
