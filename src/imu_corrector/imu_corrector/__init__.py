"""Applies a labtwin calibration (results.yaml) to raw sensor_msgs/Imu."""

from labtwin.early_signals import install

install("imu_corrector")  # a signal while importing: a clean end (run_node)
