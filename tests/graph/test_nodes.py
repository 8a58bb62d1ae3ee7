"""Launch-free node tests: each node in-process on its own Context and executor, driven by
real messages and real service calls (no mocks of rclpy, DDS or messages)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from sensor_msgs.msg import Imu, JointState

import slowness
from calibration_node.node import CalibrationNode
from harness import (
    FAST_TABLE,
    IMU_ERRORS,
    RATE,
    assert_recovers_truth,
    collect,
    overrides,
    table_client,
    zero_batch,
)
from imu_node.node import ImuNode
from lab_env_node.node import LabEnvNode
from lab_interfaces.msg import FlowCredit, ImuErrors, SampleBatch
from lab_interfaces.srv import MoveAxes, SpinAxis
from lab_recorder.node import RecorderNode
from labtwin import ros_common as rc
from labtwin.bag_source import open_bag
from labtwin.cdr import header_stamp_ns
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.params import ParameterError
from labtwin.sampling import sample_index, sample_stamp_ns
from labtwin.topics import (
    FLOW_CREDIT,
    FOUNDATION_STATE,
    GROUND_MOTION,
    IMU_DATA,
    IMU_INJECTED_ERRORS,
    JOINT_STATES,
    RECORDED_TOPICS,
    TRUE_JOINT_STATES,
    TRUE_UUT_MOTION,
)
from turntable_node.node import TurntableNode

TINY = {"rate_deg_s": 360.0, "rate_turns": 1, "static_window_s": 0.25, "settle_hold_s": 0.1,
        "credit_window_s": 0.25}
FAST = {**TINY, "rate_deg_s": 720.0}  # one turn = 0.5 s: 200 intervals, 201 samples


def test_turntable_services_drive_the_gimbals_and_refusals_change_nothing(ros):
    ros.add(TurntableNode(context=ros.context, **overrides({"use_sim_time": True})))
    probe = ros.node("probe")
    joints = collect(ros.nodes[-1], JOINT_STATES, JointState)
    feed = probe.create_publisher(SampleBatch, FOUNDATION_STATE, rc.stream_qos(200))
    table = table_client(probe)
    rate = math.radians(40.0)
    assert table.spin("inner", rate).success
    for first in range(0, 400, 40):  # 1 s of sim time
        feed.publish(zero_batch(first, 40))
    assert ros.spin_until(lambda: len(joints) == 400)
    # ramp 0.08 s at the 500 deg/s^2 default, then 40 deg/s: position = 0.5 a T^2 + w (t - T)
    last = joints[-1]
    t = 399 / RATE
    assert last.velocity[2] == pytest.approx(rate, abs=1e-12)
    assert last.position[2] == pytest.approx(math.radians(0.5 * 500 * 0.08**2 + 40 * (t - 0.08)))
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == (0, 997_500_000)
    refusals = [
        ("spin", SpinAxis.Request(axis="inner", rate=math.radians(2000.0)), "rate limit"),
        ("spin", SpinAxis.Request(axis="roll", rate=0.1), "unknown axis 'roll'"),
        ("spin", SpinAxis.Request(axis="outer", rate=math.nan), "rate limit"),
        ("move", MoveAxes.Request(axes=["middle"], positions=[math.inf]), "finite angle"),
        ("move", MoveAxes.Request(axes=["middle", "inner"], positions=[0.0]), "2 axes but 1"),
    ]
    for name, request, reason in refusals:
        response = table.call(name, request, check=False)
        assert not response.success and reason in response.reason
    for first in range(400, 800, 40):
        feed.publish(zero_batch(first, 40))
    assert ros.spin_until(lambda: len(joints) == 800)
    assert all(j.velocity[2] == pytest.approx(rate, abs=1e-12) for j in joints[400:])
    state = table.status()
    assert list(state.modes) == ["position", "position", "rate"] and state.all_settled


def test_imu_applies_eq7_and_publishes_its_errors(ros):
    ros.add(ImuNode(context=ros.context, **overrides(IMU_ERRORS)))
    probe = ros.node("probe")
    imu = collect(ros.nodes[-1], IMU_DATA, Imu)
    truth = []
    probe.create_subscription(ImuErrors, IMU_INJECTED_ERRORS, truth.append, rc.latched_qos())
    feed = probe.create_publisher(SampleBatch, TRUE_UUT_MOTION, rc.stream_qos(200))
    omega = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    force = np.array([[0.0, 0.0, 9.8], [0.0, 0.0, 0.0]])
    feed.publish(rc.pack_batch(SampleBatch(), 8, RATE, {"angular_rate": (omega, "rad/s"),
                                                        "specific_force": (force, "m/s^2")}))
    assert ros.spin_until(lambda: len(imu) == 2 and truth)
    first, second = imu
    # x-rate 1: (1 + S_x) on x, M_yx and M_zx on y and z, plus bias (eq (7), true side)
    w = first.angular_velocity
    assert (w.x, w.y, w.z) == pytest.approx((1e-5 + 1.0001, -2e-5 + 3e-4, 3e-5 + 2e-4), abs=1e-15)
    f = first.linear_acceleration
    assert (f.x, f.y, f.z) == pytest.approx((1e-3 + 9.8 * 2e-4, -2e-3 - 9.8 * 3e-4,
                                             3e-3 + 9.8 * (1 + 5e-5)), abs=1e-15)
    assert second.angular_velocity.y == pytest.approx(-2e-5 + 2 * (1 - 2e-4), abs=1e-15)
    assert first.header.frame_id == "uut" and first.orientation_covariance[0] == -1.0
    assert (second.header.stamp.sec, second.header.stamp.nanosec) == (0, 22_500_000)
    assert list(truth[0].gyro.bias) == IMU_ERRORS["gyro.bias"]


def test_imu_refuses_a_diagonal_misalignment(ros):
    bad = dict(IMU_ERRORS, **{"gyro.misalignment": [1e-3] + [0.0] * 8})
    with pytest.raises(ParameterError, match="gyro.misalignment diagonal"):
        ImuNode(context=ros.context, **overrides(bad))


def test_env_produces_exactly_the_credit_then_ends_the_stream(ros):
    env = ros.add(LabEnvNode(context=ros.context, **overrides({"batch_size": 40})))
    probe = ros.node("probe")
    batches = collect(ros.nodes[-1], FOUNDATION_STATE, SampleBatch, 200)
    credit = probe.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())

    def grant(calibration: int, recorder: int) -> None:
        credit.publish(FlowCredit(consumer="calibration_node", credit=calibration))
        credit.publish(FlowCredit(consumer="recorder_node", credit=recorder))

    def produced() -> int:
        return sum(b.count for b in batches)

    assert ros.spin_until(lambda: probe.count_subscribers(FLOW_CREDIT) > 0)
    grant(100, 1000)
    assert ros.spin_until(lambda: produced() == 100)
    wait = slowness.scaled(0.3)
    ros.spin_for(wait)
    assert produced() == 100  # never beyond the smallest credit
    assert [b.first_index for b in batches] == [0, 40, 80] and batches[-1].count == 20
    grant(130, 1000)  # credits only grow: the smallest is now 130
    # positive control: the same wait is long enough for a granted batch to be produced
    assert ros.spin_until(lambda: produced() == 130, wait)
    env.on_signal(2)
    assert ros.spin_until(env.done.done)
    assert ros.spin_until(lambda: batches[-1].count == 0)
    assert batches[-1].first_index == 130


def test_invalid_parameters_are_refused_at_start(ros):
    with pytest.raises(ParameterError, match=r"rate_deg_s = -40.0 is out of range"):
        CalibrationNode(context=ros.context, **overrides({"rate_deg_s": -40.0}))
    with pytest.raises(ParameterError, match=r"unknown parameter 'rate_turn'"):
        CalibrationNode(context=ros.context, **overrides({"rate_turn": 3}))
    with pytest.raises(ParameterError, match=r"lab.gravity = nan: not a finite number"):
        TurntableNode(context=ros.context, **overrides({"lab.gravity": math.nan}))
    with pytest.raises(ParameterError, match=r"exceeds the table's payload limit"):
        TurntableNode(context=ros.context, **overrides({"uut.mass_kg": 20.0}))


def run_calibration(ros, sim_time: bool, tmp_path, extra_env=None, schedule=TINY, table=None):
    common = {"use_sim_time": sim_time}
    calib = CalibrationNode(context=ros.context, **overrides(
        {**common, **schedule, "results_path": str(tmp_path / "results.yaml")}))
    nodes = [calib, TurntableNode(context=ros.context, **overrides({**common, **(table or {})})),
             ImuNode(context=ros.context, **overrides({**common, **IMU_ERRORS}))]
    if sim_time:
        nodes.append(LabEnvNode(context=ros.context, **overrides(
            {"consumers": ["calibration_node"], **(extra_env or {})})))
    for node in nodes:
        ros.add(node)
    assert ros.spin_until(calib.done.done, timeout=90.0)
    assert calib.done.result() == 0
    return yaml.safe_load((tmp_path / "results.yaml").read_text())


def test_calibration_in_sim_time_recovers_the_injected_errors(ros, tmp_path):
    doc = run_calibration(ros, True, tmp_path, schedule=FAST, table=FAST_TABLE)
    assert_recovers_truth(doc)
    assert [p["label"] for p in doc["poses"]][:2] == ["+x rate", "-x rate"]
    assert all(p["samples"] == 201 for p in doc["poses"][:6])  # one turn at 720 deg/s, both ends
    assert all(p["samples"] == 101 for p in doc["poses"][6:])  # 0.25 s static, both ends


def test_calibration_at_wall_time_without_the_clock_master(ros, tmp_path):
    # wall time is real time: the shortest schedule that still turns and tips the UUT
    # through every pose (a fast table: ramps and moves of a few hundredths of a second)
    doc = run_calibration(ros, False, tmp_path, schedule=FAST, table=FAST_TABLE)
    assert_recovers_truth(doc)


def test_recorder_writes_what_it_receives_and_closes_on_end_of_stream(ros, tmp_path):
    recorder = ros.add(RecorderNode(context=ros.context,
                                    **overrides({"bag_path": str(tmp_path / "bag")})))
    probe = ros.node("probe")
    pubs = {topic: probe.create_publisher(SampleBatch, topic, rc.stream_qos(200))
            for topic in (GROUND_MOTION, FOUNDATION_STATE, TRUE_JOINT_STATES,
                          TRUE_UUT_MOTION)}
    imu_pub = probe.create_publisher(Imu, IMU_DATA, rc.stream_qos(100))
    js_pub = probe.create_publisher(JointState, JOINT_STATES, rc.stream_qos(100))
    assert ros.spin_until(lambda: probe.count_subscribers(IMU_DATA) > 0)
    for k in range(3):
        stamp = sample_stamp_ns(k, RATE)
        msg = Imu()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp), 10**9)
        imu_pub.publish(msg)
        js = JointState(name=list(JOINT_NAMES), position=[0.0] * 3, velocity=[0.0] * 3)
        js.header.stamp = msg.header.stamp
        js_pub.publish(js)
    for pub in pubs.values():
        pub.publish(zero_batch(0, 3))
        pub.publish(rc.pack_batch(SampleBatch(), 3, RATE, {}))  # end of stream
    assert ros.spin_until(recorder.done.done)
    reader = open_bag(tmp_path / "bag")
    counts = {c.topic: c.msgcount for c in reader.connections}
    reader.close()
    assert counts[IMU_DATA] == 3 and counts[JOINT_STATES] == 3
    assert counts[TRUE_UUT_MOTION] == 2


def test_a_paced_env_produces_whole_blocks(ros):
    """Paced at 2x (800 samples/s, ~4 per 5 ms tick), the batches are still whole blocks of
    batch_size: as many messages per credit window as flat out."""
    ros.add(LabEnvNode(context=ros.context, **overrides({"batch_size": 40, "pace_rtf": 2.0})))
    probe = ros.node("probe")
    batches = collect(ros.nodes[-1], FOUNDATION_STATE, SampleBatch, 200)
    credit = probe.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())
    assert ros.spin_until(lambda: probe.count_subscribers(FLOW_CREDIT) > 0)
    for consumer in ("calibration_node", "recorder_node"):
        credit.publish(FlowCredit(consumer=consumer, credit=200))
    assert ros.spin_until(lambda: sum(b.count for b in batches) == 200)
    assert [(b.first_index, b.count) for b in batches] == [(40 * k, 40) for k in range(5)]


def unsubscribe(node, topic: str):
    """Drop `node`'s subscription to `topic`; returns what re-creates it as the node did."""
    sub = next(s for s in node.subscriptions if s.topic_name == topic)
    callback, qos, msg_type = sub.callback, sub.qos_profile, sub.msg_type
    node.destroy_subscription(sub)
    return lambda: node.create_subscription(msg_type, topic, callback, qos)


def test_late_matched_intermediate_subscriptions_lose_nothing(ros, tmp_path):
    """The turntable's foundation-state and the IMU's true-motion subscriptions match only
    after lab_env has produced the consumer's first credit window (10 batches of 10): the
    TRANSIENT_LOCAL history hands them every batch, so both per-sample streams start at
    sample 0 without a gap and the calibration still recovers the injected errors."""
    sim = {"use_sim_time": True}
    calib = CalibrationNode(context=ros.context, **overrides(
        {**sim, **FAST, "results_path": str(tmp_path / "results.yaml")}))
    turntable = TurntableNode(context=ros.context, **overrides({**sim, **FAST_TABLE}))
    imu = ImuNode(context=ros.context, **overrides({**sim, **IMU_ERRORS}))
    env = LabEnvNode(context=ros.context, **overrides(
        {"consumers": ["calibration_node"], "batch_size": 10}))
    late = [unsubscribe(turntable, FOUNDATION_STATE), unsubscribe(imu, TRUE_UUT_MOTION)]
    for node in (calib, turntable, imu, env):
        ros.add(node)
    probe = ros.node("probe")
    foundation = collect(ros.nodes[-1], FOUNDATION_STATE, SampleBatch, 200)
    streams = {topic: [] for topic in (JOINT_STATES, IMU_DATA)}
    for topic, msg_type in ((JOINT_STATES, JointState), (IMU_DATA, Imu)):
        probe.create_subscription(msg_type, topic, streams[topic].append,
                                  rc.stream_qos(100_000), raw=True)
    assert ros.spin_until(lambda: sum(b.count for b in foundation) == calib.window)
    wait = slowness.scaled(0.5)
    ros.spin_for(wait)
    assert env.next_index == calib.window == 100  # held at the first credit window
    assert all(not s for s in streams.values())
    for subscribe in late:
        subscribe()
    # positive control: within the same wait, matched subscriptions make both streams flow
    assert ros.spin_until(lambda: all(streams.values()), wait)
    assert ros.spin_until(calib.done.done, timeout=90.0)
    assert calib.done.result() == 0
    assert_recovers_truth(yaml.safe_load((tmp_path / "results.yaml").read_text()))
    # the probe's last messages may still be on their way: wait for them (asserted below)
    ros.spin_until(lambda: all(len(r) >= env.next_index - calib.window
                               for r in streams.values()))
    for topic, raws in streams.items():
        indices = [sample_index(header_stamp_ns(raw), RATE) for raw in raws]
        assert indices == list(range(len(indices))), topic
        assert len(indices) >= env.next_index - calib.window


def test_env_refuses_a_credit_window_its_batch_history_cannot_cover(ros):
    env = ros.add(LabEnvNode(context=ros.context, **overrides(
        {"batch_size": 10, "batch_topic_depth": 10})))
    probe = ros.node("probe")
    batches = collect(ros.nodes[-1], FOUNDATION_STATE, SampleBatch, 200)
    credit = probe.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())
    assert ros.spin_until(lambda: probe.count_subscribers(FLOW_CREDIT) > 0)
    credit.publish(FlowCredit(consumer="recorder_node", credit=90))  # 9 (+1) batches: fits
    wait = slowness.scaled(0.3)
    ros.spin_for(wait)
    assert not env.done.done()
    credit.publish(FlowCredit(consumer="calibration_node", credit=100, processed=0))
    assert ros.spin_until(env.done.done, wait)  # positive control: the same wait suffices
    assert env.done.result() == 2 and batches == []  # refused before producing anything


def test_recorder_grants_its_first_credit_once_every_stream_has_a_publisher(ros, tmp_path):
    """Data flows only after every consumer's first credit: a recorder that granted before
    its subscriptions matched would lose what came before (CI saw a paced run lose the
    first 545 samples of two truth topics that way)."""
    wait = slowness.scaled(1.0)
    recorder = ros.add(RecorderNode(context=ros.context, **overrides(
        {"bag_path": str(tmp_path / "bag"), "discovery_timeout_s": max(10.0, 5 * wait)})))
    probe = ros.node("probe")
    credits: list[FlowCredit] = []
    probe.create_subscription(FlowCredit, FLOW_CREDIT, credits.append, rc.credit_qos())
    streams = [(t, m) for t, m, kind in RECORDED_TOPICS if kind in ("sample", "batch")]
    for topic, msgtype in streams[:-1]:
        probe.create_publisher(rc.message_class(msgtype), topic, rc.stream_qos(10))
    ros.spin_for(wait)
    assert credits == []  # one stream still without a publisher
    topic, msgtype = streams[-1]
    probe.create_publisher(rc.message_class(msgtype), topic, rc.stream_qos(10))
    assert ros.spin_until(lambda: credits, wait)  # positive control: the same wait suffices
    assert credits[0].consumer == "recorder_node" and credits[0].credit == recorder.window


def test_recorder_without_truth_publishers_grants_after_its_discovery_timeout(ros, tmp_path):
    recorder = ros.add(RecorderNode(context=ros.context, **overrides(
        {"bag_path": str(tmp_path / "bag"), "discovery_timeout_s": 0.5})))
    probe = ros.node("probe")
    credits: list[FlowCredit] = []
    probe.create_subscription(FlowCredit, FLOW_CREDIT, credits.append, rc.credit_qos())
    assert ros.spin_until(lambda: credits, timeout=5.0)
    assert recorder.granted == recorder.window


def graded_imu_run(ros, values: dict, samples: int = 200):
    imu_node = ros.add(ImuNode(context=ros.context, **overrides(values)))
    probe = ros.node("probe")
    got: list[Imu] = []
    truth: list[ImuErrors] = []
    probe.create_subscription(Imu, IMU_DATA, got.append, rc.stream_qos(4000))
    probe.create_subscription(ImuErrors, IMU_INJECTED_ERRORS, truth.append, rc.latched_qos())
    feed = probe.create_publisher(SampleBatch, TRUE_UUT_MOTION, rc.stream_qos(200))
    still = np.zeros((samples, 3))
    gravity = np.tile([0.0, 0.0, 9.80745], (samples, 1))
    assert ros.spin_until(lambda: feed.get_subscription_count() > 0)
    feed.publish(rc.pack_batch(SampleBatch(), 0, RATE, {"angular_rate": (still, "rad/s"),
                                                        "specific_force": (gravity, "m/s^2")}))
    assert ros.spin_until(lambda: len(got) == samples and truth)
    rates = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                      for m in got])
    for node in (imu_node, probe):  # the next run starts on an empty graph
        ros.executor.remove_node(node)
        ros.nodes.remove(node)
        node.destroy_node()
    return rates, got, truth[0]


def test_a_graded_imu_is_noisy_reproducible_and_states_its_noise(ros):
    from imu_node.grades import preset

    values = {"grade": "tactical", "seed": 7}
    first, msgs, truth = graded_imu_run(ros, values)
    again, _, _ = graded_imu_run(ros, values)
    other, _, _ = graded_imu_run(ros, {**values, "seed": 8})
    np.testing.assert_array_equal(first, again)  # same seed, same stream
    assert np.abs(first - other).max() > 0.0
    assert np.std(first[:, 0]) > 0.0  # noise on
    # tactical ARW 0.1 deg/sqrt(h) = 0.1 * pi/180 / 60 rad/sqrt(s); one sample at 400 Hz:
    arw = 0.1 * math.pi / 180 / 60
    lsb = 1e-4 * math.pi / 180  # tactical output LSB 1e-4 deg/s: rounding var lsb^2 / 12
    assert msgs[0].angular_velocity_covariance[0] == pytest.approx(
        arw**2 * 400 + lsb**2 / 12, rel=1e-12)
    assert msgs[0].angular_velocity_covariance[1] == 0.0
    # truth = the preset's fixed bias plus a turn-on draw, and the preset's scale factor
    fixed = np.asarray(preset("tactical").gyro.bias)
    assert not np.allclose(truth.gyro.bias, fixed)
    np.testing.assert_array_equal(truth.gyro.scale_factor,
                                  np.asarray(preset("tactical").gyro.scale_factor))


def test_model_overrides_are_checked_and_named(ros):
    with pytest.raises(ParameterError, match=r"unknown parameter 'model.gyro.noise.randomwalk' "
                       r"\(did you mean 'model.gyro.noise.random_walk'\?\)"):
        ImuNode(context=ros.context, **overrides({"grade": "tactical",
                                                  "model.gyro.noise.randomwalk": 1e-5}))
    with pytest.raises(ParameterError, match="random_walk"):
        ImuNode(context=ros.context, **overrides({"grade": "tactical",
                                                  "model.gyro.noise.random_walk": -1e-5}))
    with pytest.raises(ParameterError, match="need a grade"):
        ImuNode(context=ros.context, **overrides({"model.gyro.noise.random_walk": 1e-5}))
    with pytest.raises(ParameterError, match="imu_node.grade = 'navigation'"):
        ImuNode(context=ros.context, **overrides({"grade": "navigation"}))



def test_matrix_overrides_come_row_major(ros):
    mis = [0.0, 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    _, _, truth = graded_imu_run(ros, {"grade": "tactical", "model.gyro.misalignment": mis},
                                 samples=10)
    assert list(truth.gyro.misalignment) == mis


def test_ideal_only_errors_are_refused_with_a_grade(ros):
    with pytest.raises(ParameterError, match="imu_node.gyro.bias is for grade 'ideal'; with "
                                             "grade 'tactical' write model.gyro.bias instead"):
        ImuNode(context=ros.context, **overrides({"grade": "tactical",
                                                  "gyro.bias": [1e-5, 0.0, 0.0]}))
