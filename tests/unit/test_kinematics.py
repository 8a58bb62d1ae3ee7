"""Kinematics of the three-axis motion simulator: eq (3)/(4) and the imperfect chain.

Expected values are computed independently (by hand in the test, or by finite differences of
the attitude), never by calling the function under test with other arguments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from labtwin.axis_errors import AxisErrors, Gimbals, Wobble
from labtwin.kinematics import CHUNK, gimbal_rates, uut_motion
from labtwin.lab_motion import BaseMotion, JointMotion, Lab, Mount
from labtwin.rotations import rot_vec, rot_x, rot_y, rot_z, rot_zyx, rotation_vector

W = 7.292115e-5  # rad/s
DEG = math.pi / 180.0
DEG_H = DEG / 3600.0  # rad/s per deg/h
ARCSEC = DEG / 3600.0
LAT = (48.0 + 16.0 / 60.0 + 0.3 / 3600.0) * DEG  # Table 1
G = 9.80745  # Table 1
RATE = 40.0 * DEG  # 40 deg/s, the paper's calibration rate


# --- frozen copy of the lead's ideal eq (3)/(4) implementation (the HARD CONSTRAINT) ---------
def _ref_rot(angle, axis):
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    if axis == "x":
        rows = [[o, z, z], [z, c, s], [z, -s, c]]
    else:
        rows = [[c, s, z], [-s, c, z], [z, z, o]]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def _ref_uut_motion(pos, vel, acc, latitude, gravity, r_b_t1, lever):
    """The implementation handed over by the lead (kinematics.py before the extension)."""
    earth = W * np.array([0.0, np.cos(latitude), np.sin(latitude)])
    ex, ez = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])

    def cross(axis, rate, vec):
        return rate[:, None] * np.cross(axis, vec)

    gamma, beta, alpha = pos.T
    gamma_d, beta_d, alpha_d = vel.T
    gamma_dd, beta_dd, alpha_dd = acc.T
    r3, r2, r1 = _ref_rot(gamma, "z"), _ref_rot(beta, "x"), _ref_rot(alpha, "z")
    zeros = np.zeros(len(gamma))
    e3 = r3 @ earth
    w3 = np.stack([zeros, zeros, gamma_d], -1) + e3
    w3_dot = np.stack([zeros, zeros, gamma_dd], -1) - cross(ez, gamma_d, e3)
    w3_t2 = np.einsum("nij,nj->ni", r2, w3)
    w2 = np.stack([beta_d, zeros, zeros], -1) + w3_t2
    w2_dot = (np.stack([beta_dd, zeros, zeros], -1) + np.einsum("nij,nj->ni", r2, w3_dot)
              - cross(ex, beta_d, w3_t2))
    w2_t1 = np.einsum("nij,nj->ni", r1, w2)
    w1 = np.stack([zeros, zeros, alpha_d], -1) + w2_t1
    w1_dot = (np.stack([zeros, zeros, alpha_dd], -1) + np.einsum("nij,nj->ni", r1, w2_dot)
              - cross(ez, alpha_d, w2_t1))
    r_t1_l = r1 @ r2 @ r3
    r = np.broadcast_to(lever, w1.shape)
    f_t1 = (np.cross(w1, np.cross(w1, r)) + np.cross(w1_dot, r)
            - r_t1_l @ np.array([0.0, 0.0, -gravity]))
    return (w1 @ r_b_t1.T, f_t1 @ r_b_t1.T), (w1, w1_dot, r_t1_l)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a.view(np.uint64),
                                                                        b.view(np.uint64))


def _random_joints(n: int, seed: int = 0) -> JointMotion:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-7.0, 7.0, (n, 3))
    vel = rng.uniform(-2.0, 2.0, (n, 3))
    acc = rng.uniform(-3.0, 3.0, (n, 3))
    pos[: n // 10] = np.round(pos[: n // 10] / (np.pi / 2)) * (np.pi / 2)  # exact poses too
    vel[: n // 20] = 0.0
    return JointMotion(pos, vel, acc)


def _static(gamma: float = 0.0, beta: float = 0.0, alpha: float = 0.0, n: int = 1
            ) -> JointMotion:
    pos = np.tile([gamma, beta, alpha], (n, 1)).astype(float)
    return JointMotion(pos, np.zeros((n, 3)), np.zeros((n, 3)))


MOUNTS = [Mount(),
          Mount(r_b_t1=rot_zyx(0.3, -0.2, 1.0), lever_arm_t1=np.array([0.1, -0.05, 0.02]))]


@pytest.mark.parametrize("n", [0, 1, 7, CHUNK, CHUNK + 3, 3 * CHUNK + 11])
@pytest.mark.parametrize("mount", MOUNTS)
def test_default_path_matches_a_plain_eq3_eq4_implementation(n: int, mount: Mount) -> None:
    joints = _random_joints(n, seed=n)
    (w_ref, f_ref), (w1_ref, w1d_ref, r_ref) = _ref_uut_motion(
        joints.position, joints.velocity, joints.acceleration, LAT, G, mount.r_b_t1,
        mount.lever_arm_t1)
    w, f = uut_motion(joints, Lab(LAT, G), mount)
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-14)
    for got, ref in zip(gimbal_rates(joints, Lab(LAT, G)), (w1_ref, w1d_ref, r_ref)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)


def test_results_do_not_depend_on_how_samples_are_batched() -> None:
    """The twin's lockstep promise: any batch size gives the same bits per sample."""
    joints = _random_joints(1000, seed=3)
    mount = MOUNTS[1]
    whole = uut_motion(joints, Lab(LAT, G), mount)
    for size in (1, 7, 40, 333):
        parts = [uut_motion(JointMotion(joints.position[i:i + size],
                                        joints.velocity[i:i + size],
                                        joints.acceleration[i:i + size]),
                            Lab(LAT, G), mount) for i in range(0, 1000, size)]
        for got, want in zip((np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts])),
                             whole):
            assert _same_bits(got, want)


def test_rotation_helpers() -> None:
    a = 0.37
    assert np.allclose(rot_vec([a, 0, 0]), rot_x(a), atol=1e-16)
    assert np.allclose(rot_vec([0, a, 0]), rot_y(a), atol=1e-16)
    assert np.allclose(rot_vec([0, 0, a]), rot_z(a), atol=1e-16)
    assert np.array_equal(rot_vec(np.zeros(3)), np.eye(3))
    phi = np.array([2e-6, -3e-6, 0.4])
    assert np.allclose(rotation_vector(rot_vec(phi)), phi, rtol=1e-12, atol=1e-20)
    r = rot_vec(np.random.default_rng(3).normal(size=(5, 3)))
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-14)
    # passive: a frame rotated by +90 deg about z sees the old y axis as its x axis
    assert np.allclose(rot_z(np.pi / 2) @ [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], atol=1e-16)


def test_at_rest_on_a_level_table_reads_earth_rate_and_gravity() -> None:
    w, f = uut_motion(_static(), Lab(LAT, G), Mount())
    # W = 15.041067 deg/h; N = W cos(48.26675 deg) = 10.0123, U = W sin = 11.2244 deg/h
    assert w[0] / DEG_H == pytest.approx([0.0, 10.012, 11.224], abs=1e-3)
    assert f[0] == pytest.approx([0.0, 0.0, G], abs=1e-15)
    # a UUT mounted yawed by 30 deg and rolled by 90 deg sees the same vectors rotated
    r_b_t1 = rot_zyx(30 * DEG, 0.0, 90 * DEG)
    w, f = uut_motion(_static(), Lab(LAT, G), Mount(r_b_t1=r_b_t1))
    n_, u_ = 10.01229 * DEG_H, 11.22443 * DEG_H
    # yaw 30: x_b = (cos30, sin30, 0) in ENU; then roll 90 about x_b: y_b = up, z_b = -y_yawed
    x_b = np.array([math.cos(math.pi / 6), math.sin(math.pi / 6), 0.0])
    y_b = np.array([0.0, 0.0, 1.0])
    z_b = -np.array([-math.sin(math.pi / 6), math.cos(math.pi / 6), 0.0])
    earth = np.array([0.0, n_, u_])
    assert w[0] == pytest.approx([x_b @ earth, y_b @ earth, z_b @ earth], abs=1e-9)
    assert f[0] == pytest.approx([0.0, G, 0.0], abs=1e-14)


def _spin(axis: int, rate: float, angle0: float, acc: float = 0.0) -> JointMotion:
    pos = np.zeros((1, 3))
    vel = np.zeros((1, 3))
    accel = np.zeros((1, 3))
    pos[0, axis], vel[0, axis], accel[0, axis] = angle0, rate, acc
    return JointMotion(pos, vel, accel)


def test_pure_rotation_at_40_deg_s_is_command_plus_projected_earth_rate() -> None:
    lab = Lab(LAT, G)
    wn, wu = W * math.cos(LAT), W * math.sin(LAT)
    # outer at gamma = 30 deg: the table frame's x axis points 30 deg north of east
    w, _ = uut_motion(_spin(0, RATE, 30 * DEG), lab, Mount())
    assert w[0] == pytest.approx([wn * 0.5, wn * math.sqrt(3) / 2, wu + RATE], abs=1e-15)
    # middle at beta = 30 deg: y_t2 tilts up by 30 deg, z_t2 tilts to -N
    w, _ = uut_motion(_spin(1, RATE, 30 * DEG), lab, Mount())
    assert w[0] == pytest.approx([RATE, wn * math.sqrt(3) / 2 + wu * 0.5,
                                  -wn * 0.5 + wu * math.sqrt(3) / 2], abs=1e-15)
    # inner at alpha = 60 deg (outer/middle at zero): same as an outer rotation
    w, _ = uut_motion(_spin(2, RATE, 60 * DEG), lab, Mount())
    assert w[0] == pytest.approx([wn * math.sqrt(3) / 2, wn * 0.5, wu + RATE], abs=1e-15)
    assert w[0, 2] / DEG == pytest.approx(40.0 + 11.224426 / 3600.0, abs=1e-9)


def test_ninety_degree_rotations_permute_axes() -> None:
    lab = Lab(LAT, G)
    e = lab.earth_rate  # [0, N, U]
    cases = {  # (gamma, beta, alpha): (w_t1 from ENU components, f_t1)
        (90, 0, 0): ([e[1], -e[0], e[2]], [0, 0, G]),  # x_t3 = N, y_t3 = W
        (0, 90, 0): ([e[0], e[2], -e[1]], [0, G, 0]),  # y_t2 = U, z_t2 = S
        (0, 0, 90): ([e[1], -e[0], e[2]], [0, 0, G]),
        (0, 90, 90): ([e[2], -e[0], -e[1]], [G, 0, 0]),  # x_t1 = U
        (180, 0, 0): ([-e[0], -e[1], e[2]], [0, 0, G]),
        (0, 180, 0): ([e[0], -e[1], -e[2]], [0, 0, -G]),  # upside down
    }
    for (g_, b_, a_), (w_exp, f_exp) in cases.items():
        w, f = uut_motion(_static(g_ * DEG, b_ * DEG, a_ * DEG), lab, Mount())
        assert w[0] == pytest.approx(w_exp, abs=1e-19), (g_, b_, a_)
        assert f[0] == pytest.approx(f_exp, abs=1e-14), (g_, b_, a_)


def test_offset_mass_centripetal_and_tangential() -> None:
    r = 0.1
    lab = Lab(math.pi / 2, G)  # at the pole the Earth rate is along the (inner) z axis only
    mount = Mount(lever_arm_t1=np.array([r, 0.0, 0.0]))
    _, f = uut_motion(_spin(2, RATE, 0.0), lab, mount)
    # by hand: w = 40 deg/s = 0.6981317 rad/s, r w^2 = 0.1 * 0.4873923 = 0.04873923 m/s^2
    assert -f[0, 0] == pytest.approx(0.04873923, abs=1.1e-5)  # Earth adds 2 r w W = 1.0e-5
    assert -f[0, 0] == pytest.approx(r * (RATE + W) ** 2, rel=1e-12)
    assert f[0, 1] == pytest.approx(0.0, abs=1e-18)
    assert f[0, 2] == pytest.approx(G, abs=1e-15)
    # tangential: from rest with dw/dt = 0.5 rad/s^2: f_y = r dw/dt = 0.05 m/s^2
    _, f = uut_motion(_spin(2, 0.0, 0.0, acc=0.5), lab, mount)
    assert f[0, 1] == pytest.approx(0.05, abs=1e-15)
    assert f[0, 0] == pytest.approx(-r * W ** 2, abs=1e-20)


def test_levelling_error_of_one_arcsec_gives_horizontal_specific_force() -> None:
    lab = Lab(LAT, G, base_misalignment=(ARCSEC, 0.0, 0.0))  # base tilted about E by 1"
    _, f = uut_motion(_static(), lab, Mount())
    # by hand: g * 1" = 9.80745 * 4.8481368e-6 = 4.75478e-5 m/s^2 along the base's y (N) axis
    assert f[0, 1] == pytest.approx(4.75478e-5, rel=1e-5)
    assert f[0, 0] == pytest.approx(0.0, abs=1e-18)
    lab = Lab(LAT, G, base_misalignment=(0.0, ARCSEC, 0.0))  # about N: x tilts down
    _, f = uut_motion(_static(), lab, Mount())
    assert f[0, 0] == pytest.approx(-4.75478e-5, rel=1e-5)


def test_deflection_tilts_gravity_by_the_deflection_angle() -> None:
    xi, eta = -2.70 * ARCSEC, -0.97 * ARCSEC
    # a base aligned to the ellipsoid normal (not to gravity) sees gravity tilted by (xi, eta)
    _, f = uut_motion(_static(), Lab(LAT, G, deflection=(xi, eta)), Mount())
    assert f[0, 0] / f[0, 2] == pytest.approx(eta, rel=1e-9)
    assert f[0, 1] / f[0, 2] == pytest.approx(xi, rel=1e-9)
    assert np.linalg.norm(f[0]) == pytest.approx(G, rel=1e-15)
    tilt = math.atan2(math.hypot(f[0, 0], f[0, 1]), f[0, 2])
    assert tilt / ARCSEC == pytest.approx(math.hypot(2.70, 0.97), rel=1e-9)  # 2.869"
    # levelled to gravity (base rotated by (-xi, eta, 0)): gravity vertical again
    lab = Lab(LAT, G, deflection=(xi, eta), base_misalignment=(-xi, eta, 0.0))
    _, f = uut_motion(_static(), lab, Mount())
    assert f[0] == pytest.approx([0.0, 0.0, G], abs=1e-14)


def test_non_orthogonality_changes_the_projected_rate_by_the_small_angle() -> None:
    eps = 5.0 * ARCSEC
    lab = Lab(LAT, G)
    ideal, _ = uut_motion(_spin(0, RATE, 0.0), lab, Mount())
    tilted, _ = uut_motion(_spin(0, RATE, 0.0), lab, Mount(),
                           gimbals=Gimbals.pairwise(outer_middle=eps))
    # the middle axis leans toward the outer axis by 5": it sees (w + W_U) sin(5") of the
    # outer rate. By hand: 40 deg/s * 3600 s/h * 5 / 206264.8 = 3.49066 deg/h, plus
    # 11.224 deg/h * 2.424e-5 = 0.00027 deg/h of Earth rate: 3.49093 deg/h
    assert (tilted[0, 0] - ideal[0, 0]) / DEG_H == pytest.approx(3.49093, abs=1e-5)
    assert tilted[0, 0] - ideal[0, 0] == pytest.approx((RATE + W * math.sin(LAT)) * eps,
                                                       rel=1e-9)
    # the inner axis leans toward the middle axis: the middle rate leaks into z_t1
    ideal, _ = uut_motion(_spin(1, RATE, 0.0), lab, Mount())
    tilted, _ = uut_motion(_spin(1, RATE, 0.0), lab, Mount(),
                           gimbals=Gimbals.pairwise(middle_inner=eps))
    assert tilted[0, 2] - ideal[0, 2] == pytest.approx(RATE * eps, rel=1e-6)
    # the magnitude is unchanged: a rotation, not a scale factor
    assert np.linalg.norm(tilted[0]) == pytest.approx(np.linalg.norm(ideal[0]), rel=1e-14)


def test_zero_wobble_and_zero_foundation_are_ideal_bit_for_bit() -> None:
    joints = _random_joints(2 * CHUNK + 5, seed=7)
    mount = MOUNTS[1]
    lab = Lab(LAT, G)
    ideal = uut_motion(joints, lab, mount)
    zero_wobble = Gimbals(*(AxisErrors(wobble=Wobble((1, 3), ((0.0, 0.0),) * 2,
                                                     ((0.2, 1.0),) * 2))
                            for _ in range(3)))
    n = len(joints.position)
    zero_base = BaseMotion(*(np.zeros((n, 3)) for _ in range(4)))
    for kwargs in ({"gimbals": zero_wobble}, {"base": zero_base}, {"base": BaseMotion()},
                   {"gimbals": Gimbals(), "base": zero_base}):
        got = uut_motion(joints, lab, mount, **kwargs)
        assert _same_bits(got[0], ideal[0]) and _same_bits(got[1], ideal[1]), kwargs
    assert Lab(LAT, G) == Lab(LAT, G, (0.0, 0.0), (0.0, 0.0, 0.0))
    assert hash(Lab(LAT, G)) == hash(Lab(LAT, G))


def test_constant_base_rate_adds_to_w_ib() -> None:
    joints = _random_joints(50, seed=11)
    mount = MOUNTS[1]
    lab = Lab(LAT, G)
    rate = np.tile([1e-6, -2e-6, 3e-6], (50, 1))  # rad/s in l
    w0, _ = uut_motion(joints, lab, mount)
    w1, _ = uut_motion(joints, lab, mount, base=BaseMotion(rate=rate))
    r_b_l = mount.r_b_t1 @ gimbal_rates(joints, lab)[2]
    assert np.allclose(w1 - w0, np.einsum("nij,nj->ni", r_b_l, rate), rtol=0, atol=2e-15)
    # and the Earth-rate cross term rate x W appears in the angular acceleration only
    _, wd0, _ = gimbal_rates(_static(), lab)
    _, wd1, _ = gimbal_rates(_static(), lab, base=BaseMotion(rate=rate[:1]))
    assert wd1[0] - wd0[0] == pytest.approx(-np.cross(rate[0], lab.earth_rate), abs=1e-24)


def test_base_linear_acceleration_adds_to_specific_force() -> None:
    accel = np.array([[0.01, -0.02, 0.003]])  # m/s^2 of the table centre, in l
    _, f0 = uut_motion(_static(90 * DEG), Lab(LAT, G), Mount())
    _, f1 = uut_motion(_static(90 * DEG), Lab(LAT, G), Mount(),
                       base=BaseMotion(acceleration=accel))
    # gamma = 90 deg: x_t1 = N, y_t1 = W
    assert f1[0] - f0[0] == pytest.approx([-0.02, -0.01, 0.003], abs=1e-15)
    # reported at a point 0.6 m below the table centre: alpha x rho + w x (w x rho) added
    rho = np.array([0.0, 0.0, 0.6])
    alpha, rate = np.array([[1e-3, 0.0, 0.0]]), np.array([[0.0, 2e-3, 0.0]])
    _, f2 = uut_motion(_static(90 * DEG), Lab(LAT, G), Mount(), base=BaseMotion(
        rate=rate, angular_acceleration=alpha, acceleration=accel, lever_arm=rho))
    _, f3 = uut_motion(_static(90 * DEG), Lab(LAT, G), Mount(), base=BaseMotion(
        rate=rate, angular_acceleration=alpha))
    # by hand (ENU): alpha x rho = [0, -6e-4, 0]; w x (w x rho) = [0, 0, -(2e-3)^2 0.6]
    a_c = np.array([0.01, -0.02 - 6e-4, 0.003 - 2.4e-6])
    assert f2[0] - f3[0] == pytest.approx([a_c[1], -a_c[0], a_c[2]], abs=1e-15)


def _trajectory(t: np.ndarray) -> JointMotion:
    """Smooth motion of all three axes with analytic rates and accelerations."""
    a = np.array([0.7, 0.4, 1.1])
    f = np.array([0.3, 0.5, 0.2]) * 2 * np.pi
    w = np.array([RATE, -0.3, 0.5])
    arg = t[:, None] * f
    pos = 0.2 + w * t[:, None] + a * np.sin(arg)
    vel = w + a * f * np.cos(arg)
    acc = -a * f * f * np.sin(arg)
    return JointMotion(pos, vel, acc)


def _fd(x: np.ndarray, h: float) -> np.ndarray:
    """Fourth-order central difference of samples at t + (-2, -1, 0, 1, 2) h (stride 5)."""
    return (x[0::5] - 8 * x[1::5] + 8 * x[3::5] - x[4::5]) / (12 * h)


def _angular_rate_fd(r: np.ndarray, h: float) -> np.ndarray:
    """Angular rate of frame t1 relative to l in t1 from R_t1_l(t + i h): [w x] = -R' R^T."""
    m = -_fd(r, h) @ np.swapaxes(r[2::5], 1, 2)
    return 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0],
                           m[:, 1, 0] - m[:, 0, 1]], -1)


def test_imperfect_chain_rates_are_consistent_with_its_attitude() -> None:
    """w_it1, d/dt w_it1 and R_t1_l of the full chain (misaligned base, foundation motion,
    non-orthogonality, wobble) agree with finite differences of R_t1_l(t)."""
    h = 1e-4
    centres = np.linspace(0.1, 5.0, 40)
    t = (centres[:, None] + h * np.arange(-2.0, 3.0)).reshape(-1)
    joints = _trajectory(t)
    u = np.array([0.6, -0.48, 0.64])  # foundation rotation about a fixed axis: rate = d' u
    d = 3e-4 * np.sin(2 * np.pi * 3.0 * t)
    d_d = 3e-4 * 2 * np.pi * 3.0 * np.cos(2 * np.pi * 3.0 * t)
    d_dd = -3e-4 * (2 * np.pi * 3.0) ** 2 * np.sin(2 * np.pi * 3.0 * t)
    base = BaseMotion(attitude=d[:, None] * u, rate=d_d[:, None] * u,
                      angular_acceleration=d_dd[:, None] * u)
    big = 2e-3  # exaggerated imperfections (rad) so that errors would show
    gimbals = Gimbals(
        AxisErrors((big, -big, 0.5 * big), Wobble((1, 2), ((big, big), (0.3 * big, 0.0)),
                                                  ((0.0, -np.pi / 2), (1.0, 0.0)))),
        AxisErrors((0.0, big, -big), Wobble.coning(big, 1, 0.4)),
        AxisErrors((-big, 0.0, big), Wobble((3,), ((big, -0.5 * big),), ((0.1, 0.2),))))
    lab = Lab(LAT, G, deflection=(1e-5, -2e-5), base_misalignment=(1e-3, -2e-3, 0.3))
    w, w_dot, r = gimbal_rates(joints, lab, base=base, gimbals=gimbals)
    earth_t1 = np.einsum("nij,nj->ni", r[2::5], np.broadcast_to(lab.earth_rate, (40, 3)))
    w_fd = _angular_rate_fd(r, h) + earth_t1
    assert np.abs(w[2::5] - w_fd).max() < 5e-11  # rounding: eps / h ~ 2e-12
    assert np.abs(w_dot[2::5] - _fd(w, h)).max() < 1e-10
    # the wobble's own rate is there: without the wobble terms the check fails clearly
    no_wobble = Gimbals(*(AxisErrors(a.non_orthogonality) for a in gimbals.axes))
    w_nw, _, _ = gimbal_rates(joints, lab, base=base, gimbals=no_wobble)
    assert np.abs(w[2::5] - w_nw[2::5]).max() > 1e-4


def test_wobble_extra_rate_is_dtau_dtheta_times_theta_dot() -> None:
    tilt = 0.27 * ARCSEC  # the paper's average tilt
    wob = Wobble.coning(tilt)
    assert wob.mean_tilt() == pytest.approx(tilt, rel=1e-12)
    lab = Lab(LAT, G)
    gimbals = Gimbals(inner=AxisErrors(wobble=wob))
    angles = np.linspace(0, 2 * np.pi, 13)[:-1]
    joints = JointMotion(np.stack([0 * angles, 0 * angles, angles], -1),
                         np.tile([0.0, 0.0, RATE], (12, 1)), np.zeros((12, 3)))
    w0, _ = uut_motion(joints, lab, Mount())
    w1, _ = uut_motion(joints, lab, Mount(), gimbals=gimbals)
    # circular coning at the spin rate: the axis tilt rotates, |extra rate| = tilt * rate
    # (plus the projection of the tilt on the Earth rate, tilt * W ~ 1e-10 relative)
    extra = np.linalg.norm((w1 - w0)[:, :2], axis=1)
    assert extra == pytest.approx(np.full(12, tilt * RATE), rel=2e-4)


def test_validation() -> None:
    with pytest.raises(ValueError, match="non_orthogonality"):
        AxisErrors(non_orthogonality=(5.0, 0.0, 0.0))  # 5" typed as 5 rad
    with pytest.raises(ValueError, match="Wobble.orders"):
        Wobble((1.5,), ((1e-6, 1e-6),), ((0.0, 0.0),))
    with pytest.raises(ValueError, match="Wobble"):
        Wobble((1, 2), ((1e-6, 1e-6),), ((0.0, 0.0),))
    with pytest.raises(ValueError, match="deflection"):
        Lab(LAT, G, deflection=(float("nan"), 0.0))
    with pytest.raises(ValueError, match="BaseMotion.rate"):
        BaseMotion(rate=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="samples"):
        uut_motion(_static(n=3), Lab(LAT, G), Mount(),
                   base=BaseMotion(rate=np.zeros((4, 3))))
