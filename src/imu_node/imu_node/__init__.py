"""Unit under test: IMU error model publishing sensor_msgs/Imu."""

from labtwin.early_signals import install

install("imu_node")  # a signal while importing: a clean end (run_node)
