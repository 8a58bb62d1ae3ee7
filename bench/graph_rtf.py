"""Real-time factor of a full calibration scenario through the separate node processes,
beside the raw rclpy cross-process pipeline ceiling measured in the same run.

    .venv/bin/python bench/graph_rtf.py [--scenario scenarios/ideal.yaml] [--samples 100000]

RTF = sim time of the calibration / wall time from its first to its last pose (start-up and
shutdown excluded).

Ceiling (measured right before and right after the graph; their mean): the raw rclpy
cross-process pipeline of the graph's per-sample transport, no physics:
one process publishing pre-serialized sensor_msgs/Imu and sensor_msgs/JointState per sample,
two subscriber processes (the calibration node's and the recorder's places) taking both as raw
bytes on an EventsExecutor, with the graph's credit-window flow control (its window: the
scenario's credit_window_s) and the graph's process scheduling (SCHED_BATCH when the runner
runs the scenario flat out: labtwin_cli.spawn.batch_scheduling). Its samples/s divided
by 400 Hz is the RTF no graph that keeps the per-sample topics (a real IMU driver's /imu/data
and a real table driver's /joint_states, both recorded) could beat on this machine; the
twin-only truth chain travels in batches and costs little beside it. A single-stream figure
(one Imu topic, one subscriber) is printed too, for scale.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

ROOT = Path(__file__).resolve().parents[1]
SHORT_WINDOW = 400  # samples: the ceiling's own best window, printed for scale

PUBLISHER = r"""
import sys, numpy as np, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState
from lab_interfaces.msg import FlowCredit
from labtwin import ros_common as rc
from labtwin.sampling import sample_stamp_ns
from imu_node.node import imu_serializer
from turntable_node.node import joint_state_serializer
n, window, topics, consumers = (int(a) for a in sys.argv[1:5])
rclpy.init(); node = rclpy.create_node("ceiling_pub")
qos = rc.stream_qos(2 * window + 10)
stamps = sample_stamp_ns(np.arange(n), 400.0)
zeros = np.zeros((n, 3))
streams = [(node.create_publisher(Imu, "/ceiling/imu", qos), imu_serializer("uut").build(
    stamps, {"angular_velocity": zeros, "linear_acceleration": zeros}))]
if topics == 2:
    streams.append((node.create_publisher(JointState, "/ceiling/joints", qos),
                    joint_state_serializer().build(stamps, {"position": zeros,
                                                            "velocity": zeros})))
credit, sent, finished = {}, [0], Future()
def on_credit(m):  # publish as far as the slowest consumer's credit allows, as the graph does
    credit[m.consumer] = m.credit
    allowed = min(min(credit.values()), n) if len(credit) == consumers else 0
    for pub, bufs in streams:  # per stream, as the graph's publishers (separate processes)
        rc.publish_serialized(pub, bufs[sent[0]:allowed])
    sent[0] = max(sent[0], allowed)
    if sent[0] >= n and not finished.done():
        finished.set_result(True)
node.create_subscription(FlowCredit, "/ceiling/credit", on_credit, rc.control_qos())
ex = EventsExecutor(); ex.add_node(node)
while not finished.done():  # the graph's spin (labtwin.ros_common.run_node)
    ex.spin_until_future_complete(finished, timeout_sec=0.2)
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
n, window, topics, name = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rclpy.init(); node = rclpy.create_node(name)
cred = node.create_publisher(FlowCredit, "/ceiling/credit", rc.control_qos())
qos = rc.stream_qos(2 * window + 10)
got, first, finished, granted = [0] * topics, [None], Future(), [0]
def on_msg(i):
    def callback(raw):
        got[i] += 1
        if first[0] is None: first[0] = time.monotonic()
        done = min(got)
        if done >= granted[0] + window // 4:  # whichever stream completes the quarter
            granted[0] = done
            cred.publish(FlowCredit(consumer=name, credit=done + window))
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
    if got[0] == 0: cred.publish(FlowCredit(consumer=name, credit=window))
    ex.spin_until_future_complete(finished, timeout_sec=0.05)
print(min(got), (min(got) - 1) / (time.monotonic() - first[0]))
"""


def ceiling(samples: int, topics: int = 1, consumers: int = 1, window: int = 400,
            batch: bool = False) -> float:
    """Samples/s of a raw pipeline: one process publishing `topics` pre-serialized per-sample
    streams (sensor_msgs/Imu, then sensor_msgs/JointState) to `consumers` subscriber
    processes that each take every stream, gated by the slowest consumer's credit window
    (samples); `batch`: every process under SCHED_BATCH, as the runner's flat-out graph."""
    from labtwin_cli.spawn import DomainLease, batch_scheduling, graph_env

    setup = batch_scheduling if batch else None

    lease = DomainLease()
    env = graph_env(lease.domain, Path(tempfile.mkdtemp(prefix="labtwin-ceiling-")))
    try:
        subs = [subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(samples), str(window),
                                  str(topics), f"consumer_{i}"],
                                 env=env, stdout=subprocess.PIPE, text=True, preexec_fn=setup)
                for i in range(consumers)]
        pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(samples), str(window),
                                str(topics), str(consumers)], env=env, preexec_fn=setup)
        outs = [sub.communicate(timeout=600)[0] for sub in subs]
        pub.wait(timeout=60)
    finally:
        lease.release()
    rates = []
    for out in outs:
        received, rate = out.split()
        if int(received) != samples:
            raise RuntimeError(f"ceiling run lost samples: {received} of {samples}")
        rates.append(float(rate))
    return min(rates)


def graph_rtf(scenario: Path) -> tuple[float, dict]:
    from labtwin import log_lines
    from labtwin_cli.runner import run

    marks: list[tuple[float, float]] = []
    out = Path(tempfile.mkdtemp(prefix="labtwin-bench-")) / "run"
    doc = run(scenario, out, on_progress=lambda p: marks.append((time.monotonic(), p["sim_time"])))
    (t0, s0), (t1, s1) = marks[0], marks[-1]
    usage = {}
    for log in sorted((out / "logs").glob("*.log")):
        fields = log_lines.resources_fields(log.read_text())
        if fields is not None:
            usage[log.stem] = " ".join(f"{k}={v}" for k, v in fields.items())
    lost = sum(doc["run"]["lost_samples"].values())
    if lost:
        raise RuntimeError(f"the graph lost {lost} samples")
    samples = doc["run"]["samples"]["/imu/data"]
    return (s1 - s0) / (t1 - t0), {"sim_time_s": s1 - s0, "wall_s": t1 - t0,
                                   "samples": samples, **usage}


def graph_transport(scenario: Path) -> dict:
    """The ceiling's settings from the scenario: the graph's credit window (the smaller of
    the two consumers', in samples) and whether the runner schedules it as a batch job."""
    from labtwin_cli.scenario_check import flat_out, validate_scenario

    checked = validate_scenario(scenario)
    sections = checked.sections
    seconds = min(sections[node]["credit_window_s"] for node in ("calibration_node",
                                                                 "recorder_node"))
    window = max(1, round(seconds * sections["calibration_node"]["sample_rate_hz"]))
    return {"window": window, "batch": flat_out(checked, {})}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "ideal.yaml")
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=1,
                        help="graph runs, each between two ceiling runs; medians (default 1)")
    args = parser.parse_args()
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
    # The machine's speed drifts (up to ~1.5x over a day, and from minute to minute): the
    # graph-shaped ceiling is measured right before and right after each graph run, and the
    # graph compared to their mean.
    shape = {"topics": 2, "consumers": 2, **graph_transport(args.scenario)}
    ceilings = [ceiling(args.samples, **shape) / 400.0]
    rtfs, ratios = [], []
    for k in range(args.repeat):
        rtf, detail = graph_rtf(args.scenario)
        ceilings.append(ceiling(args.samples, **shape) / 400.0)
        shaped = (ceilings[-2] + ceilings[-1]) / 2
        rtfs.append(rtf)
        ratios.append(rtf / shaped)
        print(f"run {k + 1}: graph {args.scenario.name}: {detail['sim_time_s']:.1f} s sim in "
              f"{detail['wall_s']:.1f} s wall -> RTF {rtf:.1f}x; raw pipeline ceiling "
              f"{shaped:.1f}x (mean of {ceilings[-2]:.1f}x before and {ceilings[-1]:.1f}x "
              f"after) -> {100 * rtf / shaped:.0f}%")
        for node, usage in detail.items():
            if node.endswith("_node"):
                print(f"  {node:17s} {usage}")
    single = ceiling(args.samples, window=shape["window"], batch=shape["batch"]) / 400.0
    short = ceiling(args.samples, **{**shape, "window": SHORT_WINDOW}) / 400.0
    print(f"graph: RTF {median(rtfs):.1f}x, median of {len(rtfs)} (target >= 30x); "
          f"range {min(rtfs):.1f}-{max(rtfs):.1f}x")
    print(f"raw pipeline ceiling, the graph's per-sample transport (/imu/data and "
          f"/joint_states, each to 2 subscriber processes; credit window {shape['window']} "
          f"samples, {'SCHED_BATCH' if shape['batch'] else 'default scheduling'}): "
          f"{min(ceilings):.1f}-{max(ceilings):.1f}x at 400 Hz")
    print(f"  graph / ceiling: {100 * median(ratios):.0f}%, median (target >= 50%); range "
          f"{100 * min(ratios):.0f}-{100 * max(ratios):.0f}%")
    print(f"  the same pipeline with a credit window of {SHORT_WINDOW} samples: {short:.1f}x "
          f"(the DDS histories hold fewer unread samples; the graph itself is no faster with "
          "a shorter window: its truth batches get smaller)")
    print(f"raw single stream (one Imu stream, one subscriber): RTF {single:.1f}x; the graph "
          f"reaches {100 * median(rtfs) / single:.0f}% of it with 4 per-sample deliveries "
          "per sample")
    return 0


if __name__ == "__main__":
    sys.exit(main())
