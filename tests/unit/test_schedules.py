"""Schedules as data: the shipped YAML files are the built-ins bit for bit, the 12/24-position
sets recover injected accelerometer errors exactly from hand-computed gravity projections,
underdetermined schedules are refused from their design (the real rank boundary of the
six-rate schedule), bad schedule files give one line naming the problem, and the streaming
pose average is pose_mean bit for bit in bounded memory."""

from __future__ import annotations

import itertools
import math
import struct
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from calibration_node.plan import check_schedule, nominal_mean
from calibration_node.procedure import WindowMean, pose_mean
from calibration_node.schema import SCHEMA, validate_extra
from calibration_node.sequencer import Sequencer
from calibration_node.settle import SettleRule
from imu_node.error_model import apply_simplified
from labtwin.angles import wrap_angle
from labtwin.bag_types import typestore
from labtwin.cdr import parse_imu, parse_joint_states
from labtwin.estimation import UnderdeterminedError, design_matrix, estimate_triad
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.lab_motion import Lab, Mount
from labtwin.params import ParameterError, validate
from labtwin.schedule import (
    Defaults,
    ScheduleError,
    builtin,
    load_schedule,
    six_rate,
    twelve_rate,
)
from labtwin.topics import IMU_DATA, JOINT_STATES
from labtwin.units import EARTH_RATE

SCHEDULES = Path(__file__).resolve().parents[2] / "scenarios" / "schedules"
G = 9.80745
LATITUDE = math.radians(48.26675)
LAB = Lab(LATITUDE, G)
BIAS = np.array([1e-3, -2e-3, 3e-3])
SCALE = np.array([2e-4, -1e-4, 5e-5])
MIS = np.array([[0, -1e-4, 2e-4], [1e-4, 0, -3e-4], [-2e-4, 3e-4, 0]])
S2 = math.sqrt(0.5)


def params(**given) -> dict:
    return validate("calibration_node", SCHEMA, given)


@pytest.mark.parametrize("name", ["six_rate_six_position", "twelve_position",
                                  "twenty_four_position", "twelve_rate_g"])
def test_shipped_file_is_the_builtin_bit_for_bit(name):
    from_file = load_schedule(SCHEDULES / f"{name}.yaml")
    from_code = builtin(name, math.radians(40.0), 10, 10.0)
    assert from_file == from_code  # dataclass equality: every float compared exactly
    assert [s.window_s for s in from_file] == [s.window_s for s in from_code]


def test_defaults_fill_what_a_step_leaves_out(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("steps:\n  - {label: a, move: {outer: 0, inner: 0}, spin: {middle: 90}}\n"
                    "  - {label: b, move: {outer: 0, middle: 0, inner: 0},\n"
                    "     settle: {hold_s: 2.0, position_tol_deg: 0.01}}\n")
    rate, static = load_schedule(path, Defaults(turns=3, static_window_s=7.5))
    assert rate.turns == 3 and rate.window_s == pytest.approx(12.0)  # 3 turns at 90 deg/s
    assert static.window_s == 7.5 and static.settle.hold_s == 2.0
    assert static.settle.position_tol == math.radians(0.01) and static.settle.rate_tol is None
    rule = SettleRule.from_params(params()).for_step(static)
    assert rule.hold_s == 2.0 and rule.rate_tol == math.radians(1e-3)


# --- hand-computed gravity projections (u = up direction in the UUT frame) ---------------
EDGE_UP = [(S2, S2, 0), (-S2, S2, 0), (S2, -S2, 0), (-S2, -S2, 0), (S2, 0, S2), (S2, 0, -S2),
           (-S2, 0, S2), (-S2, 0, -S2), (0, S2, S2), (0, S2, -S2), (0, -S2, S2), (0, -S2, -S2)]
FACE_UP = [(0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]


@pytest.mark.parametrize("name, up", [("twelve_position", EDGE_UP),
                                      ("twenty_four_position", FACE_UP * 4)])
def test_static_sets_point_where_claimed_and_recover_errors_exactly(name, up):
    steps = builtin(name, 1.0, 1, 1.0)
    force = G * np.array(up, dtype=float)  # by hand: gravity projected on the UUT axes
    assert len(steps) == len(up)
    for step, want in zip(steps, force):  # the table really puts the UUT there (eq (4))
        np.testing.assert_allclose(nominal_mean(step, LAB, Mount())[1], want, atol=1e-12)
    design = design_matrix(force)
    np.testing.assert_allclose(design.T @ design, np.diag([len(up)] + [len(up) / 3 * G**2] * 3),
                               atol=1e-9)  # 12: diag(12, 4g^2, ...); 24: diag(24, 8g^2, ...)
    est = estimate_triad(apply_simplified(force, BIAS, SCALE, MIS), force)  # eq (8)
    np.testing.assert_allclose(est.bias, BIAS, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(est.scale_factor, SCALE, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(est.misalignment, MIS, rtol=1e-9, atol=1e-15)
    assert np.abs(est.residual_rms()).max() < 1e-14


def test_twelve_rate_separates_the_g_sensitivity():
    rate = math.radians(40.0)
    vertical = EARTH_RATE * math.sin(LATITUDE)  # the Earth rate's part along the up axis
    omega, force = [], []
    for up in FACE_UP:  # by hand: spin about the vertical with that UUT axis up
        for sign in (1, -1):
            omega.append((sign * rate + vertical) * np.array(up, dtype=float))
            force.append(G * np.array(up, dtype=float))
    omega, force = np.array(omega), np.array(force)
    for step, w, f in zip(twelve_rate(rate, 1), omega, force):
        got = nominal_mean(step, LAB, Mount())
        np.testing.assert_allclose(got[0], w, atol=1e-15)
        np.testing.assert_allclose(got[1], f, atol=1e-12)
    g_sens = np.array([[3e-5, -1e-5, 2e-5], [0, 4e-5, -2e-5], [1e-5, 1e-5, -5e-5]])
    measured = apply_simplified(omega, BIAS * 1e-2, SCALE, MIS) + force @ g_sens.T
    est = estimate_triad(measured, omega, "gyro", force)
    np.testing.assert_allclose(est.g_sensitivity, g_sens, rtol=1e-7, atol=1e-13)
    np.testing.assert_allclose(est.bias, BIAS * 1e-2, rtol=1e-7, atol=1e-13)
    np.testing.assert_allclose(est.scale_factor, SCALE, rtol=1e-7, atol=1e-12)


# --- underdetermination: the design's real rank ---------------------------------------
def rate_means(steps):
    return np.array([nominal_mean(s, LAB, Mount()) for s in steps])


def test_six_rate_rank_boundary_over_every_subset():
    """Per output axis the unknowns [bias, scale, 2 misalignments] meet the regressors
    [1, w_x, w_y, w_z]: rank 4 iff the poses' rates are not coplanar, i.e. at least four
    poses that cover all three axes. Dropping ONE pose (any) keeps rank 4; dropping both
    poses of an axis leaves rank 3."""
    steps = six_rate(math.radians(40.0), 1)
    omega = rate_means(steps)[:, 0]
    for size in range(1, 7):
        for subset in itertools.combinations(range(6), size):
            axes = {i // 2 for i in subset}
            determined = size >= 4 and axes == {0, 1, 2}
            try:
                estimate_triad(omega[list(subset)], omega[list(subset)], "gyro")
                assert determined, subset
            except UnderdeterminedError:
                assert not determined, subset


def test_dropping_one_pose_is_accepted_and_both_z_poses_refused_before_start():
    p = params()
    steps = six_rate(math.radians(40.0), 10)
    check_schedule(steps[:5], p, "schedule")  # five of six poses: rank 4, accepted
    with pytest.raises(ScheduleError, match=r"schedule is refused before it starts: gyro: 4 "
                       r"poses give the design rank 3 < 4: cannot separate reference z "
                       r"\(scale_factor z, misalignment column z\) \(never excited\)"):
        check_schedule(steps[:4], p, "schedule")


def test_schedule_file_without_z_poses_is_refused_at_parameter_validation(tmp_path):
    path = tmp_path / "no_z.yaml"
    text = (SCHEDULES / "six_rate_six_position.yaml").read_text()
    keep = [block for block in text.split("  - label: ") if "rate\"" not in block
            or "z rate" not in block]
    path.write_text("  - label: ".join(keep))
    values = params(schedule_file=str(path))
    with pytest.raises(ParameterError, match=r"no_z.yaml is refused before it starts: gyro: "
                       r"4 poses give the design rank 3 < 4: cannot separate reference z"):
        validate_extra(values)


def test_g_sensitivity_needs_a_schedule_that_excites_it():
    with pytest.raises(ScheduleError, match=r"gyro: 6 poses give the design rank 6 < 7: "
                       r"cannot separate .*specific force x \(g_sensitivity column x\) "
                       r"\(never excited\)"):
        validate_extra(params(estimate_g_sensitivity=True))
    validate_extra(params(estimate_g_sensitivity=True, schedule="twelve_rate_g"))
    with pytest.raises(ScheduleError, match="no rate pose"):
        validate_extra(params(estimate_g_sensitivity=True, schedule="six_position"))


# --- bad schedule files: one line naming step, key, value, expectation -----------------
GOOD = "{label: p, move: {outer: 0, middle: 0, inner: 0}}"
BAD_FILES = {
    "not yaml": ("steps: [", "is not valid YAML"),
    "no steps": ("poses: []", "unknown key 'poses': expected 'steps'"),
    "empty": ("steps: []", "steps = []: expected a non-empty list of steps"),
    "not a mapping": ("steps: [3]", "step 1: step = 3: expected a mapping with keys"),
    "unknown key": ("steps: [{label: p, mvoe: {outer: 0}}]",
                    "step 1 ('p'): mvoe = {'outer': 0}: expected one of the keys label, move, "
                    "spin, settle, average (did you mean 'move'?)"),
    "axis name": ("steps: [{label: p, move: {outr: 0, middle: 0, inner: 0}}]",
                  "step 1 ('p'): move.outr = 0: expected an axis name, one of outer, middle, "
                  "inner (did you mean 'outer'?)"),
    "not a number": ("steps: [{label: p, move: {outer: ten, middle: 0, inner: 0}}]",
                     "move.outer = 'ten': expected a finite number in [-360, 360] deg"),
    "nan": ("steps: [{label: p, move: {outer: .nan, middle: 0, inner: 0}}]",
            "move.outer = nan: expected a finite number in [-360, 360] deg"),
    "too fast": ("steps: [{label: p, move: {outer: 0, inner: 0}, spin: {middle: 5000}}]",
                 "spin.middle = 5000: expected a number in [-1000, 1000] deg/s"),
    "two spins": ("steps: [{label: p, move: {outer: 0}, spin: {middle: 40, inner: 40}}]",
                  "spin = {'middle': 40, 'inner': 40}: expected at most one spinning axis"),
    "axis left out": ("steps: [{label: p, move: {outer: 0, middle: 0}}]",
                      "move = {'outer': 0, 'middle': 0}: expected a position (deg) for "
                      "'inner' (or spin it)"),
    "turns static": ("steps: [{label: p, move: {outer: 0, middle: 0, inner: 0}, "
                     "average: {turns: 3}}]", "average.turns = 3: expected only "
                     "average.seconds (a static pose averages a duration)"),
    "fraction of a turn": ("steps: [{label: p, move: {outer: 0, inner: 0}, spin: {middle: 40},"
                           " average: {turns: 2.5}}]", "average.turns = 2.5: expected a whole "
                           "number of turns in [1, 100000] (a rate pose averages whole turns"),
    "seconds on a rate pose": ("steps: [{label: p, move: {outer: 0, inner: 0}, "
                               "spin: {middle: 40}, average: {seconds: 9}}]",
                               "average.seconds = 9: expected only average.turns"),
    "negative window": ("steps: [{label: p, move: {outer: 0, middle: 0, inner: 0}, "
                        "average: {seconds: -1}}]",
                        "average.seconds = -1: expected a number in [0.001, 100000] s"),
    "settle key": ("steps: [{label: p, move: {outer: 0, middle: 0, inner: 0}, "
                   "settle: {hold: 1}}]", "settle.hold = 1: expected one of the keys "
                   "position_tol_deg, rate_tol_deg_s, hold_s, timeout_s (did you mean"),
    "duplicate label": (f"steps: [{GOOD}, {GOOD}]",
                        "step 2: label 'p' is used by step 1 too: expected unique labels"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_schedule_file_gives_one_line_naming_the_problem(tmp_path, case):
    text, expected = BAD_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScheduleError) as info:
        load_schedule(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"schedule file {path}")
    assert expected in message, message


def test_missing_schedule_file_is_named(tmp_path):
    with pytest.raises(ParameterError, match=r"schedule file .*nope.yaml does not exist: "
                       r"expected a YAML file with a 'steps' list"):
        validate_extra(params(schedule_file=str(tmp_path / "nope.yaml")))


# --- the streaming pose average --------------------------------------------------------
def _header(stamp_ns: int):
    t = typestore().types
    sec, nsec = divmod(int(stamp_ns), 10**9)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec,
                                                                           nanosec=nsec),
                                    frame_id="uut")


def imu_raw(stamp_ns: int, omega, force) -> bytes:
    t = typestore().types
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t["sensor_msgs/msg/Imu"](
        header=_header(stamp_ns), orientation=t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
        angular_velocity=vec(x=omega[0], y=omega[1], z=omega[2]),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=force[0], y=force[1], z=force[2]),
        linear_acceleration_covariance=np.zeros(9))
    return bytes(typestore().serialize_cdr(msg, "sensor_msgs/msg/Imu"))


def joints_raw(stamp_ns: int, position, velocity) -> bytes:
    msg = typestore().types["sensor_msgs/msg/JointState"](
        header=_header(stamp_ns), name=list(JOINT_NAMES),
        position=np.asarray(wrap_angle(np.asarray(position)), dtype=float),
        velocity=np.asarray(velocity, dtype=float), effort=np.zeros(0))
    return bytes(typestore().serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def _spinning_window(n: int, shift_ns: int, imu_jitter_ns: int = 0):
    """A spinning middle axis with ripple (positions wrap at +/- pi), joints shifted by
    shift_ns from the IMU; the IMU stamps jittered (seeded)."""
    rng = np.random.default_rng(n)
    imu, js = [], []
    for k in range(n):
        stamp = 3_000_000_000 + k * 2_500_000
        velocity = [0.0, 7.0 + 0.01 * math.sin(0.3 * k), 0.0]
        position = [0.1, 1.0 + 7.0 * k / 400.0 + 1e-4 * math.cos(k), 0.2]
        jitter = int(rng.integers(-imu_jitter_ns, imu_jitter_ns + 1)) if imu_jitter_ns else 0
        imu.append(imu_raw(stamp + jitter, rng.normal(size=3), rng.normal(size=3)))
        js.append(joints_raw(stamp + shift_ns, position, velocity))
    return imu, js


def _streamed(step, start, end, imu, js, mount, block, rng):
    mean = WindowMean(step, start, LAB, mount, block)
    mean.set_end(end)
    i = j = 0
    while i < len(imu) or j < len(js):  # interleaved as the two streams arrive
        if j >= len(js) or (i < len(imu) and rng.random() < 0.5):
            mean.add_imu(*parse_imu(imu[i:i + 3]))
            i += 3
        else:
            mean.add_joints(*parse_joint_states(js[j:j + 2], JOINT_NAMES))
            j += 2
    return mean.result()


@pytest.mark.parametrize("n, shift_ns, jitter_ns", [(5, 0, 0), (1001, 0, 0),
                                                    (1001, 700_000, 0), (1001, -700_000, 0),
                                                    (1001, 0, 400_000)])
def test_streaming_mean_is_pose_mean_and_independent_of_the_arrival_order(n, shift_ns,
                                                                          jitter_ns):
    mount = Mount(np.eye(3), np.array([0.05, -0.02, 0.01]))  # the lever arm uses d/dt omega
    step = six_rate(7.0, 1)[0]
    imu, js = _spinning_window(n, shift_ns, jitter_ns)
    start, end = 3_000_000_000 + 1_000_000, 3_000_000_000 + (n - 2) * 2_500_000 + 300_000
    imu_t = parse_imu(imu)
    lo = max(0, int(np.searchsorted(imu_t[0], start, side="right")) - 1)
    hi = int(np.searchsorted(imu_t[0], end, side="left")) + 1
    want = pose_mean(step, tuple(a[lo:hi] for a in imu_t), parse_joint_states(js, JOINT_NAMES),
                     LAB, mount, start, end)
    for block in (1, 7, 64, 4096):
        got = [_streamed(step, start, end, imu[lo:hi], js, mount, block,
                         np.random.default_rng(seed)) for seed in (1, 2)]
        for name in ("measured_rate", "measured_force", "reference_rate", "reference_force"):
            first, second = getattr(got[0], name), getattr(got[1], name)
            assert first.tolist() == second.tolist(), (block, name)  # any interleaving
            np.testing.assert_allclose(first, getattr(want, name), rtol=1e-12, atol=1e-15)
        assert (got[0].samples, got[0].start_ns) == (want.samples, want.start_ns)
        assert got[0].duration_s == pytest.approx((end - start) * 1e-9, abs=1e-15)


def test_the_time_weighted_mean_against_closed_forms():
    """The trapezoid rule over [lo, hi] with cut intervals: exact for a linear signal on
    any stamps (mean = its value at the middle), and the mean of a whole sine period on
    jittered stamps ~0 (a plain sample mean of unevenly spaced samples is not)."""
    from calibration_node.procedure import time_mean

    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 10.0, 500))
    f = np.stack([2.0 * t + 1.0, -t], -1)
    lo, hi = 1.234, 8.765
    np.testing.assert_allclose(time_mean(t, f, lo, hi), [lo + hi + 1.0, -(lo + hi) / 2],
                               rtol=1e-13)
    t = np.arange(0.0, 1.0 + 1e-9, 1e-3) + rng.uniform(-3e-4, 3e-4, 1001)
    sine = np.sin(2 * np.pi * t)[:, None]
    assert abs(time_mean(t, sine, 0.0, 1.0)[0]) < 2e-6
    inside = (t >= 0.0) & (t <= 1.0)
    assert abs(sine[inside].mean()) > 10 * abs(time_mean(t, sine, 0.0, 1.0)[0])


def _template_raws():
    """Serialized samples of a still table at the '+z up' pose, stamp patched per sample
    (the header stamp is bytes 4..12 of the CDR)."""
    imu = imu_raw(0, [0.0, 0.0, 0.0], [0.0, 0.0, G])
    js = joints_raw(0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def at(raw: bytes, k: int) -> bytes:
        sec, nsec = divmod(k * 2_500_000, 10**9)
        return raw[:4] + struct.pack("<iI", sec, nsec) + raw[12:]

    return imu, js, at


def _static_run_peak(samples: int) -> tuple[int, list]:
    imu, js, at = _template_raws()
    step = builtin("six_position", 1.0, 1, samples / 400.0)[0]
    rule = SettleRule(1e-5, 1e-5, 3 / 400, 1e6)
    seq = Sequencer([step], rule, LAB, Mount())
    seq.command_effective(None)
    tracemalloc.start()
    for k in range(samples + 10):
        seq.add(JOINT_STATES, k * 2_500_000, at(js, k))
        seq.add(IMU_DATA, k * 2_500_000, at(imu, k))
        if k % 1000 == 999:
            seq.advance()
    seq.advance()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak, seq.poses


def test_a_long_static_window_is_averaged_in_bounded_memory():
    """A 2-hour static pose at 400 Hz is 2.88 M samples per stream: memory must not grow
    with the window. 8 k vs 32 k samples: the same peak (the old sequencer buffered
    every raw message of the window: ~25 MB for 32 k)."""
    short, _ = _static_run_peak(8_000)
    long, poses = _static_run_peak(32_000)
    assert poses[0].samples == 32_001  # the window's 32 000 intervals
    np.testing.assert_allclose(poses[0].measured_force, [0.0, 0.0, G], rtol=1e-11)
    assert long < 8e6 and long < 1.3 * short + 1e6, (short, long)


def test_results_carry_g_sensitivity_and_residual_rms_per_pose():
    from calibration_node.procedure import PoseMean, estimate
    from labtwin.results_schema import calibration

    steps = twelve_rate(math.radians(40.0), 1)
    g_sens = np.diag([1e-5, -2e-5, 3e-5])
    poses = []
    for k, step in enumerate(steps):
        omega, force = nominal_mean(step, LAB, Mount())
        noise = 1e-9 * (-1) ** k  # a residual the fit cannot absorb
        poses.append(PoseMean(step.label, "rate", 10, k, omega + g_sens @ force + noise,
                              force, omega, force))
    doc = calibration(estimate(poses, g_sensitivity=True), poses)
    np.testing.assert_allclose(doc["gyro"]["g_sensitivity"], g_sens, atol=1e-9)
    assert np.array(doc["sigma"]["gyro"]["g_sensitivity"]).shape == (3, 3)
    rms = [p["residual_rms"] for p in doc["poses"]]
    assert len(rms) == 12 and all(0.0 < r < 2e-9 for r in rms)
    assert "g_sensitivity" not in calibration(estimate(poses), poses)["gyro"]


def _rate_window_end(step, stamps: np.ndarray, js: list[bytes], chunks: list[int]) -> float:
    """The end a PoseWindow finds for `step` from joint states fed in `chunks`."""
    from calibration_node.pose_window import JointHistory, PoseWindow
    from calibration_node.stream_buffer import StreamBuffer
    from labtwin.streams import StreamStats

    history = JointHistory()
    history.keep(*parse_joint_states(js[:1], JOINT_NAMES))
    window = PoseWindow.open(step, int(stamps[0]), LAB, Mount(), history)
    buffer = StreamBuffer(StreamStats("js", period_s=0.0025))
    k = 1
    for chunk in chunks:
        buffer.add_many(stamps[k:k + chunk], js[k:k + chunk])
        buffer.accept()
        k += chunk
        while window.end_ns is None and window.feed_joints(buffer, None, history):
            pass
    assert window.end_ns is not None
    return window.end_ns


def test_a_rate_windows_end_does_not_depend_on_how_the_joint_states_arrive():
    """ideal.yaml's rate pose (ten turns at 40 deg/s) from the same joint states fed in the
    parser's chunks and in chunks of 1 to 600: both give the end the definition gives, the
    angle covered summed sample by sample and interpolated at ten turns, bit for bit. It
    once summed each chunk on its own and then added the running angle, which rounds
    differently: for this start angle and these chunks (found by search) the end moved by
    one ulp, and two runs of ideal.yaml differed at 1e-16 that way."""
    from turntable_node.node import joint_state_serializer

    step = six_rate(math.radians(40.0), 10)[0]
    rng = np.random.default_rng(32)
    start_angle = rng.uniform(-3.0, 3.0)
    n = 36_100
    axis = np.eye(3)[JOINT_NAMES.index(step.spin_axis)]
    angle = wrap_angle(start_angle + step.spin_rate * np.arange(n) / 400.0)
    stamps = 3_000_000_000 + 2_500_000 * np.arange(n)
    js = joint_state_serializer().build(stamps, {"position": angle[:, None] * axis,
                                                 "velocity": np.tile(step.spin_rate * axis,
                                                                     (n, 1))})
    steps = np.mod(np.diff(angle) + np.pi, 2 * np.pi) - np.pi  # the short way round
    covered = np.cumsum(steps)  # sample by sample, in order
    k = int(np.flatnonzero(np.abs(covered) >= 2 * np.pi * step.turns)[0])
    fraction = (2 * np.pi * step.turns - abs(covered[k - 1])) / (abs(covered[k])
                                                                  - abs(covered[k - 1]))
    definition = stamps[k] + fraction * (stamps[k + 1] - stamps[k])
    assert definition == pytest.approx(stamps[0] + 90e9, abs=1.0)  # ten turns: 90 s
    chunks = [int(rng.integers(1, 600)) for _ in range(n // 2)]
    assert _rate_window_end(step, stamps, js, [n]) == definition
    assert _rate_window_end(step, stamps, js, chunks) == definition
