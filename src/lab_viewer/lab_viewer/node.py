"""viewer_node: a live view of the graph in Foxglove (foxglove-sdk's WebSocket server, on
127.0.0.1 by default). What it sends and how it is named: lab_viewer.channels; its rates:
lab_viewer.decimation.

It never holds the lockstep back: it grants no flow credit, and its per-sample subscriptions
are BEST_EFFORT, VOLATILE, depth 1 on a second node that no executor spins, so DDS keeps only
the newest sample of each stream (no acknowledgement, no queue, no Python callback per
sample) and a steady timer takes it at the viewer's rate. The control and latched topics
(progress, diagnostics, result) come through ordinary raw subscriptions, one callback per
message. Log times are the stamps in sim time (the bag's log times; the server advertises
Foxglove's `time` capability with the newest one), receive times at wall time."""

from __future__ import annotations

import time

import foxglove
from foxglove.websocket import Capability, ChannelView, Client, ServerListener
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.task import Future

from lab_viewer.channels import (
    FORWARDED_TOPICS,
    SAMPLED_TOPICS,
    VIEW_TOPICS,
    RobotView,
    ViewChannels,
    topic_type,
)
from lab_viewer.decimation import Decimator, tick_period_s
from lab_viewer.schema import SCHEMA
from labtwin import ros_common as rc
from labtwin.cdr import CdrError, header_stamp_ns
from labtwin.diagnostics import OK, Diagnostics, Report
from labtwin.params import ParameterError
from labtwin.ros_params import read_parameters
from labtwin.topics import JOINT_STATES, ROBOT_DESCRIPTION, TF, TF_STATIC

NEWEST_ONLY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)


class Subscribers(ServerListener):
    """The server's callbacks (its own thread): a subscription only raises a flag, the
    node's timer then sends the latched topics again."""

    def __init__(self) -> None:
        self.subscribed = False
        self.subscriptions = 0

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscriptions += 1
        self.subscribed = True

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscriptions -= 1


class ViewerNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("viewer_node", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA)
        self.done: Future = Future()
        self.wall = not self.p["use_sim_time"]
        self.robot = RobotView(self.p, time.time_ns() if self.wall else 0)
        self.fox = foxglove.Context()  # the server's and the channels'
        self.view = ViewChannels(self.fox, VIEW_TOPICS)
        self.listener = Subscribers()
        self.server = self._serve()
        self.newest_ns = 0  # the newest sample stamp sent: log time of unsampled topics
        self.view.send(ROBOT_DESCRIPTION, self.robot.description, self.log_ns(0))
        self.view.send(TF_STATIC, self.robot.static, self.log_ns(0))
        # Never added to an executor: its subscriptions are only taken from (tick).
        self.sampler = Node(f"{self.get_name()}_streams", context=self.context)
        self.sampled: dict[str, tuple[Subscription, Decimator]] = {
            topic: (self.sampler.create_subscription(rc.message_class(topic_type(topic)),
                                                     topic, lambda _: None, NEWEST_ONLY,
                                                     raw=True),
                    Decimator(self.p[rate]))
            for topic, rate in SAMPLED_TOPICS.items()}
        for topic, latched in FORWARDED_TOPICS.items():
            self.create_subscription(rc.message_class(topic_type(topic)), topic,
                                     self._forward(topic),
                                     rc.latched_qos() if latched else rc.control_qos(), raw=True)
        rc.steady_timer(self, tick_period_s([self.p[r] for r in SAMPLED_TOPICS.values()]),
                        self.tick)
        Diagnostics(self, self.diagnostics)

    def _serve(self) -> foxglove.WebSocketServer:
        host, port = self.p["host"], self.p["port"]
        try:
            server = foxglove.start_server(
                name="labtwin", host=host, port=port, context=self.fox,
                capabilities=[] if self.wall else [Capability.Time],
                server_listener=self.listener)
        except Exception as exc:  # noqa: BLE001 (the SDK raises its own RuntimeError)
            raise ParameterError(f"viewer_node.port = {port}: cannot serve on {host}:{port}: "
                                 f"{exc}") from None
        self.get_logger().info(f"serving ws://{host}:{server.port} (Foxglove: open "
                               "connection, layout foxglove/labtwin.json)")
        return server

    def log_ns(self, stamp_ns: int) -> int:
        """A message's log time: its stamp in sim time, the receive time at wall time."""
        return time.time_ns() if self.wall else stamp_ns

    def _forward(self, topic: str):
        def on_message(raw: bytes) -> None:
            self.view.send(topic, raw, self.log_ns(self.newest_ns))
        return on_message

    def tick(self) -> None:
        """The newest sample of each stream whose slot is due; the latched topics again
        for a client that subscribed since; the server's time."""
        if self.listener.subscribed:
            self.listener.subscribed = False
            self.view.resend_latched()
        now = time.monotonic()
        before = self.newest_ns
        for topic, (sub, decimator) in self.sampled.items():
            if not decimator.due(now):
                continue
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, True)
            if taken is not None:
                self.send_sample(topic, taken[0])
                decimator.sent_one(now)
        if self.newest_ns > before and not self.wall:
            self.server.broadcast_time(self.newest_ns)

    def send_sample(self, topic: str, raw: bytes) -> None:
        try:
            stamp = header_stamp_ns(raw)
        except CdrError:
            return
        self.newest_ns = max(self.newest_ns, stamp)
        self.view.send(topic, raw, self.log_ns(stamp))
        if topic == JOINT_STATES:
            tf = self.robot.tf(raw)
            if tf is not None:
                self.view.send(TF, tf[1], self.log_ns(tf[0]))

    def diagnostics(self) -> Report:
        """Where it serves, how many subscriptions its clients hold, what it sent."""
        url = f"ws://{self.p['host']}:{self.server.port}"
        return Report(OK, f"serving {url}", {
            "url": url, "subscriptions": self.listener.subscriptions,
            "tf_rate_hz": self.p["tf_rate_hz"], "imu_rate_hz": self.p["imu_rate_hz"]},
            dict(self.view.sent))

    def on_signal(self, _signum: int) -> None:
        """A viewer ends on request (exit 0): the runner stops it with the graph."""
        if not self.done.done():
            self.done.set_result(0)

    def destroy_node(self) -> None:
        self.server.stop()
        self.sampler.destroy_node()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(ViewerNode, args))
