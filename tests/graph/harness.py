"""In-process harness for node tests: real rclpy, a Context of its own per test, a
SingleThreadedExecutor on it, discovery limited to this machine on a leased domain; and the
helpers and inputs several graph tests share (no test module imports another)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
import yaml  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

import slowness  # noqa: E402
from calibration_node.run_action import feedback_qos  # noqa: E402
from lab_interfaces.action import RunCalibration  # noqa: E402
from lab_interfaces.msg import SampleBatch  # noqa: E402
from labtwin import ros_common as rc  # noqa: E402
from labtwin.estimation import BLOCKS, SENSORS  # noqa: E402
from labtwin.table_client import TableClient  # noqa: E402
from labtwin.topics import CALIBRATION_RUN  # noqa: E402
from labtwin_cli.spawn import DomainLease, executable, nest  # noqa: E402
from turntable_node.acl_tcp import AclServer  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
DATA = Path(__file__).resolve().parents[1] / "data"
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
WALL_LAB = Path(__file__).resolve().parents[1] / "wall_lab.py"  # a lab that is not the twin


class Harness:
    def __init__(self, context: rclpy.Context, executor=None) -> None:
        self.context = context
        self.executor = executor or SingleThreadedExecutor(context=context)
        self.nodes: list[Node] = []

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def node(self, name: str) -> Node:
        return self.add(Node(name, context=self.context))

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)


@contextmanager
def leased_harness(events: bool = False) -> Iterator[Harness]:
    """A Harness on a Context of its own, on a ROS domain leased for it alone (the `ros`
    fixture; also for a second, isolated graph inside one test); torn down on exit.
    `events`: on rclpy's EventsExecutor, as labtwin.ros_common.run_node spins a node process
    (several times cheaper per message than the SingleThreadedExecutor)."""
    lease = DomainLease(first=120, last=220)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain)
    harness = Harness(context, EventsExecutor(context=context) if events else None)
    try:
        yield harness
    finally:
        for node in harness.nodes:
            harness.executor.remove_node(node)
            node.destroy_node()
        harness.executor.shutdown()
        rclpy.try_shutdown(context=context)
        lease.release()


def call(harness: Harness, client, request):
    """A service call through `client`, spun until answered (asserts both within 10 s, times
    the host-speed factor: on a loaded host DDS discovery of a new service has taken over
    10 s); the table's services: table_client."""
    bound = slowness.scaled(10.0)
    assert harness.spin_until(client.service_is_ready, bound), f"{client.srv_name}: not found"
    future = client.call_async(request)
    assert harness.spin_until(future.done, bound), f"{client.srv_name}: no answer"
    return future.result()


TABLE_TIMEOUT_S = 20.0  # a table call: as call()'s 10 s for the service and 10 s for the answer


def table_client(node: Node, prefix: str = "") -> TableClient:
    """The /turntable/* services (behind `prefix`) from `node`, a node of the harness: each
    blocking call spins the harness' executor until answered (TableTimeout after 20 s)."""
    return TableClient(node, prefix, timeout_s=TABLE_TIMEOUT_S)


def overrides(values: dict) -> dict:
    """Node options carrying parameter overrides (as a params file would)."""
    return {"parameter_overrides": [Parameter(k, value=v) for k, v in values.items()]}


def process_env(harness: Harness) -> dict[str, str]:
    """The environment of a process that joins `harness`'s graph (its leased domain)."""
    return dict(os.environ, ROS_DOMAIN_ID=str(harness.context.get_domain_id()),
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")


@contextmanager
def node_processes(harness: Harness, log_dir: Path, nodes: dict[str, dict]
                   ) -> Iterator[dict[str, subprocess.Popen]]:
    """The product's own node executables (lib/<package>/<package>, as `labtwin run` starts
    them), one process each on `harness`'s domain: {package: parameters}. Their output goes
    to log_dir/<package>.log; on exit each gets SIGTERM (it ends as it does in a run) and is
    killed if still there after 30 s."""
    procs: dict[str, subprocess.Popen] = {}
    try:
        for package, params in nodes.items():
            params_file = log_dir / f"{package}.params.yaml"
            params_file.write_text(yaml.safe_dump(
                {package: {"ros__parameters": nest(params)}}))
            with open(log_dir / f"{package}.log", "w") as log:
                procs[package] = subprocess.Popen(
                    [str(executable(package, package)), "--ros-args", "--params-file",
                     str(params_file)], env=process_env(harness), stdout=log,
                    stderr=subprocess.STDOUT)
        yield procs
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in procs.values():
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


# --- tests/wall_lab.py: a lab in a process of its own, at wall time ------------------------
def start_lab(ros: Harness, *args: str) -> subprocess.Popen:
    """tests/wall_lab.py (its arguments `args`) on `ros`'s domain, once it serves."""
    lab = subprocess.Popen([sys.executable, str(WALL_LAB), *args], env=process_env(ros), text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    for line in lab.stdout:  # the event it means: serving
        if line.strip() == "READY":
            return lab
    raise AssertionError(f"wall_lab.py ended before serving (exit {lab.wait()})")


def stop_lab(lab: subprocess.Popen) -> dict:
    """SIGTERM to the wall lab: its STATS (what it published and dropped)."""
    lab.terminate()
    out, _ = lab.communicate(timeout=30)
    stats = [line for line in out.splitlines() if line.startswith("STATS ")]
    assert stats, out
    return json.loads(stats[-1][6:])


# --- what several graph tests feed and expect ------------------------------------------------
RATE = 400.0  # the twin's sample rate in these tests
IMU_ERRORS = {
    "gyro.bias": [1e-5, -2e-5, 3e-5], "gyro.scale_factor": [1e-4, -2e-4, 3e-4],
    "gyro.misalignment": [0.0, 1e-4, -2e-4, 3e-4, 0.0, -1e-4, 2e-4, -3e-4, 0.0],
    "accel.bias": [1e-3, -2e-3, 3e-3], "accel.scale_factor": [2e-4, -1e-4, 5e-5],
    "accel.misalignment": [0.0, -1e-4, 2e-4, 1e-4, 0.0, -3e-4, -2e-4, 3e-4, 0.0],
}
# A fast table for the in-process graphs, whose cost is per sample (each one a callback of one
# executor): ramps and moves of a few hundredths of a second instead of most of a second at
# the 500 deg/s^2 default, so the schedule is mostly its averaging windows. What these tests
# check (lockstep, no sample lost, the estimates) does not depend on the table's limits.
FAST_TABLE = {"max_rate_deg_s": [2000.0] * 3, "max_accel_deg_s2": [20000.0] * 3}


def assert_timer_rate(rate_hz: float, nominal_hz: float, over: float = 1e-2) -> None:
    """A stream paced by an rclpy timer at wall time: the timer skips the periods it misses,
    so on a loaded host the stream is slower, never faster than nominal (by at most `over`
    times the host-speed factor: the ends of a short measurement, whose stamps' latency
    jitter grows with the load; 20.22 Hz of 20 was seen over 2 s of ACL replies at factor
    1.58), and above half of it divided by that factor (37 Hz of 100 seen beside two busy
    loops at factor 2.16): its own rate, not another's."""
    factor = slowness.factor()
    low, high = 0.5 * nominal_hz / factor, nominal_hz * (1.0 + over * factor)
    assert low < rate_hz <= high, (rate_hz, nominal_hz, low, high)


def stamp_ns(msg) -> int:
    """A message's header stamp in ns."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def stamp_rate_hz(stamps_ns: np.ndarray) -> float:
    """Samples per second of a stream's stamps (ns), first to last."""
    return (len(stamps_ns) - 1) / ((stamps_ns[-1] - stamps_ns[0]) * 1e-9)


def collect(node: Node, topic: str, msg_type, depth: int = 4000) -> list:
    """Every message of `topic` that `node` (a probe, spun by the harness) receives."""
    got: list = []
    node.create_subscription(msg_type, topic, got.append, rc.stream_qos(depth))
    return got


def wait_for(predicate: Callable[[], bool], timeout: float) -> bool:
    """Poll `predicate` (something outside this process: a file, a process) until true, or
    False after `timeout` s."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def zero_batch(first: int, count: int) -> SampleBatch:
    """A /lab/foundation_state batch of `count` samples with zero attitude."""
    zeros = np.zeros((count, 3))
    return rc.pack_batch(SampleBatch(), first, RATE, {"attitude": (zeros, "rad")})


def foundation_batch(first: int, count: int, rate=(0.0, 0.0, 0.0)) -> SampleBatch:
    """A /lab/foundation_state batch as lab_env_node sends it: six (n, 3) channels, constant
    angular rate (so zero angular acceleration), everything else zero."""
    zeros = np.zeros((count, 3))
    channels = {"attitude": (zeros, "rad"),
                "angular_rate": (np.tile(np.asarray(rate, float), (count, 1)), "rad/s"),
                "angular_acceleration": (zeros, "rad/s^2"), "position": (zeros, "m"),
                "velocity": (zeros, "m/s"), "acceleration": (zeros, "m/s^2")}
    return rc.pack_batch(SampleBatch(), first, RATE, channels)


def feed(harness, publisher, first, count, done, rate=(0.0, 0.0, 0.0), batch=40,
         timeout=10.0):
    """Publish samples first .. first + count - 1 in batches, spin until done() (asserted
    within `timeout` s)."""
    for start in range(first, first + count, batch):
        publisher.publish(foundation_batch(start, batch, rate))
    assert harness.spin_until(done, timeout)


def assert_recovers_truth(doc: dict, rel: float = 1e-9, abs_: float = 1e-12) -> None:
    """results.yaml's estimates are IMU_ERRORS, the errors the tests inject."""
    for sensor in SENSORS:
        for block in BLOCKS:
            got = np.array(doc[sensor][block]).ravel()
            want = np.array(IMU_ERRORS[f"{sensor}.{block}"]).ravel()
            np.testing.assert_allclose(got, want, rtol=rel, atol=abs_, err_msg=f"{sensor} {block}")


# --- the ACL emulator for the driver tests ---------------------------------------------------
RATE_DEG, ACCEL_DEG = 200.0, 2000.0  # a fast table: every move and stop well under 1 s


def driver_params(server: AclServer, **extra: object) -> dict:
    """acutrol_driver parameters for the emulator `server` (the `emulator` fixture)."""
    return {"resource": f"TCPIP0::127.0.0.1::{server.port}::SOCKET", "reply_timeout_s": 0.3,
            "reconnect_backoff_s": [0.1, 0.4], "stop_timeout_s": 3.0, "seed": 7, **extra}


# --- the /calibration/run action from a test ------------------------------------------------
class Goal:
    """A goal sent from `client` (spun by the harness) to `calib`: its handle, feedback and
    result."""

    def __init__(self, ros, client: ActionClient, calib, **goal) -> None:
        self.ros, self.feedback = ros, []
        for _ in range(3):
            busy = calib.serving.busy
            sent = client.send_goal_async(
                RunCalibration.Goal(**{"static_window_s": 0.25, **goal}),
                feedback_callback=lambda m: self.feedback.append(m.feedback))
            if ros.spin_until(sent.done, timeout=5.0):
                break
            # on a loaded host the server's endpoint may match the client's a moment after
            # the client saw the server: resent only when the server never had the goal
            assert calib.serving.busy == busy, "the goal was taken, its answer never came"
        self.handle = sent.result()

    def phases(self) -> set[tuple[int, str]]:
        return {(f.step, f.phase) for f in self.feedback}

    def wait_for(self, step: int, phase: str) -> None:
        assert self.ros.spin_until(lambda: (step, phase) in self.phases(), timeout=60.0), \
            self.feedback[-1:]

    def result(self):
        """(GoalStatus, RunCalibration.Result), bounded by the node's own watchdogs."""
        future = self.handle.get_result_async()
        assert self.ros.spin_until(future.done, timeout=slowness.scaled(120.0))
        response = future.result()
        return response.status, response.result


def action_client(ros, calib) -> ActionClient:
    """A client of /calibration/run; the server exists once the node is ready. Ready on
    both sides: the client sees the server, and the server sees the client's goal service
    client (else the first goal's answer can be sent before it reaches the client)."""
    client = ActionClient(ros.node("client"), RunCalibration, CALIBRATION_RUN,
                          feedback_sub_qos_profile=feedback_qos())
    assert ros.spin_until(lambda: client.server_is_ready() and calib.count_clients(
        f"{CALIBRATION_RUN}/_action/send_goal") > 0, timeout=30.0)
    return client
