"""`labtwin allan --kalibr FILE`: kalibr's imu.yaml (imu_node.allan.kalibr_yaml) of the fitted
noise coefficients, with a header naming the data and how the values were read."""

from __future__ import annotations

from pathlib import Path

from labtwin.topics import IMU_DATA


def write_kalibr(path: Path, description: str, fits: dict, rate_hz: float) -> Path:
    """kalibr's imu.yaml (imu_node.allan.kalibr_yaml) with a header naming the data (the
    one-line description of the plot titles)."""
    from imu_node.allan import kalibr_yaml

    header = ["kalibr IMU noise model (github.com/ethz-asl/kalibr/wiki/IMU-Noise-Model), "
              "written by labtwin allan",
              f"data: {description}",
              "noise density: the -1/2 slope line of the overlapping Allan deviation at "
              "tau = 1 s; random walk: the +1/2 line at tau = 3 s (IEEE Std 952-1997 Annex C),",
              "each fitted where its term dominates; per sensor the largest of the three "
              "axes. Inflate them for a calibration as the kalibr wiki advises."]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(kalibr_yaml(fits, IMU_DATA, rate_hz, header))
    return path
