"""imu_corrector: publishes corrected sensor_msgs/Imu from raw sensor_msgs/Imu with a
calibration's results.yaml applied (labtwin.correction: (I + S + M)^-1 (measured - b), the
inverse of eq (7)/(8)), as imu_calib's apply node does. A user-side node: the runner's graph
does not start it.

With `stream_qos: auto` the subscription waits until a publisher of the input topic is
discovered and then adapts to its QoS (labtwin.ros_common.subscription_qos, like the
calibration node). Header, orientation and covariances pass unchanged (the covariance of the
corrected output differs from the raw one by the scale factors, ppm for any real sensor).
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import Imu

from imu_corrector.schema import SCHEMA, correction
from labtwin import ros_common as rc
from labtwin.ros_params import read_parameters

DISCOVERY_POLL_S = 0.05
WAIT_WARNING_S = 10.0  # wall time without a publisher before saying so (once)


class ImuCorrector(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("imu_corrector", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA)
        self.correction = correction(self.p)
        self.done: Future = Future()
        self.depth = self.p["sample_topic_depth"]
        self.input = self.resolve_topic_name(self.p["input_topic"])  # remaps apply
        self.pub = self.create_publisher(Imu, self.p["output_topic"],
                                         rc.named_qos(self.p["output_qos"], self.depth))
        self.subscription = None
        self.corrected = 0
        self.started = time.monotonic()
        self.warned = False
        self.discovery = None
        if self.p["stream_qos"] == "auto":
            self.discovery = rc.steady_timer(self, DISCOVERY_POLL_S, self.discover)
        else:
            self.subscribe()

    def discover(self) -> None:
        """auto: subscribe once the input has a publisher, with QoS adapted to it."""
        if self.get_publishers_info_by_topic(self.input):
            self.discovery.cancel()
            self.subscribe()
        elif not self.warned and time.monotonic() - self.started > WAIT_WARNING_S:
            self.warned = True
            self.get_logger().warning(f"no publisher on {self.input} after {WAIT_WARNING_S} s: "
                                      "still waiting (stream_qos auto adapts to the first)")

    def subscribe(self) -> None:
        qos = rc.subscription_qos(self, self.input, self.p["stream_qos"], self.depth)
        self.subscription = self.create_subscription(Imu, self.input, self.on_imu, qos)
        self.get_logger().info(f"correcting {self.input} ({qos.reliability.name}, "
                               f"{qos.durability.name}) -> {self.pub.topic_name} with "
                               f"{self.p['results_path']}")

    def on_imu(self, msg: Imu) -> None:
        w, f = msg.angular_velocity, msg.linear_acceleration
        omega, force = self.correction.apply(np.array([w.x, w.y, w.z]),
                                             np.array([f.x, f.y, f.z]))
        w.x, w.y, w.z = omega.tolist()
        f.x, f.y, f.z = force.tolist()
        self.pub.publish(msg)
        self.corrected += 1

    def on_signal(self, signum: int) -> None:
        """A filter ends on request (exit 0): it has no end of stream of its own."""
        if not self.done.done():
            self.done.set_result(0)


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(ImuCorrector, args))
