"""Offline calibration throughput: `labtwin calibrate`'s bag replay and estimation, beside a
bare rosbags read of the same two topics of the same bag, in the same run.

    .venv/bin/python bench/offline_calibration.py [--bag DIR] [--scenario FILE] [--repeat N]

Without --bag it first records one: `labtwin run scenarios/ideal.yaml` (the full six-rate +
six-position calibration, 2 x 245,000 per-sample messages). Target: replay >= 70% of the bare
read's messages/s.

The replay reads the bag by MCAP chunks (labtwin.bag_source.BagSource.batches: each chunk's messages
located with numpy through its message index), not one message at a time through rosbags, so
it can beat the bare rosbags read; the bench also prints that chunk read alone, so the
replay's own cost (averaging and estimation) shows beside the reading.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from machine import print_reference  # noqa: E402  (bench/, beside this one)

ROOT = Path(__file__).resolve().parents[1]
TOPICS = ["/imu/data", "/joint_states"]


def bare_read(bag: Path) -> tuple[int, float]:
    """Messages of the two per-sample topics read through rosbags' index, and the seconds."""
    from labtwin.bag_source import iter_raw, open_bag

    start = time.perf_counter()
    reader = open_bag(bag)
    try:
        count = sum(1 for _ in iter_raw(reader, TOPICS))
    finally:
        reader.close()
    return count, time.perf_counter() - start


def chunk_read(bag: Path) -> tuple[int, float]:
    """The same messages as the replay reads them (by chunks, each as bytes), and the seconds."""
    from labtwin.bag_source import BagSource

    start = time.perf_counter()
    source = BagSource(bag)
    try:
        count = sum(len(batch.raws()) for batch in source.batches(TOPICS))
    finally:
        source.close()
    return count, time.perf_counter() - start


def replay(bag: Path, scenario: Path) -> tuple[int, float]:
    """The offline calibration of the bag (the same code as `labtwin calibrate`)."""
    from calibration_node import offline

    params = offline.calibration_params(scenario)
    start = time.perf_counter()
    doc, _, source = offline.calibrate_bag(bag, params)
    seconds = time.perf_counter() - start
    source.close()
    samples = doc["run"]["samples"]
    return sum(samples.get(t, 0) for t in TOPICS), seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, help="a run's bag directory (default: record one)")
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "ideal.yaml")
    parser.add_argument("--repeat", type=int, default=3, help="best of N of each (default 3)")
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    if args.bag is not None:
        return measure(args.bag, args)
    from labtwin_cli.runner import run

    with tempfile.TemporaryDirectory(prefix="labtwin-offline-bench-") as folder:
        run(args.scenario, Path(folder) / "run")  # its bag is removed afterwards
        return measure(Path(folder) / "run" / "bag", args)


def measure(bag: Path, args: argparse.Namespace) -> int:
    """Read and replay `bag`, best of args.repeat each; print the figures."""
    bare, chunks, replays = [], [], []
    for _ in range(args.repeat):  # interleaved, best of each: the machine's noise is large
        bare.append(bare_read(bag))
        chunks.append(chunk_read(bag))
        replays.append(replay(bag, args.scenario))
    bare_n, bare_s = min(bare, key=lambda r: r[1])
    chunk_n, chunk_s = min(chunks, key=lambda r: r[1])
    replay_n, replay_s = min(replays, key=lambda r: r[1])
    bare_rate, replay_rate = bare_n / bare_s, replay_n / replay_s
    print(f"bag {bag}: {bare_n:,} messages on {', '.join(TOPICS)}")
    print(f"  best of {args.repeat}, interleaved")
    print(f"  bare rosbags read     : {bare_rate:12,.0f} msg/s ({bare_s:.2f} s)")
    print(f"  chunk read (replay's) : {chunk_n / chunk_s:12,.0f} msg/s ({chunk_s:.2f} s)")
    print(f"  offline calibration   : {replay_rate:12,.0f} msg/s ({replay_s:.2f} s, "
          f"{replay_n:,} messages replayed and estimated)")
    print(f"  replay / bare read    : {100 * replay_rate / bare_rate:.0f}% (target >= 70%)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
