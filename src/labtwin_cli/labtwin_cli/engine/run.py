"""One twin scenario run in this process (the study engine): the calibration node's sequencer
and estimator driven through engine.twin's environment, table and sensor under the node's
lockstep rules, and the results document `labtwin run` writes (results_schema's builders).

When a command acts (docs/topics-and-qos.md, "Time and lockstep"): the calibration node's
credit keeps the clock at most one credit window ahead while a pose settles and, while a
window is open, below its hold (calibration_node.lockstep: the window's planned end + slack,
moved on by the slack while all samples below it are in and the window is still open).
Once the window has closed the node sends the next command, which the table, held at the
hold, applies at its next sample: the hold. The sequencer takes it as acting after the
joint sample before the hold, and the clock goes on to the hold + one credit window. Step
0 acts at sample 0, before any sample exists. The engine produces samples exactly so far
at each point (chunk sizes do not change a result: the environment steps aligned blocks,
the table, the sensor and the sequencer are chunk-invariant), so its estimates are the
graph's to the last bit (tests/graph/test_engine_equal.py, bench/study_engine.py).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration_node.lockstep import lockstep_extend, lockstep_hold
from calibration_node.run_report import online_document
from calibration_node.schema import credit_window_samples
from calibration_node.sequencer import Sequencer
from calibration_node.sequencer_setup import sequencer_from_params
from labtwin import results_schema
from labtwin.estimation import UnderdeterminedError
from labtwin.sampling import sample_stamp_ns
from labtwin.topics import BATCH_TOPICS, IMU_DATA, JOINT_STATES, SAMPLE_TOPICS
from labtwin.units import DEG_H_PER_RAD_S
from labtwin_cli.engine.node_params import node_parameters
from labtwin_cli.engine.twin import Twin
from labtwin_cli.environment_report import MG_PER_M_S2, environment_block
from labtwin_cli.run_errors import RunError
from labtwin_cli.scenario_check import Scenario, check_seed, validate_scenario


@dataclass
class EngineRun:
    """A finished run: its results document and the twin with what it recorded."""

    scenario: Scenario
    params: dict[str, dict]
    doc: dict
    twin: Twin


def run_scenario(scenario: Path | Scenario, seed: int | None = None,
                 overrides: Mapping[str, Mapping[str, str]] | None = None) -> EngineRun:
    """Run `scenario` (with the runner's `overrides` and `--seed`) in this process.
    ParameterError for a scenario it cannot run, RunError for a failed calibration."""
    check_seed(seed)
    checked = scenario if isinstance(scenario, Scenario) else validate_scenario(scenario)
    params = node_parameters(checked, overrides, seed)
    twin = Twin(params)
    p = params["calibration_node"]
    seq = sequencer_from_params(p)
    drive(seq, twin, credit_window_samples(p, seq.steps))
    doc = calibration_document(seq, p, twin.requests)
    results_schema.add_truth(doc, twin.uut.truth())
    results_schema.twin_run(doc, checked.path, seed,
                            dict.fromkeys(SAMPLE_TOPICS + BATCH_TOPICS, twin.produced),
                            dict.fromkeys(SAMPLE_TOPICS + BATCH_TOPICS, 0))
    doc["environment"] = environment_block(
        twin.recording.channel("disturbance_angular_rate") * DEG_H_PER_RAD_S,
        twin.recording.channel("disturbance_specific_force") * MG_PER_M_S2)
    return EngineRun(checked, params, doc, twin)


def feed(seq: Sequencer, twin: Twin, limit: int) -> None:
    """The twin's samples up to `limit` into the sequencer, as the node receives them."""
    stamps, imu, joints = twin.advance_to(limit)
    if len(stamps):
        seq.add_many(IMU_DATA, stamps, imu)
        seq.add_many(JOINT_STATES, stamps, joints)


def drive(seq: Sequencer, twin: Twin, window: int) -> None:
    """The schedule through the sequencer under the node's lockstep credit (module
    docstring); RunError where the node fails (a pose that does not settle)."""
    rate = twin.rate_hz
    hold, window_step = 0, None
    twin.command(seq.step)  # step 0 acts at sample 0
    seq.command_effective(None)
    limit = window
    while True:
        commanded = False
        for event in seq.advance():
            if event.kind == "window":
                window_step = seq.steps[event.step_index]
                hold = lockstep_hold(event, window_step, rate)
            elif event.kind == "timeout":
                raise RunError(f"calibration failed: {event.message}")
            elif event.kind == "command":
                feed(seq, twin, hold)  # the clock is held there until the table answers
                twin.command(seq.step)
                seq.command_effective(int(sample_stamp_ns(hold, rate)) - 1)
                limit, commanded = hold + window, True
        if seq.phase == "done":
            return
        if commanded:
            continue  # the node advances again once the command is answered
        if seq.phase == "window":
            if twin.produced >= hold:
                hold = lockstep_extend(window_step, hold, twin.produced, rate)
            limit = hold
        else:
            limit = max(limit, twin.produced + window)
        feed(seq, twin, limit)


def calibration_document(seq: Sequencer, p: Mapping, requests: Mapping[str, int]) -> dict:
    """The calibration node's part of results.yaml (run_report.online_document, as
    CalibrationNode.complete writes it)."""
    try:
        doc, *_ = online_document(p, seq, requests)
    except UnderdeterminedError as exc:
        raise RunError(f"calibration failed: no calibration from the poses averaged: "
                       f"{exc}") from None
    return doc


def max_difference(a: object, b: object) -> float:
    """The largest |a - b| over two nested documents' numbers (0.0: equal to the bit)."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return max([max_difference(a[k], b[k]) for k in a if k in b], default=0.0)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return max([max_difference(x, y) for x, y in zip(a, b)], default=0.0)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return float(np.abs(np.float64(a) - np.float64(b)))
    return 0.0
