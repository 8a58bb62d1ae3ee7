"""Real-time factor of a full calibration scenario through the separate node processes,
beside the raw rclpy cross-process pipeline ceiling measured in the same run.

    .venv/bin/python bench/graph_rtf.py [--scenario scenarios/ideal.yaml] [--samples 100000]

RTF = sim time of the calibration / wall time from its first to its last pose (start-up and
shutdown excluded).

Ceiling (measured right before and right after the graph; their mean): the raw rclpy
cross-process pipeline of the graph's per-sample transport, no physics (bench/machine.py),
shaped as the scenario's graph (its credit window and scheduling). Its samples/s divided
by 400 Hz is the RTF no graph that keeps the per-sample topics (a real IMU driver's /imu/data
and a real table driver's /joint_states, both recorded) could beat on this machine; the
twin-only truth chain travels in batches and costs little beside it. A single-stream figure
(one Imu topic, one subscriber) is printed too, for scale.

Also printed: the same ceiling from one publisher process per stream, as the graph has
(turntable_node, imu_node): its consumers pay more per sample than the one-process
ceiling's, so part of the graph's distance to the ceiling is the transport's own.

Where the time goes: each node's CPU per sample during the poses (from /proc at the first
and the last pose) beside the ceiling's processes', and the graph's own work beyond the
transport: the bag and the estimate in the two consumers, the physics in the two
publishers, the clock master.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
from machine import RATE_HZ, Ceiling, ceiling, graph_shape, print_reference  # noqa: E402

CONSUMERS = ("calibration_node", "recorder_node")  # the per-sample streams' subscribers
PUBLISHERS = ("turntable_node", "imu_node")  # the per-sample streams' publishers
SHORT_WINDOW = 400  # samples: the ceiling's own best window, printed for scale

def graph_rtf(scenario: Path) -> tuple[float, dict]:
    """RTF over the poses and its details: sim and wall time, the samples, each node's
    RESOURCES line and its CPU per sample during the poses (`poses_us`). The run's folder
    (its bag: ~230 MB for ideal.yaml, GBs for a long window) is removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="labtwin-bench-") as folder:
        return _measured_run(scenario, Path(folder) / "run")


def _measured_run(scenario: Path, out: Path) -> tuple[float, dict]:
    from labtwin import log_lines
    from labtwin_cli.runner import run
    from labtwin_cli.scenario_check import validate_scenario

    marks: list[tuple[float, float, dict[str, float]]] = []
    doc = run(scenario, out, on_progress=lambda p: marks.append(
        (time.monotonic(), p["sim_time"], node_cpu_s(out))))
    (t0, s0, cpu0), (t1, s1, cpu1) = marks[0], marks[-1]
    rate = validate_scenario(scenario).sections["calibration_node"]["sample_rate_hz"]
    poses_us = {node: 1e6 * (cpu1[node] - cpu0[node]) / ((s1 - s0) * rate)
                for node in cpu1 if node in cpu0}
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
                                   "samples": samples, "poses_us": poses_us, **usage}


def node_cpu_s(out: Path) -> dict[str, float]:
    """CPU seconds so far (user + system, every thread) of each node process of the run
    writing to `out`, by node name, from /proc (a process is found by its --params-file
    under `out`)."""
    tick = os.sysconf("SC_CLK_TCK")
    found = {}
    for proc in Path("/proc").iterdir():
        try:
            args = (proc / "cmdline").read_bytes().split(b"\0")
            stat = (proc / "stat").read_text()
        except OSError:
            continue
        if b"--ros-args" in args and any(str(out).encode() in a for a in args):
            fields = stat[stat.rfind(")") + 2:].split()
            found[Path(args[1].decode()).name] = (int(fields[11]) + int(fields[12])) / tick
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "ideal.yaml")
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=1,
                        help="graph runs, each between two ceiling runs; medians (default 1)")
    args = parser.parse_args()
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
    print_reference(samples=0)  # the ceiling is measured beside every run below
    # The machine's speed drifts (up to ~1.5x over a day, and from minute to minute): the
    # graph-shaped ceiling is measured right before and right after each graph run, and the
    # graph compared to their mean.
    shape = graph_shape(args.scenario)
    ceilings = [ceiling(args.samples, **shape)]
    splits = [ceiling(args.samples, **shape, split=True)]
    rtfs, ratios, split_ratios, poses = [], [], [], []
    for k in range(args.repeat):
        rtf, detail = graph_rtf(args.scenario)
        ceilings.append(ceiling(args.samples, **shape))
        splits.append(ceiling(args.samples, **shape, split=True))
        shaped, split = beside(ceilings), beside(splits)
        rtfs.append(rtf)
        ratios.append(rtf / shaped)
        split_ratios.append(rtf / split)
        poses.append(detail["poses_us"])
        print(f"run {k + 1}: graph {args.scenario.name}: {detail['sim_time_s']:.1f} s sim in "
              f"{detail['wall_s']:.1f} s wall -> RTF {rtf:.1f}x; raw pipeline ceiling "
              f"{shaped:.1f}x (mean of {ceilings[-2].rtf:.1f}x before and "
              f"{ceilings[-1].rtf:.1f}x after) -> {100 * rtf / shaped:.0f}%; from one "
              f"publisher process per stream {split:.1f}x -> {100 * rtf / split:.0f}%")
        for node, usage in detail.items():
            if node.endswith("_node"):
                print(f"  {node:17s} {usage}")
    single = ceiling(args.samples, window=shape["window"], batch=shape["batch"]).rtf
    short = ceiling(args.samples, **{**shape, "window": SHORT_WINDOW}).rtf
    rates = [c.rtf for c in ceilings]
    print(f"graph: RTF {median(rtfs):.1f}x, median of {len(rtfs)} (target >= 30x); "
          f"range {min(rtfs):.1f}-{max(rtfs):.1f}x")
    print(f"raw pipeline ceiling, the graph's per-sample transport (/imu/data and "
          f"/joint_states, each to 2 subscriber processes; credit window {shape['window']} "
          f"samples, {'SCHED_BATCH' if shape['batch'] else 'default scheduling'}): "
          f"{min(rates):.1f}-{max(rates):.1f}x at 400 Hz")
    print(f"  graph / ceiling: {100 * median(ratios):.0f}%, median (issue 26 target >= 70%); "
          f"range {100 * min(ratios):.0f}-{100 * max(ratios):.0f}%")
    split_rates = [c.rtf for c in splits]
    print(f"  the same transport from one publisher process per stream, as the graph's "
          f"turntable_node and imu_node: {min(split_rates):.1f}-{max(split_rates):.1f}x; "
          f"graph / it {100 * median(split_ratios):.0f}%, median (its consumers pay more per "
          "sample: the two publishers keep their credit window full, and Fast DDS scans a "
          "reader's history of unread samples for every sample it receives)")
    print(f"  the same pipeline with a credit window of {SHORT_WINDOW} samples: {short:.1f}x "
          f"(the DDS histories hold fewer unread samples; the graph itself is no faster with "
          "a shorter window: its truth batches get smaller)")
    print(f"raw single stream (one Imu stream, one subscriber): RTF {single:.1f}x; the graph "
          f"reaches {100 * median(rtfs) / single:.0f}% of it with 4 per-sample deliveries "
          "per sample")
    print_where_the_time_goes(poses, ceilings, splits, median(rtfs), median(rates))
    return 0


def beside(runs: list[Ceiling]) -> float:
    """The ceiling beside the latest graph run: the mean of the runs right before and after."""
    return (runs[-2].rtf + runs[-1].rtf) / 2


def print_where_the_time_goes(poses: list[dict[str, float]], ceilings: list[Ceiling],
                              splits: list[Ceiling], graph_rtf: float, ceiling_rtf: float
                              ) -> None:
    """CPU per sample during the poses, per node (medians over the runs), beside the
    ceiling's processes: the graph pays the ceiling's transport plus its own work, and on
    2 cores both are CPU-bound, so graph / ceiling is about their ratio of CPU per sample."""
    nodes = {n: median(p[n] for p in poses) for n in poses[0]}
    publisher = median(c.publisher_us for c in ceilings)
    consumer = median(u for c in ceilings for u in c.consumer_us)
    graph_total, ceiling_total = sum(nodes.values()), publisher + 2 * consumer
    cores = os.cpu_count() or 1
    print("where the time goes: CPU per sample during the poses (us, every thread of each "
          "process; medians)")
    print(f"  graph {graph_total:.1f} us: " + ", ".join(
        f"{n} {nodes[n]:.1f}" for n in sorted(nodes, key=nodes.get, reverse=True))
          + f"; busy {100 * graph_total * 1e-6 * graph_rtf * RATE_HZ / cores:.0f}% of "
          f"{cores} cores")
    print(f"  ceiling {ceiling_total:.1f} us: the publisher (both streams) {publisher:.1f}, "
          f"each consumer (both streams) {consumer:.1f}; busy "
          f"{100 * ceiling_total * 1e-6 * ceiling_rtf * RATE_HZ / cores:.0f}% of {cores} cores")
    own = {"consumers' own work (calibration_node, recorder_node over a bare consumer each)":
           sum(nodes.get(n, 0.0) for n in CONSUMERS) - 2 * consumer,
           "publishers' physics (turntable_node + imu_node over the bare publisher)":
           sum(nodes.get(n, 0.0) for n in PUBLISHERS) - publisher,
           "the clock master (lab_env_node)": nodes.get("lab_env_node", 0.0)}
    split_consumer = median(u for c in splits for u in c.consumer_us)
    print(f"  from one publisher process per stream (as the graph): each consumer "
          f"{split_consumer:.1f}, publishers {median(c.publisher_us for c in splits):.1f}: "
          f"{2 * (split_consumer - consumer):.1f} us of the consumers' own work below is the "
          "transport's, from the graph's shape")
    print(f"  the graph's own work, {graph_total - ceiling_total:.1f} us beyond the transport: "
          + "; ".join(f"{what} {us:.1f}" for what, us in own.items()))
    print(f"  CPU ratio ceiling / graph {100 * ceiling_total / graph_total:.0f}% (graph / "
          "ceiling in RTF follows it while both keep the cores busy)")


if __name__ == "__main__":
    sys.exit(main())
