"""The figures of `labtwin allan`: per sensor a PNG of the measured overlapping ADEV beside
the model's noise terms (imu_node.allan.plot_allan), titled and with the terms named."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

TERM_LABELS = {
    "gyro": {"random_walk": "angle random walk N", "rate_random_walk": "rate random walk K"},
    "accel": {"random_walk": "velocity random walk N",
              "rate_random_walk": "acceleration random walk K"},
    "common": {"quantisation": "quantisation Q", "bias_instability": "bias instability B",
               "rate_ramp": "rate ramp R", "markov": "Gauss-Markov"},
}


def plot(sensor: str, block: dict[str, Any], path: Path, source: str) -> Path:
    """PNG of measured vs model ADEV (imu_node.allan.plot_allan), titled and labelled."""
    from imu_node.allan import plot_allan

    labels = {**TERM_LABELS["common"], **TERM_LABELS[sensor]}
    terms = {labels[t]: c for t, c in block["expected"].items() if t != "total"}
    adev = np.column_stack(list(block["adev"].values()))
    what = "Gyroscope" if sensor == "gyro" else "Accelerometer"
    title = f"{what} overlapping Allan deviation (Figure 10 analogue)\n{source}"
    return plot_allan(block["taus_s"], adev, terms, path, title, block["unit"])
