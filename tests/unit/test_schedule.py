"""The built-in schedules excite the UUT axes they claim (checked with eq (3)/(4))."""

import math

import numpy as np
import pytest

from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.schedule import AXES, builtin, rate_window

LAB = Lab(math.radians(48.26675), 9.80745)


def pose_motion(step, t):
    n = len(t)
    position = np.zeros((n, 3))
    velocity = np.zeros((n, 3))
    for axis, angle in step.positions.items():
        position[:, AXES.index(axis)] = angle
    if step.spin_axis:
        i = AXES.index(step.spin_axis)
        position[:, i] = step.spin_rate * t
        velocity[:, i] = step.spin_rate
    return uut_motion(JointMotion(position, velocity, np.zeros((n, 3))), LAB, Mount())


def test_rate_poses_are_plus_minus_each_axis_and_whole_turns():
    rate = math.radians(40.0)
    steps = builtin("six_rate", rate, 10, 1.0)
    assert rate_window(rate, 10) == pytest.approx(90.0)  # the paper's 90 s per pose
    for step, axis, sign in zip(steps, [0, 0, 1, 1, 2, 2], [1, -1] * 3):
        t = np.arange(step.window_samples(400.0)) / 400.0
        omega, _ = pose_motion(step, t)
        mean = omega.mean(0)
        assert mean[axis] == pytest.approx(sign * rate, abs=1e-4)  # + Earth-rate part
        assert np.abs(np.delete(mean, axis)).max() < 1e-12  # horizontal Earth rate averages out


def test_static_poses_point_each_axis_up_and_down():
    steps = builtin("six_position", 1.0, 1, 1.0)
    expected = {"+z up": [0, 0, 1], "-z up": [0, 0, -1], "+x up": [1, 0, 0],
                "-x up": [-1, 0, 0], "+y up": [0, 1, 0], "-y up": [0, -1, 0]}
    for step in steps:
        _, force = pose_motion(step, np.zeros(1))
        np.testing.assert_allclose(force[0], 9.80745 * np.array(expected[step.label]), atol=1e-12)


def test_unknown_schedule_is_named():
    with pytest.raises(ValueError, match="unknown schedule 'sixrate'"):
        builtin("sixrate", 1.0, 1, 1.0)
