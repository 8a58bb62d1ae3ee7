"""Hardware-like mode of turntable_node and imu_node (what real drivers send: own rates and
clocks, host-clock stamps, drops, QoS, slow service answers) and the recorder's QoS
adaptation and receive-time log. In-process, real rclpy, wall time."""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np
import pytest
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

import slowness
from harness import Harness, overrides, stamp_ns, stamp_rate_hz
from imu_node import schema as imu_schema
from imu_node.node import ImuNode
from lab_interfaces.msg import SampleBatch
from lab_recorder import schema as recorder_schema
from lab_recorder.node import RecorderNode
from labtwin import ros_common as rc
from labtwin.bag_source import open_bag
from labtwin.cdr import header_stamp_ns
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.params import ParameterError, sample_queue_depth, validate
from labtwin.table_client import TableClient
from labtwin.topics import IMU_DATA, JOINT_STATES, TRUE_UUT_MOTION
from turntable_node import schema as table_schema
from turntable_node.node import TurntableNode

WALL = {"use_sim_time": False}
TABLE_HW = {**WALL, "hardware.enabled": True, "wall_batch_size": 4}
IMU_HW = {**WALL, "hardware.enabled": True}


def listen(node, msg_type, topic: str, qos: str = "reliable_volatile", depth: int = 4000):
    got: list = []
    sub = node.create_subscription(msg_type, topic, got.append, rc.named_qos(qos, depth))
    return got, sub


def until_quiet(spinner, got: list, quiet_s: float = 0.5) -> None:
    """Spin until `got` has not grown for quiet_s on the reference machine (a burst of
    reliable messages may need a DDS repair round when it overflows the shared-memory
    queue)."""
    quiet_s = slowness.scaled(quiet_s)
    seen, since = -1, time.monotonic()
    while time.monotonic() - since < quiet_s:
        if len(got) != seen:
            seen, since = len(got), time.monotonic()
        spinner.spin_until(lambda: False, 0.05)


def remove_nodes(ros, *nodes) -> None:
    """Remove nodes from the harness, so the next part of a test starts on an empty graph."""
    for node in nodes:
        ros.executor.remove_node(node)
        ros.nodes.remove(node)
        node.destroy_node()


class EventsRunner(Harness):
    """Nodes spun by an EventsExecutor (what labtwin.ros_common.run_node spins a node process
    with; lighter than the harness' SingleThreadedExecutor, so timers keep their rate on a
    busy machine); a context manager that destroys them."""

    def __init__(self, context, *nodes) -> None:
        super().__init__(context, EventsExecutor(context=context))
        for node in nodes:
            self.add(node)

    def __enter__(self) -> EventsRunner:
        return self

    def __exit__(self, *_exc) -> None:
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()


def test_hardware_parameters_are_refused_in_bad_combinations(ros):
    with pytest.raises(ParameterError, match=r"turntable_node.hardware.enabled = true needs "
                                             r"use_sim_time = false"):
        TurntableNode(context=ros.context, **overrides({**TABLE_HW, "use_sim_time": True}))
    with pytest.raises(ParameterError, match=r"imu_node.hardware.enabled = true needs "
                                             r"use_sim_time = false"):
        ImuNode(context=ros.context, **overrides({**IMU_HW, "use_sim_time": True}))
    with pytest.raises(ParameterError, match=r"imu_node.hardware.qos = 'best_effort' has no "
                                             r"effect without hardware.enabled = true"):
        ImuNode(context=ros.context, **overrides({"hardware.qos": "best_effort"}))
    with pytest.raises(ParameterError, match=r"hardware.answer_delay_s = 1.0 has no effect"):
        table_schema.validate_extra(validate("turntable_node", table_schema.SCHEMA,
                                             {"hardware.answer_delay_s": 1.0}))
    with pytest.raises(ParameterError, match=r"hardware.drop_probability = 0.6 is out of range: "
                                             r"expected float in \[0, 0.5\]"):
        validate("imu_node", imu_schema.SCHEMA, {"hardware.drop_probability": 0.6})
    # the QoS names are ros_common's (the schemas stay free of rclpy)
    assert recorder_schema.SCHEMA["stream_qos"].choices == rc.QOS_PROFILES
    for schema in (imu_schema, table_schema):
        assert set(schema.SCHEMA["hardware.qos"].choices) == set(rc.QOS_PROFILES) - {"auto"}


def device_run(ros, values: dict) -> tuple[np.ndarray, np.ndarray, list[Imu]]:
    """An IMU in hardware mode fed 2 s of true motion at 400 Hz, host time 1000 s .. 1002 s,
    with angular_rate.x = t_host - 1000: each sample's value tells its true time.
    Returns (header stamps ns, true host times s, messages) of what it sent."""
    imu = ros.add(ImuNode(context=ros.context, **overrides({**IMU_HW, **values})))
    probe = ros.node("probe")
    got, sub = listen(probe, Imu, IMU_DATA)
    feed = probe.create_publisher(SampleBatch, TRUE_UUT_MOTION, rc.stream_qos(200))
    assert ros.spin_until(lambda: feed.get_subscription_count() and sub.get_publisher_count())
    t = np.arange(801) / 400.0
    ramp = np.column_stack([t, np.zeros_like(t), np.zeros_like(t)])
    feed.publish(rc.pack_batch(SampleBatch(), 400_000, 400.0, {
        "angular_rate": (ramp, "rad/s"), "specific_force": (np.zeros_like(ramp), "m/s^2")}))
    assert ros.spin_until(lambda: got)
    until_quiet(ros, got)  # one burst: every covered sample at the IMU's next 10 ms tick
    # and every message it sent has arrived (on a loaded host a repair round may pause the
    # burst for longer than the quiet time)
    assert ros.spin_until(lambda: len(got) == imu.counts[IMU_DATA],
                          timeout=slowness.scaled(10.0)), (len(got), imu.counts)
    remove_nodes(ros, imu, probe)
    return (np.array([stamp_ns(m) for m in got]),
            1000.0 + np.array([m.angular_velocity.x for m in got]), got)


def test_imu_device_clock_rate_drift_offset_phase_and_drops(ros):
    drift, offset, rate = 500e-6, 0.25, 250.0
    clock = {"hardware.rate_hz": rate, "hardware.clock_drift_ppm": drift * 1e6,
             "hardware.clock_offset_s": offset, "hardware.phase": 0.5}
    stamps, host, _ = device_run(ros, clock)
    # every device sample of the 2 s of true motion, on the device's grid (k + 0.5) / 250 s
    assert abs(len(stamps) - 2.0 * (1 + drift) * rate) <= 1
    assert set(np.diff(stamps)) == {4_000_000}
    assert set(stamps % 4_000_000) == {2_000_000}  # half a period off the epoch's grid
    # the device clock: t_dev = t_host + (t_host - epoch) drift + offset, epoch = the second
    # the IMU started in (1000 s), so device-stamp spacing is (1 + drift) x the true (host)
    # spacing: host samples 1 / (rate (1 + drift)) apart
    np.testing.assert_allclose(stamps * 1e-9, 1000.0 + (host - 1000.0) * (1 + drift) + offset,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(host), 1.0 / (rate * (1 + drift)), rtol=1e-9)

    lossy, _, _ = device_run(ros, {**clock, "hardware.drop_probability": 0.3, "hardware.seed": 5})
    assert set(lossy) < set(stamps)  # the survivors, unchanged
    assert abs(len(lossy) / len(stamps) - 0.7) < 0.08  # 500 draws: 1 sigma 0.02
    again, _, _ = device_run(ros, {**clock, "hardware.drop_probability": 0.3, "hardware.seed": 5})
    np.testing.assert_array_equal(again, lossy)  # seeded


def test_a_graded_imu_in_hardware_mode_is_noisy_at_its_own_rate(ros):
    _, _, msgs = device_run(ros, {"grade": "tactical", "hardware.rate_hz": 250.0})
    rate_x = np.array([m.angular_velocity.x for m in msgs])  # the true ramp + errors
    k = np.arange(len(rate_x))
    noise = rate_x - np.polyval(np.polyfit(k, rate_x, 1), k)
    # tactical ARW 0.1 deg/sqrt(h): the white noise of one sample at 250 Hz, not 400 Hz
    arw = 0.1 * math.pi / 180 / 60
    assert len(msgs) == 501
    assert np.std(noise) == pytest.approx(arw * math.sqrt(250.0), rel=0.12)  # 400 Hz: +26 %
    lsb = 1e-4 * math.pi / 180  # tactical output LSB 1e-4 deg/s: rounding var lsb^2 / 12
    assert msgs[0].angular_velocity_covariance[0] == pytest.approx(
        arw**2 * 250 + lsb**2 / 12, rel=1e-12)


def test_table_and_imu_stream_at_their_own_rates_with_host_clock_stamps(ros):
    """Joint states at 100 Hz from the table's own timer, the IMU at 250 Hz on its own clock
    and stamped by the 'driver' on the way out: both at wall time, neither on a k / rate
    grid, both rates measured from the received stamps."""
    probe = Node("probe", context=ros.context)
    joints, _ = listen(probe, JointState, JOINT_STATES)
    imu, _ = listen(probe, Imu, IMU_DATA)
    motion: list[tuple[int, int]] = []  # the table's true motion: (received ns, samples so far)
    probe.create_subscription(SampleBatch, TRUE_UUT_MOTION, lambda m: motion.append(
        (time.time_ns(), m.first_index + m.count)), rc.stream_qos(4000))
    table = TurntableNode(context=ros.context, **overrides(TABLE_HW))
    ticks = TickCounter(table)
    with EventsRunner(ros.context, probe, table, ImuNode(context=ros.context, **overrides(
            {**IMU_HW, "hardware.rate_hz": 250.0, "hardware.stamp": "host"}))) as run:
        assert run.spin_until(lambda: joints and imu)
        start, ticks.ticks = time.time_ns(), 0
        # the event it means: 3 s of IMU stamps after the start (longer on a loaded host)
        assert run.spin_until(lambda: stamp_ns(imu[-1]) - start > 3_000_000_000,
                              timeout=slowness.scaled(30.0))
    js = np.array([stamp_ns(m) for m in joints])
    im = np.array([stamp_ns(m) for m in imu])
    js, im = js[js >= start], im[im >= start]
    # one joint state per tick of the table's own 100 Hz timer (some in flight at the end),
    # which a loaded host slows, never speeds up (84.5 Hz seen beside two busy loops and two
    # other xdist workers, 15.6 Hz beside two busy loops at slowness 2.3)
    assert ticks.ticks - 10 <= len(js) <= ticks.ticks
    assert stamp_rate_hz(js) <= 100.0 * (1.0 + 1e-2 * slowness.factor())
    # the IMU sends every device sample, in bursts as the true motion comes in: 250 per
    # second of the table's motion (a loaded host steps the table at wall time behind the
    # clock: 210 IMU samples per wall second seen beside two busy loops), never faster
    assert burst_end_rate_hz(im, 4_000_000) <= 250.0 * 1.08
    first, last = burst_ends(im, 4_000_000)
    received, produced = np.array(motion).T  # the IMU and the probe take each batch in turn
    motion_s = np.diff(np.interp(im[[first, last]], received, produced))[0] / table.rate_hz
    assert (last - first) / motion_s == pytest.approx(250.0, rel=0.08)
    for stamps, period_ns in ((js, 10_000_000), (im, 4_000_000)):
        assert np.all(np.diff(stamps) > 0)
        assert np.ptp(np.diff(stamps)) > 10_000  # real timer jitter: spacing varies
        assert len(set(stamps % period_ns)) > len(stamps) // 2  # not k / rate
    assert stamps[-1] <= time.time_ns()  # host clock, never ahead
    # the twin's values still: a table at rest, gravity up the UUT's z axis
    assert imu[-1].linear_acceleration.z == pytest.approx(9.80745, abs=1e-6)
    assert list(joints[-1].name) == list(JOINT_NAMES)


def burst_end_rate_hz(stamps_ns: np.ndarray, period_ns: int) -> float:
    """Samples per second of a stream sent in bursts and stamped at sending, counted between
    the ends of its first and last bursts: at each end the sender has sent all it had. (First
    to last stamp, a first burst that holds what a starved process owed before the
    measurement counts as sent within it: 274.6 Hz of 250 seen beside two busy loops.)"""
    first, last = burst_ends(stamps_ns, period_ns)
    return (last - first) / ((stamps_ns[last] - stamps_ns[first]) * 1e-9)


def burst_ends(stamps_ns: np.ndarray, period_ns: int) -> tuple[int, int]:
    """The indices of the last messages of the first and the last burst of a stream."""
    ends = np.flatnonzero(np.diff(stamps_ns) > period_ns // 2)  # a burst's last message
    return int(ends[0]), int(ends[-1])


def test_best_effort_joint_states_reach_only_best_effort_subscribers_and_drop(ros):
    table = TurntableNode(context=ros.context, **overrides(
        {**TABLE_HW, "hardware.qos": "best_effort", "hardware.joint_rate_hz": 200.0,
         "hardware.drop_probability": 0.3, "hardware.seed": 3}))
    probe = Node("probe", context=ros.context)
    best_effort, be_sub = listen(probe, JointState, JOINT_STATES, "best_effort")
    reliable, rel_sub = listen(probe, JointState, JOINT_STATES, "reliable_volatile")
    ticks = TickCounter(table)
    with EventsRunner(ros.context, table, probe) as run:
        assert run.spin_until(lambda: best_effort)
        before, ticks.ticks = len(best_effort), 0
        # the event it means: 300 ticks of the table's timer (1.5 s at 200 Hz; longer on a
        # loaded host, whose timer skips ticks: those are not drops)
        assert run.spin_until(lambda: ticks.ticks >= 300, timeout=slowness.scaled(30.0))
        received, sent = len(best_effort) - before, ticks.ticks  # +-1 in flight
        assert be_sub.get_publisher_count() == 1 and rel_sub.get_publisher_count() == 0
        assert table.pub_js.get_subscription_count() == 1 and reliable == []
    assert abs(1 - received / sent - 0.3) < 0.1  # 1 sigma 0.026


class TickCounter:
    """Counts the table's joint-state timer ticks (its draws from the drop generator): on a
    busy machine the timer skips ticks, which must not count as drops."""

    def __init__(self, table) -> None:
        self.rng, self.ticks = table.mode.drops, 0
        table.mode.drops = self

    def random(self) -> float:
        self.ticks += 1
        return self.rng.random()


@pytest.mark.parametrize("executor", ["single_threaded", "events"])
def test_a_slow_controller_answers_late_but_acts_at_once(ros, executor):
    """answer_delay_s: the reply comes 1 s late, without blocking the executor (joint states
    keep coming) on both executors, and the command took effect when it arrived."""
    values = {**TABLE_HW, "hardware.answer_delay_s": 1.0}
    table = TurntableNode(context=ros.context, **overrides(values))
    probe = Node("probe", context=ros.context)
    joints, _ = listen(probe, JointState, JOINT_STATES)
    client = TableClient(probe)
    if executor == "events":
        run = EventsRunner(ros.context, table, probe)
    else:
        run = contextlib.nullcontext(ros)
        ros.add(table)
        ros.add(probe)
    rate = math.radians(40.0)
    with run as spinner:
        assert spinner.spin_until(lambda: not client.missing() and joints)
        asked = time.time_ns()
        future = client.spin_async("inner", rate)
        assert spinner.spin_until(future.done, 5.0) and future.result().success
        answered = time.time_ns()
    assert 1.0 <= (answered - asked) * 1e-9 < 1.0 + slowness.scaled(0.5)
    waiting = [stamp_ns(m) for m in joints if asked < stamp_ns(m) < answered]
    # joint states all along the 1 s wait (an executor blocked by the answer would leave a
    # 1 s hole; a loaded host's timer skips a tick or a few)
    assert len(waiting) >= 10, len(waiting)
    pauses = np.diff([asked, *waiting, answered]) * 1e-9
    assert pauses.max() < 0.5, pauses.max()
    # ramp at 500 deg/s^2 from the request's arrival: at 40 deg/s after 0.08 s, long before
    # the answer
    spinning = [m.velocity[2] for m in joints
                if asked + 150_000_000 < stamp_ns(m) < answered]
    assert spinning and spinning == pytest.approx([rate] * len(spinning), abs=1e-9)
    assert table.servos["inner"].mode == "rate"


def test_recorder_adapts_to_best_effort_drivers_and_logs_receive_time(ros, tmp_path):
    recorder = RecorderNode(context=ros.context, **overrides(
        {**WALL, "bag_path": str(tmp_path / "bag"), "discovery_timeout_s": 0.5}))
    table = TurntableNode(context=ros.context, **overrides(
        {**TABLE_HW, "hardware.qos": "best_effort"}))
    imu = ImuNode(context=ros.context, **overrides(
        {**IMU_HW, "hardware.qos": "best_effort", "hardware.clock_offset_s": 100.0}))
    with EventsRunner(ros.context, recorder, table, imu) as run:
        assert run.spin_until(lambda: len(recorder.stream_subs) == 2)
        start = time.time_ns()
        # the event it means: 1.5 s of both streams received (400 and 100 Hz)
        assert run.spin_until(lambda: recorder.taken(IMU_DATA) > 600
                              and recorder.taken(JOINT_STATES) > 150,
                              timeout=slowness.scaled(30.0))
        recorder.on_signal(2)  # a flag: the bag closes at the next housekeeping (0.1 s)
        assert run.spin_until(recorder.done.done)
        end = time.time_ns()
        for sub in recorder.stream_subs.values():
            assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    reader = open_bag(tmp_path / "bag")
    logged: dict[str, list[tuple[int, int]]] = {}
    for connection, log_ns, raw in reader.messages():
        if connection.topic in (IMU_DATA, JOINT_STATES):
            logged.setdefault(connection.topic, []).append((log_ns, header_stamp_ns(raw)))
    reader.close()
    imu, joints = (np.array(logged[t]) for t in (IMU_DATA, JOINT_STATES))
    assert len(imu) > 600 and len(joints) > 150  # every message it received
    late = [(log, stamp) for log, stamp in np.vstack([imu, joints]) if log >= start]
    assert late and all(log <= end for log, _ in late)  # host clock at receipt
    # the IMU stamps its device time (100 s ahead), the table the host time at sending; the
    # log time is the receipt, seconds at most behind (beside two busy loops the delivery
    # once took over 0.5 s: the bound only has to tell receipt from the 100 s offset)
    lag_ns = 5e9
    assert np.all(np.abs(imu[:, 1] - imu[:, 0] - 100e9) < lag_ns)
    assert np.all((joints[:, 0] >= joints[:, 1]) & (joints[:, 0] - joints[:, 1] < lag_ns))


def test_recorder_keeps_the_twins_stream_qos_for_the_twins_publishers(ros, tmp_path):
    recorder = ros.add(RecorderNode(context=ros.context, **overrides(
        {"bag_path": str(tmp_path / "bag"), "use_sim_time": True})))
    probe = ros.node("probe")
    for topic, msg_type in ((IMU_DATA, Imu), (JOINT_STATES, JointState)):
        probe.create_publisher(msg_type, topic, rc.stream_qos(4000))
    assert ros.spin_until(lambda: len(recorder.stream_subs) == 2)
    for sub in recorder.stream_subs.values():
        assert sub.qos_profile == rc.stream_qos(sample_queue_depth(
            recorder.p["sample_topic_depth"], recorder.window))
