"""The host-speed factor of this test run: how much slower this machine runs a fixed
CPU-bound loop (pure Python and numpy) than the reference machine did, never below 1.

Measured once per pytest run (tests/conftest.py, before any test), in as many processes at
once as the run has pytest-xdist workers (each worker's test shares the host with the
others'), and handed on in the environment as LABTWIN_HOST_SLOWNESS, so xdist workers,
subprocess-based tests and modules all read the same figure; printed in pytest's header and
offered as the fixture `host_slowness`. A bound that is the point of a test (a kill named
within 2 s, Ctrl-C within 3 s) is multiplied by it; every other wait waits for the event it
means.

Set LABTWIN_HOST_SLOWNESS yourself to skip the measurement (values below 1 count as 1)."""

from __future__ import annotations

import multiprocessing
import os
import statistics
import time

import numpy as np

ENV = "LABTWIN_HOST_SLOWNESS"
# The loop's time at which the suite's bounds hold unscaled: the 2-core development host
# with three xdist workers on it, idle (2026-12-24: 0.031 s alone, about 0.047 s as one of
# three at once; 0.12 s alone on an earlier, slower day: this machine drifts 2-4x between
# days). Beside two busy loops the three loops take about 0.08 s: a factor of about 1.6.
# Re-measure with `python tests/slowness.py` if the loop changes.
REFERENCE_S = 0.05
CALIBRATION_REPEATS = 7


def calibration_loop() -> float:
    """Seconds for one fixed amount of single-threaded work: an integer recurrence in pure
    Python (interpreter speed) and elementwise numpy with sorts (memory and vector units;
    no BLAS, so no thread pool makes it look faster)."""
    start = time.perf_counter()
    acc = 0
    for i in range(150_000):
        acc = (acc * 31 + i) % 1_000_003
    x = np.linspace(0.0, 50.0, 200_000)
    for _ in range(8):
        x = np.sort(np.sin(x) * 1e3 + np.cumsum(x) * 1e-6)
    return time.perf_counter() - start


def median_loop_s(_: int = 0) -> float:
    """The loop's median time (s) over CALIBRATION_REPEATS runs, after a warm-up."""
    calibration_loop()  # warm-up: imports, caches
    return statistics.median(calibration_loop() for _ in range(CALIBRATION_REPEATS))


def measure(parallel: int = 1) -> float:
    """The factor by timing: the median of a few loops (one lucky or unlucky time slice
    moves it little) against REFERENCE_S, at least 1. With `parallel` > 1 the loops run in
    that many processes at once and the slowest one's median counts."""
    if parallel <= 1:
        median = median_loop_s()
    else:
        with multiprocessing.get_context("fork").Pool(parallel) as pool:
            median = max(pool.map(median_loop_s, range(parallel)))
    return max(1.0, median / REFERENCE_S)


def factor(parallel: int = 1) -> float:
    """The run's factor: LABTWIN_HOST_SLOWNESS if set (by the pytest run that measured it, or
    by hand), else measured now (with `parallel` processes) and put there for every process
    started after."""
    value = os.environ.get(ENV)
    if value is None:
        value = f"{measure(parallel):.2f}"
        os.environ[ENV] = value
    return max(1.0, float(value))


def scaled(seconds: float) -> float:
    """A wall-clock bound of the reference machine, on this one."""
    return seconds * factor()


if __name__ == "__main__":
    times = [calibration_loop() for _ in range(CALIBRATION_REPEATS)]
    print(f"median {statistics.median(times):.4f} s, min {min(times):.4f} s, "
          f"max {max(times):.4f} s; reference {REFERENCE_S} s; factor {measure():.2f}, "
          f"two at once {measure(2):.2f}")
