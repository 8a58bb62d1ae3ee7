"""Step sequencing of a calibration in sample-index terms (pure, no rclpy): ONE implementation
that the online node drives from its subscriptions and the offline replay (`offline.py`)
drives from the samples of a bag, so both average exactly the same samples.

Per step of the schedule (its settle rule: the parameters' SettleRule with the step's own
`settle` values, SettleRule.for_step):
  command  the step's table command is due. The driver sends it (node) or not (replay) and
           calls `command_effective(index)` with the first sample the command acts on.
  settle   measured /joint_states samples from that index on feed a SettleDetector; at the
           first sample j where every commanded axis has held its command for `hold`
           samples the window is [j + 1, j + N] (N = Step.window_samples). No settle by
           command index + timeout samples: the pose fails ("timeout", terminal).
  window   /imu/data and /joint_states samples in the window are folded into a streaming
           average (procedure.WindowMean: the arithmetic of procedure.pose_mean, a few
           blocks of memory however long the window); the indices are checked as they come
           (a window is averaged only if each stream brings exactly lo, lo + 1, ..., hi);
           once both streams have passed its end the pose is averaged, or refused if a
           stream has a gap or a repeat in it (never averaged over a gap); then the next
           step's command is due. While settling, only the samples past the settle check's
           current joint sample are held (the IMU may run ahead of the joint states).

When a command takes effect (`lockstep_index`):
  twin (use_sim_time, lockstep): step 0 acts from the first sample produced (the node
    commands the table before it grants the clock any credit); step k + 1 acts from
    window_end(k) + 1, because the node holds the clock's flow credit at window_end + 1
    until the table has answered. The offline replay uses this rule, so on the twin's bag
    it reproduces the online windows sample for sample (estimates bit-identical). The recorded
    /calibration/progress messages are not needed (and carry no sample stamp).
  real table (wall time): the node uses the first sample after the table's answer, which a
    bag does not record. The replay of such a bag still starts settle detection at
    window_end + 1: the table holds the previous pose until the command acts, and no step
    of the built-in schedules accepts the previous step's pose as settled (different
    positions, spin axis or spin rate), so the window starts after the real settle (a
    schedule file that repeats a pose in consecutive steps gives this up for such a bag). Only
    the settle timeout then counts from window_end + 1 instead of the real command time.
    Windows come from the schedule + settle detection on the recorded joint states alone.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

from calibration_node.procedure import PoseMean, SettleDetector, WindowMean
from labtwin.cdr import CdrError, parse_joint_states
from labtwin.kinematics import Lab, Mount
from labtwin.schedule import Step
from labtwin.topics import IMU_DATA, JOINT_NAMES, JOINT_STATES

STREAMS = (IMU_DATA, JOINT_STATES)


@dataclass(frozen=True)
class SettleRule:
    """When a pose counts as settled, in SI and samples."""

    position_tol: float  # rad
    rate_tol: float  # rad/s
    hold: int  # samples the command must be held
    timeout: int  # samples from the command to give up
    timeout_s: float  # the same, as the parameter was given (for messages)

    @classmethod
    def from_params(cls, p: Mapping, rate_hz: float) -> SettleRule:
        """From calibration_node parameters (schema.SCHEMA names, degrees and seconds)."""
        return cls(math.radians(p["settle_position_tol_deg"]),
                   math.radians(p["settle_rate_tol_deg_s"]),
                   max(1, round(p["settle_hold_s"] * rate_hz)),
                   round(p["settle_timeout_s"] * rate_hz), p["settle_timeout_s"])

    def for_step(self, step: Step, rate_hz: float) -> SettleRule:
        """This rule with the step's own settle values (a schedule file's `settle`)."""
        own = step.settle
        rule = self
        if own.position_tol is not None:
            rule = replace(rule, position_tol=own.position_tol)
        if own.rate_tol is not None:
            rule = replace(rule, rate_tol=own.rate_tol)
        if own.hold_s is not None:
            rule = replace(rule, hold=max(1, round(own.hold_s * rate_hz)))
        if own.timeout_s is not None:
            rule = replace(rule, timeout=round(own.timeout_s * rate_hz),
                           timeout_s=own.timeout_s)
        return rule


@dataclass(frozen=True)
class Event:
    """What a sample caused. kind: 'gap', 'settle' (settling opened at the first sample),
    'window' (window opened), 'pose' (averaged), 'refused' (gap in a window, not averaged),
    'timeout' (did not settle; terminal), 'command' (next step's command due), 'done'."""

    kind: str
    message: str = ""
    index: int = 0


class Sequencer:
    """State of a schedule run, advanced one sample at a time (see the module docstring)."""

    def __init__(self, steps: Sequence[Step], rate_hz: float, rule: SettleRule, lab: Lab,
                 mount: Mount) -> None:
        if not steps:
            raise ValueError("empty schedule: expected at least one step")
        self.steps, self.rate_hz, self.rule = list(steps), rate_hz, rule
        self.lab, self.mount = lab, mount
        self.step_index = 0
        self.phase = "command"  # command, settle, window, done, failed
        self.command_index: int | None = None
        self.window_start = self.window_end = 0
        self.deadline = 0
        self.poses: list[PoseMean] = []
        self.finished_at = 0  # samples processed when the last window closed
        self.next_index: dict[str, int | None] = dict.fromkeys(STREAMS)
        self._early: dict[str, deque[tuple[int, bytes]]] = {t: deque() for t in STREAMS}
        self._mean: WindowMean | None = None
        self._window_count: dict[str, int] = dict.fromkeys(STREAMS, 0)
        self._window_bad: dict[str, bool] = dict.fromkeys(STREAMS, False)
        self._detector: SettleDetector | None = None
        self._rule = rule
        self._await_first = False

    @property
    def step(self) -> Step:
        return self.steps[self.step_index]

    def processed(self) -> int:
        """Samples received on both streams (the index of the first one still missing)."""
        if None in self.next_index.values():
            return 0
        return min(self.next_index.values())

    def lockstep_index(self) -> int | None:
        """Sample the current command acts on in lockstep (None: the first sample to come)."""
        return None if self.step_index == 0 else self.window_end + 1

    def command_effective(self, index: int | None) -> None:
        """The current step's command acts from sample `index` on; None: from the first
        sample that arrives (at wall time the first command may precede any data)."""
        if self.phase != "command":
            raise RuntimeError(f"command_effective in phase '{self.phase}', expected 'command'")
        self._rule = self.rule.for_step(self.step, self.rate_hz)
        self._detector = SettleDetector(self.step, self._rule.position_tol,
                                        self._rule.rate_tol, self._rule.hold)
        self.phase = "settle"
        self._await_first = index is None
        if index is not None:
            self._open(index)

    def _open(self, index: int) -> None:
        self.command_index = index
        self.deadline = index + self._rule.timeout

    def sample(self, topic: str, index: int, raw: bytes) -> list[Event]:
        """Feed one serialized sample of /imu/data or /joint_states (its sample index)."""
        events = []
        expected = self.next_index[topic]
        if expected is not None and index != expected:
            events.append(Event("gap", f"gap in {topic}: got sample {index}, expected {expected}",
                                index))
        self.next_index[topic] = index + 1
        if self._await_first:
            self._await_first = False
            self._open(index)
            events.append(Event("settle", index=index))
        if self._keep(topic, index, raw) and topic == JOINT_STATES and self.phase == "settle":
            events += self._settle(index, raw)
        if self.phase == "window" and self.processed() > self.window_end:
            events += self._finish()
        return events

    def window_run(self, topic: str, first: int, raws: Sequence[bytes]) -> list[Event] | None:
        """Feed samples first, first + 1, ... of one stream at once, exactly as sample() one
        by one would, when they are the stream's next ones and all inside the open window
        with no gap so far (the offline replay's bulk path). None: not such a run, nothing
        done; feed them to sample() instead."""
        last = first + len(raws) - 1
        if (self.phase != "window" or self._await_first or not raws
                or self.next_index[topic] != first or first < self.window_start
                or last > self.window_end or first < (self.command_index or 0)
                or first != self.window_start + self._window_count[topic]
                or any(self._window_bad.values())):
            return None
        self.next_index[topic] = last + 1
        self._window_count[topic] += len(raws)
        self._mean.add_many("imu" if topic == IMU_DATA else "js", raws)
        if self.processed() > self.window_end:
            return self._finish()
        return []

    def _keep(self, topic: str, index: int, raw: bytes) -> bool:
        """Hold or fold a sample from the current command on; True if it was kept."""
        keep = self.phase in ("settle", "window") and index >= self.command_index
        if not keep:
            return False
        if self.phase == "window":
            self._window_sample(topic, index, raw)
        else:
            self._early[topic].append((index, raw))  # may lie in the window to come
        return True

    def _window_sample(self, topic: str, index: int, raw: bytes) -> None:
        """Fold a window sample; any index out of the sequence lo, lo + 1, ... marks the
        stream's window as not averageable (counted, no longer folded)."""
        lo, hi = self.window_start, self.window_end
        if not lo <= index <= hi:
            return
        count = self._window_count[topic]
        self._window_count[topic] = count + 1
        if index != lo + count:
            self._window_bad[topic] = True
        if not any(self._window_bad.values()):
            self._mean.add("imu" if topic == IMU_DATA else "js", raw)

    def _settle(self, index: int, raw: bytes) -> list[Event]:
        _, position, velocity = parse_joint_states([raw], JOINT_NAMES)
        for queue in self._early.values():  # the window opens after this sample at the soonest
            while queue and queue[0][0] <= index:
                queue.popleft()
        if self._detector.update(position[0], velocity[0]):
            self._open_window(index + 1)
            return [Event("window", index=self.window_start)]
        if index >= self.deadline:
            self.phase = "failed"
            return [Event("timeout", f"pose '{self.step.label}' did not settle within "
                                     f"{self._rule.timeout_s} s of sim time", index)]
        return []

    def _open_window(self, start: int) -> None:
        n = self.step.window_samples(self.rate_hz)
        self.window_start, self.window_end = start, start + n - 1
        self.phase = "window"
        self._mean = WindowMean(self.step, n, self.lab, self.mount)
        self._window_count = dict.fromkeys(STREAMS, 0)
        self._window_bad = dict.fromkeys(STREAMS, False)
        early, self._early = self._early, {t: deque() for t in STREAMS}
        for topic, queue in early.items():
            for index, raw in queue:
                self._window_sample(topic, index, raw)

    def window_problem(self) -> str | None:
        """Why the current window cannot be averaged (a gap or a repeat), or None."""
        lo, hi = self.window_start, self.window_end
        for topic in STREAMS:
            got = self._window_count[topic]
            if self._window_bad[topic] or got != hi - lo + 1:
                return (f"pose '{self.step.label}': {topic} has {got} of {hi - lo + 1} "
                        f"samples in the averaging window [{lo}, {hi}] (a gap or a repeat): "
                        "not averaged")
        return None

    def _finish(self) -> list[Event]:
        problem = self.window_problem()
        if problem is None:
            self.poses.append(self._mean.result())
        events = [Event("refused", problem) if problem else Event("pose", self.step.label)]
        self._mean = None
        self._early = {t: deque() for t in STREAMS}
        self.finished_at = self.processed()
        if self.step_index + 1 < len(self.steps):
            self.step_index += 1
            self.phase = "command"
            events.append(Event("command", index=self.window_end + 1))
        else:
            self.phase = "done"
            events.append(Event("done"))
        return events


class RunFeed:
    """Feeds (topic, index, raw) samples to a Sequencer the way both drivers need it:
    consecutive samples of a stream inside the open averaging window are collected into runs
    that go in through Sequencer.window_run (the same result as one by one, without the
    per-sample bookkeeping); anything else flushes the runs and goes through
    Sequencer.sample. `on_events` gets the events in the order one-by-one feeding gives them
    (a driver acts on a 'command' before the next sample goes in).

    A run is flushed at the window's last sample (the next command is due at once) and at
    `max_run` samples, so a driver's sample count (`processed`, which grants flow credit)
    lags by fewer than `max_run` samples. CdrError names the stream and the first sample
    of the run or the sample."""

    def __init__(self, seq: Sequencer, on_events: Callable[[list[Event]], None],
                 max_run: int = 1 << 30) -> None:
        self.seq, self.on_events, self.max_run = seq, on_events, max(1, max_run)
        self.runs: dict[str, tuple[int, list[bytes]]] = {}

    def add(self, topic: str, index: int, raw: bytes) -> None:
        seq = self.seq
        if seq.phase == "window" and seq.window_start <= index <= seq.window_end:
            run = self.runs.get(topic)
            if run is None or index == run[0] + len(run[1]):
                if run is None:
                    self.runs[topic] = run = (index, [])
                run[1].append(raw)
                if index == seq.window_end or len(run[1]) >= self.max_run:
                    self.flush()
                return
        self.flush()
        self._one(topic, index, raw)

    def add_run(self, topic: str, first: int, raws: Sequence[bytes]) -> None:
        """add() of samples first, first + 1, ... of one stream; in one go when they all lie
        in the open window before its last sample (the offline replay's bulk)."""
        seq = self.seq
        if not (seq.phase == "window" and seq.window_start <= first
                and first + len(raws) <= seq.window_end):
            for k, raw in enumerate(raws):
                self.add(topic, first + k, raw)
            return
        run = self.runs.get(topic)
        if run is not None and first != run[0] + len(run[1]):
            self.flush()
            run = None
        if run is None:
            self.runs[topic] = run = (first, [])
        run[1].extend(raws)
        if len(run[1]) >= self.max_run:
            self.flush()

    def flush(self) -> None:
        """Feed the collected runs (IMU first: the order of the streams inside a window
        does not matter), one by one where the sequencer does not take a run whole."""
        runs, self.runs = self.runs, {}
        for topic in sorted(runs, key=lambda t: t != IMU_DATA):
            first, raws = runs[topic]
            try:
                events = self.seq.window_run(topic, first, raws)
            except CdrError as exc:
                raise CdrError(f"{topic} samples from {first}: {exc}") from exc
            if events is None:
                for k, raw in enumerate(raws):
                    self._one(topic, first + k, raw)
            else:
                self.on_events(events)

    def _one(self, topic: str, index: int, raw: bytes) -> None:
        if self.seq.phase in ("done", "failed"):
            return
        try:
            events = self.seq.sample(topic, index, raw)
        except CdrError as exc:
            raise CdrError(f"{topic} sample {index}: {exc}") from exc
        self.on_events(events)


def run_block(p: Mapping, seq: Sequencer) -> dict:
    """results.yaml `run` block of a finished calibration (online and offline alike)."""
    block = {"schedule": p["schedule_file"] or p["schedule"], "sample_rate_hz": seq.rate_hz,
             "sim_time_s": seq.finished_at / seq.rate_hz, "status": "ok"}
    if p["estimate_g_sensitivity"]:
        block["estimate_g_sensitivity"] = True
    return block


def sequencer_from_params(p: Mapping) -> Sequencer:
    """The schedule (checked: plan.checked_steps), settle rule and surveyed lab / assumed
    mount of calibration_node parameters (validated against schema.SCHEMA): one
    construction for node and replay."""
    from calibration_node.plan import checked_steps, lab_and_mount

    rate = p["sample_rate_hz"]
    lab, mount = lab_and_mount(p)
    return Sequencer(checked_steps(p), rate, SettleRule.from_params(p, rate), lab, mount)
