"""recorder_node: writes every topic of the graph, truth included, into a rosbag2 directory
with MCAP storage, passing the serialized messages through as they arrive (raw subscriptions:
no decode/encode). Grants flow credit like any final consumer, so the clock never runs ahead
of what has been written by more than `credit_window_s`. The bag is flushed every
`flush_period_s` of wall time (at least every mcap_writer.CHUNK_SECONDS), so a SIGKILL loses at most
that much (labtwin.bag_source.BagSource reads such a bag back). A disk that fills loses nothing
received before: the bag's headroom takes what is in memory (BagWriter.salvage).

Per-sample messages are held in a list per topic and written WRITE_BATCH at a time
(BagWriter.write_stamped: the MCAP records built with numpy), at each flush and at close: each
topic keeps its own order in the file (not the order across topics) and every message its
stamp as log time; the credit follows the newest sample received, written or not.

It also writes the AC3350's TF (lab_recorder.robot_tf, the robot_state_publisher role):
/robot_description and /tf_static once at start (latched in the bag's QoS metadata), and a
/tf from the /joint_states written (at most `tf_rate_hz`), at the same log time.

At wall time (use_sim_time false: real drivers, whose stamps may be device times) every
message is logged with its receive time on the host clock instead, as rosbag2 does. The
per-sample subscriptions are created once their publishers are discovered, with the QoS
`stream_qos` (auto: adapted to those publishers, e.g. BEST_EFFORT for a sensor-data driver),
also as rosbag2's recorder does; the twin's RELIABLE, TRANSIENT_LOCAL publishers get exactly
the subscription they always had."""

from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.task import Future

from lab_interfaces.msg import FlowCredit, RecorderStatus
from lab_recorder.robot_tf import RobotTf
from lab_recorder.schema import SCHEMA, credit_window_samples, validate_extra
from labtwin import ros_common as rc
from labtwin.cdr import header_stamp_ns, parse_batch_header
from labtwin.diagnostics import OK, WARN, Diagnostics, Report
from labtwin.diskspace import EXIT_DISK_FULL, disk_error
from labtwin.mcap_writer import CHUNK_SECONDS, BagWriter
from labtwin.params import sample_queue_depth, stepped_credit
from labtwin.ros_params import read_parameters
from labtwin.sampling import sample_index
from labtwin.topics import (
    BATCH_TOPICS,
    DERIVED_TOPICS,
    FLOW_CREDIT,
    JOINT_STATES,
    RECORDED_TOPICS,
    RECORDER_NODE,
    RECORDER_STATUS,
    SAMPLE_TOPICS,
)

UPDATE_EVERY = 128  # most per-sample messages between credit updates (a step: 1/2 window)
# per-sample messages held before they are written: ~500 per topic per write_stamped (0.95
# -> 0.75 us per sample of both topics against 128), ~25 ms of a flat-out run
WRITE_BATCH = 1024


class RecorderNode(Node):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__(RECORDER_NODE, automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.p = read_parameters(self, SCHEMA)
        self.done: Future = Future()
        self.rate_hz = self.p["sample_rate_hz"]
        self.window = credit_window_samples(self.p)
        validate_extra(self.p)  # the same checks the runner made
        self.writer = BagWriter(self.p["bag_path"], [
            *((t, m) for t, m, _ in RECORDED_TOPICS), *((t, m) for t, m, _ in DERIVED_TOPICS)],
            latched={t for t, _, latched in DERIVED_TOPICS if latched})
        self.next_sample = {t: 0 for t in SAMPLE_TOPICS + BATCH_TOPICS}  # next index per stream
        self.end_index: dict[str, int] = {}
        self.last_stamp = 0
        self.drain_deadline: float | None = None
        self.started = time.monotonic()
        self.granted = -1
        self.closing = False
        self.stop_requested = False  # a signal arrived: close at the next housekeeping
        self.since_update = 0
        self.pending: dict[str, list[bytes]] = {t: [] for t in SAMPLE_TOPICS}
        self.wall = not self.p["use_sim_time"]
        self.tf = RobotTf(self, self.writer, self.p, time.time_ns() if self.wall else 0)
        self.received: dict[str, list[int]] = {t: [] for t in SAMPLE_TOPICS}  # wall: ns
        self.stream_subs: dict[str, Subscription] = {}
        self.update_every = max(1, min(UPDATE_EVERY, self.window // 8))
        qos = {"batch": rc.stream_qos(self.p["batch_topic_depth"]),
               "latched": rc.latched_qos(), "control": rc.control_qos(), "clock": 10,
               "credit": rc.credit_qos()}
        for topic, msgtype, kind in RECORDED_TOPICS:
            if kind != "sample":  # those once their publishers are known (subscribe_streams)
                self.create_subscription(rc.message_class(msgtype), topic,
                                         self._callback(topic, kind), qos[kind], raw=True)
        self.pub_credit = self.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())
        self.pub_status = self.create_publisher(RecorderStatus, RECORDER_STATUS,
                                                rc.latched_qos())
        self.status_streams: list[str] = []  # per-sample topics with a message in the bag
        rc.steady_timer(self, 0.1, self.housekeeping)
        # A killed recorder keeps every chunk closed before its death
        # (labtwin.mcap_writer.BagWriter).
        rc.steady_timer(self, min(self.p["flush_period_s"], CHUNK_SECONDS), self.flush)
        self.batch_samples = dict.fromkeys(BATCH_TOPICS, 0)  # received (diagnostics)
        self.unmatched: list[str] = []  # stream topics whose publishers' QoS matches not
        Diagnostics(self, self.diagnostics)

    def diagnostics(self) -> Report:
        """State, the credit granted, messages written, streams without a publisher and
        publishers whose QoS the subscription cannot match."""
        waiting = [t for t, _, kind in RECORDED_TOPICS
                   if kind in ("sample", "batch") and self.publishers(t) == 0]
        state = ("closed" if self.closing else "draining the tail" if self.drain_deadline
                 else "recording" if self.granted >= 0 else "waiting for publishers")
        counts = {t: self.taken(t) for t in SAMPLE_TOPICS}
        counts.update(self.batch_samples)
        level = WARN if (self.unmatched or (waiting and not self.closing)) else OK
        return Report(level, state, {
            "state": state, "bag_path": self.p["bag_path"], "credit": self.granted,
            "processed": self.processed() if not self.wall else None,
            "messages_written": sum(self.writer.counts.values()),
            "streams_without_publisher": waiting or "none",
            "qos_mismatches": self.unmatched or "none"}, counts)

    def publish_status(self) -> None:
        """/recorder/status (latched) whenever another per-sample stream has its first
        message: the calibration's first command waits for both (wait_for_recorder)."""
        streams = [t for t in SAMPLE_TOPICS if self.taken(t)]
        if streams != self.status_streams:
            self.status_streams = streams
            self.pub_status.publish(RecorderStatus(streams=streams))

    def _callback(self, topic: str, kind: str):
        if kind == "sample":
            return self._sample_callback(topic)

        def on_message(raw: bytes) -> None:
            if self.closing:  # e.g. /diagnostics between the bag's close and the exit
                return
            if kind in ("batch", "clock"):
                stamp = header_stamp_ns(raw)
                self.last_stamp = max(self.last_stamp, stamp)
            else:  # unstamped: the newest sample's time
                self.note_pending()
                stamp = self.last_stamp
            if not self.written(self.writer.write, topic,
                                time.time_ns() if self.wall else stamp, raw):
                return
            if kind == "batch":
                first, count = parse_batch_header(raw)
                self.next_sample[topic] = first + count
                self.batch_samples[topic] += count
                if count == 0:
                    self.end_index[topic] = first
                self.update()
        return on_message

    def _sample_callback(self, topic: str):
        """Per-sample messages (/imu/data, /joint_states): the hot path, one append."""
        held, received = self.pending[topic], self.received[topic]

        def on_sample(raw: bytes) -> None:
            held.append(raw)
            self.since_update += 1
            if self.since_update >= self.update_every:  # credit bookkeeping: not per sample
                self.update()

        def on_sample_at_wall_time(raw: bytes) -> None:
            received.append(time.time_ns())  # EventsExecutor (7.1.6) gives no MessageInfo
            on_sample(raw)
        return on_sample_at_wall_time if self.wall else on_sample

    def subscribe_streams(self, all_topics: bool) -> None:
        """Subscribe to each per-sample topic whose publishers are discovered (every one if
        `all_topics`), with the QoS `stream_qos` resolves for them."""
        for topic, msgtype, kind in RECORDED_TOPICS:
            if kind != "sample" or topic in self.stream_subs:
                continue
            if all_topics or self.publishers(topic):
                qos = rc.subscription_qos(self, topic, self.p["stream_qos"], sample_queue_depth(
                    self.p["sample_topic_depth"], self.window))
                self.stream_subs[topic] = self.create_subscription(
                    rc.message_class(msgtype), topic, self._sample_callback(topic), qos, raw=True)

    def note_pending(self) -> None:
        """next_sample and last_stamp from the newest held sample of each stream."""
        for topic, held in self.pending.items():
            if held:
                stamp = header_stamp_ns(held[-1])
                self.last_stamp = max(self.last_stamp, stamp)
                self.next_sample[topic] = sample_index(stamp, self.rate_hz) + 1

    def write_pending(self) -> None:
        self.note_pending()
        for topic, held in self.pending.items():
            if held and topic == JOINT_STATES:  # /tf at the joint states' log times
                self.tf.joint_states(held, self.received[topic] if self.wall else None)
            if held and self.wall:  # receive times
                for raw, stamp in zip(held, self.received[topic]):
                    self.writer.write(topic, stamp, raw)
                self.received[topic].clear()
            elif held:
                self.writer.write_stamped(topic, held)
            held.clear()

    def processed(self) -> int:
        return min(self.next_sample.values())

    def taken(self, topic: str) -> int:
        """Messages of a per-sample stream taken so far: written, or waiting to be."""
        return self.writer.counts[topic] + len(self.pending[topic])

    def update(self) -> None:
        if self.closing:  # samples the executor still delivers between close and exit
            return
        self.since_update = 0
        if sum(map(len, self.pending.values())) >= WRITE_BATCH:
            if not self.written(self.write_pending):
                return
        else:
            self.note_pending()
        credit = stepped_credit(self.processed(), self.window)
        if credit > self.granted:
            self.grant(credit)
        if self.drain_deadline is None and len(self.end_index) == len(BATCH_TOPICS):
            self.drain_deadline = time.monotonic() + self.p["drain_timeout_s"]
        if self.drain_deadline is not None:
            end = min(self.end_index.values())
            if all(self.next_sample[t] >= end for t in SAMPLE_TOPICS):
                self.close(0)

    def grant(self, credit: int) -> None:
        self.granted = credit
        self.pub_credit.publish(FlowCredit(consumer="recorder_node", credit=credit,
                                           processed=self.processed()))

    def housekeeping(self) -> None:
        if self.stop_requested:
            self.close(0)
            return
        if len(self.stream_subs) < len(SAMPLE_TOPICS):  # at wall time data may flow already
            self.subscribe_streams(time.monotonic() - self.started >= self.p["discovery_timeout_s"])
        if self.granted >= 0 and not self.closing:
            self.update()  # the last samples after end of stream, fewer than UPDATE_EVERY
        self.publish_status()
        if self.granted < 0:
            self.announce()
        elif self.drain_deadline is not None and time.monotonic() > self.drain_deadline:
            missing = {t: min(self.end_index.values()) - self.next_sample[t] for t in SAMPLE_TOPICS}
            self.get_logger().error(f"end of stream, but samples missing after "
                                    f"{self.p['drain_timeout_s']} s: {missing}")
            self.close(1)

    def announce(self) -> None:
        """The first credit, once a publisher of every stream topic is discovered and the
        per-sample subscriptions have matched theirs: data flows only after it, and a
        subscription matched late keeps only `*_topic_depth` messages of what it missed
        (TRANSIENT_LOCAL). After `discovery_timeout_s` (a recording of real drivers has no
        truth topics) the credit goes out anyway."""
        timeout = self.p["discovery_timeout_s"]
        timed_out = time.monotonic() - self.started >= timeout
        waiting = [t for t, _, kind in RECORDED_TOPICS
                   if kind in ("sample", "batch") and self.publishers(t) == 0]
        unmatched = [t for t, sub in self.stream_subs.items()
                     if self.publishers(t) and not sub.get_publisher_count()]
        if (waiting or unmatched) and not timed_out:
            return
        if waiting:
            self.get_logger().warning(f"no publisher on {', '.join(waiting)} after {timeout} s: "
                                      "recording without them")
        self.unmatched = unmatched
        if unmatched:
            self.get_logger().warning(f"stream_qos {self.p['stream_qos']} matches no publisher "
                                      f"of {', '.join(unmatched)} (incompatible QoS)")
        self.grant(self.window)

    def flush(self) -> None:
        if not self.closing and self.written(self.write_pending):
            self.written(self.writer.flush)

    def close(self, code: int) -> None:
        if self.done.done() or self.closing:
            return
        self.closing = True
        if self.written(self.write_pending) and self.written(self.writer.close):
            self.get_logger().info(f"bag closed: {self.writer.counts}")
            self.done.set_result(code)

    def written(self, write: Callable[..., object], *args: object) -> bool:
        """Run a write; False if the disk is full: then the recording ends here and the
        node exits EXIT_DISK_FULL, which the runner reports as a full disk even when this
        log cannot be written. Normally the bag's headroom could not be renewed
        (writer.disk_full): every message held is written into it (salvage). A write that
        failed itself (ENOSPC, EDQUOT, EFBIG: no headroom on this filesystem, or a file size
        limit) leaves the bag its whole chunks. Either way no summary is written
        (labtwin.bag_source.BagSource reads such a bag)."""
        try:
            write(*args)
        except OSError as exc:
            reason = disk_error(exc)
            if reason is None:
                raise
            self.out_of_room(f"{reason} ({exc}): recording stopped, whole chunks kept")
            return False
        if self.writer.disk_full is not None:
            why = f"{self.writer.disk_full}: recording stopped, every message received written"
            try:
                self.write_pending()  # into the headroom, with what the writer holds
                self.writer.salvage()
            except OSError as exc:
                if disk_error(exc) is None:
                    raise
                why = f"{disk_error(exc)} ({exc}): recording stopped, whole chunks kept"
            self.out_of_room(why)
            return False
        return True

    def out_of_room(self, why: str) -> None:
        self.closing = True
        try:
            self.get_logger().error(f"cannot write the bag {self.p['bag_path']}: {why}")
        except Exception:  # noqa: BLE001 (the log may be on the same full disk)
            pass
        if not self.done.done():
            self.done.set_result(EXIT_DISK_FULL)

    def publishers(self, topic: str) -> int:
        """Publishers of `topic` as this node sees it (graph queries do not apply remaps)."""
        return self.count_publishers(self.resolve_topic_name(topic))

    def on_signal(self, _signum: int) -> None:
        """Only a flag: Python runs a signal handler between any two bytecodes of the
        callback it interrupts, so closing the bag here could close it in the middle of a
        write_pending() that then writes on (issue 18: write after close). The 10 Hz
        housekeeping timer closes it, between callbacks."""
        self.stop_requested = True


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(RecorderNode, args))
