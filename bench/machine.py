"""The machine a bench ran on, printed beside its figures so that a later measurement can be
compared as a ratio (this machine's speed drifts 2-3x between days, and by ~1.5x within
minutes): the date, the cores and their load, the host-speed loop of the test suite
(tests/slowness.py: its seconds and its factor against the suite's reference machine) and
the raw rclpy pipeline ceiling (the node graph's per-sample transport without physics).

    .venv/bin/python bench/machine.py [--samples 100000]

Every bench calls `print_reference()` first; the graph benches also compare to `ceiling()`
measured right beside their runs (bench/graph_rtf.py). docs/benchmarks.md lists the figures
with the reference line they were printed with.

The ceiling: one process publishing pre-serialized sensor_msgs/Imu and sensor_msgs/JointState
per sample (or, `split`, one process per stream as the graph's two publishers), subscriber
processes (the calibration node's and the recorder's places) taking every stream as raw
bytes on an EventsExecutor, with the graph's credit-window flow control
and the graph's process scheduling (SCHED_BATCH when the runner runs the scenario flat out:
labtwin_cli.spawn.batch_scheduling), spun and published the way the graph's nodes are.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import slowness  # noqa: E402  (the test suite's host-speed loop: its one definition)

IDEAL = ROOT / "scenarios" / "ideal.yaml"
RATE_HZ = 400.0  # the ceiling's stamps; its RTF is samples/s over this rate

PUBLISHER = r"""
import sys, time, numpy as np, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState
from lab_interfaces.msg import FlowCredit
from labtwin import ros_common as rc
from labtwin.sampling import sample_stamp_ns
from imu_node.node import imu_serializer
from turntable_node.node import joint_state_serializer
n, window, topics, consumers, only = (int(a) for a in sys.argv[1:6])  # only: -1 every stream
rclpy.init(); node = rclpy.create_node(f"ceiling_pub_{only + 1}")
qos = rc.stream_qos(2 * window + 10)
stamps = sample_stamp_ns(np.arange(n), 400.0)
zeros = np.zeros((n, 3))
streams = [(node.create_publisher(Imu, "/ceiling/imu", qos), imu_serializer("uut").build(
    stamps, {"angular_velocity": zeros, "linear_acceleration": zeros}))]
if topics == 2:
    streams.append((node.create_publisher(JointState, "/ceiling/joints", qos),
                    joint_state_serializer().build(stamps, {"position": zeros,
                                                            "velocity": zeros})))
if only >= 0:  # one stream per process, as the graph's two publishers (turntable, imu)
    streams = [streams[only]]
credit, sent, finished, cpu0 = {}, [0], Future(), [None]
def on_credit(m):  # publish as far as the slowest consumer's credit allows, as the graph does
    credit[m.consumer] = m.credit
    allowed = min(min(credit.values()), n) if len(credit) == consumers else 0
    if allowed and cpu0[0] is None: cpu0[0] = time.process_time()
    for pub, bufs in streams:  # per stream, as the graph's publishers (separate processes)
        rc.publish_serialized(pub, bufs[sent[0]:allowed])
    sent[0] = max(sent[0], allowed)
    if sent[0] >= n and not finished.done():
        finished.set_result(True)
node.create_subscription(FlowCredit, "/ceiling/credit", on_credit, rc.control_qos())
ex = EventsExecutor(); ex.add_node(node)
while not finished.done():  # the graph's spin (labtwin.ros_common.run_node)
    ex.spin_until_future_complete(finished, timeout_sec=0.2)
print(time.process_time() - cpu0[0], flush=True)  # CPU of the sending, every thread
for pub, _ in streams:
    pub.wait_for_all_acked()
"""

SUBSCRIBER = r"""
import sys, time, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState
from lab_interfaces.msg import FlowCredit
from labtwin import ros_common as rc
from labtwin.params import credit_due, stepped_credit
n, window, topics, name = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rclpy.init(); node = rclpy.create_node(name)
cred = node.create_publisher(FlowCredit, "/ceiling/credit", rc.control_qos())
qos = rc.stream_qos(2 * window + 10)
got, first, finished, due = [0] * topics, [None], Future(), [credit_due(0, window)]
def on_msg(i):
    def callback(raw):
        got[i] += 1
        if first[0] is None: first[0] = (time.monotonic(), time.process_time())
        done = min(got)
        if done >= due[0]:  # whichever stream completes the step: the graph's consumers' rule
            due[0] = credit_due(done, window)
            cred.publish(FlowCredit(consumer=name, credit=stepped_credit(done, window)))
        if done >= n and not finished.done():
            finished.set_result(True)
    return callback
node.create_subscription(Imu, "/ceiling/imu", on_msg(0), qos, raw=True)
if topics == 2:
    node.create_subscription(JointState, "/ceiling/joints", on_msg(1), qos, raw=True)
ex = EventsExecutor(); ex.add_node(node)
while node.count_publishers("/ceiling/imu") == 0: ex.spin_once(timeout_sec=0.05)
deadline = time.monotonic() + 300
while not finished.done() and time.monotonic() < deadline:  # the graph's spin
    if min(got) == 0:  # until every publisher has matched (a credit before is lost)
        cred.publish(FlowCredit(consumer=name, credit=window))
    ex.spin_until_future_complete(finished, timeout_sec=0.05)
print(min(got), (min(got) - 1) / (time.monotonic() - first[0][0]),
      time.process_time() - first[0][1])
"""


@dataclass(frozen=True)
class Ceiling:
    """One ceiling run: its RTF at 400 Hz (the slowest consumer's samples/s over 400) and
    the CPU per sample (us, every thread) of its publisher and of each consumer."""

    rtf: float
    publisher_us: float
    consumer_us: tuple[float, ...]


def ceiling(samples: int, topics: int = 1, consumers: int = 1, window: int = 400,
            batch: bool = False, split: bool = False) -> Ceiling:
    """A raw pipeline run: one process publishing `topics` pre-serialized per-sample
    streams (sensor_msgs/Imu, then sensor_msgs/JointState) to `consumers` subscriber
    processes that each take every stream, gated by the slowest consumer's credit window
    (samples); `batch`: every process under SCHED_BATCH, as the runner's flat-out graph;
    `split`: one publisher process per stream, as the graph's turntable_node and imu_node
    (`publisher_us` is then their sum)."""
    from labtwin_cli.spawn import DomainLease, batch_scheduling, graph_env

    setup = batch_scheduling if batch else None
    lease = DomainLease()
    logs = tempfile.mkdtemp(prefix="labtwin-ceiling-")
    env = graph_env(lease.domain, Path(logs))
    try:
        subs = [subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(samples), str(window),
                                  str(topics), f"consumer_{i}"],
                                 env=env, stdout=subprocess.PIPE, text=True, preexec_fn=setup)
                for i in range(consumers)]
        pubs = [subprocess.Popen([sys.executable, "-c", PUBLISHER, str(samples), str(window),
                                  str(topics), str(consumers), str(only)], env=env,
                                 stdout=subprocess.PIPE, text=True, preexec_fn=setup)
                for only in (range(topics) if split else [-1])]
        outs = [sub.communicate(timeout=600)[0] for sub in subs]
        pub_cpu = sum(float(pub.communicate(timeout=60)[0].split()[0]) for pub in pubs)
    finally:
        lease.release()
        shutil.rmtree(logs, ignore_errors=True)
    rates, cpus = [], []
    for out in outs:
        received, rate, cpu = out.split()
        if int(received) != samples:
            raise RuntimeError(f"ceiling run lost samples: {received} of {samples}")
        rates.append(float(rate))
        cpus.append(1e6 * float(cpu) / samples)
    return Ceiling(min(rates) / RATE_HZ, 1e6 * pub_cpu / samples, tuple(cpus))


def graph_shape(scenario: Path) -> dict:
    """The ceiling's settings for a scenario's graph: both per-sample streams to two
    consumers, the graph's credit window (the smaller of the two consumers', in samples)
    and whether the runner schedules it as a batch job."""
    from labtwin_cli.scenario_check import consumer_windows, flat_out, validate_scenario

    checked = validate_scenario(scenario)
    window = min(consumer_windows(checked).values())
    return {"topics": 2, "consumers": 2, "window": window, "batch": flat_out(checked, {})}


def reference_line(samples: int = 100_000) -> str:
    """The machine now, in one line (`samples` = 0: without the ceiling, ~3 s less)."""
    loop = slowness.median_loop_s()
    line = (f"machine: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
            f"{os.cpu_count()} cores ({platform.processor() or platform.machine()}), load "
            f"{os.getloadavg()[0]:.1f}; speed loop {loop:.3f} s (x{loop / slowness.REFERENCE_S:.2f}"
            f" of tests/slowness.py's reference {slowness.REFERENCE_S} s)")
    if samples:
        os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
        line += (f"; raw pipeline ceiling {ceiling(samples, **graph_shape(IDEAL)).rtf:.1f}x "
                 "(ideal.yaml's transport)")
    return line


def print_reference(samples: int = 100_000) -> None:
    print(reference_line(samples), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000,
                        help="samples of the ceiling run (0: no ceiling)")
    print_reference(parser.parse_args().samples)
    return 0


if __name__ == "__main__":
    sys.exit(main())
