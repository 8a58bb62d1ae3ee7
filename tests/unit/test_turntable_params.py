"""turntable_node.config: parameters -> error models (units at the boundary, names in every
error), and the issue-4 scenarios against the paper's figures. Hand numbers throughout."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from calibration_node.settle import SettleDetector
from labtwin.lab_motion import JointMotion, Lab
from labtwin.params import ParameterError, validate
from labtwin.schedule import AXES, six_position, six_rate
from labtwin_cli.scenario_check import validate_scenario
from turntable_node import config
from turntable_node.imperfections import Imperfections, apply, turn_rate_error
from turntable_node.schema import SCHEMA, validate_extra

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ARCSEC = math.pi / 648000.0  # rad, by hand
LAT = 48.26675


def params(**given) -> dict:
    """Schema-checked values with defaults, as the node reads them."""
    return validate("turntable_node", SCHEMA, given)


def test_defaults_are_the_ideal_table():
    lab, gimbals, imperfections = config.build(params())
    assert lab == Lab(math.radians(LAT), 9.80745)
    assert gimbals is None and imperfections == Imperfections()


def test_non_orthogonality_arcsec_becomes_pairwise_rotation_vectors():
    g = config.gimbals(params(**{"gimbals.non_orthogonality_arcsec": [5.0, 6.0, 7.0]}))
    assert g.outer.non_orthogonality == (0.0, 0.0, 0.0)
    assert g.middle.non_orthogonality == pytest.approx((0.0, -2.42406840554768e-05, 0.0),
                                                       rel=1e-15)
    assert g.inner.non_orthogonality == pytest.approx((-7 * ARCSEC, 6 * ARCSEC, 0.0), rel=1e-15)
    assert all(axis.wobble.is_ideal for axis in g.axes)


def test_wobble_pairs_per_order():
    g = config.gimbals(params(**{"gimbals.inner.wobble.orders": [1, 3],
                                 "gimbals.inner.wobble.amplitude_arcsec": [1.0, 2.0, 3.0, 4.0],
                                 "gimbals.inner.wobble.phase_deg": [0.0, 90.0, 180.0, -90.0]}))
    w = g.inner.wobble
    assert w.orders == (1, 3)
    np.testing.assert_allclose(w.amplitude, [[ARCSEC, 2 * ARCSEC], [3 * ARCSEC, 4 * ARCSEC]],
                               rtol=1e-15)
    np.testing.assert_allclose(w.phase, [[0.0, math.pi / 2], [math.pi, -math.pi / 2]],
                               rtol=1e-15)
    assert g.outer.wobble.is_ideal and g.inner.non_orthogonality == (0.0, 0.0, 0.0)


def test_levelling_and_north_errors_tilt_the_true_base():
    lab = config.true_lab(params(**{"lab.levelling_error_arcsec": [1.0, -2.0],
                                    "lab.north_error_arcsec": 10.0}))
    assert lab.deflection == (0.0, 0.0)
    np.testing.assert_allclose(lab.base_misalignment, [ARCSEC, -2 * ARCSEC, 10 * ARCSEC],
                               rtol=1e-12)


def test_deflection_with_a_levelled_base():
    # a base levelled to gravity is tilted from l by (-xi, eta, 0) (lab_motion.Lab doc)
    lab = config.true_lab(params(**{"lab.deflection_arcsec": [-2.70, -0.97]}))
    assert lab.deflection == pytest.approx((-2.70 * ARCSEC, -0.97 * ARCSEC), rel=1e-15)
    np.testing.assert_allclose(lab.base_misalignment, [2.70 * ARCSEC, -0.97 * ARCSEC, 0.0],
                               rtol=1e-9, atol=1e-20)


def test_servo_imperfections_units_and_seeds():
    p = params(seed=7, **{"imperfections.middle.resolver.orders": [2],
                          "imperfections.middle.resolver.amplitude_arcsec": [1.5],
                          "imperfections.middle.resolver.phase_deg": [90.0],
                          "imperfections.middle.resolver.noise_arcsec": 0.2,
                          "imperfections.middle.resolver.resolution_arcsec": 0.01,
                          "imperfections.middle.tracking.rms_arcsec": 0.3,
                          "imperfections.middle.tracking.bandwidth_hz": 2.0,
                          "imperfections.middle.tracking.seed": 3,
                          "imperfections.middle.rate.orders": [16],
                          "imperfections.middle.rate.ripple_ppm": [50.0],
                          "imperfections.middle.rate.phase_deg": [180.0],
                          "imperfections.middle.rate.mean_error_ppm": -1.5})
    axis = config.imperfections(p).middle
    assert axis.resolver.orders == (2,) and axis.resolver.amplitude == (1.5 * ARCSEC,)
    assert axis.resolver.phase == (math.pi / 2,)
    assert (axis.resolver.noise, axis.resolver.resolution) == pytest.approx(
        (0.2 * ARCSEC, 0.01 * ARCSEC), rel=1e-15)
    assert axis.resolver.seed == 7  # -1 (default) = the scenario seed
    assert (axis.tracking.rms, axis.tracking.bandwidth, axis.tracking.seed) == pytest.approx(
        (0.3 * ARCSEC, 2.0, 3))
    assert axis.rate.ripple == pytest.approx((5e-5,)) and axis.rate.phase == (math.pi,)
    assert axis.rate.mean_error == pytest.approx(-1.5e-6)
    outer = config.imperfections(p).outer
    assert outer.rate == Imperfections().outer.rate and not any(outer.resolver.amplitude)


@pytest.mark.parametrize(("given", "message"), [
    ({"imperfections.inner.rate.orders": [1, 2], "imperfections.inner.rate.ripple_ppm": [1.0],
      "imperfections.inner.rate.phase_deg": [0.0, 0.0]},
     r"^turntable_node\.imperfections\.inner\.rate\.ripple_ppm has 1 values: expected 1 per "
     r"order of imperfections\.inner\.rate\.orders \(2\)"),
    ({"gimbals.middle.wobble.orders": [0.5], "gimbals.middle.wobble.amplitude_arcsec": [1.0, 1.0],
      "gimbals.middle.wobble.phase_deg": [0.0, 0.0]},
     r"^turntable_node\.gimbals\.middle\.wobble\.orders = \[0\.5\]: expected integers >= 0"),
])
def test_cross_parameter_errors_name_the_parameter(given, message):
    with pytest.raises(ParameterError, match=message):
        validate_extra(params(**given))


def test_out_of_range_values_are_refused_by_the_schema():
    with pytest.raises(ParameterError, match=r"lab\.levelling_error_arcsec\[1\] = 3000\.0 is out "
                                             r"of range: expected float in \[-2000, 2000\]"):
        params(**{"lab.levelling_error_arcsec": [0.0, 3000.0]})


def test_foundation_batch_to_base_motion():
    zeros = np.zeros((4, 3))
    assert config.base_motion({}, 1.0) is None
    assert config.base_motion({name: zeros for name, _ in config.FOUNDATION_FIELDS}, 1.0) is None
    assert config.base_motion({"position": zeros + 1.0, "velocity": zeros + 2.0}, 1.0) is None
    rate = np.tile([1e-4, 0.0, 0.0], (4, 1))
    base = config.base_motion({"attitude": zeros, "angular_rate": rate,
                               "acceleration": zeros}, 0.8)
    assert base.rate is not None and np.array_equal(base.rate, rate)
    assert base.attitude is None and base.acceleration is None  # zero channels dropped
    assert list(base.lever_arm) == [0.0, 0.0, 0.8]


ISSUE4 = ("controller_resolver", "uut_offset", "wobble", "non_orthogonality",
          "non_orthogonality_wobble", "survey_errors")


@pytest.mark.parametrize("name", ISSUE4)
def test_issue4_scenarios_validate(name):
    checked = validate_scenario(SCENARIOS / f"{name}.yaml").sections
    ideal = validate_scenario(SCENARIOS / "ideal.yaml").sections
    assert checked["imu_node"] == ideal["imu_node"]  # same IMU errors, no noise
    assert checked["imu_node"].get("grade", "ideal") == "ideal"


def test_scenarios_hold_the_papers_figures():
    table = {n: validate_scenario(SCENARIOS / f"{n}.yaml").sections["turntable_node"]
             for n in ISSUE4}
    for name in ("wobble", "non_orthogonality_wobble"):
        for axis in config.gimbals(table[name]).axes:
            assert axis.wobble.mean_tilt() == pytest.approx(0.27 * ARCSEC, rel=1e-9)
    g = config.gimbals(table["non_orthogonality"])
    assert g.inner.non_orthogonality == pytest.approx((-5 * ARCSEC, 5 * ARCSEC, 0.0))
    assert table["uut_offset"]["uut.lever_arm_m"] == [0.1, 0.0, 0.0]
    calib = validate_scenario(SCENARIOS / "survey_errors.yaml").sections["calibration_node"]
    # 110 m of latitude at 48.27 deg: M ~ 6.3734e6 m -> 110 / 6.3739e6 rad = 0.000989 deg
    assert LAT - calib["survey.latitude_deg"] == pytest.approx(0.000989, abs=1e-6)
    assert 9.80745 - calib["survey.gravity"] == pytest.approx(1e-4, abs=1e-12)


def test_controller_resolver_rate_stability_within_2ppm():
    imp = config.imperfections(validate_scenario(SCENARIOS / "controller_resolver.yaml")
                               .sections["turntable_node"])
    t = np.arange(0, 40 * 400) / 400.0
    w = math.radians(40.0)
    pos = np.tile((w * t)[:, None], (1, 3))
    true, _ = apply(t, JointMotion(pos, np.full_like(pos, w), np.zeros_like(pos)), imp)
    for k in range(3):
        assert np.abs(turn_rate_error(t, true.position[:, k], w)).max() < 2e-6


def _settle_samples(step, imp, start, tols, seconds=10.0, rate_hz=400.0):
    t = (start + np.arange(round(seconds * rate_hz))) / rate_hz
    pos, vel = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    for axis, target in step.positions.items():
        pos[:, AXES.index(axis)] = target
    if step.spin_axis:
        pos[:, AXES.index(step.spin_axis)] = step.spin_rate * t
        vel[:, AXES.index(step.spin_axis)] = step.spin_rate
    _, meas = apply(t, JointMotion(pos, vel, np.zeros_like(pos)), imp, start)
    det = SettleDetector(step, math.radians(tols[0]), math.radians(tols[1]), 199 / rate_hz)
    stamps = np.round(t * 1e9).astype(np.int64)
    return det.first_settled(stamps, meas.position, meas.velocity)


def test_controller_resolver_poses_settle_with_the_scenario_tolerances():
    checked = validate_scenario(SCENARIOS / "controller_resolver.yaml").sections
    imp = config.imperfections(checked["turntable_node"])
    cal = checked["calibration_node"]
    wide = (cal["settle_position_tol_deg"], cal["settle_rate_tol_deg_s"])
    steps = six_rate(math.radians(40.0), 1) + six_position(1.0)
    starts = [400_000 * k for k in range(len(steps))]  # poses at different sim times
    assert [_settle_samples(s, imp, t0, wide) for s, t0 in zip(steps, starts)] == [199] * 12
    default = [_settle_samples(s, imp, t0, (1e-3, 1e-3)) for s, t0 in zip(steps, starts)]
    assert None in default  # the defaults (3.6", 1e-3 deg/s) are too tight for this table
