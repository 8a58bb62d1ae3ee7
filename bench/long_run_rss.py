"""Memory of every node over a long static recording through the whole graph (issue 6: a
2-hour sim-time static recording without memory growth, every node below 300 MB).

    .venv/bin/python bench/long_run_rss.py [--sim-hours 2.0] [--period 3] [--keep DIR]

Runs scenarios/static_2h.yaml (six positions, tactical-grade IMU, noise on: the bag is also
the Allan-deviation recording) with each static window set to sim-hours / 6, while sampling
the VmRSS of every node process from /proc/<pid>/status every --period wall seconds. Prints
wall time, RTF, and per node the peak RSS (VmHWM, the `RESOURCES ... peak_rss_mb=` line
each node prints at exit), the first/middle/last RSS sample and the growth: the slope of a
least-squares line through the samples of the second half of the poses (warm-up excluded),
in MB per sim hour.
With --keep DIR the run (bag included) stays in DIR, e.g. for `labtwin allan DIR/bag`.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from machine import print_reference  # noqa: E402  (bench/, beside this one)

from labtwin import log_lines

ROOT = Path(__file__).resolve().parents[1]
TARGET_MB = 300.0
POSES = 6  # six_position


def node_pids(names: set[str]) -> dict[str, int]:
    """node name -> pid of this process's children whose executable is named like a node."""
    me, found = os.getpid(), {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            argv = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        exe = next((Path(a.decode()).name for a in argv[:2] if Path(a.decode()).name in names),
                   None)
        if ppid == me and exe:
            found[exe] = int(entry)
    return found


def vm_rss_mb(pid: int) -> float | None:
    """VmRSS of a live process in MB, None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


class RssSampler(threading.Thread):
    """(wall time, VmRSS MB) per node every `period` s until stopped."""

    def __init__(self, names: set[str], period: float) -> None:
        super().__init__(daemon=True)
        self.names, self.period = names, period
        self.samples: dict[str, list[tuple[float, float]]] = {n: [] for n in names}
        self.pids: dict[str, int] = {}
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.is_set():
            if len(self.pids) < len(self.names):
                self.pids.update(node_pids(self.names - set(self.pids)))
            now = time.monotonic()
            for name, pid in self.pids.items():
                rss = vm_rss_mb(pid)
                if rss is not None:
                    self.samples[name].append((now, rss))
            self.halt.wait(self.period)


def resources(log: Path) -> dict[str, float]:
    """The fields of the node's `RESOURCES k=v ...` exit line."""
    fields = log_lines.resources_fields(log.read_text(errors="replace")) or {}
    return {k: float(v) for k, v in fields.items() if k != "sched"}  # sched: a policy name


def growth_mb_per_sim_h(samples: list[tuple[float, float]], t0: float, t1: float,
                        rtf: float) -> float:
    """Least-squares slope of RSS over wall time within [t0, t1], per sim hour."""
    pts = np.array([(t, r) for t, r in samples if t0 <= t <= t1])
    if len(pts) < 3:
        return float("nan")
    slope_per_wall_s = np.polyfit(pts[:, 0] - t0, pts[:, 1], 1)[0]
    return float(slope_per_wall_s * 3600.0 / rtf)


def long_run(sim_hours: float, period: float, out: Path) -> int:
    from labtwin_cli.runner import run
    from labtwin_cli.scenario_check import GRAPH

    names = {node for _, _, node in GRAPH}
    window = sim_hours * 3600.0 / POSES
    marks: list[tuple[float, float]] = []
    sampler = RssSampler(names, period)
    sampler.start()
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    try:
        doc = run(ROOT / "scenarios" / "static_2h.yaml", out,
                  overrides={"calibration_node": {"static_window_s": repr(window)}},
                  on_progress=lambda p: marks.append((time.monotonic(), p["sim_time"])))
    finally:
        sampler.halt.set()
        sampler.join()
    wall = time.monotonic() - start
    (t0, s0), (t1, s1) = marks[0], marks[-1]
    rtf = (s1 - s0) / (t1 - t0)
    lost = sum(doc["run"]["lost_samples"].values())
    print(f"long run: six positions x {window:.0f} s, tactical IMU: {doc['run']['sim_time_s']:.0f}"
          f" s sim ({doc['run']['sim_time_s'] / 3600:.2f} h) in {wall:.0f} s wall "
          f"(start-up and shutdown included); first to last pose: RTF {rtf:.1f}x")
    print(f"  samples: {doc['run']['samples']['/imu/data']} on /imu/data, lost: {lost}")
    print(f"  RSS per node (target: < {TARGET_MB:.0f} MB each, no growth); VmRSS sampled every "
          f"{period:g} s wall; growth = slope over the second half of the poses")
    worst = 0.0
    for node in sorted(names):
        peak = resources(out / "logs" / f"{node}.log").get("peak_rss_mb", float("nan"))
        s = sampler.samples[node]
        if s:
            first, middle, last = s[0][1], s[len(s) // 2][1], s[-1][1]
            top = max(r for _, r in s)
        else:
            first = middle = last = top = float("nan")
        slope = growth_mb_per_sim_h(s, (t0 + t1) / 2, t1, rtf)
        worst = max(worst, peak, top)
        verdict = "ok" if max(peak, top) < TARGET_MB else "OVER"
        print(f"  {node:17s} peak {peak:6.1f} MB (sampled max {top:6.1f})  VmRSS first/middle/"
              f"last {first:6.1f} / {middle:6.1f} / {last:6.1f} MB  growth {slope:+7.1f} "
              f"MB/sim-h  {verdict}  ({len(s)} samples)")
    size = sum(f.stat().st_size for f in (out / "bag").glob("*")) / 2**20
    print(f"  bag: {size:.0f} MB; worst node {worst:.1f} MB of {TARGET_MB:.0f}")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-hours", type=float, default=2.0,
                        help="sim time of the six static poses together (default 2.0)")
    parser.add_argument("--period", type=float, default=3.0,
                        help="wall seconds between VmRSS samples (default 3)")
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="run directory to keep (default: a temp dir, removed)")
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    if not args.sim_hours > 0 or not args.period > 0:
        parser.error("--sim-hours and --period must be > 0")
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
    out = args.keep or Path(tempfile.mkdtemp(prefix="labtwin-longrun-")) / "run"
    try:
        return long_run(args.sim_hours, args.period, out)
    finally:
        if args.keep is None:
            shutil.rmtree(out.parent, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
