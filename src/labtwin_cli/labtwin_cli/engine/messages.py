"""The per-sample messages of the twin (/imu/data, /joint_states) serialized apart from
rclpy: the same templates the nodes build (imu_node.node.imu_serializer,
turntable_node.node.joint_state_serializer), made with rosbags' serializer. Both round-trip
through rosbags with their padding zeroed (bag_types.template_serializer), so the bytes are
the nodes' (tested)."""

from __future__ import annotations

import numpy as np

from labtwin.bag_types import template_serializer, typestore
from labtwin.cdr import BatchSerializer
from labtwin.gimbals import NAMES as JOINT_NAMES

IMU_TYPE, JOINT_STATE_TYPE = "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState"
JOINT_FRAME = "turntable_base"  # turntable_node.node.joint_state_serializer's default


def _header(frame_id: str) -> object:
    types = typestore().types
    return types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](0, 0),
                                        frame_id=frame_id)


def _vector(x: float, y: float, z: float) -> object:
    return typestore().types["geometry_msgs/msg/Vector3"](x, y, z)


def imu_serializer(frame_id: str, gyro_var: float = 0.0, accel_var: float = 0.0
                   ) -> BatchSerializer:
    """imu_node.node.imu_serializer's template: orientation unknown, diagonal covariances."""
    types = typestore().types
    gyro_cov, accel_cov = np.zeros(9), np.zeros(9)
    gyro_cov[[0, 4, 8]], accel_cov[[0, 4, 8]] = gyro_var, accel_var
    orientation_cov = np.zeros(9)
    orientation_cov[0] = -1.0
    msg = types[IMU_TYPE](
        header=_header(frame_id),
        orientation=types["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 0.0),
        orientation_covariance=orientation_cov,
        angular_velocity=_vector(1e300, 1.1e300, 1.2e300), angular_velocity_covariance=gyro_cov,
        linear_acceleration=_vector(2e300, 2.1e300, 2.2e300),
        linear_acceleration_covariance=accel_cov)
    raw = bytes(typestore().serialize_cdr(msg, IMU_TYPE))
    return template_serializer(raw, IMU_TYPE,
                               {"angular_velocity": 1e300, "linear_acceleration": 2e300})


def joint_state_serializer(frame_id: str = JOINT_FRAME) -> BatchSerializer:
    """turntable_node.node.joint_state_serializer's template (effort NaN: not measured)."""
    msg = typestore().types[JOINT_STATE_TYPE](
        header=_header(frame_id), name=list(JOINT_NAMES),
        position=np.array([1.0e300, 1.1e300, 1.2e300]),
        velocity=np.array([2.0e300, 2.1e300, 2.2e300]), effort=np.full(3, np.nan))
    raw = bytes(typestore().serialize_cdr(msg, JOINT_STATE_TYPE))
    return template_serializer(raw, JOINT_STATE_TYPE, {"position": 1.0e300, "velocity": 2.0e300})
