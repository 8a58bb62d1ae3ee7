"""Jitter is not loss, at wall time: calibration_node with its shipped defaults against
tests/wall_lab.py (an independent lab process: OS-timer threads, host-clock stamps, service
answers after 0-200 ms) over the variant matrix of issue 23, optionally with two busy loops
beside it (one per core). Prints one line per variant: poses averaged, status, retries,
losses, the streams' jitter, and the estimate's largest errors in the issue's units (noise-
free variants: 0.01 deg/h, 1 ug, 1 ppm, 0.5 arcsec).

    .venv/bin/python bench/wall_lab.py [--busy] [--only NAME]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "graph")]
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-bench-roslog-"))

import rclpy  # noqa: E402
from machine import print_reference  # noqa: E402  (bench/, beside this one)
from wall_lab import IMU_ERRORS  # noqa: E402

from calibration_node.node import CalibrationNode  # noqa: E402
from harness import Harness, overrides  # noqa: E402
from labtwin_cli.spawn import DomainLease  # noqa: E402

SCHEDULE = {"rate_deg_s": 360.0, "rate_turns": 1, "static_window_s": 1.0,
            "settle_hold_s": 0.2, "settle_timeout_s": 20.0}
VARIANTS = {
    "imu 400, joints 100": ["--imu-rate", "400", "--joint-rate", "100"],
    "imu 200, joints 100": ["--imu-rate", "200", "--joint-rate", "100"],
    "imu = joints 400": ["--imu-rate", "400", "--joint-rate", "400"],
    "imu = joints 200": ["--imu-rate", "200", "--joint-rate", "200"],
    "imu 400, joints 100, noise": ["--imu-rate", "400", "--joint-rate", "100", "--noise"],
    "drops 1/500 + 50 ms burst": ["--imu-rate", "400", "--joint-rate", "100",
                                  "--drop-every", "500", "--burst-s", "0.05"],
}
UNITS = {"bias": {"gyro": (math.radians(1 / 3600), "deg/h"), "accel": (9.80665e-6, "ug")},
         "scale_factor": (1e-6, "ppm"), "misalignment": (math.radians(1 / 3600), "arcsec")}


def max_errors(doc: dict) -> str:
    parts = []
    for sensor in ("gyro", "accel"):
        for key in ("bias", "scale_factor", "misalignment"):
            scale, unit = UNITS[key][sensor] if key == "bias" else UNITS[key]
            truth = np.ravel(getattr(IMU_ERRORS[sensor], key))
            err = np.abs(np.ravel(doc[sensor][key]) - truth).max() / scale
            parts.append(f"{sensor[0]}.{key[:2]} {err:.3g} {unit}")
    return ", ".join(parts)


def run_variant(name: str, args: list[str], out: Path) -> str:
    lease = DomainLease(first=120, last=220)
    env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    lab = subprocess.Popen([sys.executable, str(ROOT / "tests" / "wall_lab.py"), *args,
                            "--answer-delay", "0.2"], env=env, text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    assert lab.stdout.readline().strip() == "READY"
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain)
    ros = Harness(context)
    started = time.monotonic()
    try:
        results = out / f"{name.replace(' ', '_').replace('/', '_')}.yaml"
        calib = ros.add(CalibrationNode(context=context, **overrides({
            "use_sim_time": False, "results_path": str(results), **SCHEDULE})))
        ros.spin_until(calib.done.done, timeout=600.0)
        if calib.done.result() != 0:
            return f"{name:28s} FAILED: {calib.failure}"
        doc = yaml.safe_load(results.read_text())
    finally:
        lab.terminate()
        lab.wait(timeout=30)
        for node in ros.nodes:
            ros.executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        lease.release()
    run, streams = doc["run"], doc["run"]["streams"]
    imu, js = streams["/imu/data"], streams["/joint_states"]
    return (f"{name:28s} {len(doc['poses']):2d}/12 {run['status']:7s} retries "
            f"{run['window_retries']} lost imu {imu['lost_samples']} js {js['lost_samples']}"
            f" jitter max imu {imu['jitter_max_s'] * 1e3:.1f} ms js "
            f"{js['jitter_max_s'] * 1e3:.1f} ms; {max_errors(doc)}; "
            f"{time.monotonic() - started:.0f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", action="store_true", help="two busy loops beside it")
    parser.add_argument("--only", help="one variant's name")
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    busy = [subprocess.Popen(["bash", "-c", "while true; do :; done"])
            for _ in range(2)] if args.busy else []
    try:
        print(f"{time.strftime('%Y-%m-%d %H:%M')} wall_lab bench"
              + (" with two busy loops" if busy else ""), flush=True)
        with tempfile.TemporaryDirectory() as out:
            for name, lab_args in VARIANTS.items():
                if args.only and name != args.only:
                    continue
                print(run_variant(name, lab_args, Path(out)), flush=True)
    finally:
        for loop in busy:
            loop.kill()
            loop.wait()


if __name__ == "__main__":
    main()
