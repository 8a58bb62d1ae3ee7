"""Runs a pose schedule through the turntable services and estimates the IMU errors."""

from labtwin.early_signals import install

install("calibration_node")  # a signal while importing: a clean end (run_node)
