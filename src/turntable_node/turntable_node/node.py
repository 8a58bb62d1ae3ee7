"""turntable_node: the three-axis motion simulator (AC3350) of the twin.

Steps the gimbal servos in lockstep with the foundation batches of lab_env_node (or on a wall
timer when use_sim_time is false), serves the table's command services, publishes the measured
joint states per sample and, for the twin only, the true joint states and the true UUT motion
(eq (3)/(4)) in batches.

The servo trajectory is ideal; the error models of section 5 (turntable_node.imperfections)
turn it into the TRUE joint motion (rate stability, tracking error), which drives eq (3)/(4)
with the TRUE lab (section 4), the gimbals' non-orthogonality and wobble (Figure 9) and the
foundation's motion; /joint_states carry the MEASURED (resolver) view of it.

How it runs (the clock, the /joint_states, the services) is its mode, one strategy object
of turntable_node.modes: lockstep, wall clock, hardware-like (`hardware.enabled`: like a real
driver, turntable_node.hardware) or ACL server (`acl_server.enabled`: the table served over
ACL like its ACUTROL3000, turntable_node.acl_params); the twin's truth streams in every mode.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState

from lab_interfaces.msg import SampleBatch
from lab_interfaces.srv import GetAxesStatus, MoveAxes, SpinAxis, StopAxes
from labtwin import ros_common as rc
from labtwin.angles import wrap_angle
from labtwin.axis_errors import AxisTilts
from labtwin.bag_types import template_serializer
from labtwin.batch_channels import TRUE_JOINT_CHANNELS, TRUE_MOTION_CHANNELS, UUT_MOTION_CHANNELS
from labtwin.cdr import BatchSerializer
from labtwin.diagnostics import OK, WARN, Diagnostics, Report
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.lab_motion import BaseMotion, JointMotion
from labtwin.ros_params import read_parameters
from labtwin.table_interface import (
    answer,
    move_refusal,
    request_axes,
    spin_refusal,
    stop_refusal,
)
from labtwin.topics import (
    JOINT_STATES,
    SRV_MOVE,
    SRV_SPIN,
    SRV_STATUS,
    SRV_STOP,
    TRUE_JOINT_STATES,
    TRUE_UUT_MOTION,
)
from turntable_node import config
from turntable_node.modes import table_mode
from turntable_node.request_rules import request_refusal, table_state
from turntable_node.schema import SCHEMA, check_acl_server, check_hardware, check_payload
from turntable_node.table_motion import table_joints, uut_motion_parts

# /joint_states effort (N m): NaN = not measured. The servo model is kinematic (rate and
# acceleration limits, no gimbal inertia or friction), so it implies no drive torque.
UNMEASURED_EFFORT = (math.nan, math.nan, math.nan)


def joint_state_serializer(frame_id: str = "turntable_base") -> BatchSerializer:
    """Template JointState (outer, middle, inner) with marker values to find the offsets.

    effort is UNMEASURED_EFFORT, never empty: rmw_serialize pads a message that ends in an
    empty float64[] by 4 bytes, which strict CDR readers (rosbags) refuse."""
    msg = JointState()
    msg.header.frame_id = frame_id
    msg.name = list(JOINT_NAMES)
    msg.position = [1.0e300, 1.1e300, 1.2e300]
    msg.velocity = [2.0e300, 2.1e300, 2.2e300]
    msg.effort = list(UNMEASURED_EFFORT)
    return template_serializer(serialize_message(msg), "sensor_msgs/msg/JointState",
                               {"position": 1.0e300, "velocity": 2.0e300})


class TurntableNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("turntable_node", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA)
        check_payload(self.p)
        check_hardware(self.p)
        check_acl_server(self.p)
        self.mode = table_mode(self)
        self.servo_lock = threading.Lock()  # ACL mode: the server's thread commands the servos
        self.done: Future = Future()
        self.ended: str | None = None  # why no sample will follow (request_rules)
        self.rate_hz = self.p["sample_rate_hz"]
        self.servos = config.servos_from_params(self.p)
        self.lab, self.gimbals, self.imperfections = config.build(self.p)
        self.unbalance = config.unbalance(self.p)  # the acentric UUT's load (issue 17)
        self.mount = config.uut_mount(self.p)
        self.next_index = 0
        self.js_serializer = joint_state_serializer()
        depth = self.p["batch_topic_depth"]
        js_qos = self.mode.joint_states_qos()
        self.pub_js = None if js_qos is None else self.create_publisher(JointState, JOINT_STATES,
                                                                         js_qos)
        self.pub_true_js = self.create_publisher(SampleBatch, TRUE_JOINT_STATES,
                                                 rc.stream_qos(depth))
        self.pub_motion = self.create_publisher(SampleBatch, TRUE_UUT_MOTION,
                                                rc.stream_qos(depth))
        services = [] if not self.mode.serves_services else [
            self.create_service(MoveAxes, SRV_MOVE, self.on_move,
                                qos_profile=rc.service_qos()),
            self.create_service(SpinAxis, SRV_SPIN, self.on_spin,
                                qos_profile=rc.service_qos()),
            self.create_service(StopAxes, SRV_STOP, self.on_stop,
                                qos_profile=rc.service_qos()),
            self.create_service(GetAxesStatus, SRV_STATUS, self.on_status,
                                qos_profile=rc.service_qos())]
        self.published = {JOINT_STATES: 0, TRUE_UUT_MOTION: 0}  # samples (diagnostics)
        self.lost_samples = 0  # foundation samples missing upstream (lockstep)
        self.mode.start(services)
        Diagnostics(self, self.diagnostics)

    def diagnostics(self) -> Report:
        """Mode, each axis' servo mode, samples published, samples lost upstream."""
        mode = self.mode.label
        level = WARN if self.lost_samples else OK
        message = (f"{self.lost_samples} foundation samples lost upstream" if self.lost_samples
                   else "ended" if self.done.done() else f"running: {mode}")
        return Report(level, message, {
            "mode": mode, "sim_time_s": self.now_s,
            "axis_modes": {name: servo.mode for name, servo in self.servos.items()},
            "lost_samples": self.lost_samples}, dict(self.published))

    def on_signal(self, signum: int) -> None:
        self.ended = self.ended or f"stopping (signal {signum})"
        rc.end_on_signal(self.done, self.p["use_sim_time"], signum)

    def destroy_node(self) -> None:
        """Stops what the mode runs besides the node (ACL mode: its server) first."""
        self.mode.stop()
        super().destroy_node()

    # --- stepping -------------------------------------------------------------------------
    @property
    def now_s(self) -> float:
        """Sim time of the next sample to be produced: where a new command takes effect."""
        return self.next_index / self.rate_hz

    @property
    def command_s(self) -> float:
        """Where a command takes effect (the mode's rule: the next sample, or later)."""
        return self.mode.command_s()

    def joints(self, times: np.ndarray, first: int) -> tuple[JointMotion, JointMotion]:
        """(true, measured) joint motion at `times` (s); `first` = index of the first sample."""
        true, measured, _ = self.loaded_joints(times, first)
        return true, measured

    def loaded_joints(self, times: np.ndarray, first: int
                      ) -> tuple[JointMotion, JointMotion, AxisTilts | None]:
        """joints() and the bearings' tilts under the acentric UUT (None without: issue 17)."""
        with self.servo_lock:
            return table_joints(self.servos.values(), self.imperfections, self.unbalance,
                                self.lab, times, first)

    def motion(self, true: JointMotion, base: BaseMotion | None, tilts: AxisTilts | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """UUT rate and specific force and the foundation's part of each (table_motion)."""
        return uut_motion_parts(true, self.lab, self.mount, self.gimbals, base, tilts)

    def step(self, count: int, base: BaseMotion | None = None) -> None:
        first = self.next_index
        index = first + np.arange(count)
        times = index / self.rate_hz
        true, measured, tilts = self.loaded_joints(times, first)
        motion = self.motion(true, base, tilts)
        self.mode.publish_joint_states(index, measured)
        self.publish_batches(first, (true, *motion), disturbed=base is not None)
        self.next_index = first + count
        self.published[TRUE_UUT_MOTION] += count

    def publish_batches(self, first: int, data: tuple | None, disturbed: bool = True) -> None:
        """The true joint states and UUT motion of a step (None: the end of the stream);
        not `disturbed` (a foundation at rest): the disturbance channels, exactly zero, are
        left out (labtwin.batch_channels)."""
        if data is None:
            true_js, motion = {}, {}
        else:
            joints, *uut = data
            true_js = {name: (getattr(joints, name), unit) for name, unit in TRUE_JOINT_CHANNELS}
            kept = TRUE_MOTION_CHANNELS if disturbed else UUT_MOTION_CHANNELS
            motion = {name: (values, unit) for (name, unit), values in zip(kept, uut)}
        self.pub_true_js.publish(rc.pack_batch(SampleBatch(), first, self.rate_hz, true_js))
        self.pub_motion.publish(rc.pack_batch(SampleBatch(), first, self.rate_hz, motion))

    def finish(self) -> None:
        rc.wait_all_acked(self, [p for p in (self.pub_js, self.pub_true_js, self.pub_motion)
                                 if p is not None])
        if not self.done.done():
            self.done.set_result(0)

    # --- services ---------------------------------------------------------------------------
    def _refusal(self, request: str) -> str | None:
        """Why the node's state refuses `request` now (request_rules); None if served."""
        return request_refusal(request, table_state(not self.mode.serves_services, self.ended,
                                                    self.mode.started()))

    def on_move(self, request: MoveAxes.Request, response: MoveAxes.Response
                ) -> MoveAxes.Response:
        axes = request_axes(request.axes, JOINT_NAMES)
        positions = list(request.positions)
        reason = self._refusal("move") or move_refusal(axes, positions, JOINT_NAMES)
        if reason is None:
            t0 = self.command_s
            for axis, target in zip(axes, positions):
                self.servos[axis].move(t0, target)
        return answer(response, reason, f"move {dict(zip(axes, positions))}",
                      self.get_logger())

    def on_spin(self, request: SpinAxis.Request, response: SpinAxis.Response
                ) -> SpinAxis.Response:
        servo = self.servos.get(request.axis)
        limit = servo.limits.max_rate if servo is not None else None
        reason = self._refusal("spin") or spin_refusal(request.axis, request.rate, limit,
                                                       JOINT_NAMES)
        if reason is None:
            self.servos[request.axis].spin(self.command_s, request.rate)
        return answer(response, reason, f"spin {request.axis} at {request.rate} rad/s",
                      self.get_logger())

    def on_stop(self, request: StopAxes.Request, response: StopAxes.Response
                ) -> StopAxes.Response:
        axes = request_axes(request.axes, JOINT_NAMES)
        reason = self._refusal("stop") or stop_refusal(axes, JOINT_NAMES)
        if reason is None:
            t0 = self.command_s
            for axis in axes:
                self.servos[axis].stop(t0)
        return answer(response, reason, f"stop {axes}", self.get_logger())

    def on_status(self, _request: GetAxesStatus.Request, response: GetAxesStatus.Response
                  ) -> GetAxesStatus.Response:
        t = self.mode.status_s()  # the last produced sample; hardware-like: now
        response.axes = list(JOINT_NAMES)
        response.modes = [s.mode for s in self.servos.values()]
        response.settled = [s.settled(t) for s in self.servos.values()]
        # the resolvers' view at that instant, as a real table reports it
        _, measured = self.joints(np.array([t]), round(t * self.rate_hz))
        response.position = [float(p) for p in wrap_angle(measured.position[0])]
        response.velocity = [float(v) for v in measured.velocity[0]]
        response.all_settled = all(response.settled)
        return response


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(TurntableNode, args))
