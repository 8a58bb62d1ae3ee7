"""lab_env_node: the sim clock master and the laboratory environment.

Publishes /clock and, per batch of samples, the ground motion and the foundation state at the
table's mount point (lab_env_node.environment: ground waves eq (1), direct loads, the floating
foundation of Figure 3). Lockstep: sample k is produced only while k < the flow credit of every
consumer named in `consumers`, so nothing is dropped and the result does not depend on the
machine's speed (README "Time and lockstep").

The unbalance (centrifugal) load and the drives' reaction moments need the gimbal states:
the node then also waits, before each
batch, for the turntable's true joint states up to the sample before it, and propagates that
last state through the batch at constant acceleration. A batch is thus one batch behind any
change of the servo's acceleration (0.25 s at 100 samples and 400 Hz; smaller batches, less
lag), but it stays deterministic: it never depends on which message happened to arrive first.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from lab_env_node.credit_rules import CreditLog, credit_refusal
from lab_env_node.lab_model import carried_joints, lab_model
from lab_env_node.schema import OPEN_PREFIXES, SCHEMA, environment_config, window_history_error
from lab_interfaces.msg import FlowCredit, SampleBatch
from labtwin import ros_common as rc
from labtwin.diagnostics import OK, WARN, Diagnostics, Report
from labtwin.ros_params import read_parameters
from labtwin.sampling import sample_stamp_ns
from labtwin.topics import CLOCK, FLOW_CREDIT, FOUNDATION_STATE, GROUND_MOTION, TRUE_JOINT_STATES


class LabEnvNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("lab_env_node", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA, OPEN_PREFIXES)
        self.done: Future = Future()
        self.rate_hz = self.p["sample_rate_hz"]
        config = environment_config(self.p)
        self.model = lab_model(config, self.rate_hz)
        self.next_index = 0
        # Last true joint state (index, (position, velocity, acceleration)) for the unbalance.
        self.joints: tuple[int, tuple] = (-1, (np.zeros(3), np.zeros(3), np.zeros(3)))
        self.cache: tuple[int, dict, dict] | None = None
        self.credits: dict[str, int] = {}
        self.stopping = False
        self.credit_log = CreditLog()  # refused credits: counted, logged throttled
        self.wall_start: float | None = None
        depth = self.p["batch_topic_depth"]
        self.pub_clock = self.create_publisher(Clock, CLOCK, 10)
        self.pub_ground = self.create_publisher(SampleBatch, GROUND_MOTION, rc.stream_qos(depth))
        self.pub_foundation = self.create_publisher(SampleBatch, FOUNDATION_STATE,
                                                    rc.stream_qos(depth))
        # KEEP_LAST depth 10 on our side: each consumer's latched last credit arrives on match.
        credit_qos = rc.credit_qos()
        credit_qos.depth = 10
        self.create_subscription(FlowCredit, FLOW_CREDIT, self.on_credit, credit_qos)
        if self.model.needs_joints:
            self.create_subscription(SampleBatch, TRUE_JOINT_STATES, self.on_joints,
                                     rc.stream_qos(depth))
        # Flat out, credits drive production; a paced run also needs a clock to wait for.
        rc.steady_timer(self, 0.005 if self.p["pace_rtf"] > 0 else 0.1, self.produce)
        self.reported_index = -1  # diagnostics: next_index at the last report
        Diagnostics(self, self.diagnostics)

    def diagnostics(self) -> Report:
        """State, sim time, each consumer's credit; WARN while production stands still,
        naming what holds it (a consumer's credit, the true joint states)."""
        moved, self.reported_index = self.next_index != self.reported_index, self.next_index
        missing = [c for c in self.p["consumers"] if c not in self.credits]
        credit = min(self.credits.values()) if self.credits and not missing else None
        if self.done.done():
            level, state = OK, f"ended after {self.next_index} samples"
        elif self.stopping:
            level, state = WARN, "stopping (signal)"
        elif missing:
            level, state = WARN, f"waiting for the first credit of {', '.join(missing)}"
        elif moved:
            level, state = OK, "producing"
        elif credit is not None and self.next_index >= credit:
            holder = min(self.credits, key=self.credits.get)
            level, state = WARN, f"held by the credit of {holder} (sample {credit})"
        else:
            level, state = WARN, "waiting for the true joint states (unbalance load)"
        return Report(level, state, {
            "state": state, "sim_time_s": self.next_index / self.rate_hz,
            "samples_produced": self.next_index, "credit": dict(self.credits),
            "credit_ahead_samples": None if credit is None else credit - self.next_index,
            "pace_rtf": self.p["pace_rtf"],
            "environment": type(self.model).__name__,
            "credits_refused": dict(self.credit_log.counts),
            "last_refused_credit": self.credit_log.last_reason},
            {FOUNDATION_STATE: self.next_index})

    def on_credit(self, msg: FlowCredit) -> None:
        """Take a consumer's credit (credit_rules: who, when, never back, never beyond the
        samples produced); a refused one is counted and logged, production unmoved."""
        refusal = credit_refusal(
            msg.consumer, int(msg.credit), int(msg.processed), consumers=self.p["consumers"],
            credits=self.credits, produced=self.next_index,
            producing=not (self.done.done() or self.stopping))
        if refusal is not None:
            line = self.credit_log.refused(msg.consumer, refusal, time.monotonic())
            if line:
                self.get_logger().warning(f"refused {line}")
            return
        if not self.window_fits_history(msg):
            self.done.set_result(2)
            return
        self.credits[msg.consumer] = max(self.credits.get(msg.consumer, 0), int(msg.credit))
        self.produce()

    def window_fits_history(self, msg: FlowCredit) -> bool:
        """A downstream subscription that matches late (turntable <- foundation state,
        imu <- true UUT motion) gets only the last batch_topic_depth batches (TRANSIENT_LOCAL).
        Until it has matched, no consumer processes anything, so production stops at the
        consumers' first credit window: a window, in batches, must fit the history."""
        error = window_history_error(msg.consumer, int(msg.credit) - int(msg.processed),
                                     self.p["batch_size"], self.p["batch_topic_depth"])
        if error:
            self.get_logger().error(error)
        return error is None

    def on_joints(self, msg: SampleBatch) -> None:
        if msg.count == 0:
            return
        data = rc.unpack_batch(msg)
        last = msg.first_index + msg.count - 1
        self.joints = (last, tuple(data[name][-1].copy()
                                   for name in ("position", "velocity", "acceleration")))
        self.produce()

    def joints_ready(self) -> bool:
        """The unbalance load of a block needs the true joints up to the sample before it."""
        if not self.model.needs_joints or (self.cache and self.cache[0] == self.block_start()):
            return True
        return self.joints[0] >= self.block_start() - 1

    def batch_joints(self, first: int, count: int) -> tuple | None:
        """True joints over samples first.. : the last known state carried forward."""
        if not self.model.needs_joints:
            return None
        return carried_joints(self.joints, first, count, self.rate_hz)

    def on_signal(self, _signum: int) -> None:
        self.stopping = True

    def allowed(self) -> int:
        """Samples that may exist now: the smallest credit, and the pacing limit."""
        if self.stopping or set(self.p["consumers"]) - set(self.credits):
            return self.next_index
        limit = min(self.credits.values())
        if self.p["pace_rtf"] > 0.0:
            if self.wall_start is None:
                self.wall_start = time.monotonic()
            elapsed = time.monotonic() - self.wall_start
            paced = int(elapsed * self.p["pace_rtf"] * self.rate_hz) + 1
            # In whole blocks, as flat out: a subscriber matched late keeps only its QoS
            # depth of messages (TRANSIENT_LOCAL), so a paced run must not send more of them.
            limit = min(limit, paced - paced % self.p["batch_size"])
        return limit

    def produce(self) -> None:
        if self.stopping:
            self.finish()
            return
        limit = self.allowed()
        while self.next_index < limit and self.joints_ready():
            block_end = self.block_start() + self.p["batch_size"]
            self.publish_batch(min(block_end, limit) - self.next_index)

    def block_start(self) -> int:
        return self.next_index - self.next_index % self.p["batch_size"]

    def block(self) -> tuple[int, dict, dict]:
        """The model's output for the aligned block of batch_size samples holding next_index.

        The model always steps whole aligned blocks, however the credits happen to split
        them into batches: its floating-point results (matrix products over a block) then
        never depend on message timing.
        """
        start = self.block_start()
        if self.cache is None or self.cache[0] != start:
            size = self.p["batch_size"]
            self.cache = (start, *self.model.step(size, self.batch_joints(start, size)))
        return self.cache

    def publish_batch(self, count: int) -> None:
        first = self.next_index
        start, ground_block, foundation_block = self.block()
        part = slice(first - start, first - start + count)
        ground = {name: (data[part], unit) for name, (data, unit) in ground_block.items()}
        foundation = {name: (data[part], unit) for name, (data, unit) in foundation_block.items()}
        clock = Clock()
        stamp_ns = int(sample_stamp_ns(first + count - 1, self.rate_hz))
        clock.clock.sec, clock.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.pub_clock.publish(clock)
        self.pub_ground.publish(rc.pack_batch(SampleBatch(), first, self.rate_hz, ground, count))
        self.pub_foundation.publish(rc.pack_batch(SampleBatch(), first, self.rate_hz, foundation,
                                                    count))
        self.next_index = first + count

    def finish(self) -> None:
        """End of stream: an empty batch at the next index tells every node downstream."""
        if self.done.done():
            return
        for pub in (self.pub_ground, self.pub_foundation):
            pub.publish(rc.pack_batch(SampleBatch(), self.next_index, self.rate_hz, {}))
        rc.wait_all_acked(self, (self.pub_ground, self.pub_foundation))
        self.get_logger().info(f"end of stream after {self.next_index} samples")
        self.done.set_result(0)


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(LabEnvNode, args))
