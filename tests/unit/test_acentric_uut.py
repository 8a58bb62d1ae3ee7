"""The acentric UUT's load on the table (issue 17, turntable_node.unbalance.Unbalance):
gravity and centrifugal torques on the gimbal servos, the angle errors they leave (seen by
the resolver and not), the bearings' elastic tilt, and its entry into eq (3)/(4)
(axis_errors.AxisTilts). Every expected value is a hand calculation; 1 kg at 0.1 m along x_t1
as in the paper's 'UUT positioning' case."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from labtwin.axis_errors import AxisTilts
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.params import ParameterError
from labtwin_cli.commands.study import CASES
from labtwin_cli.scenario_check import validate_scenario
from turntable_node import config
from turntable_node.imperfections import Imperfections, apply
from turntable_node.schema import SCHEMA
from turntable_node.unbalance import AxisCompliance, Unbalance

G = 9.80745
LAB = Lab(math.radians(48.26675), G)
M, R = 1.0, 0.1
MGR = M * G * R  # 0.980745 N m: the gravity torque of the paper's case
ARCSEC = math.pi / 648000.0
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
K_INNER = 0.8 * (2 * math.pi * 20.0) ** 2  # J (2 pi f_bw)^2 = 12633.09 N m/rad
K_STRUCT = 0.8 * (2 * math.pi * 100.0) ** 2  # 315827.3 N m/rad


def pose(gamma=0.0, beta=0.0, alpha=0.0, rates=(0.0, 0.0, 0.0)) -> JointMotion:
    return JointMotion(np.array([[gamma, beta, alpha]]), np.array([rates], dtype=float),
                       np.zeros((1, 3)))


def unbalance(offset=(R, 0.0, 0.0), **inner) -> Unbalance:
    stiff = AxisCompliance(servo=3.0e4, tilt=1.0e7)
    return Unbalance(M, offset, (stiff, stiff, AxisCompliance(**inner)))


@pytest.mark.parametrize("beta_deg", [0.0, 30.0, 90.0, 150.0])
def test_the_gravity_torque_on_the_inner_axis_follows_the_middle_angle(beta_deg):
    """alpha = 0: r lies along the middle axis x_t3, the weight -m g z_l acts at it, so
    M = r x F = m g r y_l; the inner axis z_t2 = [0, -sin b, cos b] in t3 carries
    T = -m g r sin(beta), the middle and outer axes nothing."""
    beta = math.radians(beta_deg)
    torque = unbalance().torques(pose(beta=beta), LAB)[0]
    np.testing.assert_allclose(torque, [0.0, 0.0, -MGR * math.sin(beta)], atol=1e-9)


@pytest.mark.parametrize("alpha_deg", [0.0, 45.0, 90.0, 200.0])
def test_the_gravity_torque_on_the_middle_axis_follows_the_inner_angle(alpha_deg):
    """beta = 0: r = 0.1 [cos a, sin a, 0] in t3, M = r x (-m g z) = m g r [-sin a, cos a, 0]:
    the middle axis x_t3 carries -m g r sin(alpha); the vertical axes nothing (to the Earth
    rate's centripetal terms, ~1e-11 N m)."""
    alpha = math.radians(alpha_deg)
    torque = unbalance().torques(pose(alpha=alpha), LAB)[0]
    np.testing.assert_allclose(torque, [0.0, -MGR * math.sin(alpha), 0.0], atol=1e-9)


def test_the_centrifugal_torque_of_an_offset_along_and_normal_to_the_spin_axis():
    """Inner axis spinning at 400 deg/s, r = [0.1, 0, 0.05] in t1: the centrifugal force
    m w^2 [0.1, 0, 0] and the weight -m g z give M_y = m (0.05 w^2 0.1 + g 0.1) about y_t1;
    at alpha = 90 deg the middle axis is x_t3 = -y_t1 there: T_middle = -1.2244 N m. A point
    mass with r normal to the spin axis alone has no centrifugal torque."""
    w = math.radians(400.0)
    expected = -M * (0.05 * w * w * 0.1 + G * 0.1)  # -(0.24370 + 0.98075) N m
    torque = unbalance((R, 0.0, 0.05)).torques(pose(alpha=math.pi / 2, rates=(0, 0, w)), LAB)
    assert torque[0, 1] == pytest.approx(expected, rel=1e-4)  # Earth-rate terms ~2e-5
    spinning = unbalance().torques(pose(alpha=math.pi / 2, rates=(0, 0, w)), LAB)[0]
    assert spinning[1] == pytest.approx(-MGR, rel=1e-4)  # gravity only


def test_the_servo_angle_error_and_the_unseen_structural_twist():
    """+y up (beta = 90 deg): T_inner = -m g r = -0.980745 N m. K_servo = J (2 pi f_bw)^2 =
    0.8 (40 pi)^2 = 12633.09 N m/rad: delta = -7.7633e-5 rad = -16.013"; the structure (mode
    100 Hz: K = 315827 N m/rad) twists 25x less, -0.6405", beyond the resolver."""
    assert AxisCompliance.loop_stiffness(0.8, 20.0) == pytest.approx(12633.0936, rel=1e-8)
    u = unbalance(servo=K_INNER, structural=K_STRUCT)
    seen, unseen, tilts = u.deflection(pose(beta=math.pi / 2), LAB)
    assert seen[0, 2] / ARCSEC == pytest.approx(-16.013, abs=1e-3)
    assert unseen[0, 2] / ARCSEC == pytest.approx(-0.6405, abs=1e-4)
    assert not np.any(tilts[0, 2])  # the inner bearing is rigid here
    # into the joints: the resolver sees the servo's error, the payload both
    ideal = pose(beta=math.pi / 2)
    load = u.response(np.array([0.0]), lambda t: pose(beta=math.pi / 2), LAB)
    true, measured = apply(np.array([0.0]), ideal, Imperfections(), 0, load)
    assert measured.position[0, 2] == pytest.approx(-MGR / K_INNER, rel=1e-12)
    assert true.position[0, 2] == pytest.approx(-MGR / K_INNER - MGR / K_STRUCT, rel=1e-12)
    assert load.seen.velocity[0, 2] == pytest.approx(0.0, abs=1e-15)  # static pose


def test_the_error_of_a_spinning_middle_axis_has_the_rate_of_its_closed_form():
    """x pose: middle spinning at w, alpha = 0: delta_inner(t) = -m g r sin(w t) / K, so the
    rate is -m g r w cos(w t) / K and the acceleration +m g r w^2 sin(w t) / K (central
    differences of 1 ms: relative truncation (w h)^2 / 6 ~ 1e-7)."""
    w = math.radians(40.0)
    t = np.linspace(0.0, 9.0, 37)

    def trajectory(times):
        n = len(times)
        pos = np.zeros((n, 3))
        pos[:, 1] = w * times
        return JointMotion(pos, np.tile([0.0, w, 0.0], (n, 1)), np.zeros((n, 3)))

    seen = unbalance(servo=K_INNER).response(t, trajectory, LAB).seen
    amp = MGR / K_INNER
    np.testing.assert_allclose(seen.position[:, 2], -amp * np.sin(w * t), rtol=0,
                               atol=1e-5 * amp)
    np.testing.assert_allclose(seen.velocity[:, 2], -amp * w * np.cos(w * t), rtol=0,
                               atol=1e-5 * amp * w)
    np.testing.assert_allclose(seen.acceleration[:, 2], amp * w * w * np.sin(w * t), rtol=0,
                               atol=1e-4 * amp * w * w)


def test_the_bearing_tilt_under_the_moment_and_its_offset():
    """+z up: M = m g r about y (= y_t0 = y_t3 = y_t2 at zero angles): each bearing tilts
    about y by M / K_tilt (inner 5e6: 1.9615e-7 rad = 0.0405"). Spinning the outer axis at
    400 deg/s adds the centrifugal force m w^2 r along x_t1; the outer bearing, d = -0.8 m
    below the centre, carries M - d e_z x F: + 0.8 m w^2 r about y."""
    w = math.radians(400.0)
    axes = (AxisCompliance(tilt=1e7, bearing_offset=-0.8), AxisCompliance(tilt=1e7),
            AxisCompliance(tilt=5e6, bearing_offset=-0.15))
    u = Unbalance(M, (R, 0.0, 0.0), axes)
    _, _, tilts = u.deflection(pose(), LAB)
    np.testing.assert_allclose(tilts[0], [[0.0, MGR / 1e7], [MGR / 1e7, 0.0],
                                          [0.0, MGR / 5e6]], rtol=1e-8, atol=1e-20)
    assert tilts[0, 2, 1] / ARCSEC == pytest.approx(0.04046, abs=1e-5)
    _, _, spun = u.deflection(pose(rates=(w, 0.0, 0.0)), LAB)
    assert spun[0, 0, 1] == pytest.approx((MGR + 0.8 * M * w * w * R) / 1e7, rel=1e-4)


def test_a_bearing_tilt_enters_eq_3_and_4():
    """axis_errors.AxisTilts: an inner tilt tau about y_t2 turns the static specific force
    g z into [-g sin tau, 0, g cos tau] (passive Ry); a tilt rate of 1e-3 rad/s about x_t2
    adds 1e-3 rad/s to w_x; zero tilts change nothing (to the bit)."""
    joints = pose()
    tau = 2e-6
    tilt = np.zeros((1, 3, 2))
    tilt[0, 2, 1] = tau
    zeros = np.zeros((1, 3, 2))
    _, f = uut_motion(joints, LAB, Mount(), tilts=AxisTilts(tilt, zeros, zeros))
    assert f[0, 0] == pytest.approx(-G * math.sin(tau), rel=1e-9)
    assert f[0, 2] == pytest.approx(G * math.cos(tau), rel=1e-12)
    rate = np.zeros((1, 3, 2))
    rate[0, 2, 0] = 1e-3
    w0, f0 = uut_motion(joints, LAB, Mount())
    w1, _ = uut_motion(joints, LAB, Mount(), tilts=AxisTilts(zeros, rate, zeros))
    np.testing.assert_allclose(w1 - w0, [[1e-3, 0.0, 0.0]], rtol=1e-12, atol=1e-20)
    w2, f2 = uut_motion(joints, LAB, Mount(), tilts=AxisTilts(zeros, zeros, zeros))
    assert np.array_equal(w2, w0) and np.array_equal(f2, f0)


def _params(**values):
    p = {name: spec.default for name, spec in SCHEMA.items()}
    p.update({"seed": 0, "sample_rate_hz": 400.0, "use_sim_time": True})
    p.update(values)
    return p


def test_off_by_default_and_on_in_the_scenarios():
    assert config.unbalance(_params()) is None  # ideal.yaml: nothing changes
    assert config.unbalance(_params(**{"acentric.enabled": True})) is None  # centred UUT
    on = config.unbalance(_params(**{"acentric.enabled": True, "uut.lever_arm_m": [R, 0, 0]}))
    # the ASSUMED defaults: K_servo = J (2 pi f_bw)^2 with J = 8, 3, 0.8 and 10, 15, 20 Hz
    servo = [8.0 * (20 * math.pi) ** 2, 3.0 * (30 * math.pi) ** 2, K_INNER]
    np.testing.assert_allclose([a.servo for a in on.axes], servo, rtol=1e-12)
    assert [a.tilt for a in on.axes] == [1e7, 1e7, 5e6]
    scenarios = {n: config.unbalance(validate_scenario(SCENARIOS / f"{n}.yaml")
                                     .sections["turntable_node"])
                 for n in ("uut_offset", "uut_offset_servo", "uut_offset_bearing")}
    assert scenarios["uut_offset"].axes == on.axes
    assert all(a.tilt == math.inf for a in scenarios["uut_offset_servo"].axes)
    assert all(a.servo == a.structural == math.inf for a in scenarios["uut_offset_bearing"].axes)
    assert {"uut_offset", "uut_offset_servo", "uut_offset_bearing"} <= set(CASES)
    with pytest.raises(ParameterError, match="acentric"):
        config.unbalance(_params(**{"acentric.enabled": True, "uut.lever_arm_m": [R, 0, 0],
                                    "uut.mass_kg": 2000.0}))
