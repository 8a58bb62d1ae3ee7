"""Throughput of the foundation + ground-wave core (lab_env_node), in samples per second.

Vectorised core: ground motion evaluated over a time array, foundation advanced with
``Foundation.step_inputs`` (exact FOH discrete system, modal lfilter recursion).  Beside it
the same model as a plain per-step Python loop (one sample of ground motion and one state
update per iteration).  Both produce the same numbers; only the speed differs.

Run: /tmp/probe/bin/python bench/foundation.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

# one BLAS thread: the figures are per core, and threads only add overhead at 18 x 12
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "lab_env_node"))

from machine import print_reference  # noqa: E402  (bench/, beside this one)

from lab_env_node.foundation import Foundation
from lab_env_node.ground import GroundField, road_truck, subway

DT = 1 / 6000  # internal step of LabEnvironment at 400 Hz with the subway on (15 substeps)


def _model() -> tuple[GroundField, Foundation]:
    return GroundField([road_truck(), subway()]), Foundation(dt=DT)


def _timed(fn) -> tuple[float, float, object]:
    """(wall s, CPU s of this process, result): CPU time is robust to a busy machine."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, result


def vectorised(n: int, chunk: int) -> tuple[float, float, np.ndarray]:
    """Samples/s (wall, CPU) of the vectorised core in calls of ``chunk`` samples."""
    ground, found = _model()

    def run() -> np.ndarray:
        for k0 in range(0, n, chunk):
            disp, vel, _ = ground.motion((k0 + np.arange(min(chunk, n - k0))) * DT)
            out = found.step(disp, vel)
        return out["acceleration"][-1]

    wall, cpu, last = _timed(run)
    return n / wall, n / cpu, last


def per_step_loop(n: int) -> tuple[float, float, np.ndarray]:
    """Samples/s (wall, CPU) of the same model advanced one sample per Python iteration."""
    ground, found = _model()

    def run() -> np.ndarray:
        for k in range(n):
            disp, vel, _ = ground.motion(np.array([k * DT]))
            out = found.step_loop(found.inputs(1, disp, vel))
        return out["acceleration"][-1]

    wall, cpu, last = _timed(run)
    return n / wall, n / cpu, last


def main() -> None:
    print_reference()  # the machine, beside the figures (bench/machine.py)
    n_slow = 20_000
    print(f"foundation (12 states, FOH, dt = {DT:.3g} s) + road & subway Rayleigh waves")
    print(f"  {'':44s}{'wall':>14s} {'CPU':>14s}  [samples/s]")
    for n, chunk in ((2_000_000, 8192), (600_000, 600), (200_000, 40)):
        wall, cpu, _ = vectorised(n, chunk)
        print(f"  vectorised core, calls of {chunk:>6,d} samples:      {wall:14,.0f} {cpu:14,.0f}")
    wall, cpu, last_loop = per_step_loop(n_slow)
    print(f"  plain per-step Python loop:                  {wall:14,.0f} {cpu:14,.0f}")
    _, cpu_ref, last_ref = vectorised(n_slow, n_slow)
    same = np.allclose(last_loop, last_ref, rtol=1e-9, atol=1e-18)
    print(f"  speed-up, one call vs loop (CPU, n = {n_slow:,d}): {cpu_ref / cpu:,.0f}x;"
          f" same result: {same}")
    print(f"  load average: {', '.join(f'{v:.1f}' for v in os.getloadavg())}"
          f" on {os.cpu_count()} CPUs (wall figures suffer from other load, CPU figures less)")


if __name__ == "__main__":
    main()
