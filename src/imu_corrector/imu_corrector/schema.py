"""Parameters of imu_corrector (pure: usable without rclpy, like every node's schema).

The node applies a calibration (a results.yaml of `labtwin run` or `labtwin calibrate`) to a
raw sensor_msgs/Imu stream: labtwin.correction, the inverse of eq (7)/(8).
"""

from __future__ import annotations

from typing import Any

from labtwin.correction import CorrectionError, ImuCorrection, load_results
from labtwin.params import PUBLISHER_QOS, SUBSCRIPTION_QOS, Param, ParameterError
from labtwin.topics import IMU_DATA

IMU_CORRECTED = "/imu/corrected"

SCHEMA = {
    "results_path": Param("str", "", "results.yaml whose gyro / accel estimates are applied "
                          "(required)"),
    "input_topic": Param("str", IMU_DATA, "raw sensor_msgs/Imu to correct"),
    "output_topic": Param("str", IMU_CORRECTED, "corrected sensor_msgs/Imu (header, "
                          "orientation and covariances as received)"),
    "stream_qos": Param("str", "auto", "QoS of the input subscription: auto adapts to the "
                        "publishers discovered (as rosbag2's recorder does), or a named "
                        "profile", choices=SUBSCRIPTION_QOS),
    "output_qos": Param("str", "reliable_volatile", "QoS of the output publisher "
                        "(reliable_volatile: the ROS default)", choices=PUBLISHER_QOS),
    "sample_topic_depth": Param("int", 1000, "queue depth of input and output", 1, 1000000),
}


def correction(values: dict[str, Any]) -> ImuCorrection:
    """The correction of `results_path`; ParameterError naming the parameter otherwise."""
    path = values["results_path"]
    if not path:
        raise ParameterError("imu_corrector.results_path is empty: expected the path of a "
                             "results.yaml (labtwin run / labtwin calibrate)")
    try:
        return load_results(path)
    except CorrectionError as exc:
        raise ParameterError(f"imu_corrector.results_path: {exc}") from exc
