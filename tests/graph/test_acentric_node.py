"""turntable_node with the acentric UUT's load on (issue 17), in-process on real rclpy: the
servo's angle error in /joint_states, the unseen twist in the true joint states, and the whole
droop (servo + structure + both bearings) in the UUT's specific force. Hand calculations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from harness import collect, feed, overrides, table_client
from lab_interfaces.msg import SampleBatch
from labtwin import ros_common as rc
from labtwin.topics import (
    FOUNDATION_STATE,
    JOINT_STATES,
    TRUE_JOINT_STATES,
    TRUE_UUT_MOTION,
)
from turntable_node.node import TurntableNode

G = 9.80745
MGR = 1.0 * G * 0.1  # 1 kg at 0.1 m: 0.980745 N m
K_SERVO = 0.8 * (2 * math.pi * 20.0) ** 2  # inner: J (2 pi f_bw)^2, the schema's defaults
K_STRUCT = 0.8 * (2 * math.pi * 100.0) ** 2


@pytest.mark.graph
def test_the_payload_droops_under_its_weight_and_the_resolver_sees_the_servo_part(ros):
    """+y up (middle 90 deg, inner 0): M = r x F = 0.1 x_t1 x (-m g y_t1) = -m g r z_t1, all
    of it torque on the inner axis: the servo yields -m g r / K_servo = -7.7633e-5 rad (in
    /joint_states), the structure -m g r / K_struct = -3.105e-6 rad more (true only); the
    middle and outer bearings (1e7 N m/rad) each tilt the payload -m g r / 1e7 about z_t1
    too. The UUT's x axis so droops by phi = -8.0934e-5 rad: f_x = g sin(phi)."""
    ros.add(TurntableNode(context=ros.context, **overrides({
        "use_sim_time": True, "uut.mass_kg": 1.0, "uut.lever_arm_m": [0.1, 0.0, 0.0],
        "acentric.enabled": True})))
    probe = ros.node("probe")
    joints = collect(probe, JOINT_STATES, JointState)
    truth = collect(probe, TRUE_JOINT_STATES, SampleBatch, 200)
    motion = collect(probe, TRUE_UUT_MOTION, SampleBatch, 200)
    pub = probe.create_publisher(SampleBatch, FOUNDATION_STATE, rc.stream_qos(200))
    assert table_client(probe).move([math.pi / 2], ["middle"]).success
    # the 90 deg move takes 2 sqrt(90 / 500) = 0.85 s of the 1.2 s fed
    feed(ros, pub, 0, 480, lambda: len(joints) == 480 and len(motion) == 12)
    assert ros.spin_until(lambda: sum(b.count for b in truth) == 480)
    seen = -MGR / K_SERVO
    assert joints[-1].position[2] == pytest.approx(seen, rel=1e-6)
    assert abs(joints[-1].velocity[2]) < 1e-12  # static: the error does not move
    true_inner = np.concatenate([rc.unpack_batch(b)["position"] for b in truth])[-1, 2]
    assert true_inner == pytest.approx(seen - MGR / K_STRUCT, rel=1e-6)
    phi = -MGR * (1 / K_SERVO + 1 / K_STRUCT + 2 / 1e7)
    force = rc.unpack_batch(motion[-1])["specific_force"][-1]
    assert force[0] == pytest.approx(G * math.sin(phi), rel=1e-6)
    assert force[1] == pytest.approx(G * math.cos(phi), rel=1e-9)
