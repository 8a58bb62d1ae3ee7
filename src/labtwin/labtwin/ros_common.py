"""What every labtwin node shares on the ROS 2 side: QoS, the SampleBatch packing and the
process main loop (names: labtwin.topics; parameters: labtwin.ros_params). Physics never
lives here."""

from __future__ import annotations

import array
import importlib
import os
import re
import resource
import signal
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

warnings.filterwarnings("ignore", category=DeprecationWarning, module="lark")

import rclpy  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.impl.implementation_singleton import rclpy_implementation  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from rclpy.task import Future  # noqa: E402

from labtwin import early_signals, log_lines  # noqa: E402
from labtwin.heartbeat import Heartbeat  # noqa: E402
from labtwin.params import SUBSCRIPTION_QOS, ParameterError  # noqa: E402
from labtwin.sampling import sample_stamp_ns  # noqa: E402

RCLError = rclpy_implementation.RCLError  # rcl's own failures (e.g. at init)
ACK_TIMEOUT_S = 5.0  # a node's last samples must be acked before it exits, within this


def wait_all_acked(node: Node, publishers: Sequence[Any], timeout_s: float = ACK_TIMEOUT_S
                   ) -> bool:
    """Wait until every RELIABLE subscriber has acknowledged what `publishers` sent, all
    within one `timeout_s` (a node's end must not take n x the timeout); a publisher still
    unacknowledged is named in the log (a subscriber stuck or gone without a goodbye)."""
    deadline = time.monotonic() + timeout_s
    late = []
    for pub in publishers:
        left = max(0.0, deadline - time.monotonic())
        if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
            late.append(pub.topic_name)
    if late:
        node.get_logger().warning(f"not acknowledged within {timeout_s:g} s: "
                                  f"{', '.join(late)}: ending anyway")
    return not late


def message_class(type_name: str) -> Any:
    """'sensor_msgs/msg/Imu' -> the rclpy message class; an action's own messages too
    ('pkg/action/Name_FeedbackMessage' -> Name.Impl.FeedbackMessage)."""
    package, kind, name = type_name.split("/")
    module = importlib.import_module(f"{package}.{kind}")
    if kind == "action" and not hasattr(module, name):
        action, part = name.split("_", 1)
        return getattr(getattr(module, action).Impl, part)
    return getattr(module, name)


def stream_qos(depth: int) -> QoSProfile:
    """Data streams: RELIABLE, KEEP_LAST deep enough for the lockstep credit window, and
    TRANSIENT_LOCAL so a subscriber that matches a moment late still gets the first samples."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def latched_qos() -> QoSProfile:
    """Once-published facts (injected errors, results): RELIABLE, TRANSIENT_LOCAL, depth 1."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def credit_qos() -> QoSProfile:
    """Flow credits: latched (RELIABLE, TRANSIENT_LOCAL, depth 1). Credits only grow, so the
    last one is all that matters, and a clock master that matches late still receives it:
    a lost first credit would otherwise stall the whole graph."""
    return latched_qos()


def control_qos() -> QoSProfile:
    """Flow-control credits: RELIABLE, VOLATILE, depth 10 (only the newest matters)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


SERVICE_DEPTH = 1000  # requests (and responses) held per service endpoint


def service_qos() -> QoSProfile:
    """Every /turntable/* service and its clients: RELIABLE, VOLATILE, KEEP_LAST 1000.

    rclpy's default (services_default) keeps only 10: a burst of more than 10 requests,
    taken by the executor after they arrived, lost the rest without an answer (issue 18:
    100 sent, 10 answered). KEEP_LAST 1000, not KEEP_ALL: a full KEEP_ALL queue blocks the
    writer, so a client flooding a busy server would block inside its own executor; with
    1000 every request of a burst of 1000 is answered (accepted or refused with a reason),
    at a preallocated cost of ~1000 small samples per endpoint. Both sides use it: the
    response reader of a client is as shallow as the request reader of a server."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SERVICE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def pack_batch(msg: Any, first_index: int, rate_hz: float,
               channels: Mapping[str, tuple[np.ndarray, str]], count: int | None = None
               ) -> Any:
    """Fill a lab_interfaces/SampleBatch from (N,3) arrays; array.array assignment is ~100x
    cheaper than a numpy array (rclpy validates numpy element by element). `count`: the
    batch's samples, needed when it leaves every channel out (labtwin.batch_channels)."""
    if count is None:
        count = len(next(iter(channels.values()))[0]) if channels else 0
    stamp_ns = int(sample_stamp_ns(first_index, rate_hz))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.rate_hz = float(rate_hz)
    msg.first_index = int(first_index)
    msg.count = count
    msg.channels = list(channels)
    msg.units = [unit for _, unit in channels.values()]
    values = array.array("d")
    for data, _ in channels.values():
        values.frombytes(np.ascontiguousarray(data, dtype=float).tobytes())
    msg.values = values
    return msg


def unpack_batch(msg: Any) -> dict[str, np.ndarray]:
    """SampleBatch -> {channel: (count, 3) array}."""
    values = np.frombuffer(msg.values, dtype=float) if len(msg.values) else np.zeros(0)
    n = msg.count
    return {name: values[i * n * 3:(i + 1) * n * 3].reshape(n, 3)
            for i, name in enumerate(msg.channels)}


def publish_serialized(publisher: Any, messages: Sequence[bytes]) -> None:
    """publisher.publish() of each serialized message, in one go: rclpy's publish() enters
    the handle and checks the type per message, ~10% of a per-sample publisher's CPU."""
    handle = publisher.handle
    with handle:
        publish = handle.publish_raw
        for message in messages:
            publish(message)


def steady_timer(node: Node, period_s: float, callback: Callable[[], None]) -> Any:
    """A wall-clock (steady) timer, independent of /clock: timeouts and housekeeping."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def peak_rss_mb() -> float:
    """This process' resident-set high-water mark (VmHWM). Not getrusage's ru_maxrss: that
    survives fork and exec, so a node would report its parent's peak if it was larger."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def scheduling_policy() -> str:
    """This process' scheduling policy: 'other' (the default), 'batch' (the runner's
    flat-out graph: labtwin_cli.spawn.batch_scheduling), ..."""
    names = {getattr(os, f"SCHED_{n.upper()}", None): n for n in ("other", "batch", "idle",
                                                                   "fifo", "rr")}
    return names.get(os.sched_getscheduler(0), "unknown")


def end_on_signal(done: Future, use_sim_time: bool, signum: int) -> None:
    """A source node's SIGINT / SIGTERM: at wall time it ends on request (exit 0, the runner's
    graceful stop of a graph without a clock master); in sim time the end of stream comes
    from the clock master, so a signal interrupts the run (128 + signum)."""
    if not done.done():
        done.set_result(128 + signum if use_sim_time else 0)


def rcl_error_line(exc: Exception) -> str:
    """rcl's error as one line for the user: the file and the parser's own words, without
    rcl's source locations (', at /project/src/parse.c:391')."""
    text = " ".join(str(exc).split())
    match = re.search(r"params file: '--params-file (.*?)'\. Error: (.*?)(?:, at /|$)", text)
    if match:
        return (f"parameters file {match.group(1)}: {match.group(2)}: expected a file rcl's "
                "parameter parser accepts (ROS 2 parameters YAML)")
    return re.sub(r", at /\S+", "", text)


def _quiet_init(args: Sequence[str] | None) -> None:
    """rclpy.init with rcl's own stderr held back until it succeeds: on failure rcl also
    logs 'Failed to parse global arguments', a second line beside the RCLError's."""
    with tempfile.TemporaryFile() as held:
        saved = os.dup(2)
        sys.stderr.flush()
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        held.seek(0)
        sys.stderr.buffer.write(held.read())  # a successful init's warnings are kept
        sys.stderr.flush()


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Process main: create the node (a ParameterError exits 2 with one clear line), spin it
    on an EventsExecutor until it completes its `done` future (its exit code).

    SIGINT/SIGTERM call the node's `on_signal()` (default: finish at once), so a node can end
    gracefully (close a bag, forward end-of-stream) instead of having its context torn down.
    A 10 Hz steady timer gives Python control so the handler runs even when no data flows.
    """
    early_signals.hold()  # from here a signal is handed to the node, not the end at once
    try:
        _quiet_init(args)
    except RCLError as exc:  # e.g. a parameters file rcl's parser refuses
        print(f"error: {rcl_error_line(exc)}", file=sys.stderr, flush=True)
        return 2
    try:
        node = factory()
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    done: Future = node.done if hasattr(node, "done") else Future()

    def on_signal(signum: int, _frame: Any) -> None:
        handler = getattr(node, "on_signal", None)
        if handler is not None:
            handler(signum)
        elif not done.done():
            done.set_result(128 + signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    early_signals.release()  # where install() did not match: still blocked by the starter
    for signum in early_signals.take():  # arrived while importing / building the node
        on_signal(signum, None)
    steady_timer(node, 0.1, Heartbeat(node.get_name()))  # also hands Python the signals
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        # Not spin_once: it returns after every callback and then calls the Python
        # Context.ok(), ~10% of a busy subscriber's CPU. The timeout bounds each call.
        while not done.done():
            executor.spin_until_future_complete(done, timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        code = int(done.result() or 0) if done.done() else 1
        report_resources(code)  # the node's work is over: said before the teardown, which
        exit_guard(code)  # has hung in rclpy (the runner kills a node stuck after this line)
        executor.shutdown()  # now, not in the interpreter's teardown (an exit hung there)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def report_resources(code: int) -> None:
    """The final `RESOURCES ... exit=N` line the runner reads (labtwin_cli.supervise)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    try:
        print(log_lines.resources_line(usage.ru_utime, usage.ru_stime, peak_rss_mb(),
                                       scheduling_policy(), code), flush=True)
    except OSError:  # the log is on a full disk: the exit code must still get out
        os._exit(code)  # (a failed flush at the interpreter's exit would make it 120)


EXIT_GRACE_S = 5.0  # the interpreter's teardown after RESOURCES: at most this long


def exit_guard(code: int, grace_s: float = EXIT_GRACE_S) -> None:
    """End the process with `code` if the interpreter's teardown (threads, atexit, the DDS
    objects' finalizers) has not within `grace_s`: the node's work is done and reported,
    so a stuck teardown must not turn a completed run into a hung one (issue 18). A daemon
    thread, so a normal exit does not wait for it; a teardown stuck holding the GIL is
    caught by the runner instead (it kills a node that printed RESOURCES and did not exit)."""
    guard = threading.Timer(grace_s, os._exit, (code,))
    guard.daemon = True
    guard.start()


QOS_PROFILES = SUBSCRIPTION_QOS  # labtwin.params: the names schemas accept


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


def named_qos(name: str, depth: int) -> QoSProfile:
    """A KEEP_LAST `depth` profile by name: reliable_transient_local (the twin's streams),
    reliable_volatile (the ROS default a stock driver offers), best_effort (sensor-data QoS:
    BEST_EFFORT, VOLATILE)."""
    reliability, durability = {
        "reliable_transient_local": (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL),
        "reliable_volatile": (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE),
        "best_effort": (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE),
    }[name]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def adapted_qos(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """The subscription QoS that matches every discovered publisher, as rosbag2's recorder
    adapts: BEST_EFFORT if any publisher is best-effort, TRANSIENT_LOCAL only if all are
    (a VOLATILE publisher cannot feed a TRANSIENT_LOCAL subscription). With no publisher:
    the twin's stream QoS."""
    if not offered:
        return stream_qos(depth)
    best_effort = any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def subscription_qos(node: Node, topic: str, setting: str, depth: int) -> QoSProfile:
    """QoS of a subscription to `topic`: `setting` 'auto' adapts to the publishers
    discovered now (adapted_qos), else the named profile (named_qos)."""
    if setting == "auto":  # graph queries do not apply remaps (-r /imu/data:=...): resolve
        offered = node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
        return adapted_qos([i.qos_profile for i in offered], depth)
    return named_qos(setting, depth)
