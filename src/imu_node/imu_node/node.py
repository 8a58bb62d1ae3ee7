"""imu_node: the unit under test. Turns the true UUT motion into sensor_msgs/Imu on /imu/data
with the UUT's errors: eq (7)/(8) for `grade: ideal`, else the full model of eq (5)/(6) with
Allan-deviation noise (imu_node.ieee647). Publishes the injected deterministic errors once
(transient-local) so the runner can fill results.yaml's `truth` block from the bag.

With `hardware.enabled` (wall time only) /imu/data is what a real IMU driver sends instead:
samples on the device's own clock and rate (imu_node.hardware), emitted from a wall timer.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.task import Future
from sensor_msgs.msg import Imu

from imu_node.hardware import DeviceClock, DeviceSampler
from imu_node.schema import OPEN_PREFIXES, SCHEMA, check_hardware
from imu_node.uut import Uut, noise_variance
from lab_interfaces.msg import ImuErrors, SampleBatch
from labtwin import ros_common as rc
from labtwin.bag_types import template_serializer
from labtwin.cdr import BatchSerializer
from labtwin.diagnostics import OK, WARN, Diagnostics, Report
from labtwin.estimation import SENSORS
from labtwin.params import publisher_queue_depth
from labtwin.ros_params import read_parameters
from labtwin.sampling import sample_stamp_ns
from labtwin.topics import IMU_DATA, IMU_INJECTED_ERRORS, TRUE_UUT_MOTION

HARDWARE_TICK_S = 0.01  # hardware mode: wall time between emissions of the covered samples
NOISE_STREAM = 0x1E0  # seed key of drops and stamp jitter: independent of the table's drops


def imu_serializer(frame_id: str, gyro_var: float = 0.0, accel_var: float = 0.0
                   ) -> BatchSerializer:
    """Template Imu: orientation unknown (orientation_covariance[0] = -1, the message's own
    convention), diagonal covariances of the per-sample noise, marker values to find the
    offsets of the vectors."""
    msg = Imu()
    msg.header.frame_id = frame_id
    for i in (0, 4, 8):
        msg.angular_velocity_covariance[i] = gyro_var
        msg.linear_acceleration_covariance[i] = accel_var
    msg.orientation.w = 0.0
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = 1e300, 1.1e300, 1.2e300
    a = msg.linear_acceleration
    a.x, a.y, a.z = 2e300, 2.1e300, 2.2e300
    return template_serializer(serialize_message(msg), "sensor_msgs/msg/Imu",
                               {"angular_velocity": 1e300, "linear_acceleration": 2e300})


class ImuNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("imu_node", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA, OPEN_PREFIXES)
        check_hardware(self.p)
        self.hardware = self.p["hardware.enabled"]
        self.done: Future = Future()
        self.rate_hz = self.p["sample_rate_hz"]
        # the sensor's own rate: the graded model's noise and covariance are per output sample
        out_rate = self.p["hardware.rate_hz"] if self.hardware else self.rate_hz
        self.uut = Uut(self.p, out_rate)
        self.params, self.model, self.errors = self.uut.params, self.uut.model, self.uut.errors
        self.serializer = imu_serializer(self.p["frame_id"],
                                         *noise_variance(self.params, out_rate))
        depth = publisher_queue_depth(self.p["sample_topic_depth"])
        self.pub_imu = self.create_publisher(Imu, IMU_DATA, (
            rc.named_qos(self.p["hardware.qos"], depth) if self.hardware
            else rc.stream_qos(depth)))
        self.pub_errors = self.create_publisher(ImuErrors, IMU_INJECTED_ERRORS, rc.latched_qos())
        self.pub_errors.publish(self._injected_errors())
        self.create_subscription(SampleBatch, TRUE_UUT_MOTION, self.on_motion,
                                 rc.stream_qos(self.p["batch_topic_depth"]))
        self.next_index: int | None = None
        if self.hardware:
            self.sampler = DeviceSampler(DeviceClock(
                out_rate, self.p["hardware.clock_offset_s"], self.p["hardware.clock_drift_ppm"],
                self.p["hardware.phase"]))
            seed = self.p["hardware.seed"] if self.p["hardware.seed"] >= 0 else self.p["seed"]
            self.drops, self.jitter = (np.random.default_rng(s) for s in
                                       np.random.SeedSequence([seed, NOISE_STREAM]).spawn(2))
            rc.steady_timer(self, HARDWARE_TICK_S, self.emit_device_samples)
        self.counts = {TRUE_UUT_MOTION: 0, IMU_DATA: 0}  # samples in and out
        self.lost_samples = self.dropped = 0  # lost upstream; dropped on purpose (hardware.*)
        Diagnostics(self, self.diagnostics)

    def diagnostics(self) -> Report:
        """Grade and mode, samples in and out, samples lost upstream, drops (hardware.*)."""
        level = WARN if self.lost_samples else OK
        message = (f"{self.lost_samples} true-motion samples lost upstream" if self.lost_samples
                   else "ended" if self.done.done() else "running")
        return Report(level, message, {
            "grade": self.p["grade"], "mode": "hardware-like" if self.hardware else "twin",
            "lost_samples": self.lost_samples, "dropped_samples": self.dropped},
            dict(self.counts))

    def _injected_errors(self) -> ImuErrors:
        msg = ImuErrors()
        msg.header.frame_id = self.p["frame_id"]
        for sensor in SENSORS:
            bias, scale, mis = self.errors[sensor]
            block = getattr(msg, sensor)
            block.bias, block.scale_factor = bias.tolist(), scale.tolist()
            block.misalignment = mis.ravel().tolist()
        return msg

    def measure(self, omega: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's view of true rate and specific force, (N, 3) each."""
        return self.uut.measure(omega, force)

    def on_signal(self, signum: int) -> None:
        rc.end_on_signal(self.done, self.p["use_sim_time"], signum)

    def on_motion(self, msg: SampleBatch) -> None:
        if msg.count == 0:
            if self.hardware:
                self.emit_device_samples()
            rc.wait_all_acked(self, (self.pub_imu,))
            if not self.done.done():
                self.done.set_result(0)
            return
        if self.next_index is not None and msg.first_index != self.next_index:
            self.lost_samples += max(0, msg.first_index - self.next_index)
            self.get_logger().error(f"true-motion batch starts at sample {msg.first_index}, "
                                    f"expected {self.next_index}: samples lost upstream")
        data = rc.unpack_batch(msg)
        self.next_index = msg.first_index + msg.count
        self.counts[TRUE_UUT_MOTION] += msg.count
        if self.hardware:  # emitted by the wall timer once covered
            self.sampler.add(msg.first_index, msg.rate_hz, data["angular_rate"],
                             data["specific_force"])
            return
        omega, force = self.measure(data["angular_rate"], data["specific_force"])
        index = msg.first_index + np.arange(msg.count)
        stamps = sample_stamp_ns(index, msg.rate_hz)
        rc.publish_serialized(self.pub_imu, self.serializer.build(
            stamps, {"angular_velocity": omega, "linear_acceleration": force}))
        self.counts[IMU_DATA] += msg.count

    def emit_device_samples(self) -> None:
        """Hardware mode: publish every device sample the true motion covers by now, each
        stamped with its device time or with the host clock as it goes out (+ jitter); a
        seeded fraction is lost after measuring, so the noise stays one continuous stream."""
        k, _, omega, force = self.sampler.take()
        if not len(k):
            return
        omega, force = self.measure(omega, force)
        kept = self.drops.random(len(k)) >= self.p["hardware.drop_probability"]
        self.counts[IMU_DATA] += int(kept.sum())
        self.dropped += len(k) - int(kept.sum())
        jitter = np.round(self.jitter.standard_normal(len(k))
                          * (self.p["hardware.stamp_jitter_s"] * 1e9)).astype(np.int64)
        values = {"angular_velocity": omega[kept], "linear_acceleration": force[kept]}
        if self.p["hardware.stamp"] == "device":
            stamps = self.sampler.clock.stamps_ns(k[kept]) + jitter[kept]
            rc.publish_serialized(self.pub_imu, self.serializer.build(stamps, values))
            return
        for i, extra in enumerate(jitter[kept]):  # stamped on the way out, one by one
            rc.publish_serialized(self.pub_imu, self.serializer.build(
                np.array([time.time_ns() + extra]),
                {name: block[i:i + 1] for name, block in values.items()}))


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(ImuNode, args))
