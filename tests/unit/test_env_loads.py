"""Direct loads (lab_env_node.loads) against hand values and independent kinematics."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lab_env_node.loads import WalkingPerson, unbalance_force


def _spectrum(x, dt):
    """One-sided amplitude spectrum (amplitude of each cosine) and complex bins."""
    bins = np.fft.rfft(x) / x.size
    amp = 2 * np.abs(bins)
    amp[0] /= 2
    return np.fft.rfftfreq(x.size, dt), amp, bins


def test_walking_spectrum_harmonics_and_factors():
    walker = WalkingPerson()  # G = 800 N, f_s = 2.2 Hz, factors 0.4 / 0.1 / 0.1
    dt = 1 / 220.0
    t = np.arange(2200) * dt  # 10 s = 22 step periods: every line falls on a bin
    force, _ = walker.load(t)
    freq, amp, bins = _spectrum(force[:, 2], dt)
    for f, expected in ((0.0, 800.0), (2.2, 320.0), (4.4, 80.0), (6.6, 80.0)):
        assert amp[np.isclose(freq, f)][0] == pytest.approx(expected, rel=1e-9)
    # nothing else in the vertical force
    lines = np.isin(np.round(freq, 6), [0.0, 2.2, 4.4, 6.6])
    assert amp[~lines].max() < 1e-9
    # phase phi_2 = pi/2: -G a_2 sin(2 w t - pi/2) = +80 cos(2 w t) -> real positive bin
    assert np.angle(bins[np.isclose(freq, 4.4)][0]) == pytest.approx(0.0, abs=1e-9)
    # lateral: 0.1 * 800 N at half the step frequency (path along x: lateral is y)
    _, amp_y, _ = _spectrum(force[:, 1], dt)
    assert amp_y[np.isclose(freq, 1.1)][0] == pytest.approx(80.0, rel=1e-9)


def test_walking_path_back_and_forth_on_top_face():
    walker = WalkingPerson(speed=1.5)  # 4.5 m edge: end after 3 s, back at start after 6 s
    _, point = walker.load(np.array([0.0, 1.5, 3.0, 4.5, 6.0]))
    assert point[:, 0] == pytest.approx([-2.25, 0.0, 2.25, 0.0, -2.25])
    assert np.all(point[:, 2] == 2.0) and np.all(point[:, 1] == -1.45)


def test_centrifugal_paper_worst_case():
    # 16 kg at 0.2 m, 400 deg/s: m r w^2 = 16 * 0.2 * (6.98132)^2 = 155.96 N
    n = 50
    rate = math.radians(400.0)
    angle = rate * np.arange(n) / 400.0
    force = unbalance_force(16.0, [0.2, 0.0, 0.0], angle, np.full(n, rate), np.zeros(n))
    assert np.linalg.norm(force, axis=1) == pytest.approx(np.full(n, 155.96), abs=0.01)
    # outward, rotating with the gimbal angle
    radial = np.column_stack([np.cos(angle), np.sin(angle), np.zeros(n)])
    assert np.einsum("ij,ij->i", force, radial) == pytest.approx(np.full(n, 155.964), abs=1e-3)


def test_tangential_load_from_angular_acceleration():
    # at rest, dw/dt = 10 rad/s^2: |F| = m r dw/dt = 16 * 0.2 * 10 = 32 N, against the motion
    force = unbalance_force(16.0, [0.2, 0.0, 0.0], np.zeros(1), np.zeros(1), np.full(1, 10.0))
    assert force[0] == pytest.approx([0.0, -32.0, 0.0])


def test_three_gimbal_load_matches_finite_differences():
    # independent kinematics: payload position R(t) r with R = Rz(g) Rx(b) Rz(a) (scipy)
    dt, n = 1e-4, 4001
    t = np.arange(n) * dt
    w = np.array([1.3, 0.7, 2.1])
    ang = np.column_stack([0.8 * np.sin(w[0] * t), 0.5 * np.sin(w[1] * t + 0.3), 2.0 * t])
    rate = np.column_stack([0.8 * w[0] * np.cos(w[0] * t),
                            0.5 * w[1] * np.cos(w[1] * t + 0.3), np.full(n, 2.0)])
    acc = np.column_stack([-0.8 * w[0] ** 2 * np.sin(w[0] * t),
                           -0.5 * w[1] ** 2 * np.sin(w[1] * t + 0.3), np.zeros(n)])
    offset = np.array([0.15, -0.05, 0.1])
    pos = Rotation.from_euler("ZXZ", ang).apply(offset)
    accel_fd = (pos[2:] - 2 * pos[1:-1] + pos[:-2]) / dt**2
    force = unbalance_force(2.0, offset, ang, rate, acc)[1:-1]
    assert force == pytest.approx(-2.0 * accel_fd, abs=1e-5)
    # accelerations estimated from the rates when not given
    estimated = unbalance_force(2.0, offset, ang, rate, t=t)[1:-1]
    assert estimated == pytest.approx(force, abs=1e-5)


@pytest.mark.parametrize("kw, name", [
    ({"weight": -800.0}, "weight"), ({"step_frequency": 0.0}, "step_frequency"),
    ({"vertical_phases": (0.0,)}, "vertical_phases"),
])
def test_invalid_walking_refused(kw, name):
    with pytest.raises(ValueError, match=name):
        WalkingPerson(**kw)


def test_drive_reaction_moment_hand_values():
    from lab_env_node.loads import drive_reaction_moment

    j = [50.0, 20.0, 5.0]
    # outer axis accelerating: -J_o alpha about the vertical
    m = drive_reaction_moment(j, np.zeros((1, 3)), np.array([[2.0, 0.0, 0.0]]))
    np.testing.assert_allclose(m, [[0.0, 0.0, -100.0]], atol=1e-12)
    # middle axis with the outer gimbal at 90 deg: its axis x_outer points North (y)
    m = drive_reaction_moment(j, np.array([[np.pi / 2, 0.0, 0.0]]), np.array([[0.0, 3.0, 0.0]]))
    np.testing.assert_allclose(m, [[0.0, -60.0, 0.0]], atol=1e-12)
    # inner axis with the middle gimbal at 90 deg: z_middle = -y of the outer frame
    m = drive_reaction_moment(j, np.array([[0.0, np.pi / 2, 0.0]]), np.array([[0.0, 0.0, 4.0]]))
    np.testing.assert_allclose(m, [[0.0, 20.0, 0.0]], atol=1e-12)
