"""lab_env_node with the simulated environment (issue 3): real rclpy in-process, real messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

import slowness
from harness import RATE, collect, overrides
from lab_env_node.environment import LabEnvironment
from lab_env_node.lab_model import propagate
from lab_env_node.node import LabEnvNode
from lab_interfaces.msg import FlowCredit, SampleBatch
from labtwin import ros_common as rc
from labtwin.params import ParameterError
from labtwin.topics import FLOW_CREDIT, FOUNDATION_STATE, GROUND_MOTION, TRUE_JOINT_STATES

WALKING = {"environment.enabled": True, "environment.ground.road.enabled": False,
           "environment.ground.subway.enabled": False,
           "environment.loads.walking.enabled": True}
UNBALANCE = {"environment.enabled": True, "environment.ground.road.enabled": False,
             "environment.ground.subway.enabled": False,
             "environment.loads.unbalance.enabled": True}


def grant(ros, publisher, credit: int) -> None:
    assert ros.spin_until(lambda: publisher.get_subscription_count() > 0)
    publisher.publish(FlowCredit(consumer="calibration_node", credit=credit))


def stacked(batches, channel: str) -> np.ndarray:
    return np.concatenate([rc.unpack_batch(b)[channel] for b in batches if b.count])


def test_the_motionless_lab_publishes_its_batches_without_channels(ros):
    """No environment: every channel is zero, so none is sent (labtwin.batch_channels)."""
    ros.add(LabEnvNode(context=ros.context, **overrides(
        {"batch_size": 40, "consumers": ["calibration_node"]})))
    probe = ros.node("probe")
    foundation = collect(probe, FOUNDATION_STATE, SampleBatch, 200)
    ground = collect(probe, GROUND_MOTION, SampleBatch, 200)
    grant(ros, probe.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos()), 130)
    assert ros.spin_until(lambda: sum(b.count for b in foundation) == 130
                          and sum(b.count for b in ground) == 130)
    assert [b.first_index for b in foundation] == [0, 40, 80, 120]
    assert all(list(b.channels) == [] and len(b.values) == 0 for b in foundation + ground)


def test_the_node_publishes_the_environment_model_sample_for_sample(ros):
    ros.add(LabEnvNode(context=ros.context, **overrides(
        {"batch_size": 40, "consumers": ["calibration_node"], **WALKING})))
    probe = ros.node("probe")
    probe = ros.nodes[-1]
    foundation = collect(probe, FOUNDATION_STATE, SampleBatch, 200)
    ground = collect(probe, GROUND_MOTION, SampleBatch, 200)
    credit = probe.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())
    for limit in (130, 133, 400):  # credits that split the batches at odd samples
        grant(ros, credit, limit)
        assert ros.spin_until(lambda n=limit: sum(b.count for b in foundation) == n
                              and sum(b.count for b in ground) == n)
    # The same model stepped alone in its blocks of 40: the node adds nothing, loses nothing,
    # and how credits split the batches changes no bit.
    model = LabEnvironment({"ground.road.enabled": False, "ground.subway.enabled": False,
                            "loads.walking.enabled": True}, 1 / RATE)
    blocks = [model.step(40) for _ in range(10)]
    want = {key: np.concatenate([b[key] for b in blocks]) for key in blocks[0]}
    rate = stacked(foundation, "angular_rate")
    assert np.abs(rate).max() > 0.0  # a walking person rocks the block
    assert np.array_equal(rate, want["angular_rate"])
    assert np.array_equal(stacked(foundation, "acceleration"), want["acceleration"])
    assert np.array_equal(stacked(ground, "velocity"), want["ground_velocity"])  # no waves: 0


def test_the_unbalance_load_waits_for_the_true_joint_states(ros):
    ros.add(LabEnvNode(context=ros.context, **overrides(
        {"batch_size": 40, "consumers": ["calibration_node"], **UNBALANCE})))
    probe = ros.node("probe")
    foundation = collect(ros.nodes[-1], FOUNDATION_STATE, SampleBatch, 200)
    joints = probe.create_publisher(SampleBatch, TRUE_JOINT_STATES, rc.stream_qos(200))
    grant(ros, probe.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos()), 4000)
    assert ros.spin_until(lambda: sum(b.count for b in foundation) == 40)
    wait = slowness.scaled(0.3)
    ros.spin_for(wait)
    assert sum(b.count for b in foundation) == 40  # no joints for samples 0..39 yet: it waits
    spin = math.radians(400.0)  # inner axis at 400 deg/s
    for first in (0, 40, 80):
        index = first + np.arange(40)
        position = np.zeros((40, 3))
        position[:, 2] = spin * index / RATE
        velocity = np.tile([0.0, 0.0, spin], (40, 1))
        # positive control: the joints it waited for move it on within the same wait
        assert ros.spin_until(lambda f=first: sum(b.count for b in foundation) == f + 40, wait)
        joints.publish(rc.pack_batch(SampleBatch(), first, RATE, {
            "position": (position, "rad"), "velocity": (velocity, "rad/s"),
            "acceleration": (np.zeros((40, 3)), "rad/s^2")}))
    assert ros.spin_until(lambda: sum(b.count for b in foundation) == 160, wait)
    ros.spin_for(wait)
    assert sum(b.count for b in foundation) == 160
    # 16 kg at 0.2 m spun at 400 deg/s (156 N) starts rocking the block once the spin is known.
    rate = stacked(foundation, "angular_rate")
    assert np.abs(rate[:40]).max() == 0.0 and np.abs(rate[40:]).min() > 0.0


def test_propagation_at_constant_acceleration_matches_the_hand_value():
    position, velocity, acceleration = propagate(
        (np.array([1.0, 0, 0]), np.array([2.0, 0, 0]), np.array([4.0, 0, 0])),
        np.array([0.0, 0.5]))
    assert position[:, 0].tolist() == [1.0, 2.5]  # 1 + 2 * 0.5 + 4 * 0.5^2 / 2
    assert velocity[:, 0].tolist() == [2.0, 4.0]
    assert acceleration[:, 0].tolist() == [4.0, 4.0]


@pytest.mark.parametrize(("name", "value", "message"), [
    ("environment.soil.shear_modulus", -1.0e6, r"'environment.soil.shear_modulus': value "
     r"-1000000.0 not allowed, expected \(0, inf\)"),
    ("environment.soil.poisson_ratio", 0.6, r"'environment.soil.poisson_ratio'.*\(0, 0.5\]"),
    ("environment.table.mass", 0.0, r"'environment.table.mass'.*\(0, inf\)"),
    ("environment.soil.density", math.nan, r"'environment.soil.density'.*finite number"),
    ("environment.soil.shear_modulos", 1.0e7,
     r"unknown parameter 'environment.soil.shear_modulos' \(did you mean "
     r"'environment.soil.shear_modulus'\?\)"),
])
def test_out_of_range_environment_parameters_are_refused_at_start(ros, name, value, message):
    with pytest.raises(ParameterError, match=message):
        LabEnvNode(context=ros.context, **overrides({"environment.enabled": True, name: value}))
