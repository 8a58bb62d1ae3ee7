"""The nodes as a ROS 2 user meets them, through the real parameter services and topics
(rcl_interfaces on a client node, /diagnostics): described parameters with units, ranges and
read_only; a read-only set refused with a reason; a writable one changing what the node does;
unknown names still refused; one DiagnosticStatus per node once a second with its keys."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from sensor_msgs.msg import JointState

import slowness
from acutrol_driver.node import AcutrolDriver
from calibration_node.node import CalibrationNode
from harness import assert_timer_rate, call, overrides, stamp_ns, stamp_rate_hz
from imu_node.node import ImuNode
from lab_env_node.node import LabEnvNode
from lab_interfaces.msg import CalibrationResult, FlowCredit
from lab_recorder.node import RecorderNode
from labtwin import ros_common as rc
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.params import ParameterError
from labtwin.topics import CALIBRATION_RESULT, DIAGNOSTICS, FLOW_CREDIT, IMU_DATA, JOINT_STATES
from turntable_node.acl_controller import AclController
from turntable_node.acl_tcp import AclServer
from turntable_node.node import TurntableNode
from turntable_node.servo import AxisLimits, AxisServo

pytestmark = pytest.mark.graph


def service(ros, node: str, kind, name: str):
    return ros.nodes[-1].create_client(kind, f"/{node}/{name}")


def describe(ros, node: str, names: list[str]) -> dict:
    probe = ros.node(f"describe_{node}")
    client = probe.create_client(DescribeParameters, f"/{node}/describe_parameters")
    response = call(ros, client, DescribeParameters.Request(names=names))
    return {d.name: d for d in response.descriptors}


def set_remote(ros, node: str, name: str, value: ParameterValue):
    probe = ros.node(f"set_{node}_{len(ros.nodes)}")
    client = probe.create_client(SetParameters, f"/{node}/set_parameters")
    request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
    return call(ros, client, request).results[0]


def get_remote(ros, node: str, names: list[str]) -> list[ParameterValue]:
    probe = ros.node(f"get_{node}_{len(ros.nodes)}")
    client = probe.create_client(GetParameters, f"/{node}/get_parameters")
    return list(call(ros, client, GetParameters.Request(names=names)).values)


def double(x: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=x)


def test_descriptors_are_visible_through_the_parameter_services(ros):
    ros.add(TurntableNode(context=ros.context, **overrides({
        "use_sim_time": True, "max_rate_deg_s": [100, 200, 300]})))  # ints, as YAML may give
    d = describe(ros, "turntable_node", ["lab.gravity", "wall_batch_size", "max_rate_deg_s",
                                          "hardware.qos", "use_sim_time"])
    gravity = d["lab.gravity"]
    assert gravity.description == "true local gravity (m/s^2)" and gravity.read_only
    assert gravity.type == ParameterType.PARAMETER_DOUBLE
    assert [(r.from_value, r.to_value) for r in gravity.floating_point_range] == [(9.7, 9.9)]
    batch = d["wall_batch_size"]
    assert batch.type == ParameterType.PARAMETER_INTEGER and batch.read_only
    assert [(r.from_value, r.to_value) for r in batch.integer_range] == [(1, 10000)]
    rates = d["max_rate_deg_s"]
    assert rates.type == ParameterType.PARAMETER_DOUBLE_ARRAY and "deg/s" in rates.description
    assert "of length 3, each value in [0, 100000]" in rates.additional_constraints
    assert "one of reliable_transient_local, reliable_volatile, best_effort" in (
        d["hardware.qos"].additional_constraints)
    assert d["use_sim_time"].read_only and d["use_sim_time"].description

    # the checked values, typed as declared: ints of a float list become doubles; an
    # empty list is an empty double array, not rclpy's guess (a byte array)
    values = get_remote(ros, "turntable_node", ["max_rate_deg_s", "gimbals.outer.wobble.orders"])
    assert values[0].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(values[0].double_array_value) == [100.0, 200.0, 300.0]
    assert values[1].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert list(values[1].double_array_value) == []

    listing = call(ros, service(ros, "turntable_node", ListParameters, "list_parameters"),
                   ListParameters.Request())
    names = set(listing.result.names)
    assert {"lab.gravity", "imperfections.inner.rate.mean_error_ppm", "acl_server.port",
            "seed", "sample_rate_hz"} <= names

    ros.add(CalibrationNode(context=ros.context))
    stall = describe(ros, "calibration_node", ["stall_timeout_s", "rate_deg_s"])
    assert not stall["stall_timeout_s"].read_only and stall["rate_deg_s"].read_only
    assert "(s)" in stall["stall_timeout_s"].description
    assert "changeable at runtime" in stall["stall_timeout_s"].additional_constraints
    assert [(r.from_value, r.to_value)
            for r in stall["stall_timeout_s"].floating_point_range] == [(0.1, 86400.0)]


def test_sets_are_refused_with_a_reason_and_change_nothing(ros, capfd):
    ros.add(TurntableNode(context=ros.context, **overrides({"use_sim_time": True})))
    ros.add(CalibrationNode(context=ros.context))
    refused = set_remote(ros, "turntable_node", "lab.gravity", double(9.8))
    assert not refused.successful
    assert "read-only" in refused.reason and "lab.gravity" in refused.reason
    assert get_remote(ros, "turntable_node", ["lab.gravity"])[0].double_value == 9.80745
    # a writable one out of its range, of the wrong type, not finite
    for value, reason in ((double(0.01), "out of range"), (double(math.nan), "out of range"),
                          (ParameterValue(type=ParameterType.PARAMETER_STRING,
                                          string_value="10"), "Wrong parameter type")):
        result = set_remote(ros, "calibration_node", "stall_timeout_s", value)
        assert not result.successful and reason in result.reason, result.reason
    assert get_remote(ros, "calibration_node", ["stall_timeout_s"])[0].double_value == 30.0
    # rclpy refuses an undeclared name (its reason leaves the name out); the log names it
    unknown = set_remote(ros, "calibration_node", "stall_timout_s", double(1.0))
    assert not unknown.successful and "undeclared parameter" in unknown.reason
    assert ("refused a set of the unknown parameter 'stall_timout_s' (did you mean "
            "'stall_timeout_s'?)") in capfd.readouterr().err


def test_unknown_names_are_still_refused_at_start_with_a_hint(ros):
    with pytest.raises(ParameterError, match=r"unknown parameter 'stall_timout_s' \(did you "
                                             r"mean 'stall_timeout_s'\?\)"):
        CalibrationNode(context=ros.context, **overrides({"stall_timout_s": 5.0}))
    with pytest.raises(ParameterError, match=r"lab_env_node.environment.enabled = 1"):
        LabEnvNode(context=ros.context, **overrides({"environment.enabled": 1}))


def test_a_runtime_set_of_startup_timeout_applies(ros):
    """Alone (no table, no IMU) the calibration waits startup_timeout_s = 30 s; set to 0.5 s
    through the service it gives up half a second after it started, naming what is missing."""
    started = time.monotonic()
    ros.add(CalibrationNode(context=ros.context))
    probe = ros.node("probe")
    results: list[CalibrationResult] = []
    probe.create_subscription(CalibrationResult, CALIBRATION_RESULT, results.append,
                              rc.latched_qos())
    assert set_remote(ros, "calibration_node", "startup_timeout_s", double(0.5)).successful
    bound = slowness.scaled(5.0)  # far below the 30 s it would wait without the set
    assert ros.spin_until(lambda: results, bound)
    elapsed = time.monotonic() - started
    assert 0.5 <= elapsed < bound
    assert not results[0].success
    assert results[0].reason.startswith("timed out after 0.5 s waiting for service "
                                        "/turntable/move_axes")


class Diagnostics:
    """Every DiagnosticStatus on /diagnostics by name: the newest, how many came."""

    def __init__(self, ros) -> None:
        self.history: dict[str, list[DiagnosticStatus]] = {}
        ros.node("diagnostics_probe").create_subscription(
            DiagnosticArray, DIAGNOSTICS, self.on_array, rc.control_qos())

    def on_array(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.history.setdefault(status.name, []).append(status)

    @property
    def latest(self) -> dict[str, DiagnosticStatus]:
        return {name: statuses[-1] for name, statuses in self.history.items()}

    @property
    def count(self) -> dict[str, int]:
        return {name: len(statuses) for name, statuses in self.history.items()}

    def values(self, name: str, k: int = -1) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.history[name][k].values}

    def mean_rate(self, name: str, key: str) -> float:
        """The mean of a rate over the reports after the first two (subscriptions matched
        late get the TRANSIENT_LOCAL history at once): a wall-time rate of 1 s scatters on a
        loaded machine (an executor that falls behind catches up in bursts), its mean over
        equal seconds much less."""
        rates = [float(self.values(name, k)[key]) for k in range(2, len(self.history[name]))]
        assert all(0.0 <= r < 5000.0 for r in rates), rates
        return sum(rates) / len(rates)


def test_diagnostics_of_a_wall_clock_twin_say_state_rates_and_qos(ros, tmp_path):
    """Table at wall time (400 Hz joint states), the IMU on its true motion, the recorder
    and the calibration on both streams: every node's status once a second, with rates
    near the 400 Hz the table steps at."""
    diag = Diagnostics(ros)
    for node in (TurntableNode(context=ros.context), ImuNode(context=ros.context),
                 RecorderNode(context=ros.context, **overrides({
                     "bag_path": str(tmp_path / "bag"), "discovery_timeout_s": 0.5})),
                 CalibrationNode(context=ros.context, **overrides({"rate_turns": 1}))):
        ros.add(node)
    names = {f"{n}: status" for n in ("turntable_node", "imu_node", "recorder_node",
                                      "calibration_node")}
    assert ros.spin_until(lambda: all(diag.count.get(n, 0) >= 6 for n in names), 20.0)
    table = diag.values("turntable_node: status")
    assert table["mode"] == "wall clock" and table["lost_samples"] == "0"
    # rates of 1 s windows at wall time (in-process timers: slower on a loaded host)
    assert_timer_rate(diag.mean_rate("turntable_node: status", "/joint_states rate_hz"), 400.0,
                      over=0.25)
    imu = diag.values("imu_node: status")
    assert imu["grade"] == "ideal" and imu["lost_samples"] == "0"
    assert_timer_rate(diag.mean_rate("imu_node: status", "/imu/data rate_hz"), 400.0,
                      over=0.25)
    recorder = diag.values("recorder_node: status")
    assert recorder["state"] == "recording"
    assert diag.mean_rate("recorder_node: status", "/imu/data rate_hz") > 0.0  # see below
    assert recorder["streams_without_publisher"] == "/lab/ground_motion, /lab/foundation_state"
    assert diag.latest["recorder_node: status"].level == DiagnosticStatus.WARN
    cal = diag.values("calibration_node: status")
    assert cal["phase"] in ("command", "settle", "window") and cal["lockstep"] == "false"
    for topic in (IMU_DATA, JOINT_STATES):  # from the stamps: k / 400 s exactly
        assert float(cal[f"{topic} stamp_rate_hz"]) == pytest.approx(400.0, rel=1e-5)
        assert cal[f"{topic} lost_samples"] == "0" and cal[f"{topic} gaps"] == "0"
        assert cal[f"{topic} qos"].startswith("RELIABLE, TRANSIENT_LOCAL")
    assert cal["qos_mismatches"] == "none"
    # what the consumers receive per second of wall time: positive, but on a loaded machine
    # the one executor of this test may let them lag far behind the producers
    assert diag.mean_rate("calibration_node: status", "/imu/data rate_hz") > 0.0
    assert diag.latest["calibration_node: status"].level == DiagnosticStatus.OK
    # six to seven seconds of wall time at 1 Hz
    assert all(diag.count[n] <= 9 for n in names), diag.count


def test_diagnostics_of_the_clock_master_name_who_holds_it(ros):
    diag = Diagnostics(ros)
    ros.add(LabEnvNode(context=ros.context, **overrides({"batch_size": 40})))
    name = "lab_env_node: status"
    assert ros.spin_until(lambda: name in diag.latest, 3.0)
    assert diag.values(name)["state"] == ("waiting for the first credit of calibration_node, "
                                          "recorder_node")
    credits = ros.nodes[0].create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())
    credits.publish(FlowCredit(consumer="calibration_node", credit=2000, processed=0))
    credits.publish(FlowCredit(consumer="recorder_node", credit=1200, processed=0))
    assert ros.spin_until(lambda: diag.values(name)["state"].startswith("held"), 5.0)
    values = diag.values(name)
    assert values["state"] == "held by the credit of recorder_node (sample 1200)"
    assert values["samples_produced"] == "1200" and values["credit_ahead_samples"] == "0"
    assert float(values["sim_time_s"]) == 1200 / 400
    assert diag.latest[name].level == DiagnosticStatus.WARN


@pytest.fixture
def emulator() -> Iterator[AclServer]:
    servos = {n: AxisServo(AxisLimits(math.radians(200.0), math.radians(2000.0)))
              for n in JOINT_NAMES}
    server = AclServer(AclController(servos), port=0)
    server.start()
    yield server
    server.stop()


def test_the_driver_reports_its_link_and_applies_a_new_poll_rate(ros, emulator):
    diag = Diagnostics(ros)
    resource = f"TCPIP0::127.0.0.1::{emulator.port}::SOCKET"
    driver = ros.add(AcutrolDriver(context=ros.context, **overrides({
        "resource": resource, "reply_timeout_s": 0.3, "reconnect_backoff_s": [0.1, 0.4]})))
    joints: list[JointState] = []
    ros.nodes[0].create_subscription(JointState, JOINT_STATES, joints.append,
                                     rc.named_qos("reliable_volatile", 1000))
    name = "acutrol_driver: ACUTROL3000 link"
    assert ros.spin_until(lambda: driver.state_label == "active", 5.0)
    assert set_remote(ros, "acutrol_driver", "poll_rate_hz", double(20.0)).successful
    changed = len(joints)  # the events it means: the polls after the change
    assert ros.spin_until(lambda: len(joints) >= changed + 42, 60.0)
    stamps = np.array([stamp_ns(m) for m in joints[changed + 2:]])  # past the restart
    assert_timer_rate(stamp_rate_hz(stamps), 20.0)  # 20 Hz now, not 100 Hz
    before = diag.count.get(name, 0)
    assert ros.spin_until(lambda: diag.count.get(name, 0) > before, 2.0)
    values = diag.values(name)
    assert diag.latest[name].hardware_id == resource
    assert diag.latest[name].level == DiagnosticStatus.OK
    assert values["lifecycle_state"] == "active" and values["connection"] == "connected"
    assert values["poll_rate_hz"] == "20"
    assert float(values["/joint_states rate_hz"]) == pytest.approx(20.0, rel=0.3)
    refused = set_remote(ros, "acutrol_driver", "resource", ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value="TCPIP0::10.0.0.1::9878::SOCKET"))
    assert not refused.successful and "read-only" in refused.reason

    emulator.stop()
    assert ros.spin_until(lambda: diag.latest[name].level == DiagnosticStatus.ERROR, 3.0)
    values = diag.values(name)
    assert values["connection"] == "lost: connection closed by the controller"
    assert values["lifecycle_state"] == "active"
    assert diag.latest[name].message == (f"lost the connection to {resource}: connection "
                                         "closed by the controller")
