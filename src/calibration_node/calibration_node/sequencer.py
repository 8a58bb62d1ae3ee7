"""Step sequencing of a calibration in TIME, from each stream's own stamps (pure, no rclpy):
ONE implementation that the online node drives from its subscriptions and the offline
replay (`offline.py`) drives from a bag, so both average exactly the same samples.

Nothing here assumes a sample index shared by the streams, a k / rate grid or equal rates:
/imu/data and /joint_states each keep their own stamps and their own nominal period
(labtwin.streams.StreamStats: estimated from the stamps unless given), and arrive in any
interleaving. Per step of the schedule (its SettleRule, with the step's own `settle`):
  command  the step's table command is due. The driver sends it (node) or not (replay) and
           calls `command_effective(t_ns)`: joint samples stamped after t_ns show its effect
           (None: the joint samples added from now on).
  settle   from there, joint samples feed a SettleDetector: settled at the first joint
           sample at which every commanded axis has held its command for `hold_s` seconds
           of joint-state time. The window starts at that sample's stamp t_s. No settle
           within `timeout_s` of joint-state time from the first joint sample of the step:
           the pose fails ("timeout", terminal).
  window   a static window is [t_s, t_s + window_s]; a rate window ends at t_e where the
           measured, unwrapped angle of the spinning axis has covered the step's whole
           turns since t_s (interpolated between joint samples). Both streams are averaged
           with each sample's own time weight (procedure.WindowMean: the trapezoid rule of
           the IMU samples over [t_s, t_e], the reference motion from the joint states
           interpolated at the IMU stamps). The window closes once the IMU has a sample at
           or after t_e and the joint states cover it; the pose is averaged, or refused when
           what its streams lost inside it could matter (loss_rule.LossRule: one line per
           broken limit; a late sample that its stream catches up loses nothing,
           labtwin.streams). A refused window is retried at the same pose (settle again,
           a new window) up to `retries` times; then the pose is given up. A rate window or
           a retry's window is also given up when the table leaves the pose during it
           (settle.SettleDetector.first_off_pose; no retry: the table is gone).
           Then the next command is due. The open window: pose_window.PoseWindow.
Duplicates and late (out-of-order) samples are counted and left out (StreamStats.accept);
drops outside windows are counted, never fatal. Times in messages and results are durations
from the first stamp of the run (`origin_ns`), never epoch seconds.

When a command takes effect:
  twin (sim time, lockstep; lockstep.py): the node holds the clock's flow credit at a
    sample index computed from the window's planned end, so every command acts at a sample
    that does not depend on machine speed; the offline replay of the twin's bag uses the
    same rule and reproduces the online windows. Only this rule knows the twin's sample
    rate; the sequencer never does.
  real table (wall time): the joint samples that arrive after the table's answer. A replay
    of such a bag starts the next step's settle detection right after the window closed
    (the table holds the previous pose until the command acts, and no built-in schedule
    accepts the previous pose as settled).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from calibration_node.loss_rule import LossRule
from calibration_node.pose_window import HISTORY, ImuTransform, JointHistory, PoseWindow
from calibration_node.procedure import PoseMean
from calibration_node.schema import SCHEMA
from calibration_node.settle import SettleDetector, SettleRule
from calibration_node.stream_buffer import StreamBuffer
from labtwin.cdr import parse_joint_states
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.lab_motion import Lab, Mount
from labtwin.schedule import Step
from labtwin.streams import GAP_PERIODS, StreamStats
from labtwin.topics import IMU_DATA, JOINT_STATES

STREAMS = (IMU_DATA, JOINT_STATES)
SCHEMA_DEFAULTS = {name: param.default for name, param in SCHEMA.items()}


@dataclass(frozen=True)
class Event:
    """What feeding samples caused. kind: 'window' (opened), 'pose' (averaged), 'refused'
    (not averaged: what it lost could matter, or the table left the pose), 'retry' (after
    'refused': the same pose settles again for a new window, no command), 'timeout' (did
    not settle; terminal), 'command' (next step's command due), 'done'."""

    kind: str
    message: str = ""
    step_index: int = -1  # the step it belongs to
    planned_end_ns: int | None = None  # 'window': Sequencer.planned_end_ns() at the opening


class Sequencer:
    """State of a schedule run, advanced by stamped samples of the two streams (see the
    module docstring). `periods`: nominal period (s) per stream, 0 = estimate."""

    def __init__(self, steps: Sequence[Step], rule: SettleRule, lab: Lab, mount: Mount,
                 periods: Mapping[str, float] | None = None,
                 gap_periods: float | Mapping[str, float] = GAP_PERIODS,
                 loss_rule: LossRule | None = None, retries: int | None = None) -> None:
        """gap_periods: the long-interval threshold of every stream, or per stream (default
        GAP_PERIODS); loss_rule: when a window that lost samples is refused; retries: new
        windows at a pose after a refused one (both: the schema's defaults if None)."""
        if not steps:
            raise ValueError("empty schedule: expected at least one step")
        self.steps, self.rule, self.lab, self.mount = list(steps), rule, lab, mount
        self.loss_rule = loss_rule or LossRule.from_params(SCHEMA_DEFAULTS)
        self.retries = SCHEMA_DEFAULTS["window_retries"] if retries is None else retries
        # judge a window's long intervals before deciding it (the streams may catch up);
        # the twin's lockstep holds the clock at the window's end, so it decides at once
        self.await_judgement = True
        self.retried = 0  # refused windows at the current step
        self.refusals: list[str] = []  # every 'refused' line, in order (results.yaml)
        self.retries_used = 0  # new windows over the whole run
        periods = periods or {}
        gaps = (gap_periods if isinstance(gap_periods, Mapping)
                else dict.fromkeys(STREAMS, gap_periods))
        self.streams = {t: StreamBuffer(StreamStats(t, periods.get(t, 0.0),
                                               gaps.get(t, GAP_PERIODS)))
                        for t in STREAMS}
        self.step_index = 0
        self.phase = "command"  # command, settle, window, done, failed
        self.poses: list[PoseMean] = []
        self.origin_ns: int | None = None  # first stamp of the run (durations count from it)
        self.closed_ns: int | None = None  # stamp of the sample that closed the last window
        self.command_ns: int | None = None
        self.window: PoseWindow | None = None
        self._rule = rule
        self._detector: SettleDetector | None = None
        self._settle_from: int | None = None  # first joint stamp of this step's settling
        self._history = JointHistory()
        # every averaged IMU sample's (omega, force) passes through it (None: as measured):
        # `labtwin verify` calibrates corrected data (labtwin.correction.ImuCorrection.apply)
        self.imu_correction: ImuTransform | None = None

    @property
    def step(self) -> Step:
        return self.steps[self.step_index]

    # --- driver interface -------------------------------------------------------------------
    def add(self, topic: str, stamp_ns: int, raw: bytes, received_ns: int | None = None
            ) -> None:
        """One serialized sample of /imu/data or /joint_states (any order; cheap: the work
        is done in advance())."""
        self.streams[topic].add(stamp_ns, raw, received_ns)

    def add_many(self, topic: str, stamps_ns: np.ndarray, raws: Sequence[bytes],
                 received_ns: np.ndarray | None = None) -> None:
        """add() of a batch of one stream."""
        self.streams[topic].add_many(stamps_ns, raws, received_ns)

    def command_effective(self, stamp_ns: int | None) -> None:
        """The current step's command shows in joint samples stamped after `stamp_ns`;
        None: in the joint samples added from now on (at wall time, the answer's arrival)."""
        if self.phase != "command":
            raise RuntimeError(f"command_effective in phase '{self.phase}', expected 'command'")
        if stamp_ns is None:
            stamp_ns = self.streams[JOINT_STATES].latest
        self.command_ns = stamp_ns
        self._rule = self.rule.for_step(self.step)
        self._settle_again()

    def _settle_again(self) -> None:
        """Settle detection of the current step from `command_ns` on."""
        self._detector = SettleDetector(self.step, self._rule.position_tol,
                                        self._rule.rate_tol, self._rule.hold_s)
        self._settle_from = None
        self.phase = "settle"

    def advance(self) -> list[Event]:
        """Take in what was added and move through the schedule as far as it allows."""
        for stream in self.streams.values():
            stream.accept()
            if stream.available and (self.origin_ns is None
                                     or stream.stamps[stream.pos] < self.origin_ns):
                self.origin_ns = int(stream.stamps[stream.pos])
        events: list[Event] = []
        while True:
            if self.phase == "settle":
                progressed = self._settle(events)
            elif self.phase == "window":
                progressed = self._window_step(events)
            else:
                return events
            if not progressed:
                return events

    def seconds(self, stamp_ns: float | None) -> float:
        """A stamp as a duration from the run's first stamp (s)."""
        if stamp_ns is None or self.origin_ns is None:
            return 0.0
        return (stamp_ns - self.origin_ns) * 1e-9

    def planned_end_ns(self) -> int | None:
        """Where the open window should end on the nominal table (PoseWindow.planned_end_ns;
        None: no window open)."""
        return None if self.window is None else self.window.planned_end_ns()

    # --- settle -----------------------------------------------------------------------------
    def _settle(self, events: list[Event]) -> bool:
        js = self.streams[JOINT_STATES]
        if self.command_ns is not None:  # samples from before the command: history only
            skip = int(np.searchsorted(js.stamps, self.command_ns, side="right"))
            if skip > js.pos:
                self._remember(js, max(js.pos, skip - HISTORY), skip)
                js.pos = skip
        if not js.available:
            return False
        stamps, position, velocity = parse_joint_states(js.raws[js.pos:js.chunk_end()],
                                                        JOINT_NAMES)
        if self._settle_from is None:
            self._settle_from = int(stamps[0])
        hit = self._detector.first_settled(stamps, position, velocity)
        if self.retried:  # a retry: the table holds the pose, unless it has moved on
            off = self._detector.first_off_pose(position, velocity)
            if off is not None and (hit is None or off <= hit):
                js.pos += off
                self._refuse(events, f"pose '{self.step.label}': the table left the pose at "
                             f"t = {self.seconds(stamps[off]):.4f} s before retry "
                             f"{self.retried} of {self.retries}: given up")
                self._next_step(events, int(stamps[off - 1]) if off else self.closed_ns)
                return True
        limit = self._settle_from + self._rule.timeout_s * 1e9
        late = np.flatnonzero(stamps[:len(stamps) if hit is None else hit + 1] > limit)
        if len(late):
            self.phase = "failed"
            events.append(Event("timeout", f"pose '{self.step.label}' did not settle within "
                                           f"{self._rule.timeout_s} s of joint-state time"))
            return False
        used = len(stamps) if hit is None else hit + 1
        self._history.keep(stamps, position, velocity, used)
        js.pos += used
        if hit is not None:
            self._open_window(int(stamps[hit]), events)
        return True

    def _remember(self, stream: StreamBuffer, lo: int, hi: int) -> None:
        if hi > lo:
            self._history.keep(*parse_joint_states(stream.raws[lo:hi], JOINT_NAMES))

    def _open_window(self, start_ns: int, events: list[Event]) -> None:
        self.window = PoseWindow.open(self.step, start_ns, self.lab, self.mount, self._history)
        self.phase = "window"
        events.append(Event("window", step_index=self.step_index,
                            planned_end_ns=self.planned_end_ns()))

    # --- window -----------------------------------------------------------------------------
    def _window_step(self, events: list[Event]) -> bool:
        w = self.window
        imu, js = self.streams[IMU_DATA], self.streams[JOINT_STATES]
        # a rate window needs the table's turns, a retry's window may outlast the table's
        # hold: they give up when the table leaves the pose (it may leave at the end)
        watch = self._detector if w.end_ns is None or self.retried > 0 else None
        progressed = (w.feed_joints(js, watch, self._history)
                      | w.feed_imu(imu, self.imu_correction))
        if w.left_ns is not None:
            self._refuse(events, w.left_message(self.seconds))
            self.window = None
            self._next_step(events, w.js_last_ns)
            return True
        if w.end_covered and not (self.await_judgement and w.undecided(imu.stats, js.stats)):
            self._finish(events)
            return True
        return progressed

    def end_of_streams(self) -> list[Event]:
        """No sample will follow (a bag's end): judge what is still waiting, advance."""
        for stream in self.streams.values():
            stream.stats.finish()
        return self.advance()

    def _finish(self, events: list[Event]) -> None:
        """Average the window, or refuse it (loss_rule) and retry the pose or give it up."""
        w, step = self.window, self.step
        holes = w.holes(self.streams[IMU_DATA].stats, self.streams[JOINT_STATES].stats)
        period = self.streams[IMU_DATA].stats.period_s() or 1.0
        samples = max(1, round((w.end_ns - w.start_ns) * 1e-9 / period))
        problems = self.loss_rule.problems(step, holes, samples, self.seconds)
        self.window = None
        closed = max(w.imu_end_ns, w.js_last_ns)
        if not problems:
            lost = {topic: sum(g.missing for g in holes[topic]) for topic in STREAMS}
            self.poses.append(replace(w.mean.result(), retries=self.retried,
                                      lost_samples=lost))
            events.append(Event("pose", step.label))
        else:
            self._refuse(events, *problems)
            if self.retried < self.retries:
                self.retried += 1
                self.retries_used += 1
                self.closed_ns = self.command_ns = closed
                events.append(Event("retry", f"pose '{step.label}': retry {self.retried} of "
                                    f"{self.retries}: a new window at the same pose",
                                    step_index=self.step_index))
                self._settle_again()
                return
            if self.retries:
                self._refuse(events, f"pose '{step.label}': given up after {self.retries} "
                             "retries")
        self._next_step(events, closed)

    def _refuse(self, events: list[Event], *lines: str) -> None:
        self.refusals.extend(lines)
        events.extend(Event("refused", line, step_index=self.step_index) for line in lines)

    def _next_step(self, events: list[Event], closed_ns: int) -> None:
        """The current step is over (its window closed at `closed_ns`): the joint samples
        after it wait for the next step (its command decides), or the schedule is done."""
        self.closed_ns, self.retried = closed_ns, 0
        for stream in self.streams.values():
            stream.stats.forget_before(closed_ns)
        if self.step_index + 1 < len(self.steps):
            self.step_index += 1
            self.phase = "command"
            events.append(Event("command"))
        else:
            self.phase = "done"
            events.append(Event("done"))
