"""Offline calibration from a recorded bag (pure, no rclpy): the same Sequencer as the
online node, driven by the bag's /imu/data and /joint_states samples, and the same estimate
and results document (`procedure.results_document`).

Windows: command k + 1 acts from sample window_end(k) + 1, step 0 from the first sample
(the twin's lockstep rule, sequencer.py docstring): on the twin's bag the replay averages
exactly the online samples; on a real-hardware bag windows come from the schedule and
settle detection on the recorded joint states.

Reading is streaming: per stream only the samples of the current step (settle + window)
are held, and the two streams are merged into sample-index order through a small reorder
buffer (a truncated bag is read in file order, not log-time order).

Bad input never gives a silent result: OfflineError (one line naming what is wrong and
what was expected) for a bag that cannot be calibrated, a warning per refused pose (a gap
or a repeat inside its window), per pose the bag ends in, and for a truncated file.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calibration_node import procedure
from calibration_node.plan import resolve_schedule_file
from calibration_node.schema import SCHEMA, validate_extra
from calibration_node.sequencer import (
    STREAMS,
    Event,
    RunFeed,
    Sequencer,
    run_block,
    sequencer_from_params,
)
from labtwin.bag import BagError, BagSource, imu_errors_block
from labtwin.cdr import CdrError
from labtwin.estimation import TriadEstimate, UnderdeterminedError
from labtwin.params import ParameterError, load_scenario, validate
from labtwin.sampling import IndexCount
from labtwin.schedule import BUILTIN_SCHEDULES
from labtwin.topics import IMU_DATA, IMU_INJECTED_ERRORS, JOINT_STATES

NODE = "calibration_node"
EXPECTED_TYPES = {IMU_DATA: "sensor_msgs/msg/Imu", JOINT_STATES: "sensor_msgs/msg/JointState"}


class OfflineError(ValueError):
    """A bag that gives no calibration (one line, names the value). `notes`: the warnings
    of the replay so far (truncation, refused poses), to show before the error."""

    notes: tuple[str, ...] = ()


@dataclass
class Replay:
    """What the replay of one bag found."""

    seq: Sequencer
    counts: dict[str, IndexCount] = field(
        default_factory=lambda: {t: IndexCount() for t in STREAMS})
    warnings: list[str] = field(default_factory=list)
    gaps: int = 0
    truth_raw: bytes | None = None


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
    validate_extra(values)
    return values


def calibrate_bag(bag_dir: str | Path, params: Mapping) -> tuple[dict, list[str], BagSource]:
    """Replay a bag: (results document with `truth` if recorded, warnings, the bag source
    with its recovery counts). OfflineError / BagError for a bag that gives no result."""
    source = BagSource(bag_dir)
    replay = Replay(sequencer_from_params(params))
    try:
        check_topics(source)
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


def check_streams(source: BagSource, replay: Replay) -> None:
    rate = replay.seq.rate_hz
    for topic, count in replay.counts.items():
        if count.samples == 0:
            where = (f"; recovered {source.recovered} messages of a truncated file"
                     if not source.complete else "")
            raise OfflineError(f"bag {source.path} has no {topic} messages: expected "
                               f"{EXPECTED_TYPES[topic]} samples at the sample rate{where}")
        if count.repeats * 4 > count.samples:  # not an odd repeat: the wrong rate
            raise OfflineError(f"bag {source.path}: {count.repeats} of {count.samples} {topic} "
                               f"stamps repeat a sample index at sample_rate_hz = {rate:g}: "
                               f"expected one sample per 1/{rate:g} s (is the scenario's "
                               "sample rate the bag's?)")


def run_replay(source: BagSource, replay: Replay) -> None:
    """Feed the bag's samples to the sequencer (sequencer.RunFeed: window samples in runs,
    anything else one by one) in sample-index order, counting every sample and keeping the
    first /imu/injected_errors message. The bag comes in batches (a chunk's messages of one
    topic, labtwin.bag.BagSource.batches): stamps, sample indices and counts are computed
    per batch, and the two streams are merged (StreamMerge)."""
    seq = replay.seq
    seq.command_effective(seq.lockstep_index())  # step 0: from the first sample
    merge = StreamMerge(seq, RunFeed(seq, lambda events: on_events(replay, events)))
    try:
        for batch in source.batches((*STREAMS, IMU_INJECTED_ERRORS)):
            if batch.topic == IMU_INJECTED_ERRORS:
                replay.truth_raw = replay.truth_raw or batch.raws()[0]
                continue
            indices = batch.sample_indices(seq.rate_hz)
            replay.counts[batch.topic].add_many(indices)  # counted even once done
            merge.push(batch.topic, indices, batch.raws())
        merge.finish()
    except CdrError as exc:
        raise OfflineError(f"bag {source.path}, {exc}") from exc
    if seq.phase not in ("done", "failed"):
        replay.warnings.append(
            f"bag ends at sample {seq.processed()} in phase '{seq.phase}' of pose "
            f"'{seq.step.label}' (step {seq.step_index + 1} of {len(seq.steps)}): expected the "
            "whole schedule; the remaining poses are missing")


class _Pending:
    """A stream's samples read but not yet fed: indices[pos:], raws[pos:]. `ascending`:
    the pending indices strictly increase (then bisect finds a window's end)."""

    def __init__(self) -> None:
        self.indices: list[int] = []
        self.raws: list[bytes] = []
        self.pos = 0
        self.ascending = True

    def __bool__(self) -> bool:
        return self.pos < len(self.indices)

    def extend(self, indices: np.ndarray, raws: list[bytes]) -> None:
        if not len(indices):
            return
        if self.pos:  # drop what was fed
            del self.indices[:self.pos], self.raws[:self.pos]
            self.pos = 0
        if not self.indices:
            self.ascending = True
        self.ascending = self.ascending and bool((np.diff(indices) > 0).all()) and (
            not self.indices or int(indices[0]) > self.indices[-1])
        self.indices.extend(indices.tolist())
        self.raws.extend(raws)


class StreamMerge:
    """The two streams merged into sample-index order for a RunFeed (joint states first on
    a tie), as they come in batches.

    Log time need not be the stamp order (a truncated bag is read in file order, another
    recorder logs receive time), so a stream's samples wait until the other stream has
    caught up. Inside an open averaging window (short of its last sample) the order of the
    two streams does not matter, only each stream's own: there a stream's samples go in at
    once, as a run when they are consecutive (the bulk of a bag)."""

    def __init__(self, seq: Sequencer, feed: RunFeed) -> None:
        self.seq, self.feed = seq, feed
        self.pending = {topic: _Pending() for topic in STREAMS}

    def push(self, topic: str, indices: np.ndarray, raws: list[bytes]) -> None:
        if self.seq.phase in ("done", "failed"):
            return
        self.pending[topic].extend(indices, raws)
        self._drain()

    def finish(self) -> None:
        """The bag has ended: feed what the stream that outlasted the other still holds."""
        self._drain()
        for topic, queue in self.pending.items():
            while queue:
                self.feed.add(topic, queue.indices[queue.pos], queue.raws[queue.pos])
                queue.pos += 1
        self.feed.flush()

    def _drain(self) -> None:
        seq, feed = self.seq, self.feed
        imu, js = self.pending[IMU_DATA], self.pending[JOINT_STATES]
        while seq.phase not in ("done", "failed"):
            if seq.phase == "window":
                self._window_bulk(IMU_DATA, imu)
                self._window_bulk(JOINT_STATES, js)
            if not (imu and js):
                return
            topic, queue = ((IMU_DATA, imu) if imu.indices[imu.pos] < js.indices[js.pos]
                            else (JOINT_STATES, js))
            feed.add(topic, queue.indices[queue.pos], queue.raws[queue.pos])
            queue.pos += 1

    def _window_bulk(self, topic: str, queue: _Pending) -> None:
        """Feed the stream's pending samples before the open window's last one."""
        seq, feed = self.seq, self.feed
        indices, raws, end = queue.indices, queue.raws, seq.window_end
        if queue.ascending:
            stop = bisect_left(indices, end, queue.pos)
            start = bisect_left(indices, seq.window_start, queue.pos, stop)
            for k in range(queue.pos, start):  # before the window: one by one
                feed.add(topic, indices[k], raws[k])
            if start < stop and indices[stop - 1] - indices[start] == stop - 1 - start:
                feed.add_run(topic, indices[start], raws[start:stop])  # consecutive
                queue.pos = stop
                return
            queue.pos = start
        while queue and indices[queue.pos] < end and seq.phase == "window":
            feed.add(topic, indices[queue.pos], raws[queue.pos])
            queue.pos += 1


def on_events(replay: Replay, events: list[Event]) -> None:
    for event in events:
        on_event(replay, event)


def on_event(replay: Replay, event: Event) -> None:
    seq = replay.seq
    if event.kind == "command":  # the twin's lockstep rule (sequencer docstring)
        seq.command_effective(seq.lockstep_index())
    elif event.kind == "gap":
        replay.gaps += 1
    elif event.kind in ("refused", "timeout"):
        replay.warnings.append(event.message)


def estimates_of(poses: list[procedure.PoseMean], warnings: list[str],
                 g_sensitivity: bool = False) -> dict[str, TriadEstimate]:
    """procedure.estimate per sensor, so a bag that lost the static poses still gives the
    gyro (a warning names what is missing); OfflineError if neither sensor can be estimated."""
    out, reasons = {}, []
    for kind in ("rate", "static"):
        subset = [p for p in poses if p.kind == kind]
        try:
            out.update(procedure.estimate(subset, g_sensitivity))
        except UnderdeterminedError as exc:
            reasons.append(str(exc))
    if not out:
        raise OfflineError("no calibration from this bag: " + "; ".join(reasons or [
            "no pose was averaged"]))
    warnings.extend(reasons)
    return out


def document(replay: Replay, params: Mapping, source: BagSource) -> dict:
    """results.yaml content: the online node's document and run block, plus the bag's
    truth and what the replay found (stream counts, recovery, warnings)."""
    estimates = estimates_of(replay.seq.poses, replay.warnings,
                             params["estimate_g_sensitivity"])
    doc = procedure.results_document(estimates, replay.seq.poses)
    if replay.truth_raw is not None:
        doc["truth"] = imu_errors_block(replay.truth_raw)
    run = run_block(params, replay.seq)
    complete = replay.seq.phase == "done" and not replay.warnings and source.complete
    run.update({"status": "ok" if complete else "partial", "source": "offline",
                "bag": str(source.path),
                "samples": {t: c.samples for t, c in replay.counts.items()},
                "lost_samples": {t: c.lost for t, c in replay.counts.items()},
                "warnings": list(replay.warnings)})
    if not source.complete:
        run["recovered_messages"] = source.recovered
        run["truncation"] = source.truncation or source.problem
    doc["run"] = run
    return doc


def iter_warnings(source: BagSource, warnings: Iterable[str]) -> Iterator[str]:
    """The lines a user must see about a replay: truncation first, then per pose."""
    if not source.complete:
        yield (f"{source.problem}: read as a truncated recording, recovered "
               f"{source.recovered} messages" + (f" ({source.truncation})"
                                                 if source.truncation else ""))
    yield from warnings


__all__ = ["BagError", "OfflineError", "calibrate_bag", "calibration_params", "iter_warnings"]
