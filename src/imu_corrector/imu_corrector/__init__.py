"""Applies a labtwin calibration (results.yaml) to raw sensor_msgs/Imu."""
