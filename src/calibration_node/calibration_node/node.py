"""calibration_node: runs a pose schedule through the turntable services, averages the IMU
output and the reference motion estimated from the measured joint states per pose, and
estimates 12 + 12 error parameters by least squares.

It uses only what a real lab offers: the table's services and /joint_states, and /imu/data.
No truth topic, no foundation state. In the twin (use_sim_time) it also grants flow credit
so that every command takes effect at a sample index that does not depend on machine speed;
at wall time the same code drives a real table and a real IMU.

Step sequencing (command index, settle detection, window, timeout, gap refusal) is the pure
`sequencer.Sequencer`, which the offline replay (`offline.py`) drives from a bag; this node
only turns its events into table commands, progress, flow credit and the result.

With `autostart: false` it serves goals on /calibration/run, one at a time (run_action).

At wall time it never ends with a run under way before every axis is stopped (a failure, a
SIGINT / SIGTERM): a real table at a rate keeps turning once its client has gone.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable

from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.task import Future

from calibration_node.lockstep import lockstep_extend, lockstep_hold
from calibration_node.node_report import node_report
from calibration_node.result_message import result_message
from calibration_node.run_action import RunAction, RunEnd
from calibration_node.run_report import online_document
from calibration_node.schema import SCHEMA, credit_window_samples
from calibration_node.sequencer import Event
from calibration_node.sequencer_setup import sequencer_from_params
from calibration_node.startup_check import (
    STREAM_TYPES,
    recorder_ready,
    stream_problem,
    subscribe,
)
from calibration_node.table_call import FinalStop, call_chain
from lab_interfaces.msg import CalibrationProgress, CalibrationResult, FlowCredit, RecorderStatus
from labtwin import log_lines, preload, results_schema
from labtwin import ros_common as rc
from labtwin.cdr import header_stamp_ns
from labtwin.diagnostics import Diagnostics
from labtwin.estimation import UnderdeterminedError
from labtwin.params import (
    check_window_fits_queue,
    credit_due,
    credit_step,
    sample_queue_depth,
    stepped_credit,
)
from labtwin.ros_params import read_parameters
from labtwin.sampling import sample_index, sample_stamp_ns
from labtwin.schedule import Step
from labtwin.table_client import TableClient, move_request, spin_request
from labtwin.topics import (
    CALIBRATION_PROGRESS,
    CALIBRATION_RESULT,
    CALIBRATION_RUN,
    FLOW_CREDIT,
    JOINT_STATES,
    RECORDER_STATUS,
)

WALL_ADVANCE_S = 0.02  # at wall time the samples are taken in every 20 ms
WALL_ADVANCE_SAMPLES = 2000  # ... or once this many wait


class CalibrationNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("calibration_node", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA)
        self.done: Future = Future()
        self.rate_hz = self.p["sample_rate_hz"]  # the twin's clock (lockstep credit only)
        self.lockstep = bool(self.p["use_sim_time"])
        self.hold = 0  # lockstep: the clock is held below it while a window is open
        self.command_waits = False  # lockstep: the next command waits for the clock's hold
        self.prepare(self.p)
        self.depth = sample_queue_depth(self.p["sample_topic_depth"], self.window)
        self.stream_qos: dict[str, QoSProfile] = {}  # topic -> the subscription's QoS
        self.qos_events: dict[str, str] = {}  # topic -> incompatible policy DDS reported
        self.pub_credit = self.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())
        self.pub_progress = self.create_publisher(CalibrationProgress, CALIBRATION_PROGRESS,
                                                  rc.control_qos())
        self.pub_result = self.create_publisher(CalibrationResult, CALIBRATION_RESULT,
                                                rc.latched_qos())
        self.table = TableClient(self)
        self.commands_in_flight = 0  # table commands not answered yet (table_call)
        self.started_schedule = False
        self.collecting = self.p["autostart"]  # samples go to the sequencer
        self.serving: RunAction | None = None  # autostart false: once the table and IMU are
        self.ending: RunEnd | None = None  # a goal's run is ending: the table stops
        self.final_stop: FinalStop | None = None  # the node is ending: the table stops
        self.signalled: int | None = None  # 128 + signum once SIGINT / SIGTERM came
        self.failed = False
        self.failure = ""  # why the calibration failed (also on /calibration/result)
        self.credit = 0
        self.newest = dict.fromkeys(STREAM_TYPES, -1)  # lockstep: newest sample index
        self.next_check = 0  # lockstep: processed count at which to advance next
        self.arrived = dict.fromkeys(STREAM_TYPES, 0)
        self.waiting = 0  # wall time: samples added since the last advance
        self.started = time.monotonic()
        if self.p["stream_qos"] != "auto":
            subscribe(self)
        self.recorder_streams: list[str] = []  # what the recorder has written (wall time)
        self.recorder_since: float | None = None  # when the wait for it began
        if self.p["wait_for_recorder"] and not self.lockstep:
            self.create_subscription(RecorderStatus, RECORDER_STATUS, self.on_recorder,
                                     rc.latched_qos())
        self.startup_timer = rc.steady_timer(self, 0.05, self.check_startup)
        self.last_progress = (0, time.monotonic())
        rc.steady_timer(self, 1.0, self.check_stall)
        if not self.lockstep:
            rc.steady_timer(self, WALL_ADVANCE_S, self.advance)
        Diagnostics(self, lambda: node_report(self))
        preload.in_background()  # results.yaml's scipy, while the graph starts

    def prepare(self, p: dict) -> None:
        """The run of parameters `p` (the node's own, or a goal's): its sequencer and credit
        window; ParameterError (one line) when its schedule cannot run."""
        seq = sequencer_from_params(p)
        # The clock may run ahead by at most one averaging window: a command must never be
        # due at a sample that has already been produced.
        window = credit_window_samples(p, seq.steps)
        if p["use_sim_time"]:  # only the lockstep has a credit window
            check_window_fits_queue(self.get_name(), window, p["sample_topic_depth"])
        self.run_p, self.seq, self.steps, self.window = p, seq, seq.steps, window
        self.table_requests: dict[str, int] = {}  # commands sent per service (resends counted)
        self.window_step: Step | None = None

    @property
    def phase(self) -> str:
        """startup, then the sequencer's (command, settle, window, done), or failed; serving
        goals: idle between them, stopping at the end of each."""
        if self.failed:
            return "failed"
        if self.ending is not None:
            return "stopping"
        if not self.started_schedule:
            return "idle" if self.serving else "startup"
        return self.seq.phase

    # --- startup ------------------------------------------------------------------------------
    def check_startup(self) -> None:
        if self.started_schedule:
            return
        missing = [f"service {name}" for name in self.table.missing()]
        missing += [problem for t in STREAM_TYPES if (problem := stream_problem(self, t))]
        if missing:
            if time.monotonic() - self.started > self.p["startup_timeout_s"]:
                self.fail(f"timed out after {self.p['startup_timeout_s']} s waiting for "
                          + ", ".join(missing))
            return
        if not self.stream_qos:
            subscribe(self)
        if not recorder_ready(self):
            return
        self.startup_timer.cancel()
        self.grant(0)
        if self.p["autostart"]:
            self.started_schedule = True
            self.start_step()
        else:
            self.serving = RunAction(self)
            self.get_logger().info(f"ready: waiting for goals on {CALIBRATION_RUN}")

    def on_recorder(self, msg: RecorderStatus) -> None:
        self.recorder_streams = list(msg.streams)

    def check_stall(self) -> None:
        """Wall-clock watchdog: data must keep coming while a pose settles or averages."""
        done, since = self.last_progress
        arrived = sum(self.arrived.values())
        if arrived != done or self.phase not in ("settle", "window", "stopping"):
            self.last_progress = (arrived, time.monotonic())
        elif time.monotonic() - since > self.p["stall_timeout_s"]:
            self.fail(f"no data for {self.p['stall_timeout_s']} s on "
                      f"{', '.join(STREAM_TYPES)} (received {self.arrived}) while in phase "
                      f"'{self.phase}' of pose '{self.seq.step.label}'")

    # --- data ---------------------------------------------------------------------------------
    def sample_callback(self, topic: str) -> Callable[[bytes], None]:
        """The subscription callback of one stream (half a million calls per ideal.yaml
        run): in lockstep a closure over what it needs, at wall time on_sample."""
        if not self.lockstep:
            return lambda raw: self.on_sample(topic, raw)
        newest, arrived, rate_hz = self.newest, self.arrived, self.rate_hz
        joints = topic == JOINT_STATES

        def on_lockstep_sample(raw: bytes) -> None:
            """Samples go to the pure Sequencer by their stamps; it is advanced in bulk, once
            half a credit window is in or the clock's credit is used up (next_check)."""
            if self.failed:
                return
            stamp = header_stamp_ns(raw)
            arrived[topic] += 1
            if joints and self.ending is not None:
                self.ending.on_joints(stamp, raw)
            if self.collecting:
                self.seq.add(topic, stamp, raw)
            index = sample_index(stamp, rate_hz)
            if index > newest[topic]:
                newest[topic] = index  # processed() <= index + 1: no min() below it
                if index + 1 >= self.next_check and self.processed() >= self.next_check:
                    self.advance()
        return on_lockstep_sample

    def on_sample(self, topic: str, raw: bytes) -> None:
        """At wall time: samples go to the pure Sequencer by their stamps, with their
        arrival times; it is advanced every WALL_ADVANCE_S (a timer) or WALL_ADVANCE_SAMPLES."""
        if self.failed:
            return
        stamp = header_stamp_ns(raw)
        self.arrived[topic] += 1
        if self.ending is not None and topic == JOINT_STATES:
            self.ending.on_joints(stamp, raw)
        if self.collecting:
            self.seq.add(topic, stamp, raw, time.time_ns())
            self.waiting += 1
            if self.waiting >= WALL_ADVANCE_SAMPLES:
                self.advance()

    def processed(self) -> int:
        """Lockstep: samples received on both streams (the index of the first one missing)."""
        return min(self.newest.values()) + 1

    def advance(self) -> None:
        if self.failed or not self.started_schedule:
            return
        self.waiting = 0
        if self.ending is None:
            self.on_events(self.seq.advance())
        if self.command_waits and not self.failed and self.processed() >= self.hold:
            self.command_at_hold()
        if self.lockstep and not self.failed and self.started_schedule:
            self.grant_lockstep()

    def on_events(self, events: list[Event]) -> None:
        for event in events:
            if self.failed:
                return
            self.on_event(event)

    def on_event(self, event: Event) -> None:
        if event.kind == "window":
            if self.lockstep:
                self.window_step = self.seq.steps[event.step_index]
                self.hold = lockstep_hold(event, self.window_step, self.rate_hz)
            self.publish_progress(self.seq.window.start_ns)
        elif event.kind == "refused":  # retried, or left out: the others may still suffice
            self.get_logger().warning(event.message)
        elif event.kind == "retry":  # the same pose settles again: no table command
            self.get_logger().warning(event.message)
            self.publish_progress()
        elif event.kind == "timeout":
            self.fail(event.message)
        elif event.kind == "command":
            self.command_at_hold()
        elif event.kind == "done":
            self.complete()

    def grant_lockstep(self) -> None:
        """Credit: a credit window ahead while settling; while a window is open, never past
        the hold (moved on by the slack while the window is still open when all samples
        below it are in); none while a command is in flight."""
        done, phase = self.processed(), self.phase
        if phase == "window":
            self.hold = lockstep_extend(self.window_step, self.hold, done, self.rate_hz)
            credit = min(stepped_credit(done, self.window), self.hold)
        elif phase in ("settle", "stopping"):  # stopping: until the table is at rest
            credit = stepped_credit(done, self.window)
        else:
            credit = self.credit
        if credit > self.credit and (credit >= self.credit + credit_step(self.window)
                                     or credit == self.hold):
            self.grant(credit)
        self.next_check = min(self.credit, credit_due(done, self.window))
        if self.command_waits:  # advance once every sample below the hold is in
            self.next_check = self.hold

    def grant(self, credit: int) -> None:
        self.credit = max(self.credit, credit)
        self.pub_credit.publish(FlowCredit(consumer="calibration_node", credit=self.credit,
                                           processed=max(0, self.processed())))

    # --- schedule -----------------------------------------------------------------------------
    def command_at_hold(self) -> None:
        """The next step's command; in lockstep once every sample below the hold is in (the
        table's joint states show it has stepped there, the credit stops it there), so it
        acts at the hold, as the sequencer, the replay and the engine take it. Sent sooner,
        it could overtake the clock's last batch and act early (on a loaded host: at sample
        1750 of a hold at 1752)."""
        if self.lockstep and self.processed() < self.hold:
            self.command_waits = True
            self.grant(self.hold)
            self.next_check = self.hold
            return
        self.command_waits = False
        self.start_step()

    def start_step(self) -> None:
        """Send the current step's table command; settling starts once it is answered."""
        step = self.seq.step
        self.publish_progress()
        calls = [("move", move_request(step.positions))] if step.positions else []
        if step.spin_axis is not None:
            calls.append(("spin", spin_request(step.spin_axis, step.spin_rate)))
        call_chain(self, calls, self.begin_settle)

    def begin_settle(self) -> None:
        """The command acts: in lockstep at the hold (the clock is held there; step 0 at the
        first sample, or of a later goal at the credit where the last one left the clock),
        at wall time in the joint samples that arrive from now on."""
        if self.failed or self.ending is not None:
            return
        if self.lockstep and (self.seq.step_index > 0 or self.hold > 0):
            self.seq.command_effective(int(sample_stamp_ns(self.hold, self.rate_hz)) - 1)
            self.grant(stepped_credit(self.hold, self.window))
        else:
            self.seq.command_effective(None)
            self.grant(stepped_credit(max(0, self.processed()), self.window))
        self.publish_progress(self.seq.command_ns)  # where the command acts: for a replay
        self.next_check = 0
        self.advance()

    # --- result -------------------------------------------------------------------------------
    def publish_progress(self, stamp_ns: int | None = None) -> None:
        """/calibration/progress (and the runner's PROGRESS line). `stamp_ns`, the header
        stamp: in phase 'settle' the joint-state stamp after which the step's command acts,
        in phase 'window' the window's start, on the streams' clock (offline.py follows
        them in a bag); zero otherwise."""
        step, number = self.seq.step, self.seq.step_index + 1
        msg = CalibrationProgress(step=number, steps=len(self.steps), label=step.label,
                                  phase=self.phase)
        if self.serving is not None:
            self.serving.feedback(number, len(self.steps), step.label, self.phase)
        if stamp_ns is not None:
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
        self.pub_progress.publish(msg)
        elapsed = self.seq.seconds(self.seq.streams[JOINT_STATES].latest)
        print(log_lines.progress_line(number, len(self.steps), elapsed, self.phase, step.label),
              flush=True)

    def complete(self) -> None:
        if self.serving is not None:  # the goal's results once the table is at rest
            self.end_run("complete")
            return
        try:
            doc, estimates, table, warnings = online_document(self.run_p, self.seq,
                                                              self.table_requests)
        except UnderdeterminedError as exc:
            self.fail(f"no calibration from the poses averaged: {exc}")
            return
        for line in warnings:
            self.get_logger().error(line)
        self.deliver(doc, estimates, table)
        FinalStop(self, lambda: self._exit(0))
        print("CALIBRATION DONE", flush=True)

    def deliver(self, doc: dict, estimates: dict, table: dict | None) -> str:
        """results.yaml (at `results_path`, if set) and, with estimates, /calibration/result;
        the path written ('' = none)."""
        if self.p["results_path"]:
            results_schema.write(doc, self.p["results_path"])
        if estimates:
            self.pub_result.publish(result_message(estimates, table))
        return self.p["results_path"]

    # --- goals (autostart false: run_action) -------------------------------------------------
    def begin_run(self, p: dict) -> list[Step]:
        """A goal's run with parameters `p`: a new sequencer, then its first command; in
        lockstep that acts at the credit where the last run left the clock. Its steps."""
        self.prepare(p)
        self.collecting = self.started_schedule = True
        self.hold = self.credit
        self.command_at_hold()
        return self.steps

    def end_run(self, status: str, reason: str = "") -> None:
        """A goal's run ends (complete, cancelled, failed): every axis stops (RunEnd), then
        the result; a failure while it stops ends it at once."""
        if self.ending is None:
            self.collecting = False
            self.ending = RunEnd(self, status, reason)
            self.publish_progress()
            self.advance()  # lockstep: the clock goes on until the table is at rest
        elif status == "failed":
            self.ending.give_up(reason)

    def run_over(self) -> None:
        """After a goal's result: idle until the next one, or the node ends (a signal)."""
        self.ending, self.started_schedule = None, False
        if self.signalled is not None:
            self._exit(self.signalled)

    def on_signal(self, signum: int) -> None:
        """SIGINT / SIGTERM (run_node). At wall time with a run under way, every axis is
        stopped before the node ends (128 + signum), as the table's driver does on its own
        signal: an autostart run fails (FinalStop), a goal's run fails once the table is at
        rest (RunEnd). At once in lockstep (the twin's clock ends with its graph), with no
        run under way, or at a second signal."""
        code = 128 + signum
        if self.done.done():
            return
        if (self.lockstep or not self.started_schedule or self.signalled is not None
                or self.final_stop is not None):
            self.done.set_result(code)
            return
        self.signalled = code
        name = signal.Signals(signum).name
        self.get_logger().warning(f"{name}: every axis is stopped before the node ends "
                                  "(a second signal ends it at once)")
        if self.serving is None:
            self.fail(f"interrupted by {name}", code)
        elif self.ending is None:  # else the run's end under way ends the node (run_over)
            self.end_run("failed", f"interrupted by {name}")

    def fail(self, reason: str, code: int = 1) -> None:
        if self.failed:
            return
        if self.serving is not None and self.started_schedule:  # the goal fails, not the node
            self.get_logger().error(f"calibration goal failed: {reason}")
            self.end_run("failed", reason)
            return
        self.failed = True
        self.failure = reason
        self.get_logger().error(f"calibration failed: {reason}")
        print(f"CALIBRATION FAILED {reason}", flush=True)
        self.pub_result.publish(CalibrationResult(success=False, reason=reason))
        if self.started_schedule and not self.lockstep:
            FinalStop(self, lambda: self._exit(code))
        else:
            self._exit(code)

    def destroy_node(self) -> None:
        if self.serving is not None:  # a waitable: Node.destroy_node leaves it to its owner
            self.serving.server.destroy()
        super().destroy_node()

    def _exit(self, code: int) -> None:
        rc.wait_all_acked(self, (self.pub_result, self.pub_credit))
        if not self.done.done():
            self.done.set_result(code)


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(CalibrationNode, args))
