"""Cost per sample against the sample rate: one scenario run through the node graph at
several `sample_rate_hz` (only that value changed: the credit windows' queues follow it,
labtwin.params.sample_queue_depth), each node's CPU per sample during the poses side by side.

    .venv/bin/python bench/sample_rates.py [--scenario scenarios/ideal_short.yaml]
                                           [--rates 400,1000,2000]

Flat means the cost per sample does not grow with the rate (issue 26: 400 to 2000 Hz).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
from graph_rtf import graph_rtf  # noqa: E402  (the bench beside this one)
from machine import print_reference  # noqa: E402  (bench/, beside this one)

NODES = ("lab_env_node", "turntable_node", "imu_node", "calibration_node", "recorder_node")


def at_rate(scenario: Path, rate_hz: float, folder: Path) -> Path:
    """The scenario with only its `/**` sample_rate_hz set to `rate_hz`."""
    text, count = re.subn(r"(sample_rate_hz:\s*)[0-9.eE+-]+", rf"\g<1>{rate_hz}",
                          scenario.read_text())
    if count != 1:
        raise SystemExit(f"{scenario}: expected one sample_rate_hz line, found {count}")
    path = folder / f"{scenario.stem}_{rate_hz:g}hz.yaml"
    path.write_text(text)
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "ideal_short.yaml")
    parser.add_argument("--rates", default="400,1000,2000")
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
    rates = [float(r) for r in args.rates.split(",")]
    print(f"{args.scenario.name}: node CPU per sample (us), RTF")
    print(f"{'rate Hz':>8s} {'RTF':>6s} {'samples/s':>10s} "
          + " ".join(f"{n[:-5]:>14s}" for n in NODES))
    for rate in rates:
        with tempfile.TemporaryDirectory(prefix="labtwin-rates-") as folder:
            rtf, detail = graph_rtf(at_rate(args.scenario, rate, Path(folder)))
        cpu = detail["poses_us"]  # during the poses: no start-up or shutdown in it
        cells = [f"{cpu[n]:14.1f}" if n in cpu else f"{'-':>14s}" for n in NODES]
        print(f"{rate:8g} {rtf:6.1f} {rtf * rate:10.0f} " + " ".join(cells))
    print("(CPU of every thread of each node process from its first to its last pose, over "
          "the samples in between)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
