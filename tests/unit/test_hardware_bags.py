"""The hardware-bag emulator (tests/hardware_bags.py) against independent numbers: what a
test of the offline calibration on its bags relies on must hold of the bags themselves.
Read back with rosbags' own Reader and type store only; hand values from the WGS84 Earth
rate, the survey's latitude and gravity, and the commanded rates."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hardware_bags import (
    IMU_TOPIC,
    JOINT_TOPIC,
    BagRecord,
    Drop,
    HardwareConfig,
    SensorErrors,
    TableProfile,
    plan_motion,
    qos,
    write_hardware_bag,
)
from rosbags.interfaces import Connection, QosDurability, QosReliability
from rosbags.rosbag2 import Reader

from labtwin.bag_types import typestore
from labtwin.schedule import builtin, six_position

RATE = math.radians(90.0)  # rad/s, one turn = 4 s
STEPS = builtin("six_rate_six_position", RATE, 1, 1.0)
EARTH = 7.292115e-5  # rad/s, WGS84
LAT = math.radians(48.26675)  # calibration_node survey.latitude_deg
G = 9.80745  # calibration_node survey.gravity
ARCSEC = math.pi / 180 / 3600
GYRO = SensorErrors(bias=(2e-5, -1e-5, 3e-5), scale_factor=(150e-6, -80e-6, 40e-6),
                    misalignment=((0, 20 * ARCSEC, -15 * ARCSEC), (10 * ARCSEC, 0, 25 * ARCSEC),
                                  (-30 * ARCSEC, 5 * ARCSEC, 0)))
ACCEL = SensorErrors(bias=(2e-3, -3e-3, 1e-3), scale_factor=(300e-6, -150e-6, 90e-6),
                     misalignment=((0, -12 * ARCSEC, 18 * ARCSEC), (22 * ARCSEC, 0, -8 * ARCSEC),
                                   (6 * ARCSEC, -25 * ARCSEC, 0)))


class Stream:
    """One topic of a bag in file (log-time) order: log times, stamps (ns), messages, raws."""

    def __init__(self, rows: list) -> None:
        self.log = np.array([r[0] for r in rows], dtype=np.int64)
        self.stamp = np.array([r[1].header.stamp.sec * 10**9 + r[1].header.stamp.nanosec
                               for r in rows], dtype=np.int64)
        self.msgs = [r[1] for r in rows]
        self.raws = [r[2] for r in rows]

    def between(self, lo_ns: int, hi_ns: int) -> list:
        return [m for s, m in zip(self.stamp, self.msgs) if lo_ns <= s <= hi_ns]


def read(path: Path) -> tuple[dict[str, Stream], list[Connection]]:
    """Every message of the bag by topic, and its connections (rosbags' view)."""
    store = typestore()
    rows: dict[str, list] = {}
    with Reader(path) as reader:
        connections = list(reader.connections)
        for connection, log, raw in reader.messages():
            rows.setdefault(connection.topic, []).append(
                (log, store.deserialize_cdr(raw, connection.msgtype), bytes(raw)))
    return {topic: Stream(r) for topic, r in rows.items()}, connections


def vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


@pytest.fixture(scope="module")
def ideal(tmp_path_factory) -> tuple[BagRecord, dict[str, Stream], list[Connection]]:
    """An ideal IMU at 400 Hz on the host's grid, joints at 100 Hz, the default table."""
    rec = write_hardware_bag(tmp_path_factory.mktemp("ideal") / "bag", STEPS,
                             HardwareConfig(imu_rate_hz=400.0))
    return (rec, *read(rec.path))


DRIFT, OFFSET, PHASE = 50.0, 2e-3, 0.25


@pytest.fixture(scope="module")
def real(tmp_path_factory) -> tuple[BagRecord, dict[str, Stream], list[Connection]]:
    """Errors, a drifting IMU clock with an offset and a phase, joint jitter, faults and
    BEST_EFFORT for the IMU."""
    motion = plan_motion(STEPS)
    up = motion.hold("+z up")
    cfg = HardwareConfig(
        imu_rate_hz=200.0, imu_drift_ppm=DRIFT, imu_offset_s=OFFSET, imu_phase=PHASE,
        joint_jitter_s=50e-6, gyro=GYRO, accel=ACCEL,
        drops=(Drop(IMU_TOPIC, up.command_s + 0.2, up.command_s + 0.25),
               Drop(JOINT_TOPIC, up.command_s + 0.5)),
        duplicates=((IMU_TOPIC, 30.0), (JOINT_TOPIC, 31.0)),
        reorders=((IMU_TOPIC, 40.0), (IMU_TOPIC, 50.0), (JOINT_TOPIC, 41.0)),
        qos={IMU_TOPIC: qos("best_effort", depth=5), JOINT_TOPIC: qos()})
    rec = write_hardware_bag(tmp_path_factory.mktemp("real") / "bag", STEPS, cfg)
    return (rec, *read(rec.path))


# --- the table's trajectory ----------------------------------------------------------------
def test_the_table_ramps_at_its_limit_and_holds_long_enough():
    table = TableProfile()
    motion = plan_motion(STEPS, table)
    first, second = motion.holds[:2]
    assert first.arrive_s - first.command_s == pytest.approx(90 / 50)  # spin-up 0 -> 90 deg/s
    assert second.arrive_s - second.command_s == pytest.approx(180 / 50)  # +90 -> -90 deg/s
    for hold in motion.holds:
        assert hold.end_s - hold.arrive_s == pytest.approx(
            table.settle_hold_s + 1.3 * hold.window_s + 0.5)
        lo, hi = hold.window
        assert hold.arrive_s < lo < hi < hold.end_s
    t = np.arange(0.0, motion.duration_s, 1e-3)
    state = motion.state(t)
    limit = math.radians(50.0)
    assert np.abs(state.acceleration).max() == pytest.approx(limit)
    assert np.abs(np.diff(state.velocity, axis=0)).max() <= limit * 1e-3 * (1 + 1e-9)
    dv = np.diff(state.velocity, axis=0) / 1e-3  # acceleration is the rate's slope
    inside = np.abs(np.diff(state.acceleration, axis=0)).max(1) == 0
    np.testing.assert_allclose(dv[inside], state.acceleration[1:][inside], atol=1e-9)


def test_each_hold_is_the_commanded_pose_and_moves_take_the_short_way():
    motion = plan_motion(STEPS)
    for step, hold in zip(STEPS, motion.holds):
        t = np.linspace(hold.arrive_s, hold.end_s, 50)
        state = motion.state(t)
        for i, axis in enumerate(("outer", "middle", "inner")):
            if axis == step.spin_axis:
                np.testing.assert_allclose(state.velocity[:, i], step.spin_rate, rtol=1e-12)
            else:
                wrapped = (state.position[:, i] - step.positions[axis] + math.pi) % (
                    2 * math.pi) - math.pi
                np.testing.assert_allclose(wrapped, 0.0, atol=1e-12)
                np.testing.assert_allclose(state.velocity[:, i], 0.0, atol=1e-12)
    static = [h for h in motion.holds if h.kind == "static"]
    for before, after in zip(static, static[1:]):  # between rest poses: at most half a turn
        t = np.linspace(before.end_s, after.arrive_s, 400)
        travel = np.ptp(motion.state(t).position, axis=0)
        assert travel.max() <= math.pi + 1e-9


# --- counts, clocks, stamps ----------------------------------------------------------------
def test_counts_are_duration_times_rate(ideal, real):
    rec, streams, _ = ideal
    assert abs(len(streams[IMU_TOPIC].stamp) - rec.duration_s * 400.0) <= 1
    assert abs(len(streams[JOINT_TOPIC].stamp) - rec.duration_s * 100.0) <= 1
    assert rec.counts == {t: len(s.stamp) for t, s in streams.items()}
    rec, streams, _ = real  # minus the drops, plus the duplicates
    imu = len(streams[IMU_TOPIC].stamp) + len(rec.dropped[IMU_TOPIC]) - 1
    assert abs(imu - rec.duration_s * 200.0 * (1 + DRIFT * 1e-6)) <= 1
    js = len(streams[JOINT_TOPIC].stamp) + len(rec.dropped[JOINT_TOPIC]) - 1
    assert abs(js - rec.duration_s * 100.0) <= 1
    assert len(rec.dropped[IMU_TOPIC]) == 10 and len(rec.dropped[JOINT_TOPIC]) == 1


def test_ideal_stamps_sit_on_the_host_grid_and_log_time_is_receive_time(ideal):
    rec, streams, _ = ideal
    epoch = 1_700_000_000 * 10**9
    for topic, rate in ((IMU_TOPIC, 400), (JOINT_TOPIC, 100)):
        s = streams[topic]
        assert s.stamp[0] == epoch and set(np.diff(s.stamp).tolist()) == {10**9 // rate}
        latency = s.log - s.stamp  # a real recorder logs when it received the message
        assert 0.3e6 <= latency.min() and latency.max() <= 2.0e6 and latency.std() > 0.3e6
        assert np.all(np.diff(s.log) > 0)
    assert len(set(streams[IMU_TOPIC].stamp) & set(streams[JOINT_TOPIC].stamp)) == len(
        streams[JOINT_TOPIC].stamp)  # every joint sample has an IMU sample at its stamp


def test_the_imu_clock_drifts_off_the_host_with_its_phase(real):
    rec, streams, _ = real
    s = streams[IMU_TOPIC]
    order = np.argsort(s.stamp, kind="stable")
    stamps = np.unique(s.stamp)
    period = 10**9 // 200
    assert set(np.diff(stamps).tolist()) - {period} == {11 * period}  # the 50 ms drop
    epoch = 1_700_000_000 * 10**9
    assert set(((stamps - epoch) % period).tolist()) == {round(PHASE * period)}
    # the device clock against the host's receive times: slope = drift, intercept = offset
    t = (s.log[order] - epoch) * 1e-9
    ahead = (s.stamp[order] - s.log[order]) * 1e-9  # device time minus receive time
    slope, intercept = np.polyfit(t, ahead, 1)
    assert slope == pytest.approx(DRIFT * 1e-6, abs=1e-6)
    mean_latency = 1.15e-3  # uniform in [0.3, 2] ms
    assert intercept == pytest.approx(OFFSET - mean_latency, abs=5e-5)


def test_joint_stamps_jitter_by_the_configured_sigma(real):
    rec, streams, _ = real
    s = streams[JOINT_TOPIC]
    t = (np.unique(s.stamp) - 1_700_000_000 * 10**9) * 1e-9
    residual = t - np.round(t * 100.0) / 100.0
    assert residual.std() == pytest.approx(50e-6, rel=0.05)
    assert abs(residual.mean()) < 5e-6


def test_imu_jitter_and_white_noise_have_the_configured_sigma(tmp_path):
    cfg = HardwareConfig(imu_jitter_s=30e-6, gyro=SensorErrors(noise_std=1e-4),
                         accel=SensorErrors(noise_std=2e-3), seed=7)
    rec = write_hardware_bag(tmp_path / "bag", six_position(2.0), cfg)
    streams, _ = read(rec.path)
    s = streams[IMU_TOPIC]
    t = (s.stamp - 1_700_000_000 * 10**9) * 1e-9
    assert (t - np.round(t * 200.0) / 200.0).std() == pytest.approx(30e-6, rel=0.05)
    hold = rec.motion.hold("+z up")
    lo, hi = (rec.config.imu_stamp_ns(x) for x in (hold.arrive_s, hold.end_s))
    msgs = s.between(int(lo) + 10**8, int(hi) - 10**8)
    rate = np.array([vec(m.angular_velocity) for m in msgs])
    force = np.array([vec(m.linear_acceleration) for m in msgs])
    assert len(msgs) > 300
    np.testing.assert_allclose(rate.std(0), 1e-4, rtol=0.1)
    np.testing.assert_allclose(force.std(0), 2e-3, rtol=0.1)
    np.testing.assert_allclose(force.mean(0), [0, 0, G], atol=4 * 2e-3 / math.sqrt(len(msgs)))
    assert msgs[0].angular_velocity_covariance[0] == pytest.approx(1e-8)
    again = write_hardware_bag(tmp_path / "again", six_position(2.0), cfg)
    assert read(again.path)[0][IMU_TOPIC].raws == s.raws  # seeded: the same bag


# --- values ------------------------------------------------------------------------------
def hold_samples(rec: BagRecord, s: Stream, label: str) -> list:
    hold = rec.motion.hold(label)
    lo, hi = (int(rec.config.imu_stamp_ns(x)) for x in (hold.arrive_s, hold.end_s))
    return s.between(lo + 10**7, hi - 10**7)


def test_static_pose_output_is_eq_7_8_of_gravity_and_earth_rate(ideal, real):
    earth_up = np.array([0.0, EARTH * math.cos(LAT), EARTH * math.sin(LAT)])  # +z up: b = ENU
    for (rec, streams, _), gyro, accel in ((ideal, SensorErrors(), SensorErrors()),
                                           (real, GYRO, ACCEL)):
        msgs = hold_samples(rec, streams[IMU_TOPIC], "+z up")
        assert len(msgs) > 200
        b_g, b_a = np.array(gyro.bias), np.array(accel.bias)
        k_g = np.eye(3) + np.diag(gyro.scale_factor) + np.array(gyro.misalignment)
        k_a = np.eye(3) + np.diag(accel.scale_factor) + np.array(accel.misalignment)
        for m in msgs:
            np.testing.assert_allclose(vec(m.angular_velocity), b_g + k_g @ earth_up,
                                       rtol=1e-9, atol=1e-15)
            np.testing.assert_allclose(vec(m.linear_acceleration), b_a + k_a @ [0, 0, G],
                                       rtol=1e-12, atol=1e-13)
        for m in hold_samples(rec, streams[IMU_TOPIC], "+x up"):
            np.testing.assert_allclose(vec(m.linear_acceleration), b_a + k_a @ [G, 0, 0],
                                       rtol=1e-12, atol=1e-12)


def test_spinning_pose_rate_is_the_commanded_rate(ideal):
    rec, streams, _ = ideal
    for label, axis, sign in (("+x rate", 0, 1), ("-x rate", 0, -1)):
        rate = np.array([vec(m.angular_velocity)
                         for m in hold_samples(rec, streams[IMU_TOPIC], label)])
        # x is horizontal (East) while the middle axis spins: no Earth rate along it
        np.testing.assert_allclose(rate[:, axis], sign * RATE, rtol=1e-12)
        np.testing.assert_allclose(np.hypot(rate[:, 1], rate[:, 2]), EARTH, rtol=1e-9)
    rate = np.array([vec(m.angular_velocity)
                     for m in hold_samples(rec, streams[IMU_TOPIC], "+z rate")])
    np.testing.assert_allclose(rate[:, 2], RATE + EARTH * math.sin(LAT), rtol=1e-12)
    np.testing.assert_allclose(np.hypot(rate[:, 0], rate[:, 1]), EARTH * math.cos(LAT),
                               rtol=1e-9)
    hold = rec.motion.hold("+z rate")
    joints = streams[JOINT_TOPIC]
    msgs = joints.between(int(rec.config.imu_stamp_ns(hold.arrive_s)) + 10**7,
                          int(rec.config.imu_stamp_ns(hold.end_s)) - 10**7)
    inner = np.unwrap([m.position[2] for m in msgs])
    np.testing.assert_allclose(np.diff(inner) * 100.0, RATE, rtol=1e-9)
    np.testing.assert_allclose([m.velocity[2] for m in msgs], RATE, rtol=1e-12)


def test_messages_look_like_the_drivers(ideal):
    _, streams, _ = ideal
    imu, js = streams[IMU_TOPIC].msgs[0], streams[JOINT_TOPIC].msgs
    assert imu.header.frame_id == "uut" and imu.orientation_covariance[0] == -1.0
    assert all(list(m.name) == ["outer", "middle", "inner"] and len(m.effort) == 0 for m in js)
    position = np.array([m.position for m in js])
    assert position.min() >= -math.pi and position.max() < math.pi
    assert position.max() > 3.1 and position.min() < -3.1  # wrapped while spinning


# --- faults and metadata -----------------------------------------------------------------
def test_drops_duplicates_and_reorders_are_where_asked(real):
    rec, streams, _ = real
    cfg = rec.config
    s = streams[IMU_TOPIC]
    lo, hi = (int(cfg.imu_stamp_ns(cfg.drops[0].start_s)), int(cfg.imu_stamp_ns(
        cfg.drops[0].end_s)))
    assert not np.any((s.stamp > lo) & (s.stamp < hi - 5 * 10**6))
    for topic, stream in streams.items():
        repeated = len(stream.raws) - len(set(stream.raws))
        assert repeated == len(rec.duplicated[topic]) == 1
        backwards = int(np.sum(np.diff(stream.stamp) < 0))  # file order is log-time order
        assert backwards == len(rec.reordered[topic]) == {IMU_TOPIC: 2, JOINT_TOPIC: 1}[topic]
        assert np.all(np.diff(stream.log) >= 0)
    joint_times = np.round((np.unique(streams[JOINT_TOPIC].stamp) - cfg.epoch_ns) * 1e-7)
    missing = sorted(set(range(int(joint_times.max()) + 1)) - set(joint_times.astype(int)))
    assert missing == [round(rec.dropped[JOINT_TOPIC][0] * 100)]


def test_metadata_offers_the_given_qos(real, ideal):
    rec, _, connections = real
    offered = {c.topic: c.ext.offered_qos_profiles for c in connections}
    assert offered[IMU_TOPIC][0].reliability == QosReliability.BEST_EFFORT
    assert offered[IMU_TOPIC][0].depth == 5
    assert offered[JOINT_TOPIC][0].reliability == QosReliability.RELIABLE
    assert {q[0].durability for q in offered.values()} == {QosDurability.VOLATILE}
    assert {c.topic: c.msgtype for c in connections} == {
        IMU_TOPIC: "sensor_msgs/msg/Imu", JOINT_TOPIC: "sensor_msgs/msg/JointState"}
    assert {c.topic: c.msgcount for c in connections} == rec.counts
    text = (rec.path / "metadata.yaml").read_text()
    assert "reliability: best_effort" in text and "reliability: reliable" in text
    assert "storage_identifier: mcap" in text and text.count("durability: volatile") == 2
    _, _, connections = ideal
    assert {c.ext.offered_qos_profiles[0].reliability for c in connections} == {
        QosReliability.RELIABLE}
