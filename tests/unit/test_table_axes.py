"""The table's non-orthogonality estimated with the IMU errors (issue 17, item 3), pure cores:
hand-derived effects, the rank over random motions and its null space, the recovered 5"."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from calibration_node import procedure
from calibration_node.plan import check_schedule, nominal_mean, pose_joints
from calibration_node.schema import SCHEMA
from labtwin.axis_errors import AxisErrors, Gimbals
from labtwin.estimation import UnderdeterminedError, estimate_triad
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.params import validate
from labtwin.schedule import ScheduleError, builtin, load_schedule, rate_step
from labtwin.table_axes import corrected_force, estimate_with_axes, pose_effect
from labtwin.units import ARCSEC
from labtwin_cli.cli import main
from labtwin_cli.sensitivity import sensitivity

LAB = Lab(math.radians(48.26675), 9.80745)
MOUNT = Mount()
RATE = math.radians(40.0)
NU = np.array([5.0, 5.0, 5.0]) * ARCSEC  # scenarios/non_orthogonality.yaml
GYRO = (np.array([1e-5, -2e-5, 3e-5]), np.array([1e-4, -2e-4, 3e-4]),
        np.array([[0, 1e-4, -2e-4], [3e-4, 0, -1e-4], [2e-4, -3e-4, 0]]))
ACCEL = (np.array([1e-3, -2e-3, 3e-3]), np.array([2e-4, -1e-4, 5e-5]),
         np.array([[0, -1e-4, 2e-4], [1e-4, 0, -3e-4], [-2e-4, 3e-4, 0]]))


def sensor(true: np.ndarray, errors: tuple) -> np.ndarray:
    """eq (7)/(8): measured = b + (I + S + M) true (poses x 3)."""
    bias, scale, mis = errors
    return bias + true @ (np.eye(3) + np.diag(scale) + mis).T


def spin(axis: int, rate: float, positions: tuple[float, float, float], n: int = 360
         ) -> JointMotion:
    """One whole turn of `axis` at `rate`, the others held at `positions` (rad)."""
    pos = np.tile(np.array(positions, dtype=float), (n, 1))
    pos[:, axis] = np.arange(n) * 2 * math.pi / n * math.copysign(1.0, rate)
    vel = np.zeros((n, 3))
    vel[:, axis] = rate
    return JointMotion(pos, vel, np.zeros((n, 3)))


# --- hand-derived effects of one tilt ----------------------------------------------------
def test_the_middle_inner_tilt_does_not_turn_with_the_inner_axis():
    """By hand (first order): with the inner axis tilted by d toward x_t2 (N1 = rot_vec(0, d,
    0)), spinning the middle axis at rate r gives the UUT r Rz(alpha) e_x plus d r e_z at
    every inner angle alpha: at alpha = 0 the reference reads +r x, at 180 deg -r x, so the
    z/x coupling is +d there and -d here (a UUT misalignment would give the same sign)."""
    d = 1e-6
    for alpha, sign_x in ((0.0, 1.0), (math.pi, -1.0)):
        effect = pose_effect(spin(1, RATE, (0.0, 0.0, alpha)), LAB, MOUNT, np.array([0, d, 0]))
        np.testing.assert_allclose(effect[0], [0.0, 0.0, d * RATE], atol=1e-12 * RATE)
        ref = nominal_mean(rate_step("p", {"outer": 0.0, "inner": alpha}, "middle", RATE, 1),
                           LAB, MOUNT)[0]
        assert ref[0] == pytest.approx(sign_x * RATE, abs=1e-9)


def test_the_outer_middle_tilt_shows_turned_by_the_inner_angle():
    """By hand: the middle axis tilted by d toward +z_t3 (N2 = rot_vec(0, -d, 0)), the
    outer axis spinning at r with middle = 0: w_t1 = (r + W sin phi) Rz(alpha) (e_z + d e_x)
    (the Earth rate's vertical part W sin phi turns the outer gimbal too; its horizontal part
    averages out over the turn): the extra d (r + W sin phi) [cos alpha, -sin alpha, 0] turns
    with alpha while the reference stays (r + W sin phi) e_z."""
    d = 1e-6
    vertical = RATE + 7.292115e-5 * math.sin(LAB.latitude)
    for alpha in (0.0, math.pi / 2, math.pi, -math.pi / 2):
        effect = pose_effect(spin(0, RATE, (0.0, 0.0, alpha)), LAB, MOUNT, np.array([d, 0, 0]))
        want = d * vertical * np.array([math.cos(alpha), -math.sin(alpha), 0.0])
        np.testing.assert_allclose(effect[0], want, atol=1e-11 * RATE)


def test_two_middle_spins_at_inner_0_and_180_separate_the_tilt_by_hand():
    """The two-pose-pair case by hand: poses +/- r about the middle axis at alpha = 0 and at
    180 deg, the only unknowns the gyro's z/x coupling K_zx and the tilt d. Measured z:
    K_zx (+/-r) + d (+/-r) at alpha 0, K_zx (-/+r) + d (+/-r) at 180, so
    K_zx = (z0 - z180) / 2r, d = (z0 + z180) / 2r for the + poses; from the kinematics."""
    d, k_zx = 3.0 * ARCSEC, 2e-4
    z = {}
    for alpha in (0.0, math.pi):
        jm = spin(1, RATE, (0.0, 0.0, alpha))
        true = uut_motion(jm, LAB, MOUNT, gimbals=Gimbals.pairwise(middle_inner=d))[0].mean(0)
        z[alpha] = true[2] + k_zx * true[0]  # measured z of a gyro with K_zx only
    assert (z[0.0] - z[math.pi]) / (2 * RATE) == pytest.approx(k_zx, rel=1e-6)
    assert (z[0.0] + z[math.pi]) / (2 * RATE) == pytest.approx(d, rel=1e-6)


# --- the rank: separable by the right motions, not by the six-rate schedule -------------
def _general(nu9: np.ndarray) -> Gimbals:
    """All nine bearing-frame angles: outer (x, y, z), middle (x, y, z), inner (x, y, z)."""
    return Gimbals(*(AxisErrors(non_orthogonality=tuple(nu9[3 * k:3 * k + 3]))
                     for k in range(3)))


def _pairwise(nu3: np.ndarray) -> Gimbals:
    return Gimbals.pairwise(*nu3)


def _motions(seed: int) -> tuple[list[JointMotion], list[JointMotion]]:
    """Random rate poses (single- and multi-axis, whole common periods) and attitudes."""
    rng = np.random.default_rng(seed)
    rate = []
    for k in range(36):
        rates = np.zeros(3)
        if k < 24:
            rates[rng.integers(3)] = RATE * rng.choice([-1, 1])
        else:  # two or three axes at once, integer rate ratios: one common period
            rates = RATE * rng.choice([-2, -1, 1, 2], 3) * (rng.random(3) < 0.7)
            rates[0] = rates[0] or RATE
        n, start = 720, rng.uniform(-math.pi, math.pi, 3)
        t = np.arange(n) * 2 * math.pi / np.abs(rates[rates != 0]).min() / n
        pos = start + rates * t[:, None]
        rate.append(JointMotion(pos, np.tile(rates, (n, 1)), np.zeros((n, 3))))
    static = [JointMotion(rng.uniform(-math.pi, math.pi, (1, 3)), np.zeros((1, 3)),
                          np.zeros((1, 3))) for _ in range(24)]
    return rate, static


def _joint_design(rate: list, static: list, gimbals, k: int, h: float = 1e-5) -> np.ndarray:
    """Rows: gyro outputs of the rate poses and of the static poses (Earth rate), accel
    outputs of the static poses; columns: gyro (b, K) 12, accel (b, K) 12, k table angles."""
    rows = []
    for jm, sensors in [(j, ((0, 0),)) for j in rate] + [(j, ((0, 0), (1, 12))) for j in static]:
        ref = uut_motion(jm, LAB, MOUNT)
        for pick, col in sensors:
            x = ref[pick].mean(0)
            jac = np.zeros((3, k))
            for j in range(k):
                e = np.zeros(k)
                e[j] = h
                jac[:, j] = (uut_motion(jm, LAB, MOUNT, gimbals=gimbals(e))[pick].mean(0)
                             - uut_motion(jm, LAB, MOUNT, gimbals=gimbals(-e))[pick].mean(0)
                             ) / (2 * h)
            for i in range(3):
                row = np.zeros(24 + k)
                row[col + 4 * i] = 1.0
                row[col + 4 * i + 1:col + 4 * i + 4] = x
                row[24:] = jac[i]
                rows.append(row)
    design = np.array(rows)
    return design / np.abs(design).max(0)


def _rank(design: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    _, sv, vt = np.linalg.svd(design)
    rank = int((sv > 1e-8 * sv[0]).sum())
    return rank, sv, vt[rank:]


def test_the_three_pairwise_angles_are_separable_over_random_motions():
    rate, static = _motions(1)
    rank, sv, _ = _rank(_joint_design(rate, static, _pairwise, 3))
    assert rank == 27  # 12 gyro + 12 accel + 3 angles, well conditioned
    assert sv[-1] / sv[0] > 0.05


def test_a_general_axis_error_has_a_three_dimensional_null_space():
    """The nine bearing-frame angles: rank 30 of 33. The null space, by hand: a rotation
    about the inner axis (inner z) with a UUT mounting rotation about z_t1 (antisymmetric
    gyro and accel K_xy = -K_yx); middle x against inner x (both rotate about the middle
    axis: only their sum, a middle-angle offset, shows); outer z against middle z (both
    about the outer axis). The pairwise angles (middle y, inner y, inner x) lie outside."""
    rate, static = _motions(2)
    rank, _, null = _rank(_joint_design(rate, static, _general, 9))
    assert rank == 30
    names = [f"g{i}" for i in range(12)] + [f"a{i}" for i in range(12)] + [
        f"{axis} {c}" for axis in ("outer", "middle", "inner") for c in "xyz"]
    design = _joint_design(rate, static, _general, 9)
    for a, b in (("middle x", "inner x"), ("outer z", "middle z")):  # by hand: a - b
        vector = np.zeros(33)
        vector[[names.index(a), names.index(b)]] = [1.0, -1.0]
        scale = np.abs(design).max()  # the columns are scaled: compare to their size
        assert np.abs(design @ vector).max() < 1e-8 * scale, (a, b)
    projector = null.T @ null
    ny = [names.index("middle y"), names.index("inner y")]
    assert np.abs(projector[np.ix_(ny, ny)]).max() < 1e-8  # the two tilts: observable
    inner_x = names.index("inner x")  # inner_outer: only with the middle's zero offset
    assert projector[inner_x, inner_x] == pytest.approx(0.5, abs=0.05)
    inner_z = names.index("inner z")  # with the UUT mounting rotation about z_t1
    assert projector[inner_z, inner_z] > 0.1
    k_xy, k_yx = 4 * 0 + 2, 4 * 1 + 1  # gyro columns: output i, regressor j at 4 i + j
    assert projector[inner_z, k_xy] * projector[inner_z, k_yx] < -1e-4  # K_xy = -K_yx


def test_the_six_rate_schedule_cannot_separate_them_and_is_refused_with_the_estimator():
    p = validate("calibration_node", SCHEMA, {"schedule": "six_rate_six_position",
                                               "estimate_table_axes": True})
    with pytest.raises(ScheduleError, match="non-orthogonality"):
        check_schedule(builtin("six_rate_six_position", RATE, 1, 1.0), p, "six")
    p["schedule"] = "axis_compensating"
    check_schedule(builtin("axis_compensating", RATE, 1, 1.0), p, "axis")  # accepted


# --- the schedule -------------------------------------------------------------------------
def test_the_axis_compensating_schedule_points_where_its_labels_say():
    steps = builtin("axis_compensating", RATE, 1, 1.0)
    assert len(steps) == 22 and sum(s.kind == "rate" for s in steps) == 16
    unit = {"x": 0, "y": 1, "z": 2}
    for step in steps[:16]:
        want = np.zeros(3)
        want[unit[step.label[1]]] = RATE if step.label[0] == "+" else -RATE
        np.testing.assert_allclose(nominal_mean(step, LAB, MOUNT)[0], want, atol=1e-4 * RATE)


def test_the_shipped_file_is_the_builtin_bit_for_bit():
    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    from_file = load_schedule(root / "scenarios" / "schedules" / "axis_compensating.yaml")
    assert from_file == builtin("axis_compensating", RATE, 10, 10.0)


# --- the estimate -------------------------------------------------------------------------
def _pose_means(steps, gimbals) -> dict:
    """Pose means of an IMU with GYRO / ACCEL errors on a table with `gimbals`
    (labtwin.kinematics), and the ideal-table reference of the calibration."""
    out = {"rate": ([], [], []), "static": ([], [], [])}
    for step in steps:
        jm = pose_joints(step)
        pick, errors = (0, GYRO) if step.kind == "rate" else (1, ACCEL)
        true = uut_motion(jm, LAB, MOUNT, gimbals=gimbals)[pick].mean(0)
        out[step.kind][0].append(sensor(true[None], errors)[0])
        out[step.kind][1].append(uut_motion(jm, LAB, MOUNT)[pick].mean(0))
        out[step.kind][2].append(jm)
    return out


def test_the_injected_5_arcsec_are_recovered_with_the_imu_errors():
    steps = builtin("axis_compensating", RATE, 1, 1.0)
    means = _pose_means(steps, Gimbals.pairwise(*NU))
    rate, static = means["rate"], means["static"]
    est = estimate_with_axes(rate[0], rate[1], rate[2], LAB, MOUNT, static[0], static[1],
                             static[2])
    np.testing.assert_allclose(est.non_orthogonality / ARCSEC, [5.0, 5.0, 5.0], atol=1e-6)
    for got, truth in ((est.gyro, GYRO), (est.accel, ACCEL)):
        np.testing.assert_allclose(got.bias, truth[0], rtol=1e-6, atol=1e-14)
        np.testing.assert_allclose(got.scale_factor, truth[1], rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(got.misalignment, truth[2], atol=1e-6 * ARCSEC)
    assert est.iterations <= 4
    # without the estimator: the gyro's misalignment is clean by the schedule's symmetry,
    # the accelerometer's (six static positions) takes the tilts 1:1
    plain = estimate_triad(static[0], static[1])
    assert np.abs(plain.misalignment - ACCEL[2]).max() / ARCSEC > 4.0


def test_the_estimate_sigma_follows_the_noise():
    """Noise of 1e-7 rad/s on each rate-pose mean: sigma(nu) = 0.5, 0.35, 0.35 x noise / rate
    (the schedule's (D^T D)^-1, docstring) within the residual's scatter."""
    rng = np.random.default_rng(3)
    steps = [s for s in builtin("axis_compensating", RATE, 1, 1.0) if s.kind == "rate"]
    rate = _pose_means(steps, Gimbals.pairwise(*NU))["rate"]
    noisy = np.array(rate[0]) + rng.normal(0.0, 1e-7, (16, 3))
    est = estimate_with_axes(noisy, rate[1], rate[2], LAB, MOUNT)
    np.testing.assert_allclose(est.non_orthogonality_sigma * RATE / est.gyro.residual_sigma,
                               [0.5, math.sqrt(0.125), math.sqrt(0.125)], rtol=1e-3)
    assert est.gyro.dof == 48 - 15
    assert np.all(np.abs(est.non_orthogonality - NU) < 5 * est.non_orthogonality_sigma)


def test_the_accelerometer_sigma_carries_the_angles_uncertainty():
    """Monte Carlo over 40 noisy calibrations (seeded): rate-pose noise 1e-6 rad/s makes the
    angles uncertain by ~0.15" (0.5 / 0.35 x noise / rate), which the accelerometer's xy, xz,
    yx, yz misalignments take ~1:1; its own static noise (1e-6 m/s^2) alone gives ~0.015"
    (zx, zy see only that). The reported sigma follows the estimates' scatter element by
    element: 0.75-1.6 x where the angles dominate (a std of 40 draws is good to ~11%),
    0.5-2.5 x where the own noise does (its share is estimated from 6 poses whose residuals
    the angles' misfit dominates; seeds 1, 2, 3, 17: 0.7-2.1 x). The sigma from the
    accelerometer's residuals alone misses the angles' share: under half the scatter there."""
    rng = np.random.default_rng(17)
    steps = builtin("axis_compensating", RATE, 1, 1.0)
    means = _pose_means(steps, Gimbals.pairwise(*NU))
    rate, static = means["rate"], means["static"]
    estimates, reported, conditional = [], [], []
    for _ in range(40):
        gyro = np.array(rate[0]) + rng.normal(0.0, 1e-6, (16, 3))
        accel = np.array(static[0]) + rng.normal(0.0, 1e-6, (6, 3))
        est = estimate_with_axes(gyro, rate[1], rate[2], LAB, MOUNT, accel, static[1], static[2])
        estimates.append(est.accel.misalignment)
        reported.append(est.accel.misalignment_sigma)
        conditional.append(estimate_triad(accel, corrected_force(
            static[1], static[2], LAB, MOUNT, est.non_orthogonality)).misalignment_sigma)
    off = ~np.eye(3, dtype=bool)
    scatter = np.std(estimates, axis=0, ddof=1)[off]
    ratio = np.mean(reported, axis=0)[off] / scatter  # xy, xz, yx, yz, zx, zy
    assert np.all((ratio[:4] > 0.75) & (ratio[:4] < 1.6)) and np.all(
        (ratio[4:] > 0.5) & (ratio[4:] < 2.5)), ratio
    residual_only = np.mean(conditional, axis=0)[off] / scatter
    assert np.any(residual_only[:4] < 0.5), residual_only  # it misses the angles' share
    assert np.all(scatter[:4] / ARCSEC > 0.08)  # the angles' share in xy, xz, yx, yz


def test_the_node_procedure_writes_the_table_block_only_when_asked():
    steps = builtin("axis_compensating", RATE, 1, 1.0)
    means = _pose_means(steps, Gimbals.pairwise(*NU))
    poses, k = [], {"rate": 0, "static": 0}
    for step in steps:
        i = k[step.kind]
        k[step.kind] += 1
        measured, reference = means[step.kind][0][i], means[step.kind][1][i]
        zero = np.zeros(3)
        poses.append(procedure.PoseMean(
            step.label, step.kind, 1, 0, measured if step.kind == "rate" else zero,
            measured if step.kind == "static" else zero,
            reference if step.kind == "rate" else zero,
            reference if step.kind == "static" else zero))
    p = validate("calibration_node", SCHEMA, {"schedule": "axis_compensating"})
    plain, table = procedure.estimate_from_params(poses, [], p, steps)
    assert table is None
    p["estimate_table_axes"] = True
    warnings: list[str] = []
    estimates, table = procedure.estimate_from_params(poses, warnings, p, steps)
    assert not warnings and table["pairs"] == ["outer-middle", "middle-inner", "inner-outer"]
    np.testing.assert_allclose(table["non_orthogonality_arcsec"], [5.0] * 3, atol=1e-6)
    np.testing.assert_allclose(estimates["accel"].misalignment, ACCEL[2], atol=1e-6 * ARCSEC)
    # the node's accelerometer is table_axes' (its sigma carries the angles' uncertainty:
    # test_the_accelerometer_sigma_carries_the_angles_uncertainty), not a copy of it
    rate, static = means["rate"], means["static"]
    own = estimate_with_axes(rate[0], rate[1], rate[2], LAB, MOUNT, static[0], static[1],
                             static[2]).accel
    np.testing.assert_array_equal(estimates["accel"].misalignment_sigma, own.misalignment_sigma)
    # the plain estimate is the existing one (estimate_available), unchanged
    np.testing.assert_array_equal(plain["gyro"].misalignment,
                                  procedure.estimate(poses)["gyro"].misalignment)


def test_rate_poses_at_one_inner_angle_are_refused_naming_the_angles():
    steps = builtin("six_rate", RATE, 1, 1.0)
    x = np.array([nominal_mean(s, LAB, MOUNT)[0] for s in steps])
    with pytest.raises(UnderdeterminedError, match="non-orthogonality"):
        estimate_with_axes(x, x, [pose_joints(s) for s in steps], LAB, MOUNT)


# --- the schedule check -----------------------------------------------------------------
def test_sensitivity_shows_no_non_orthogonality_left_in_the_misalignments():
    six = sensitivity(builtin("six_rate_six_position", RATE, 1, 1.0))
    comp = sensitivity(builtin("axis_compensating", RATE, 1, 1.0), table_axes=True)
    for pair, j in (("outer-middle", 0), ("middle-inner", 1), ("inner-outer", 2)):
        name = f"non_orthogonality {pair}"
        assert np.abs(six[name]["gyro"]["misalignment"]).max() == pytest.approx(1.0, rel=1e-4)
        for s in ("gyro", "accel"):
            assert np.abs(comp[name][s]["misalignment"]).max() < 1e-9, (pair, s)
        want = np.zeros(3)
        want[j] = 1.0
        np.testing.assert_allclose(comp[name]["table"]["non_orthogonality"], want, atol=1e-8)
    # a levelling error stays out of the angles (only the rate poses determine them)
    level = comp["levelling about east"]["table"]["non_orthogonality"]
    assert np.abs(level).max() < 1e-6


def test_the_command_shows_the_estimated_angles_and_refuses_a_schedule_without_them(capsys):
    assert main(["study", "sensitivity", "--schedule", "axis_compensating",
                 "--estimate-table-axes", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["sensitivity"]
    row = rows["non_orthogonality middle-inner"]
    assert row["table axes [arcsec/arcsec]"] == pytest.approx(1.0, rel=1e-6)
    assert row["gyro misalignment [arcsec/arcsec]"] < 1e-9
    assert main(["study", "sensitivity", "--estimate-table-axes"]) == 2  # six-rate: refused
    assert "non-orthogonality" in capsys.readouterr().err


def test_the_angles_come_with_the_gyro_g_sensitivity_too():
    """axis_compensating + twelve_rate_g rate poses, a gyro with g-sensitivity A (eq (5)):
    y = b + (I + K) w + A f on the 5" table; A and the angles both recovered."""
    steps = [s for s in builtin("axis_compensating", RATE, 1, 1.0)
             + builtin("twelve_rate_g", RATE, 1, 1.0) if s.kind == "rate"]
    a = np.arange(1.0, 10.0).reshape(3, 3) * 1e-6  # rad/s per m/s^2
    measured, reference, force, joints = [], [], [], []
    for step in steps:
        jm = pose_joints(step)
        w, f = (v.mean(0) for v in uut_motion(jm, LAB, MOUNT, gimbals=Gimbals.pairwise(*NU)))
        measured.append(sensor(w[None], GYRO)[0] + a @ f)
        ref_w, ref_f = (v.mean(0) for v in uut_motion(jm, LAB, MOUNT))
        reference.append(ref_w)
        force.append(ref_f)
        joints.append(jm)
    est = estimate_with_axes(measured, reference, joints, LAB, MOUNT, rate_force=force)
    np.testing.assert_allclose(est.non_orthogonality / ARCSEC, [5.0] * 3, atol=1e-6)
    np.testing.assert_allclose(est.gyro.g_sensitivity, a, atol=1e-12)
    np.testing.assert_allclose(est.gyro.misalignment, GYRO[2], atol=1e-6 * ARCSEC)
