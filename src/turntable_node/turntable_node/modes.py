"""turntable_node's modes, one class each: what drives the clock, who publishes /joint_states
and how they are stamped, whether the ROS services are served, when a command takes effect
and what the diagnostics name the mode. TurntableNode (turntable_node.node) is the shared
core: servos, error models, eq (3)/(4), the truth batches, the request rules.

- Lockstep (use_sim_time): steps on each foundation batch of lab_env_node; one /joint_states
  per sample, stamped k / rate.
- WallClock: steps on a steady timer to the host clock; /joint_states as in lockstep.
- HardwareLike (`hardware.enabled`, wall time): /joint_states and the services as a real
  driver's (turntable_node.hardware); the truth batches keep their k / rate grid.
- AclServer (`acl_server.enabled`, wall time): the table served over ACL like its ACUTROL3000
  (turntable_node.acl_params): no services, no /joint_states (an ACL driver provides both).

The schema (check_hardware, check_acl_server) lets the last two run at wall time only and
never together, so `table_mode` picks one mode from the parameters.
"""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING

import numpy as np
from rclpy.qos import QoSProfile
from rclpy.service import Service

from lab_interfaces.msg import SampleBatch
from labtwin import ros_common as rc
from labtwin.angles import wrap_angle
from labtwin.lab_motion import JointMotion
from labtwin.params import publisher_queue_depth
from labtwin.sampling import sample_stamp_ns
from labtwin.topics import FOUNDATION_STATE, JOINT_STATES
from turntable_node import acl_grammar, acl_params, acl_tcp, config
from turntable_node.hardware import defer_responses, drop_generator

if TYPE_CHECKING:
    from turntable_node.node import TurntableNode


class TableMode:
    """The base: a mode of `node`; the defaults are the twin's own (per-sample joint states
    stamped k / rate, a command acting at the next sample)."""

    label = ""  # the diagnostics' "mode"
    serves_services = True  # the /turntable/* services exist

    def __init__(self, node: TurntableNode) -> None:
        self.node = node

    def joint_states_qos(self) -> QoSProfile | None:
        """The /joint_states publisher's QoS; None: the node publishes no /joint_states."""
        return rc.stream_qos(self.depth())

    def depth(self) -> int:
        """The /joint_states queue depth (labtwin.params.publisher_queue_depth)."""
        return publisher_queue_depth(self.node.p["sample_topic_depth"])

    def start(self, services: list[Service]) -> None:
        """Start the clock (and what else the mode runs) once the node's publishers and
        `services` exist."""
        raise NotImplementedError

    def started(self) -> bool:
        """Whether the clock runs (request_rules: before that a command waits at sample 0)."""
        return True

    def publish_joint_states(self, index: np.ndarray, measured: JointMotion) -> None:
        """The stepped samples' /joint_states (the resolvers' view), stamped k / rate."""
        node = self.node
        rc.publish_serialized(node.pub_js, node.js_serializer.build(
            sample_stamp_ns(index, node.rate_hz), {"position": wrap_angle(measured.position),
                                                    "velocity": measured.velocity}))
        node.published[JOINT_STATES] += len(index)

    def command_s(self) -> float:
        """Where a command takes effect: the next sample to be produced."""
        return self.node.now_s

    def status_s(self) -> float:
        """The instant a status request reports: the last produced sample."""
        return max(self.node.now_s - 1.0 / self.node.rate_hz, 0.0)

    def stop(self) -> None:
        """The node is being destroyed: stop what the mode runs besides the node."""


class Lockstep(TableMode):
    """use_sim_time: one step per foundation batch, so the table runs in lockstep with the
    lab (and its credit window) and forwards the end of stream."""

    label = "lockstep (sim time)"

    def start(self, services: list[Service]) -> None:
        node = self.node
        node.create_subscription(SampleBatch, FOUNDATION_STATE, self.on_foundation,
                                 rc.stream_qos(node.p["batch_topic_depth"]))

    def started(self) -> bool:
        return self.node.next_index > 0

    def on_foundation(self, msg: SampleBatch) -> None:
        node = self.node
        if msg.count == 0:  # end of stream: forward it, then finish
            node.ended = node.ended or f"ended (end of stream after {msg.first_index} samples)"
            node.publish_batches(msg.first_index, None)
            node.finish()
            return
        if msg.first_index != node.next_index:
            node.lost_samples += max(0, msg.first_index - node.next_index)
            node.get_logger().error(f"foundation batch starts at sample {msg.first_index}, "
                                    f"expected {node.next_index}: samples lost upstream")
        node.next_index = msg.first_index
        try:
            base = config.base_motion(rc.unpack_batch(msg), node.p["table.center_height_m"])
        except ValueError as exc:  # NaN, a tilt beyond small angles, a malformed batch
            node.get_logger().error(f"foundation batch at sample {msg.first_index} refused: "
                                    f"{exc}; stopping (no UUT motion from a corrupt base)")
            node.ended = node.ended or (f"stopped (foundation batch at sample "
                                        f"{msg.first_index} refused)")
            if not node.done.done():
                node.done.set_result(1)
            return
        node.step(msg.count, base)


class WallClock(TableMode):
    """use_sim_time false: steps on a steady timer up to the host clock's sample, at most
    ten timer batches at once (a stalled executor catches up in bounded steps)."""

    label = "wall clock"

    def start(self, services: list[Service]) -> None:
        node = self.node
        node.next_index = round(time.time() * node.rate_hz)
        rc.steady_timer(node, node.p["wall_batch_size"] / node.rate_hz, self.on_tick)

    def on_tick(self) -> None:
        node = self.node
        due = round(time.time() * node.rate_hz)
        if due > node.next_index:
            node.step(min(due - node.next_index, 10 * node.p["wall_batch_size"]))


class HardwareLike(WallClock):
    """hardware.*: /joint_states from a timer of their own, stamped with the host clock, a
    seeded fraction dropped, QoS `hardware.qos`; the services answer late; a command acts
    at the host clock of its arrival (turntable_node.hardware)."""

    label = "hardware-like"

    def joint_states_qos(self) -> QoSProfile | None:
        p = self.node.p
        return rc.named_qos(p["hardware.qos"], self.depth())

    def start(self, services: list[Service]) -> None:
        super().start(services)
        node, p = self.node, self.node.p
        self.drops = drop_generator(p["hardware.seed"], p["seed"])
        rc.steady_timer(node, 1.0 / p["hardware.joint_rate_hz"], self.on_joint_timer)
        if p["hardware.answer_delay_s"] > 0.0:
            defer_responses(node, services, p["hardware.answer_delay_s"])

    def publish_joint_states(self, index: np.ndarray, measured: JointMotion) -> None:
        """None per step: the joint-state timer publishes them."""

    def command_s(self) -> float:
        """The host clock at the request's arrival (joint states up to then are out
        already), never before the next sample."""
        return max(self.node.now_s, time.time())

    def status_s(self) -> float:
        """The controller's state now."""
        return time.time()

    def on_joint_timer(self) -> None:
        """One joint state stamped with the host clock now (timer jitter and all), the
        resolvers' view of the joints at that instant; a seeded fraction lost."""
        node = self.node
        stamp_ns = time.time_ns()
        if self.drops.random() < node.p["hardware.drop_probability"]:
            return
        t = stamp_ns * 1e-9
        _, measured = node.joints(np.array([t]), round(t * node.rate_hz))
        rc.publish_serialized(node.pub_js, node.js_serializer.build(
            np.array([stamp_ns]), {"position": wrap_angle(measured.position),
                                   "velocity": measured.velocity}))
        node.published[JOINT_STATES] += 1


class AclServer(WallClock):
    """acl_server.*: the emulator's thread commands the servos (under the node's
    servo_lock) at wall time; no services, no /joint_states."""

    serves_services = False

    def __init__(self, node: TurntableNode) -> None:
        super().__init__(node)
        self.server: acl_tcp.AclServer | None = None  # while it serves
        self.port = 0

    def joint_states_qos(self) -> QoSProfile | None:
        return None

    def publish_joint_states(self, index: np.ndarray, measured: JointMotion) -> None:
        """None: the ACL driver publishes them."""

    def start(self, services: list[Service]) -> None:
        super().start(services)
        node = self.node
        server = acl_params.server_from_params(node.p, node.servos, node.imperfections,
                                               lock=node.servo_lock)
        try:
            self.port = server.start()
        except acl_tcp.AclServerError as exc:
            raise rc.ParameterError(f"turntable_node.acl_server.port = "
                                    f"{node.p['acl_server.port']}: {exc}") from None
        self.server = server
        print(f"ACL_SERVER listening on {acl_grammar.HOST}:{self.port}", flush=True)

    @property
    def label(self) -> str:
        return f"ACL server on {acl_grammar.HOST}:{self.port}"

    def stop(self) -> None:
        """Stop serving, then one line ACL_STATS <json of the command counts>."""
        if self.server is not None:
            server, self.server = self.server, None
            server.stop()
            print(f"ACL_STATS {json.dumps(server.command_counts, sort_keys=True)}", flush=True)


def table_mode(node: TurntableNode) -> TableMode:
    """The mode `node`'s parameters (node.p) choose."""
    p = node.p
    if p["acl_server.enabled"]:
        return AclServer(node)
    if p["hardware.enabled"]:
        return HardwareLike(node)
    return Lockstep(node) if p["use_sim_time"] else WallClock(node)
