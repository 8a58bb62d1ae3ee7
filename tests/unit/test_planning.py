"""`labtwin plan` (labtwin_cli.planning, plan_noise, commands/plan): the window-mean
covariance of every noise term against its closed forms and the Allan variance of IEEE 952,
a planned sigma computed by hand, a target below the bias-instability floor reported as
unreachable, the command's schedule file run through the calibration node's own checks, its
bad input in one line (exit 2), and a Monte Carlo of a planned schedule with the twin's own
noise synthesis (imu_node.noise_synthesis) through the twin's estimator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from calibration_node.offline import calibration_params
from calibration_node.plan import check_schedule, lab_and_mount, nominal_mean
from imu_node.grades import preset
from imu_node.noise import NoiseParams, term_avar
from imu_node.noise_synthesis import NoiseGenerator
from labtwin.estimation import estimate_triad
from labtwin.params import validate
from labtwin.schedule import load_schedule
from labtwin.units import DEG_H, PPM, UG
from labtwin_cli.cli import main
from labtwin_cli.plan_noise import window_covariance
from labtwin_cli.planning import FLOOR_MARGIN, Planner, SensorModel, plan, timeline
from turntable_node.schema import SCHEMA as TABLE_SCHEMA

TERM_PARAMS = {"random_walk": NoiseParams(random_walk=2e-4),
               "quantisation": NoiseParams(quantisation=3e-5),
               "bias_instability": NoiseParams(bias_instability=1e-5),
               "rate_random_walk": NoiseParams(rate_random_walk=4e-6),
               "rate_ramp": NoiseParams(rate_ramp=1e-7),
               "markov": NoiseParams(markov_sigma=2e-5, markov_tau=30.0)}


def _planner(model: SensorModel, base: str, targets: dict) -> Planner:
    calibration = calibration_params()
    lab, mount = lab_and_mount(calibration)
    return Planner(model, base, validate("turntable_node", TABLE_SCHEMA, {}), lab, mount,
                   calibration["settle_hold_s"], targets)


def _tactical() -> SensorModel:
    params = preset("tactical")
    return SensorModel(params.gyro.noise, params.accel.noise, "tactical",
                       params.gyro.measurement_range)


@pytest.mark.parametrize("window", [0.5, 7.0, 300.0])
def test_one_window_from_zero_has_the_closed_form_variance(window):
    white = window_covariance(NoiseParams(random_walk=2e-4), [0.0], [window])["random_walk"]
    assert white[0, 0] == pytest.approx(2e-4**2 / window, rel=1e-12)  # N^2 / T
    rrw = window_covariance(NoiseParams(rate_random_walk=4e-6), [0.0], [window])
    assert rrw["rate_random_walk"][0, 0] == pytest.approx(4e-6**2 * window / 3, rel=1e-12)
    assert rrw["rate_random_walk"][0, 0] == pytest.approx(
        term_avar(NoiseParams(rate_random_walk=4e-6), "rate_random_walk", window), rel=1e-12)


@pytest.mark.parametrize("term", sorted(TERM_PARAMS))
@pytest.mark.parametrize("window", [0.3, 12.0, 900.0])
def test_two_adjacent_windows_give_the_allan_variance(term, window):
    """IEEE 952: sigma_A^2(T) = E[(y_2 - y_1)^2] / 2 of two adjacent windows of length T."""
    cov = window_covariance(TERM_PARAMS[term], [5.0, 5.0 + window],
                            [5.0 + window, 5.0 + 2 * window])[term]
    allan = (cov[0, 0] + cov[1, 1] - 2 * cov[0, 1]) / 2
    assert allan == pytest.approx(float(term_avar(TERM_PARAMS[term], term, window)), rel=1e-6)


def test_six_static_poses_white_noise_sigma_by_hand():
    """Six faces up, white noise N only: A^T A = diag(6, 2 g^2, 2 g^2, 2 g^2), so sigma_bias =
    (N / sqrt T) / sqrt 6 and sigma_scale_factor = (N / sqrt T) / (sqrt 2 g)."""
    n, window = 50 * UG, 4.0
    model = SensorModel(NoiseParams(), NoiseParams(random_walk=n), "white")
    planner = _planner(model, "six_position", {"accel.bias": 1 * UG})
    variances, _ = planner.evaluate(1.0, 1, window)
    sigma_mean = n / math.sqrt(window)
    g = planner.lab.gravity
    assert math.sqrt(variances["accel.bias"][0]) == pytest.approx(sigma_mean / math.sqrt(6),
                                                                  rel=1e-9)
    assert math.sqrt(variances["accel.scale_factor"][0]) == pytest.approx(
        sigma_mean / (math.sqrt(2) * g), rel=1e-6)
    result = plan(planner)  # and the window that reaches 1 ug: T = N^2 / (6 (1 ug)^2)
    assert result.static_window_s == pytest.approx(n**2 / (6 * UG**2), rel=2e-3)
    assert result.static_window_s >= n**2 / (6 * UG**2)


def test_a_target_below_the_bias_instability_floor_is_unreachable():
    planner = _planner(_tactical(), "twelve_position", {"accel.bias": 5 * UG})
    result = plan(planner)
    (bias,) = [t for t in result.terms if t.term == "accel.bias"]
    assert not bias.reachable and bias.limiting == "bias_instability"
    assert bias.floor > 5 * UG
    assert bias.sigma == pytest.approx(FLOOR_MARGIN * bias.floor, rel=2e-2)
    assert result.static_window_s < 1e4  # planned at the floor, not forever


def _monte_carlo(result, model: SensorModel, planner: Planner, runs: int, rate_hz: float
                 ) -> dict[str, np.ndarray]:
    """The estimation stage of the twin, `runs` times: the imu_node noise of each seed over
    the whole timeline, each window's mean added to the pose's nominal mean, estimate_triad."""
    times = timeline(result.steps, planner.table, planner.hold_s)
    means = [nominal_mean(s, planner.lab, planner.mount) for s in result.steps]
    t = np.arange(int(math.ceil(times.total_s * rate_hz)) + 1) / rate_hz
    masks = [(t >= a) & (t <= b) for a, b in zip(times.starts, times.ends)]
    errors: dict[str, list] = {}
    for seed in range(runs):
        for index, (sensor, kind) in enumerate((("gyro", "rate"), ("accel", "static"))):
            noise = NoiseGenerator(getattr(model, sensor), rate_hz, [seed, index]).generate(
                len(t))
            poses = [i for i, s in enumerate(result.steps) if s.kind == kind]
            reference = np.array([means[i][index] for i in poses])
            measured = reference + np.array([noise[masks[i]].mean(0) for i in poses])
            fit = estimate_triad(measured, reference)
            off = ~np.eye(3, dtype=bool)
            for block, value in (("bias", fit.bias), ("scale_factor", fit.scale_factor),
                                 ("misalignment", fit.misalignment[off])):
                errors.setdefault(f"{sensor}.{block}", []).append(value)
    return {term: np.array(v) for term, v in errors.items()}


def test_monte_carlo_of_a_planned_schedule_matches_its_planned_sigma():
    """300 runs x 3 axes (6 components for the misalignment): the relative standard error of
    the scatter is 1 / sqrt(2 x 900) = 2.4 %, so +-25 % is 10 of them. The scatter is the RMS
    error about the truth (zero: only noise is added)."""
    model = _tactical()
    planner = _planner(model, "six_rate_six_position", {
        "gyro.bias": 2 * DEG_H, "gyro.scale_factor": 50 * PPM, "accel.bias": 30 * UG})
    result = plan(planner)
    assert result.table_time_s < 120 and result.static_window_s < 10
    errors = _monte_carlo(result, model, planner, runs=300, rate_hz=400.0)
    for term in result.terms:
        scatter = math.sqrt(float((errors[term.term] ** 2).mean()))
        assert scatter == pytest.approx(term.sigma, rel=0.25), term.term
        if term.target is not None:
            assert term.sigma <= term.target * (1 + 1e-9), term.term


def test_the_command_writes_a_schedule_the_calibration_node_runs(tmp_path, capsys):
    out = tmp_path / "plan.yaml"
    assert main(["plan", "--grade", "tactical", "--target", "gyro.bias=2deg/h",
                 "--target", "accel.bias = 30 ug", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "gyro.bias" in printed and "table time" in printed and "limiting" in printed
    steps = load_schedule(out)
    check_schedule(steps, calibration_params(), str(out))
    params = calibration_params(None, str(out))  # what the runner checks of schedule_file
    assert params["schedule_file"] == str(out)
    assert [s.kind for s in steps] == ["rate"] * 6 + ["static"] * 6


def test_an_allan_fit_is_a_sensor_model(tmp_path, capsys):
    n, taus = 1e-4, [0.1, 1.0, 10.0, 100.0]
    block = {"unit": "m/s^2", "taus_s": taus,
             "adev": {a: [n / math.sqrt(t) for t in taus] for a in "xyz"},
             "noise": {"noise_density": {a: {"value": n} for a in "xyz"},
                       "random_walk": {a: {"value": 0.0} for a in "xyz"}}}
    gyro = {**block, "unit": "deg/h", "adev": {a: [v / DEG_H for v in block["adev"][a]]
                                               for a in "xyz"}}
    path = tmp_path / "allan.json"
    path.write_text(json.dumps({"gyro": gyro, "accel": block}))
    assert main(["plan", "--allan", str(path), "--target", "accel.bias=10ug",
                 "--base", "six_position"]) == 0
    assert "accel.bias" in capsys.readouterr().out


@pytest.mark.parametrize("args, words", [
    (["--target", "gyro.bais=1deg/h"], ["gyro.bais", "gyro.bias"]),
    (["--target", "gyro.g_sensitivity=1deg/h/g"], ["gyro.g_sensitivity"]),
    (["--target", "accel.bias=0ug"], ["accel.bias=0ug", "> 0"]),
    (["--target", "accel.bias=-3ug"], ["accel.bias", ">= 0"]),
    (["--target", "gyro.bias=1deg/h", "--rate", "150", "--scenario", "SLOW"],
     ["150 deg/s", "100 deg/s", "max_rate_deg_s"]),
    (["--target", "gyro.bias=1deg/h", "--base", "six_position"], ["six_position", "rate pose"]),
])
def test_bad_input_is_one_line_naming_the_value_and_the_limit(args, words, tmp_path, capsys):
    slow = tmp_path / "slow.yaml"
    slow.write_text("imu_node:\n  ros__parameters:\n    grade: tactical\nturntable_node:\n"
                    "  ros__parameters:\n    max_rate_deg_s: [100.0, 100.0, 100.0]\n")
    args = [str(slow) if a == "SLOW" else a for a in args]
    if "--scenario" not in args:
        args = ["--grade", "tactical", *args]
    assert main(["plan", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("labtwin plan: ") and "\n" not in err
    for word in words:
        assert word in err
