"""Offline calibration from a recorded bag (pure, no rclpy): the same Sequencer as the
online node, driven by the bag's /imu/data and /joint_states samples by their stamps, and the
same estimate and results document (`labtwin.results_schema`).

Commands: on the twin's bag (use_sim_time) step 0 acts from the first joint sample and step
k + 1 where the node's lockstep hold put it (lockstep.lockstep_extend), so the
replay averages exactly the online samples. On a wall-time bag each step acts where the
online node said it did: the stamp of its /calibration/progress message in phase 'settle'
(the joint-state stamp after which the command showed), so the replay averages the windows
the node averaged even when the bag starts late; where the bag has no such message (another
recorder, an older bag, a truncated bag read in one pass) step 0 acts from the first joint
sample and the next step's settle detection starts right after the window closed (sequencer
docstring).

Reading is streaming, by MCAP chunks: each stream's samples go to the sequencer in stamp
order (sorted per batch, the newest REORDER_S held back until the next batch, so a bag
logged in receive order with a few messages out of order loses nothing); only the samples
of the current step are held.

Bad input never gives a silent result: OfflineError (one line naming what is wrong and
what was expected) for a bag that cannot be calibrated, a warning per refused pose (one per
gap inside its window), per pose the bag ends in, and for a truncated file.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.serde import SerdeError

from calibration_node import procedure
from calibration_node.lockstep import lockstep_extend, lockstep_hold
from calibration_node.plan import resolve_schedule_file
from calibration_node.pose_window import ImuTransform
from calibration_node.run_report import run_block
from calibration_node.schema import SCHEMA, validate_extra
from calibration_node.sequencer import STREAMS, Event, Sequencer
from calibration_node.sequencer_setup import sequencer_from_params
from labtwin import results_schema
from labtwin.bag_source import BagSource
from labtwin.bag_types import BagError, imu_errors_block, typestore
from labtwin.cdr import CdrError
from labtwin.estimation import TriadEstimate, UnderdeterminedError
from labtwin.params import ParameterError, load_scenario, validate
from labtwin.sampling import sample_index, sample_stamp_ns
from labtwin.schedule import BUILTIN_SCHEDULES, Step
from labtwin.topics import (
    CALIBRATION_PROGRESS,
    IMU_DATA,
    IMU_INJECTED_ERRORS,
    JOINT_STATES,
    TOPIC_TYPES,
)

NODE = "calibration_node"
EXPECTED_TYPES = {topic: TOPIC_TYPES[topic] for topic in STREAMS}
PROGRESS_TYPE = "lab_interfaces/msg/CalibrationProgress"


class OfflineError(ValueError):
    """A bag that gives no calibration (one line, names the value). `notes`: the warnings
    of the replay so far (truncation, refused poses), to show before the error."""

    notes: tuple[str, ...] = ()


REORDER_S = 0.05  # the newest part of a batch that waits for the next one (out-of-order)


@dataclass
class Replay:
    """What the replay of one bag found."""

    seq: Sequencer
    params: Mapping
    warnings: list[str] = field(default_factory=list)
    truth_raw: bytes | None = None
    hold: int = 0  # lockstep: the open window's first hold (lockstep.lockstep_hold)
    commands: dict[int, int] = field(default_factory=dict)  # step -> stamp it acted after
    refused: list[str] = field(default_factory=list)  # this step's, until retried or not
    window_step: Step | None = None

    @property
    def lockstep(self) -> bool:
        return bool(self.params["use_sim_time"])


def calibration_params(scenario: str | Path | None = None, schedule: str | None = None
                       ) -> dict:
    """calibration_node parameters from a scenario file (its calibration_node section with
    `/**` merged in), else the schema defaults; `schedule` overrides the schedule: a
    built-in name or a schedule YAML file. Checked as the runner checks a scenario
    (schema.validate_extra: the schedule loads and determines its unknowns)."""
    given: dict = {}
    if scenario is not None:
        doc = load_scenario(scenario)
        given = dict(doc.get(NODE, doc["/**"]))
    if schedule is not None:
        if schedule in BUILTIN_SCHEDULES:
            given.update(schedule=schedule, schedule_file="")
        elif Path(schedule).is_file():
            given["schedule_file"] = schedule
        else:
            raise ParameterError(f"schedule {schedule!r} is neither a file nor a built-in "
                                 "schedule: expected a built-in schedule, one of "
                                 f"{', '.join(BUILTIN_SCHEDULES)}, or a schedule YAML file")
    values = resolve_schedule_file(validate(NODE, SCHEMA, given), scenario)
    validate_extra(values, lockstep=False)  # a replay has no credit window
    return values


def calibrate_bag(bag_dir: str | Path, params: Mapping, correct: ImuTransform | None = None
                  ) -> tuple[dict, list[str], BagSource]:
    """Replay a bag: (results document with `truth` if recorded, warnings, the bag source
    with its recovery counts). OfflineError / BagError for a bag that gives no result.
    `correct`: applied to the IMU samples before averaging (Sequencer.imu_correction), so
    the calibration is that of the corrected data (`labtwin verify`)."""
    source = BagSource(bag_dir, warn=False)  # damaged chunks: in iter_warnings
    replay = Replay(sequencer_from_params(params), params)
    replay.seq.imu_correction = correct
    try:
        check_topics(source)
        if not replay.lockstep:
            replay.commands = recorded_commands(source, replay.warnings)
        run_replay(source, replay)
        check_streams(source, replay)
        doc = document(replay, params, source)
    except OfflineError as exc:
        exc.notes = tuple(iter_warnings(source, replay.warnings))
        raise
    finally:
        source.close()
    return doc, replay.warnings, source


def check_topics(source: BagSource) -> None:
    """A complete bag must have both streams with their types (a truncated one: after)."""
    types = source.topic_types()
    if types is None:
        return
    for topic, msgtype in EXPECTED_TYPES.items():
        if topic not in types:
            raise OfflineError(f"bag {source.path} has no {topic} topic: expected {msgtype} on "
                               f"{IMU_DATA} and {JOINT_STATES}; it has {', '.join(sorted(types))}")
        if types[topic] != msgtype:
            raise OfflineError(f"bag {source.path}: {topic} is {types[topic]}, expected {msgtype}")


RATE_PARAMETERS = {IMU_DATA: "imu_rate_hz", JOINT_STATES: "joint_states_rate_hz"}


def check_streams(source: BagSource, replay: Replay) -> None:
    """Both streams have samples, and a nominal rate given as a parameter is what the
    stamps show (within 10%: else every interval would be judged against a wrong period)."""
    for topic, stream in replay.seq.streams.items():
        if stream.stats.samples == 0:
            where = (f"; recovered {source.recovered} messages of a truncated file"
                     if not source.complete else "")
            raise OfflineError(f"bag {source.path} has no {topic} messages: expected "
                               f"{EXPECTED_TYPES[topic]} samples{where}")
        given, measured = replay.params[RATE_PARAMETERS[topic]], stream.stats.rate_hz()
        if given > 0 and measured is not None and abs(measured / given - 1) > 0.1:
            raise OfflineError(f"bag {source.path}: {RATE_PARAMETERS[topic]} = {given:g} Hz, "
                               f"but the {topic} stamps come at {measured:.6g} Hz: expected "
                               "the stream's nominal rate (or 0 to estimate it)")


def recorded_commands(source: BagSource, warnings: list[str]) -> dict[int, int]:
    """Step index -> the stamp after which its command acted online (the node's
    /calibration/progress in phase 'settle', stamped; CalibrationNode.publish_progress)."""
    store, commands = typestore(), {}
    types = source.topic_types()  # None: a truncated bag, streamed once (its own rule)
    if types is None or CALIBRATION_PROGRESS not in types:
        return commands  # (rosbags reads every topic for an empty connection list)
    try:
        for _, _, raw in source.messages([CALIBRATION_PROGRESS]):
            msg = store.deserialize_cdr(raw, PROGRESS_TYPE)
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if msg.phase == "settle" and stamp > 0 and msg.step >= 1:
                commands.setdefault(int(msg.step) - 1, stamp)
    except (SerdeError, ValueError, IndexError, KeyError, TypeError, struct.error) as exc:
        warnings.append(f"{CALIBRATION_PROGRESS} is malformed ({type(exc).__name__}): the "
                        "replay places the commands by its own rule")
        return {}
    return commands


def run_replay(source: BagSource, replay: Replay) -> None:
    """Feed the bag's samples to the sequencer by their stamps, each stream in stamp order
    (sorted per batch, REORDER_S held back), keeping the first /imu/injected_errors."""
    seq = replay.seq
    seq.command_effective(replay.commands.get(0))  # else from the first joint sample
    held: dict[str, tuple[np.ndarray, list[bytes], np.ndarray | None]] = {}
    try:
        for batch in source.batches((*STREAMS, IMU_INJECTED_ERRORS)):
            if batch.topic == IMU_INJECTED_ERRORS:
                replay.truth_raw = replay.truth_raw or batch.raws()[0]
                continue
            stamps, raws, logs = _merged(held.pop(batch.topic, None), batch)
            cut = int(np.searchsorted(stamps, stamps[-1] - REORDER_S * 1e9, side="right"))
            held[batch.topic] = (stamps[cut:], raws[cut:], None if logs is None else logs[cut:])
            seq.add_many(batch.topic, stamps[:cut], raws[:cut],
                         None if logs is None else logs[:cut])
            pump(replay)
        for topic, (stamps, raws, logs) in held.items():
            seq.add_many(topic, stamps, raws, logs)
        pump(replay)
        for event in seq.end_of_streams():  # judge what waited for samples to come
            on_event(replay, event)
        pump(replay)
    except CdrError as exc:
        raise OfflineError(f"bag {source.path}, {exc}") from exc
    replay.warnings.extend(replay.refused)  # refused as the bag ended: not retried
    replay.refused.clear()
    if seq.phase not in ("done", "failed"):
        replay.warnings.append(
            f"bag ends at t = {seq.seconds(seq.streams[JOINT_STATES].latest):.3f} s in phase "
            f"'{seq.phase}' of pose '{seq.step.label}' (step {seq.step_index + 1} of "
            f"{len(seq.steps)}): expected the whole schedule; the remaining poses are missing")


def _merged(held: tuple | None, batch) -> tuple[np.ndarray, list[bytes], np.ndarray | None]:
    """The held-back samples and a new batch of one stream, in stamp order (stable)."""
    stamps, raws, logs = batch.stamps_ns(), batch.raws(), batch.log_ns
    if held is not None and len(held[0]):
        stamps = np.concatenate([held[0], stamps])
        raws = held[1] + raws
        logs = None if logs is None or held[2] is None else np.concatenate([held[2], logs])
    order = np.argsort(stamps, kind="stable")
    if not bool((np.diff(order) == 1).all()):
        stamps, raws = stamps[order], [raws[k] for k in order.tolist()]
        logs = None if logs is None else logs[order]
    return stamps, raws, logs


def pump(replay: Replay) -> None:
    """Advance the sequencer as far as the samples fed allow, giving each due command the
    replay's rule (module docstring)."""
    seq = replay.seq
    while True:
        events = seq.advance()
        for event in events:
            on_event(replay, event)
        if not any(e.kind == "command" for e in events) or seq.phase != "settle":
            return


def on_event(replay: Replay, event: Event) -> None:
    seq = replay.seq
    if event.kind == "window" and replay.lockstep:
        replay.window_step = seq.steps[event.step_index]
        replay.hold = lockstep_hold(event, replay.window_step, replay.params["sample_rate_hz"])
    if event.kind in ("refused", "retry"):  # warnings unless a retry averages the pose
        replay.refused.append(event.message)
        return
    if event.kind == "pose":  # retried and averaged: the lines stay in run.refusals
        replay.refused.clear()
    elif event.kind != "window":  # given up
        replay.warnings.extend(replay.refused)
        replay.refused.clear()
    if event.kind == "command":
        seq.command_effective(command_stamp(replay))
    elif event.kind == "timeout":
        replay.warnings.append(event.message)


def command_stamp(replay: Replay) -> int:
    """The stamp after which the next command shows (command_effective)."""
    seq = replay.seq
    if not replay.lockstep:
        return replay.commands.get(seq.step_index, seq.closed_ns)
    rate = replay.params["sample_rate_hz"]
    index = lockstep_extend(replay.window_step, replay.hold, sample_index(seq.closed_ns, rate),
                            rate)
    return int(sample_stamp_ns(index, rate)) - 1


def estimates_of(poses: list[procedure.PoseMean], warnings: list[str],
                 g_sensitivity: bool = False) -> dict[str, TriadEstimate]:
    """procedure.estimate_available; OfflineError if neither sensor can be estimated."""
    try:
        return procedure.estimate_available(poses, warnings, g_sensitivity)
    except UnderdeterminedError as exc:
        raise OfflineError(f"no calibration from this bag: {exc}") from exc


def estimates_from_params(replay: Replay, params: Mapping
                          ) -> tuple[dict[str, TriadEstimate], dict | None]:
    """procedure.estimate_from_params (the node's estimate, with the table's axes when
    `estimate_table_axes`); OfflineError if neither sensor can be estimated."""
    try:
        return procedure.estimate_from_params(replay.seq.poses, replay.warnings, params,
                                              replay.seq.steps)
    except UnderdeterminedError as exc:
        raise OfflineError(f"no calibration from this bag: {exc}") from exc


def document(replay: Replay, params: Mapping, source: BagSource) -> dict:
    """results.yaml content: the online node's document and run block, plus the bag's
    truth and what the replay found (stream counts, recovery, warnings)."""
    estimates, table = estimates_from_params(replay, params)
    doc = results_schema.calibration(estimates, replay.seq.poses, replay.seq.origin_ns or 0,
                                     table)
    if replay.truth_raw is not None:
        try:
            doc["truth"] = imu_errors_block(replay.truth_raw)
        except (ValueError, IndexError, KeyError, TypeError, struct.error) as exc:
            why = " ".join(str(exc).split())
            replay.warnings.append(f"{IMU_INJECTED_ERRORS} is malformed ({type(exc).__name__}:"
                                   f" {why}): the results have no truth block")
    run = run_block(params, replay.seq)
    complete = replay.seq.phase == "done" and source.complete and not source.damaged
    results_schema.offline_run(run, source.path, replay.warnings, complete)
    if not source.complete:
        run["recovered_messages"] = source.recovered
        run["truncation"] = source.truncation or source.problem
    if source.damaged:
        run["damaged_chunks"] = list(source.damaged)
    doc["run"] = run
    results_schema.identify(doc, params, replay.seq.origin_ns or 0)
    return doc


def iter_warnings(source: BagSource, warnings: Iterable[str]) -> Iterator[str]:
    """The lines a user must see about a replay: truncation and damaged chunks first, then
    per pose."""
    if not source.complete:
        yield (f"{source.problem}: read as a truncated recording, recovered "
               f"{source.recovered} messages" + (f" ({source.truncation})"
                                                 if source.truncation else ""))
    yield from source.damaged
    yield from warnings


__all__ = ["BagError", "OfflineError", "calibrate_bag", "calibration_params", "iter_warnings"]
