"""What the live view costs: a scenario run flat out through the node graph without and with
`--view` (lab_viewer's viewer_node, a WebSocket client subscribed to every channel the whole
time, as the Foxglove app is), alternately, and the real-time factors compared.

    .venv/bin/python bench/viewer_rtf.py [--scenario scenarios/ideal_short.yaml] [--repeat 3]

RTF = sim time of the calibration / wall time from its first to its last pose (start-up and
shutdown excluded, as bench/graph_rtf.py). The goal (issue 27): with the view at most 10%
slower, i.e. a ratio of medians >= 0.90. The machine drifts from minute to minute, so the
runs alternate and the medians are compared; each pair's ratio is printed too."""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import threading
import time
from pathlib import Path
from statistics import median

from machine import print_reference  # noqa: E402  (bench/, beside this one)

ROOT = Path(__file__).resolve().parents[1]
SERVING = re.compile(r"serving (ws://\S+)")


class Watcher(threading.Thread):
    """Connects a lab_viewer.client.ViewClient as soon as the viewer's log says where it
    serves, and keeps it until the run is over."""

    def __init__(self, log: Path) -> None:
        super().__init__(daemon=True)
        self.log, self.client, self.over = log, None, threading.Event()

    def run(self) -> None:
        from lab_viewer.client import ViewClient

        while not self.over.is_set():
            found = SERVING.search(self.log.read_text()) if self.log.exists() else None
            if found:
                self.client = ViewClient(found.group(1))
                return
            time.sleep(0.01)


def one_run(scenario: Path, view: bool) -> tuple[float, dict]:
    """(RTF, details) of one run; with `view`, the client's messages per topic. The run's
    folder (its bag) is removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="labtwin-bench-view-") as folder:
        return _measured_run(scenario, view, Path(folder) / "run")


def _measured_run(scenario: Path, view: bool, out: Path) -> tuple[float, dict]:
    from labtwin import log_lines
    from labtwin_cli.runner import run

    marks: list[tuple[float, float]] = []
    watcher = Watcher(out / "logs" / "viewer_node.log")
    if view:
        watcher.start()
    try:
        doc = run(scenario, out, view=view, view_port=0 if view else None,
                  on_progress=lambda p: marks.append((time.monotonic(), p["sim_time"])))
    finally:
        watcher.over.set()
    lost = sum(doc["run"]["lost_samples"].values())
    if lost:
        raise RuntimeError(f"the graph lost {lost} samples")
    (t0, s0), (t1, s1) = marks[0], marks[-1]
    detail: dict = {"sim_s": s1 - s0, "wall_s": t1 - t0}
    if view:
        viewer = log_lines.resources_fields((out / "logs" / "viewer_node.log").read_text())
        detail["viewer_cpu_s"] = float(viewer["cpu_user_s"]) + float(viewer["cpu_sys_s"])
        if watcher.client is None:
            raise RuntimeError("the client never connected to the viewer")
        watcher.client.close()
        detail["received"] = {t: len(m) for t, m in sorted(watcher.client.messages.items())}
    return (s1 - s0) / (t1 - t0), detail


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "ideal_short.yaml")
    parser.add_argument("--repeat", type=int, default=3, help="pairs of runs (default 3)")
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
    plain, viewed = [], []
    for k in range(args.repeat):
        rtf, detail = one_run(args.scenario, view=False)
        plain.append(rtf)
        print(f"pair {k + 1}: without --view: {detail['sim_s']:.1f} s sim in "
              f"{detail['wall_s']:.2f} s wall -> RTF {rtf:.1f}x", flush=True)
        rtf, detail = one_run(args.scenario, view=True)
        viewed.append(rtf)
        wall = detail["wall_s"]
        rates = ", ".join(f"{t} {n} ({n / wall:.0f}/s)" for t, n in detail["received"].items()
                          if n > 1)
        print(f"pair {k + 1}: with --view:    {detail['sim_s']:.1f} s sim in {wall:.2f} s "
              f"wall -> RTF {rtf:.1f}x (ratio {rtf / plain[-1]:.2f}); viewer CPU "
              f"{detail['viewer_cpu_s']:.2f} s; client received {rates}", flush=True)
    ratio = median(viewed) / median(plain)
    print(f"{args.scenario.name}: median RTF without --view {median(plain):.1f}x, with --view "
          f"{median(viewed):.1f}x: ratio {ratio:.2f} (goal >= 0.90: "
          f"{'met' if ratio >= 0.90 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
