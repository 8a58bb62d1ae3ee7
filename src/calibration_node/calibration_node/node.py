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
"""

from __future__ import annotations

import time
from pathlib import Path

import yaml
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_policy_name_from_kind
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState

from calibration_node import procedure
from calibration_node.schema import SCHEMA
from calibration_node.sequencer import Event, RunFeed, run_block, sequencer_from_params
from lab_interfaces.msg import CalibrationProgress, CalibrationResult, FlowCredit
from lab_interfaces.srv import MoveAxes, SpinAxis, StopAxes
from labtwin import ros_common as rc
from labtwin.cdr import header_stamp_ns
from labtwin.estimation import UnderdeterminedError
from labtwin.sampling import sample_index
from labtwin.schedule import Step

SERVICE_TIMEOUT_S = 2.0  # wall time to wait for the table's answer before asking again
SERVICE_RETRIES = 5
STREAM_TYPES = {rc.IMU_DATA: "sensor_msgs/msg/Imu", rc.JOINT_STATES: "sensor_msgs/msg/JointState"}


def qos_text(qos: QoSProfile) -> str:
    """'RELIABLE, TRANSIENT_LOCAL, KEEP_LAST depth 4000' (names as ros2 topic info shows)."""
    return (f"{qos.reliability.name}, {qos.durability.name}, {qos.history.name} "
            f"depth {qos.depth}")


def incompatibility(offered: QoSProfile, expected: QoSProfile) -> str | None:
    """Why a publisher's QoS cannot feed a subscription of `expected` QoS, or None (the
    DDS request/offer rules for reliability and durability)."""
    reasons = []
    if (expected.reliability == ReliabilityPolicy.RELIABLE
            and offered.reliability == ReliabilityPolicy.BEST_EFFORT):
        reasons.append("reliability BEST_EFFORT, expected RELIABLE")
    if (expected.durability == DurabilityPolicy.TRANSIENT_LOCAL
            and offered.durability == DurabilityPolicy.VOLATILE):
        reasons.append("durability VOLATILE, expected TRANSIENT_LOCAL")
    return "; ".join(reasons) or None


class CalibrationNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("calibration_node", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = rc.read_parameters(self, SCHEMA)
        self.done: Future = Future()
        self.rate_hz = self.p["sample_rate_hz"]
        self.seq = sequencer_from_params(self.p)
        self.steps: list[Step] = self.seq.steps
        # The clock may run ahead by at most one averaging window: a command must never be
        # due at a sample that has already been produced.
        shortest = min(s.window_samples(self.rate_hz) for s in self.steps)
        self.window = min(max(1, round(self.p["credit_window_s"] * self.rate_hz)), shortest)
        rc.check_window_fits_queue(self.get_name(), self.window, self.p["sample_topic_depth"])
        # Window samples go in runs of at most a quarter credit window: credit is granted
        # per quarter window of processed samples, so a pending run never holds the clock.
        self.feed = RunFeed(self.seq, self.on_events, max_run=self.window // 4)
        self.stream_qos = rc.stream_qos(self.p["sample_topic_depth"])
        self.qos_events: dict[str, str] = {}  # topic -> incompatible policy DDS reported
        for msg_type, topic, callback in ((Imu, rc.IMU_DATA, self.on_imu),
                                          (JointState, rc.JOINT_STATES, self.on_joints)):
            events = SubscriptionEventCallbacks(
                incompatible_qos=lambda status, topic=topic: self.on_incompatible(topic, status))
            self.create_subscription(msg_type, topic, callback, self.stream_qos, raw=True,
                                     event_callbacks=events)
        self.pub_credit = self.create_publisher(FlowCredit, rc.FLOW_CREDIT, rc.credit_qos())
        self.pub_progress = self.create_publisher(CalibrationProgress, rc.CALIBRATION_PROGRESS,
                                                  rc.control_qos())
        self.pub_result = self.create_publisher(CalibrationResult, rc.CALIBRATION_RESULT,
                                                rc.latched_qos())
        self.table = {"move": self.create_client(MoveAxes, rc.SRV_MOVE),
                        "spin": self.create_client(SpinAxis, rc.SRV_SPIN),
                        "stop": self.create_client(StopAxes, rc.SRV_STOP)}
        self.started_schedule = False
        self.failed = False
        self.failure = ""  # why the calibration failed (also on /calibration/result)
        self.credit = 0
        self.started = time.monotonic()
        self.startup_timer = rc.steady_timer(self, 0.05, self.check_startup)
        self.last_progress = (0, time.monotonic())
        rc.steady_timer(self, 1.0, self.check_stall)

    @property
    def phase(self) -> str:
        """startup, then the sequencer's (command, settle, window, done), or failed."""
        if self.failed:
            return "failed"
        return self.seq.phase if self.started_schedule else "startup"

    # --- startup ------------------------------------------------------------------------------
    def check_startup(self) -> None:
        if self.started_schedule:
            return
        missing = [f"service {c.srv_name}" for c in self.table.values()
                   if not c.service_is_ready()]
        missing += [problem for t in STREAM_TYPES if (problem := self.stream_problem(t))]
        if not missing:
            self.startup_timer.cancel()
            self.started_schedule = True
            self.grant(0)
            self.start_step()
        elif time.monotonic() - self.started > self.p["startup_timeout_s"]:
            self.fail(f"timed out after {self.p['startup_timeout_s']} s waiting for "
                      + ", ".join(missing))

    def stream_problem(self, topic: str) -> str | None:
        """None if `topic` has a publisher this node can match, else what is wrong with it:
        no publisher, or only publishers of another type or incompatible QoS (named)."""
        expected = f"{STREAM_TYPES[topic]} with QoS {qos_text(self.stream_qos)}"
        infos = self.get_publishers_info_by_topic(topic)
        bad = []
        for info in infos:
            why = incompatibility(info.qos_profile, self.stream_qos)
            if info.topic_type != STREAM_TYPES[topic]:
                why = f"type {info.topic_type}"
            if why is None:
                return None
            offered = info.qos_profile  # discovery carries no history / depth
            bad.append(f"node '{info.node_namespace.rstrip('/')}/{info.node_name}' offers "
                       f"{offered.reliability.name}, {offered.durability.name} ({why})")
        if not infos:
            return f"topic {topic} (no publisher; expected {expected})"
        event = self.qos_events.get(topic)
        return (f"topic {topic} (publisher(s) with incompatible QoS: {'; '.join(bad)}; "
                f"expected {expected}" + (f"; DDS reports incompatible {event}" if event
                                          else "") + ")")

    def on_incompatible(self, topic: str, status: object) -> None:
        """DDS found a publisher on `topic` whose QoS cannot match ours: say so at once."""
        policy = qos_policy_name_from_kind(status.last_policy_kind)
        self.qos_events[topic] = policy
        self.get_logger().warning(f"{topic}: a publisher offers an incompatible {policy} QoS "
                                  f"policy: expected {qos_text(self.stream_qos)}")

    def check_stall(self) -> None:
        """Wall-clock watchdog: data must keep coming while a pose settles or averages."""
        done, since = self.last_progress
        if self.processed() != done or self.phase not in ("settle", "window"):
            self.last_progress = (self.processed(), time.monotonic())
        elif time.monotonic() - since > self.p["stall_timeout_s"]:
            quiet = [t for t, n in self.seq.next_index.items() if n is None or n <= done]
            self.fail(f"no data for {self.p['stall_timeout_s']} s on {', '.join(quiet)} "
                      "(expected RELIABLE samples at sample_rate_hz) while in phase "
                      f"'{self.phase}' of pose '{self.seq.step.label}'")

    # --- data ---------------------------------------------------------------------------------
    def on_imu(self, raw: bytes) -> None:
        self.on_sample(rc.IMU_DATA, raw)

    def on_joints(self, raw: bytes) -> None:
        self.on_sample(rc.JOINT_STATES, raw)

    def on_sample(self, topic: str, raw: bytes) -> None:
        """Step sequencing is the pure Sequencer's (shared with the offline replay, through
        the same RunFeed); the node turns its events into table commands, progress, credit
        and the result."""
        if self.failed:
            return
        self.feed.add(topic, sample_index(header_stamp_ns(raw), self.rate_hz), raw)
        if topic not in self.feed.runs:  # a sample held in a run changes no count yet
            self.advance()

    def on_events(self, events: list[Event]) -> None:
        for event in events:
            if self.failed:
                return
            self.on_event(event)

    def on_event(self, event: Event) -> None:
        if event.kind == "gap":  # the window check refuses to average one
            self.get_logger().error(event.message)
        elif event.kind == "settle":
            self.grant(event.index + self.window)
        elif event.kind == "window":
            self.publish_progress()
        elif event.kind in ("refused", "timeout"):
            self.fail(event.message)
        elif event.kind == "command":
            self.start_step()
        elif event.kind == "done":
            self.complete()

    def processed(self) -> int:
        """Samples received on both streams (the index of the first one still missing)."""
        return self.seq.processed()

    def advance(self) -> None:
        if self.phase in ("settle", "window"):
            done = self.processed()
            hold = self.seq.window_end + 1 if self.phase == "window" else None
            credit = done + self.window if hold is None else min(done + self.window, hold)
            if credit > self.credit and (credit >= self.credit + self.window // 4
                                         or credit == hold):
                self.grant(credit)

    def grant(self, credit: int) -> None:
        self.credit = max(self.credit, credit)
        self.pub_credit.publish(FlowCredit(consumer="calibration_node", credit=self.credit,
                                           processed=self.processed()))

    # --- schedule -----------------------------------------------------------------------------
    def start_step(self) -> None:
        """Send the current step's table command; settling starts once it is answered."""
        step = self.seq.step
        self.publish_progress()
        calls = []
        if step.positions:
            calls.append(("move", MoveAxes.Request(axes=list(step.positions),
                                                   positions=list(step.positions.values()))))
        if step.spin_axis is not None:
            calls.append(("spin", SpinAxis.Request(axis=step.spin_axis, rate=step.spin_rate)))
        self.call_chain(calls, self.begin_settle)

    def call_chain(self, calls: list, then) -> None:
        if not calls:
            then()
            return
        name, request = calls[0]
        client = self.table[name]

        def on_response(future: Future) -> None:
            if future.cancelled():
                return
            self.destroy_timer(timer)
            response = future.result()
            if not response.success:
                self.fail(f"turntable refused {name} {request}: {response.reason}")
                return
            self.call_chain(calls[1:], then)

        def send() -> Future:
            future = client.call_async(request)
            future.add_done_callback(on_response)
            return future

        def on_timeout() -> None:
            # A request sent right after discovery can be lost (the reply path not matched
            # yet); commands are idempotent and the twin's clock waits, so send it again.
            nonlocal pending, attempts
            pending.cancel()
            client.remove_pending_request(pending)
            if attempts > SERVICE_RETRIES:
                timer.cancel()
                self.fail(f"no answer from {client.srv_name} after {attempts} attempts")
                return
            attempts += 1
            pending = send()

        attempts = 1  # requests sent
        pending = send()
        timer = rc.steady_timer(self, SERVICE_TIMEOUT_S, on_timeout)

    def begin_settle(self) -> None:
        if self.failed:
            return
        # At wall time the first command may precede any data: settling starts then at the
        # first sample that arrives. In lockstep the clock holds at the command index.
        started = None not in self.seq.next_index.values()
        index = self.processed() if started else None
        lockstep = self.seq.lockstep_index()
        if self.p["use_sim_time"] and started and lockstep is not None and index != lockstep:
            self.get_logger().error(f"command of pose '{self.seq.step.label}' acts at sample "
                                    f"{index}, expected {lockstep} (lockstep): the offline "
                                    "replay of this run will not match")
        self.seq.command_effective(index)
        self.grant((index or 0) + self.window)  # the twin's first samples: 0 .. window - 1

    # --- result -------------------------------------------------------------------------------
    def publish_progress(self) -> None:
        step, number = self.seq.step, self.seq.step_index + 1
        msg = CalibrationProgress(step=number, steps=len(self.steps), label=step.label,
                                  phase=self.phase)
        self.pub_progress.publish(msg)
        print(f"PROGRESS step={number} steps={len(self.steps)} "
              f"sim_time={self.processed() / self.rate_hz:.3f} phase={self.phase} "
              f"label={step.label}", flush=True)

    def complete(self) -> None:
        try:
            estimates = procedure.estimate(self.seq.poses,
                                           self.p["estimate_g_sensitivity"])
        except UnderdeterminedError as exc:
            self.fail(str(exc))
            return
        doc = procedure.results_document(estimates, self.seq.poses)
        doc["run"] = run_block(self.p, self.seq)
        if self.p["results_path"]:
            path = Path(self.p["results_path"])
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(yaml.safe_dump(doc, sort_keys=False))
            tmp.replace(path)  # atomic: a reader never sees half a results.yaml
        self.pub_result.publish(self.result_message(estimates))
        self.table["stop"].call_async(StopAxes.Request()).add_done_callback(
            lambda _f: self._exit(0))
        print("CALIBRATION DONE", flush=True)

    def result_message(self, estimates: dict) -> CalibrationResult:
        msg = CalibrationResult(success=True)
        for name, est in estimates.items():
            for block, (b, s, m) in ((name, (est.bias, est.scale_factor, est.misalignment)),
                                     (f"{name}_sigma", (est.bias_sigma, est.scale_factor_sigma,
                                                        est.misalignment_sigma))):
                target = getattr(msg, block)
                target.bias, target.scale_factor = b.tolist(), s.tolist()
                target.misalignment = m.ravel().tolist()
        gyro = estimates.get("gyro")
        if gyro is not None and gyro.g_sensitivity is not None:
            msg.gyro_g_sensitivity = gyro.g_sensitivity.ravel().tolist()
            msg.gyro_g_sensitivity_sigma = gyro.g_sensitivity_sigma.ravel().tolist()
        return msg

    def fail(self, reason: str) -> None:
        if self.failed:
            return
        self.failed = True
        self.failure = reason
        self.get_logger().error(f"calibration failed: {reason}")
        print(f"CALIBRATION FAILED {reason}", flush=True)
        self.pub_result.publish(CalibrationResult(success=False, reason=reason))
        self._exit(1)

    def _exit(self, code: int) -> None:
        for pub in (self.pub_result, self.pub_credit):
            pub.wait_for_all_acked(rc.ACK_TIMEOUT)
        if not self.done.done():
            self.done.set_result(code)


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(CalibrationNode, args))
