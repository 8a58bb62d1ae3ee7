"""The lab environment's effect on the UUT, from a run's true motion as its bag recorded it
(issue 3, paper Figures 5-7; labtwin_cli.true_motion): the `environment` block of
results.yaml and the figure of the UUT's disturbance angular rate (deg/h) and acceleration
(mg) over time.

The disturbance is what turntable_node publishes on /uut/true_motion as
`disturbance_angular_rate` / `disturbance_specific_force`: the UUT's true motion minus the same
motion on a foundation at rest, in the UUT frame. Peaks are of the vector magnitude (and per
axis); mg is milli standard gravity (9.80665e-3 m/s^2).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from labtwin.units import DEG_H_PER_RAD_S, MG
from labtwin_cli.true_motion import TrueMotion

MG_PER_M_S2 = 1.0 / MG  # mg per (m/s^2)


def disturbance(motion: TrueMotion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, rate deg/h, acceleration mg), each (N,[3]) over the run. A batch without the
    disturbance channels had the foundation at rest: zero (labtwin.batch_channels)."""
    return (motion.time_s, motion.disturbance_rate * DEG_H_PER_RAD_S,
            motion.disturbance_force * MG_PER_M_S2)


def environment_block(rate_dph: np.ndarray, accel_mg: np.ndarray) -> dict:
    """Peak magnitude and per-axis peaks of the disturbance (deg/h, mg)."""
    return {"peak_angular_rate_dph": float(np.linalg.norm(rate_dph, axis=1).max()),
            "peak_acceleration_mg": float(np.linalg.norm(accel_mg, axis=1).max()),
            "peak_angular_rate_dph_axes": np.abs(rate_dph).max(0).tolist(),
            "peak_acceleration_mg_axes": np.abs(accel_mg).max(0).tolist()}


def plot(time_s: np.ndarray, rate_dph: np.ndarray, accel_mg: np.ndarray, path: Path,
         title: str) -> Path:
    """Figure 5/6/7 analogue: UUT disturbance rate and acceleration per axis over time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_rate, ax_acc = fig.subplots(2, 1, sharex=True)
    for i, axis in enumerate("xyz"):
        ax_rate.plot(time_s, rate_dph[:, i], lw=0.6, label=f"$\\omega_{axis}$")
        ax_acc.plot(time_s, accel_mg[:, i], lw=0.6, label=f"$a_{axis}$")
    ax_rate.set_ylabel("angular rate (deg/h)")
    ax_acc.set_ylabel("acceleration (mg)")
    ax_acc.set_xlabel("sim time (s)")
    for ax in (ax_rate, ax_acc):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", ncols=3)
    fig.suptitle(f"UUT motion caused by the lab environment: {title}")
    fig.savefig(path, dpi=110)
    return path


def report(motion: TrueMotion | None, out: Path, title: str) -> dict | None:
    """The `environment` block (and out/environment.png when the lab moved); None without a
    true motion (a real lab's bag)."""
    if motion is None:
        return None
    time_s, rate_dph, accel_mg = disturbance(motion)
    block = environment_block(rate_dph, accel_mg)
    if block["peak_angular_rate_dph"] > 0.0 or block["peak_acceleration_mg"] > 0.0:
        block["figure"] = plot(time_s, rate_dph, accel_mg, out / "environment.png", title).name
    return block
