"""UUT truth-generation throughput of labtwin.kinematics.uut_motion (eq (3)/(4)).

Vectorised over N samples (ideal chain, then the full imperfect chain: misaligned base,
foundation motion, non-orthogonality, wobble) beside a per-sample Python loop of the same
model. Target: >= 1e6 samples/s for the vectorised ideal chain.

    .venv/bin/python bench/kinematics.py [--samples N] [--loop M]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "labtwin"))

from machine import print_reference  # noqa: E402  (bench/, beside this one)

from labtwin.axis_errors import AxisErrors, Gimbals, Wobble
from labtwin.kinematics import CHUNK, uut_motion
from labtwin.lab_motion import BaseMotion, JointMotion, Lab, Mount
from labtwin.rotations import rot_zyx
from labtwin.units import ARCSEC

TARGET = 1e6


def profile(n: int, rate_hz: float = 1000.0) -> JointMotion:
    """All three axes moving: constant rates with a superposed sinusoid (analytic rates)."""
    t = np.arange(n) / rate_hz
    w = np.array([40.0, -15.0, 25.0]) * np.pi / 180.0
    a = np.array([0.3, 0.5, 0.2])
    f = 2 * np.pi * np.array([0.05, 0.11, 0.07])
    arg = t[:, None] * f
    return JointMotion(w * t[:, None] + a * np.sin(arg), w + a * f * np.cos(arg),
                       -a * f * f * np.sin(arg))


def imperfect(n: int, rate_hz: float = 1000.0) -> tuple[Lab, BaseMotion, Gimbals]:
    """Paper-sized imperfections: 1" levelling, deflection, 0.06 deg/h foundation sway,
    5" pairwise non-orthogonality, 0.27" coning wobble on every axis."""
    t = np.arange(n) / rate_hz
    sway = 0.06 * np.pi / 180 / 3600 / (2 * np.pi * 10.0)  # 0.06 deg/h at 10 Hz
    s, c = np.sin(2 * np.pi * 10.0 * t), np.cos(2 * np.pi * 10.0 * t)
    u = np.array([0.6, 0.8, 0.0])
    base = BaseMotion(attitude=sway * s[:, None] * u,
                      rate=sway * 2 * np.pi * 10.0 * c[:, None] * u,
                      angular_acceleration=-sway * (2 * np.pi * 10.0) ** 2 * s[:, None] * u,
                      acceleration=1e-5 * s[:, None] * np.array([0.0, 0.0, 1.0]))
    lab = Lab(0.8424, 9.80745, deflection=(-2.70 * ARCSEC, -0.97 * ARCSEC),
              base_misalignment=(3.7 * ARCSEC, -0.97 * ARCSEC, 0.0))
    wob = Wobble.coning(0.27 * ARCSEC)
    pair = Gimbals.pairwise(5 * ARCSEC, 5 * ARCSEC, 5 * ARCSEC)
    gimbals = Gimbals(AxisErrors(wobble=wob),
                      AxisErrors(pair.middle.non_orthogonality, wob),
                      AxisErrors(pair.inner.non_orthogonality, wob))
    return lab, base, gimbals


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--loop", type=int, default=3000, help="samples for the Python loop")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    n, m = args.samples, min(args.loop, args.samples)
    joints = profile(n)
    lab_ideal = Lab(0.8424, 9.80745)
    mount = Mount(r_b_t1=rot_zyx(0.1, 0.2, 0.3), lever_arm_t1=np.array([0.1, 0.0, 0.0]))
    lab, base, gimbals = imperfect(n)

    dt_vec = best_of(lambda: uut_motion(joints, lab_ideal, mount), args.repeats)
    dt_full = best_of(lambda: uut_motion(joints, lab, mount, base=base, gimbals=gimbals),
                      args.repeats)

    w_vec, f_vec = uut_motion(joints, lab_ideal, mount)
    w_loop, f_loop = np.empty((m, 3)), np.empty((m, 3))
    t0 = time.perf_counter()
    for i in range(m):
        one = JointMotion(joints.position[i:i + 1], joints.velocity[i:i + 1],
                          joints.acceleration[i:i + 1])
        w_i, f_i = uut_motion(one, lab_ideal, mount)
        w_loop[i], f_loop[i] = w_i[0], f_i[0]
    dt_loop = time.perf_counter() - t0
    diff = max(np.abs(w_loop - w_vec[:m]).max(), np.abs(f_loop - f_vec[:m]).max())

    rate_vec, rate_full, rate_loop = n / dt_vec, n / dt_full, m / dt_loop
    print(f"uut_motion truth generation, N = {n} samples (block {CHUNK})")
    print(f"  vectorised, ideal chain      : {rate_vec:12.3e} samples/s "
          f"({dt_vec * 1e3:.1f} ms) target >= {TARGET:.0e}: "
          f"{'met' if rate_vec >= TARGET else 'NOT met'}")
    print(f"  vectorised, imperfect chain  : {rate_full:12.3e} samples/s ({dt_full * 1e3:.1f} ms)")
    print(f"  per-sample Python loop       : {rate_loop:12.3e} samples/s ({m} samples, "
          f"speed-up x{rate_vec / rate_loop:.0f}); max |loop - vectorised| = {diff:.1e}")


if __name__ == "__main__":
    main()
