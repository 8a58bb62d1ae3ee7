"""Long static windows against ideal.yaml: each node's CPU per sample (during the poses) for the
six-position static schedule with 60 s, 300 s and 1200 s windows (a tactical sensor, as the
Allan recording scenarios/static_2h.yaml; 1200 s is that scenario) beside ideal.yaml, all in
one run. Goal (issue 26): every static scenario within 1.3x of ideal.yaml per node (a graded
sensor may add its noise synthesis: bench/imu_model.py measures it on its own).

    .venv/bin/python bench/long_window.py [--windows 60,300,1200]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
from graph_rtf import graph_rtf  # noqa: E402  (the benches beside this one)
from machine import print_reference  # noqa: E402  (bench/, beside this one)
from sample_rates import NODES  # noqa: E402

STATIC = ROOT / "scenarios" / "static_2h.yaml"


def static_scenario(window_s: float, folder: Path) -> Path:
    """static_2h.yaml with its static_window_s set to `window_s`."""
    text = STATIC.read_text()
    if text.count("static_window_s: 1200.0") != 1:
        raise SystemExit(f"{STATIC}: expected its static_window_s: 1200.0 line")
    path = folder / f"static_{window_s:g}s.yaml"
    path.write_text(text.replace("static_window_s: 1200.0", f"static_window_s: {window_s}"))
    return path


def per_sample(scenario: Path) -> tuple[float, dict[str, float]]:
    """RTF and each node's CPU (us) per sample during the poses of one run (start-up and
    shutdown left out: bench/graph_rtf.py)."""
    rtf, detail = graph_rtf(scenario)
    return rtf, detail["poses_us"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", default="60,300,1200")
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
    with tempfile.TemporaryDirectory(prefix="labtwin-long-") as tmp:
        folder = Path(tmp)  # the static scenarios (each run's folder is graph_rtf's)
        runs = {"ideal.yaml": ROOT / "scenarios" / "ideal.yaml"}
        runs.update({f"static {w} s": static_scenario(float(w), folder)
                     for w in args.windows.split(",")})
        results = {name: per_sample(path) for name, path in runs.items()}
    base = results["ideal.yaml"][1]
    print("node CPU per sample during the poses (us), and against ideal.yaml")
    print(f"{'run':14s} {'RTF':>6s} " + " ".join(f"{n[:-5]:>16s}" for n in NODES))
    worst = 0.0
    for name, (rtf, cpu) in results.items():
        cells = []
        for n in NODES:
            ratio = cpu[n] / base[n]
            worst = max(worst, ratio) if name != "ideal.yaml" else worst
            cells.append(f"{cpu[n]:7.1f} ({ratio:4.2f}x)")
        print(f"{name:14s} {rtf:6.1f} " + " ".join(cells))
    print(f"worst static node against ideal.yaml: {worst:.2f}x (goal <= 1.3x; imu_node "
          "includes the tactical sensor's noise synthesis, which ideal.yaml has none of)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
