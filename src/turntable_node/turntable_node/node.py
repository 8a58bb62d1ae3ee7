"""turntable_node: the three-axis motion simulator (AC3350) of the twin.

Steps the gimbal servos in lockstep with the foundation batches of lab_env_node (or on a wall
timer when use_sim_time is false), serves the table's command services, publishes the measured
joint states per sample and, for the twin only, the true joint states and the true UUT motion
(eq (3)/(4)) in batches.

The servo trajectory is ideal; the error models of section 5 (turntable_node.imperfections)
turn it into the TRUE joint motion (rate stability, tracking error), which drives eq (3)/(4)
with the TRUE lab (section 4), the gimbals' non-orthogonality and wobble (Figure 9) and the
foundation's motion; /joint_states carry the MEASURED (resolver) view of it.

With `hardware.enabled` (wall time only) /joint_states and the services behave like a real
driver's instead (turntable_node.hardware). With `acl_server.enabled` (wall time only) the
table is served over ACL like its ACUTROL3000 (turntable_node.acl_params): no services, no
/joint_states (an ACL driver provides both), the twin's truth streams as ever.
"""

from __future__ import annotations

import json
import math
import threading
import time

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
from labtwin.cdr import BatchSerializer, locate_double
from labtwin.diagnostics import OK, WARN, Diagnostics, Report
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import BaseMotion, JointMotion, Mount
from labtwin.ros_params import read_parameters
from labtwin.rotations import rot_zyx
from labtwin.sampling import sample_stamp_ns
from labtwin.table_interface import move_refusal, request_axes, spin_refusal, stop_refusal
from labtwin.topics import (
    FOUNDATION_STATE,
    JOINT_NAMES,
    JOINT_STATES,
    SRV_MOVE,
    SRV_SPIN,
    SRV_STATUS,
    SRV_STOP,
    TRUE_JOINT_STATES,
    TRUE_UUT_MOTION,
)
from turntable_node import acl_grammar, acl_params, acl_tcp, config
from turntable_node.hardware import defer_responses, drop_generator
from turntable_node.imperfections import apply
from turntable_node.request_rules import request_refusal, table_state
from turntable_node.schema import SCHEMA, check_acl_server, check_hardware, check_payload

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
    buf = serialize_message(msg)
    return BatchSerializer(buf, {"position": (locate_double(buf, 1.0e300), 3),
                                 "velocity": (locate_double(buf, 2.0e300), 3)})


class TurntableNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("turntable_node", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA)
        check_payload(self.p)
        check_hardware(self.p)
        check_acl_server(self.p)
        self.hardware = self.p["hardware.enabled"]
        acl_mode = self.p["acl_server.enabled"]
        self.acl: acl_tcp.AclServer | None = None
        self.servo_lock = threading.Lock()  # ACL mode: the server's thread commands the servos
        self.done: Future = Future()
        self.ended: str | None = None  # why no sample will follow (request_rules)
        self.rate_hz = self.p["sample_rate_hz"]
        self.servos = config.servos_from_params(self.p)
        self.lab, self.gimbals, self.imperfections = config.build(self.p)
        self.unbalance = config.unbalance(self.p)  # the acentric UUT's load (issue 17)
        roll, pitch, yaw = np.radians(self.p["uut.mount_rpy_deg"])
        self.mount = Mount(rot_zyx(yaw, pitch, roll), np.array(self.p["uut.lever_arm_m"]))
        self.next_index = 0
        self.js_serializer = joint_state_serializer()
        depth = self.p["batch_topic_depth"]
        js_depth = self.p["sample_topic_depth"]
        self.pub_js = None if acl_mode else self.create_publisher(JointState, JOINT_STATES, (
            rc.named_qos(self.p["hardware.qos"], js_depth) if self.hardware
            else rc.stream_qos(js_depth)))
        self.pub_true_js = self.create_publisher(SampleBatch, TRUE_JOINT_STATES,
                                                 rc.stream_qos(depth))
        self.pub_motion = self.create_publisher(SampleBatch, TRUE_UUT_MOTION,
                                                rc.stream_qos(depth))
        services = [] if acl_mode else [
            self.create_service(MoveAxes, SRV_MOVE, self.on_move,
                                qos_profile=rc.service_qos()),
            self.create_service(SpinAxis, SRV_SPIN, self.on_spin,
                                qos_profile=rc.service_qos()),
            self.create_service(StopAxes, SRV_STOP, self.on_stop,
                                qos_profile=rc.service_qos()),
            self.create_service(GetAxesStatus, SRV_STATUS, self.on_status,
                                qos_profile=rc.service_qos())]
        if self.p["use_sim_time"]:
            self.create_subscription(SampleBatch, FOUNDATION_STATE, self.on_foundation,
                                     rc.stream_qos(depth))
        else:
            self._wall_start = time.monotonic()
            self.next_index = round(time.time() * self.rate_hz)
            rc.steady_timer(self, self.p["wall_batch_size"] / self.rate_hz, self.on_wall_tick)
        if self.hardware:
            self.drops = drop_generator(self.p["hardware.seed"], self.p["seed"])
            rc.steady_timer(self, 1.0 / self.p["hardware.joint_rate_hz"], self.on_joint_timer)
            if self.p["hardware.answer_delay_s"] > 0.0:
                defer_responses(self, services, self.p["hardware.answer_delay_s"])
        if acl_mode:
            self.acl = self._serve_acl()
        self.published = {JOINT_STATES: 0, TRUE_UUT_MOTION: 0}  # samples (diagnostics)
        self.lost_samples = 0  # foundation samples missing upstream (lockstep)
        Diagnostics(self, self.diagnostics)

    def diagnostics(self) -> Report:
        """Mode, each axis' servo mode, samples published, samples lost upstream."""
        if self.acl is not None:
            mode = f"ACL server on {acl_grammar.HOST}:{self.acl.port}"
        else:
            mode = ("hardware-like" if self.hardware else
                    "lockstep (sim time)" if self.p["use_sim_time"] else "wall clock")
        level = WARN if self.lost_samples else OK
        message = (f"{self.lost_samples} foundation samples lost upstream" if self.lost_samples
                   else "ended" if self.done.done() else f"running: {mode}")
        return Report(level, message, {
            "mode": mode, "sim_time_s": self.now_s,
            "axis_modes": {name: servo.mode for name, servo in self.servos.items()},
            "lost_samples": self.lost_samples}, dict(self.published))

    def _serve_acl(self) -> acl_tcp.AclServer:
        """ACL mode: the emulator commands these servos (under servo_lock) at wall time."""
        server = acl_params.server_from_params(self.p, self.servos, self.imperfections,
                                               lock=self.servo_lock)
        try:
            port = server.start()
        except acl_tcp.AclServerError as exc:
            raise rc.ParameterError(f"turntable_node.acl_server.port = "
                                    f"{self.p['acl_server.port']}: {exc}") from None
        print(f"ACL_SERVER listening on {acl_grammar.HOST}:{port}", flush=True)
        return server

    def on_signal(self, signum: int) -> None:
        self.ended = self.ended or f"stopping (signal {signum})"
        rc.end_on_signal(self.done, self.p["use_sim_time"], signum)

    def destroy_node(self) -> None:
        """ACL mode: stop serving, then one line ACL_STATS <json of the command counts>."""
        if self.acl is not None:
            server, self.acl = self.acl, None
            server.stop()
            print(f"ACL_STATS {json.dumps(server.command_counts, sort_keys=True)}", flush=True)
        super().destroy_node()

    # --- stepping -------------------------------------------------------------------------
    @property
    def now_s(self) -> float:
        """Sim time of the next sample to be produced: where a new command takes effect."""
        return self.next_index / self.rate_hz

    @property
    def command_s(self) -> float:
        """Where a command takes effect: the next sample; in hardware mode the host clock at
        the request's arrival (joint states up to then are out already), never earlier."""
        return max(self.now_s, time.time()) if self.hardware else self.now_s

    def on_foundation(self, msg: SampleBatch) -> None:
        if msg.count == 0:  # end of stream: forward it, then finish
            self.ended = self.ended or f"ended (end of stream after {msg.first_index} samples)"
            self._publish_batches(msg.first_index, None)
            self._finish()
            return
        if msg.first_index != self.next_index:
            self.lost_samples += max(0, msg.first_index - self.next_index)
            self.get_logger().error(f"foundation batch starts at sample {msg.first_index}, "
                                    f"expected {self.next_index}: samples lost upstream")
        self.next_index = msg.first_index
        try:
            base = config.base_motion(rc.unpack_batch(msg), self.p["table.center_height_m"])
        except ValueError as exc:  # NaN, a tilt beyond small angles, a malformed batch
            self.get_logger().error(f"foundation batch at sample {msg.first_index} refused: "
                                    f"{exc}; stopping (no UUT motion from a corrupt base)")
            self.ended = self.ended or (f"stopped (foundation batch at sample "
                                        f"{msg.first_index} refused)")
            if not self.done.done():
                self.done.set_result(1)
            return
        self.step(msg.count, base)

    def on_wall_tick(self) -> None:
        due = round(time.time() * self.rate_hz)
        if due > self.next_index:
            self.step(min(due - self.next_index, 10 * self.p["wall_batch_size"]))

    def joints(self, times: np.ndarray, first: int) -> tuple[JointMotion, JointMotion]:
        """(true, measured) joint motion at `times` (s); `first` = index of the first sample."""
        true, measured, _ = self.loaded_joints(times, first)
        return true, measured

    def _commanded(self, times: np.ndarray) -> JointMotion:
        pva = [servo.evaluate(times) for servo in self.servos.values()]
        return JointMotion(*(np.stack([axis[i] for axis in pva], -1) for i in range(3)))

    def loaded_joints(self, times: np.ndarray, first: int
                      ) -> tuple[JointMotion, JointMotion, AxisTilts | None]:
        """joints() and the bearings' tilts under the acentric UUT (None without: issue 17)."""
        with self.servo_lock:
            ideal = self._commanded(times)
            load = (None if self.unbalance is None
                    else self.unbalance.response(times, self._commanded, self.lab))
        true, measured = apply(times, ideal, self.imperfections, first, load)
        return true, measured, None if load is None else load.tilts

    def motion(self, true: JointMotion, base: BaseMotion | None, tilts: AxisTilts | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """UUT rate and specific force (eq (3)/(4), true lab, gimbals, base), and the part of
        each due to the foundation's motion (with base minus without; zeros without base)."""
        omega, force = uut_motion(true, self.lab, self.mount, base=base, gimbals=self.gimbals,
                                  tilts=tilts)
        if base is None:
            return omega, force, np.zeros_like(omega), np.zeros_like(force)
        still_omega, still_force = uut_motion(true, self.lab, self.mount, gimbals=self.gimbals,
                                              tilts=tilts)
        return omega, force, omega - still_omega, force - still_force

    def step(self, count: int, base: BaseMotion | None = None) -> None:
        first = self.next_index
        index = first + np.arange(count)
        times = index / self.rate_hz
        true, measured, tilts = self.loaded_joints(times, first)
        motion = self.motion(true, base, tilts)
        if self.pub_js is not None and not self.hardware:  # else the timer or a driver does
            stamps = sample_stamp_ns(index, self.rate_hz)
            rc.publish_serialized(self.pub_js, self.js_serializer.build(
                stamps, {"position": wrap_angle(measured.position),
                         "velocity": measured.velocity}))
        self._publish_batches(first, (true, *motion))
        self.next_index = first + count
        self.published[TRUE_UUT_MOTION] += count
        if self.pub_js is not None and not self.hardware:
            self.published[JOINT_STATES] += count

    def on_joint_timer(self) -> None:
        """Hardware mode: one joint state stamped with the host clock now (timer jitter and
        all), the resolvers' view of the joints at that instant; a seeded fraction lost."""
        stamp_ns = time.time_ns()
        if self.drops.random() < self.p["hardware.drop_probability"]:
            return
        t = stamp_ns * 1e-9
        _, measured = self.joints(np.array([t]), round(t * self.rate_hz))
        rc.publish_serialized(self.pub_js, self.js_serializer.build(
            np.array([stamp_ns]), {"position": wrap_angle(measured.position),
                                   "velocity": measured.velocity}))
        self.published[JOINT_STATES] += 1

    def _publish_batches(self, first: int, data: tuple | None) -> None:
        if data is None:
            true_js, motion = {}, {}
        else:
            joints, omega, force, d_omega, d_force = data
            true_js = {"position": (joints.position, "rad"), "velocity": (joints.velocity, "rad/s"),
                       "acceleration": (joints.acceleration, "rad/s^2")}
            motion = {"angular_rate": (omega, "rad/s"), "specific_force": (force, "m/s^2"),
                      "disturbance_angular_rate": (d_omega, "rad/s"),
                      "disturbance_specific_force": (d_force, "m/s^2")}
        self.pub_true_js.publish(rc.pack_batch(SampleBatch(), first, self.rate_hz, true_js))
        self.pub_motion.publish(rc.pack_batch(SampleBatch(), first, self.rate_hz, motion))

    def _finish(self) -> None:
        rc.wait_all_acked(self, [p for p in (self.pub_js, self.pub_true_js, self.pub_motion)
                                 if p is not None])
        if not self.done.done():
            self.done.set_result(0)

    # --- services ---------------------------------------------------------------------------
    def _refusal(self, request: str) -> str | None:
        """Why the node's state refuses `request` now (request_rules); None if served."""
        started = self.next_index > 0 or not self.p["use_sim_time"]
        return request_refusal(request, table_state(self.acl is not None, self.ended, started))

    def on_move(self, request: MoveAxes.Request, response: MoveAxes.Response
                ) -> MoveAxes.Response:
        axes = request_axes(request.axes, JOINT_NAMES)
        positions = list(request.positions)
        reason = self._refusal("move") or move_refusal(axes, positions, JOINT_NAMES)
        if reason is None:
            t0 = self.command_s
            for axis, target in zip(axes, positions):
                self.servos[axis].move(t0, target)
        return self._respond(response, reason, f"move {dict(zip(axes, positions))}")

    def on_spin(self, request: SpinAxis.Request, response: SpinAxis.Response
                ) -> SpinAxis.Response:
        servo = self.servos.get(request.axis)
        limit = servo.limits.max_rate if servo is not None else None
        reason = self._refusal("spin") or spin_refusal(request.axis, request.rate, limit,
                                                       JOINT_NAMES)
        if reason is None:
            self.servos[request.axis].spin(self.command_s, request.rate)
        return self._respond(response, reason, f"spin {request.axis} at {request.rate} rad/s")

    def on_stop(self, request: StopAxes.Request, response: StopAxes.Response
                ) -> StopAxes.Response:
        axes = request_axes(request.axes, JOINT_NAMES)
        reason = self._refusal("stop") or stop_refusal(axes, JOINT_NAMES)
        if reason is None:
            t0 = self.command_s
            for axis in axes:
                self.servos[axis].stop(t0)
        return self._respond(response, reason, f"stop {axes}")

    def _respond(self, response, reason: str | None, what: str):
        response.success = reason is None
        response.reason = reason or ""
        if reason:
            self.get_logger().warning(f"refused {what}: {reason}")
        return response

    def on_status(self, _request: GetAxesStatus.Request, response: GetAxesStatus.Response
                  ) -> GetAxesStatus.Response:
        # hardware mode: the controller's state now; else the last produced sample
        t = time.time() if self.hardware else max(self.now_s - 1.0 / self.rate_hz, 0.0)
        response.axes = list(JOINT_NAMES)
        response.modes = [s.mode for s in self.servos.values()]
        response.settled = [s.settled(t) for s in self.servos.values()]
        # the resolver's view of the last produced sample, as a real table reports it
        _, measured = self.joints(np.array([t]), round(t * self.rate_hz))
        response.position = [float(p) for p in wrap_angle(measured.position[0])]
        response.velocity = [float(v) for v in measured.velocity[0]]
        response.all_settled = all(response.settled)
        return response


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(TurntableNode, args))
