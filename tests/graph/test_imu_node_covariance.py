"""imu_node states the total per-sample noise of its model as the /imu/data covariance: the
navigation grade's quantisation-dominated gyro (in-process node, real rclpy)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import Imu

from harness import overrides
from imu_node.node import ImuNode
from lab_interfaces.msg import SampleBatch
from labtwin import ros_common as rc
from labtwin.topics import IMU_DATA, TRUE_UUT_MOTION

RATE = 400.0
SAMPLES = 4000  # 10 s at rest: the sample variance within ~2 % (1-sigma)


def test_the_navigation_grade_states_its_quantisation_in_the_covariance(ros):
    ros.add(ImuNode(context=ros.context, **overrides({"grade": "navigation_rlg", "seed": 11})))
    probe = ros.node("probe")
    got: list[Imu] = []
    probe.create_subscription(Imu, IMU_DATA, got.append, rc.stream_qos(SAMPLES))
    feed = probe.create_publisher(SampleBatch, TRUE_UUT_MOTION, rc.stream_qos(200))
    assert ros.spin_until(lambda: feed.get_subscription_count() > 0)
    still = np.zeros((SAMPLES, 3))
    gravity = np.tile([0.0, 0.0, 9.80745], (SAMPLES, 1))
    feed.publish(rc.pack_batch(SampleBatch(), 0, RATE, {"angular_rate": (still, "rad/s"),
                                                        "specific_force": (gravity, "m/s^2")}))
    assert ros.spin_until(lambda: len(got) == SAMPLES, timeout=30.0)

    # by hand: Q 0.05 arcsec differenced, 2 Q^2 rate^2, plus ARW 0.0015 deg/sqrt(h), N^2 rate
    q, arw = 0.05 * math.pi / 180 / 3600, 0.0015 * math.pi / 180 / 60
    gyro_var = 2 * q**2 * RATE**2 + arw**2 * RATE  # 1.888e-8 (rad/s)^2, 248x the ARW alone
    vrw, lsb = 8e-6 * 9.80665, 1e-6 * 9.80665  # 8 ug/sqrt(Hz), 1 ug output LSB
    accel_var = vrw**2 * RATE + lsb**2 / 12
    for msg in (got[0], got[-1]):
        np.testing.assert_allclose(msg.angular_velocity_covariance,
                                   np.diag([gyro_var] * 3).ravel(), rtol=1e-12, atol=0)
        np.testing.assert_allclose(msg.linear_acceleration_covariance,
                                   np.diag([accel_var] * 3).ravel(), rtol=1e-12, atol=0)
        assert msg.orientation_covariance[0] == -1.0
    rates = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                      for m in got])
    forces = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                        m.linear_acceleration.z] for m in got])
    assert np.var(rates, axis=0) == pytest.approx([gyro_var] * 3, rel=0.1)
    assert np.var(forces, axis=0) == pytest.approx([accel_var] * 3, rel=0.1)
