"""calibration_node in-process with a schedule file against the real turntable, IMU and lab
environment nodes; its refusals before it starts (underdetermined file, g-sensitivity the
schedule cannot excite) and its startup timeout naming a missing or QoS-incompatible
publisher (a real BEST_EFFORT publisher on /imu/data, no mocks)."""

from __future__ import annotations

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

from calibration_node.node import CalibrationNode
from harness import DATA, FAST_TABLE, IMU_ERRORS, assert_recovers_truth, overrides
from imu_node.node import ImuNode
from lab_env_node.node import LabEnvNode
from labtwin import ros_common as rc
from labtwin.params import ParameterError
from labtwin.topics import CALIBRATION_RESULT, IMU_DATA, JOINT_STATES
from turntable_node.node import TurntableNode

RATE_POSES = [("+x", "{outer: 0, inner: 0}", "middle"), ("+y", "{middle: 90, inner: 0}", "outer"),
              ("+z", "{outer: 0, middle: 0}", "inner")]
STATIC_POSES = [("+x+y up", "{outer: 0, middle: 90, inner: 45}"),
                ("-x-y up", "{outer: 0, middle: 90, inner: -135}"),
                ("+x-z up", "{outer: 0, middle: 135, inner: 90}"),
                ("-y+z up", "{outer: 0, middle: 45, inner: 180}"),
                ("+y-z up", "{outer: 0, middle: 135, inner: 0}"),
                ("-x+z up", "{outer: 0, middle: 45, inner: -90}")]


def short_schedule(path, with_z: bool = True) -> str:
    """+/- x, y, z at 720 deg/s for one turn (0.5 s) and six of the twelve cube edges for
    0.25 s."""
    lines = ["steps:"]
    for name, move, axis in RATE_POSES:
        if name == "+z" and not with_z:
            continue
        for sign in ("", "-"):
            label = name if not sign else "-" + name[1:]
            lines += [f"  - label: '{label} rate'", f"    move: {move}",
                      f"    spin: {{{axis}: {sign}720}}", "    average: {turns: 1}"]
    for label, move in STATIC_POSES:
        lines += [f"  - label: '{label}'", f"    move: {move}", "    average: {seconds: 0.25}",
                  "    settle: {hold_s: 0.05}"]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def run_with_the_graph(ros, calib: CalibrationNode, timeout: float) -> None:
    """`calib` with the real turntable (a fast one: test_nodes.FAST_TABLE), IMU (IMU_ERRORS)
    and clock-master nodes, in sim time, until it is done (within `timeout` s wall),
    successfully."""
    for node in (calib, TurntableNode(context=ros.context, **overrides({"use_sim_time": True,
                                                                        **FAST_TABLE})),
                 ImuNode(context=ros.context, **overrides({"use_sim_time": True,
                                                           **IMU_ERRORS})),
                 LabEnvNode(context=ros.context, **overrides({
                     "consumers": ["calibration_node"]}))):
        ros.add(node)
    assert ros.spin_until(calib.done.done, timeout=timeout)
    assert calib.done.result() == 0, calib.failure


def test_calibration_runs_a_schedule_file_to_completion(ros, tmp_path):
    schedule = short_schedule(tmp_path / "short.yaml")
    calib = CalibrationNode(context=ros.context, **overrides({
        "use_sim_time": True, "schedule_file": schedule, "settle_hold_s": 0.1,
        "credit_window_s": 0.25, "results_path": str(tmp_path / "results.yaml")}))
    run_with_the_graph(ros, calib, timeout=120.0)
    doc = yaml.safe_load((tmp_path / "results.yaml").read_text())
    assert_recovers_truth(doc)
    assert [p["label"] for p in doc["poses"]] == (
        ["+x rate", "-x rate", "+y rate", "-y rate", "+z rate", "-z rate"]
        + [label for label, _ in STATIC_POSES])
    # one turn at 720 deg/s (200 intervals), 0.25 s static (100): both end samples
    assert [p["samples"] for p in doc["poses"]] == [201] * 6 + [101] * 6
    assert all(0.0 <= p["residual_rms"] < 1e-12 for p in doc["poses"])  # ideal IMU: exact
    assert doc["run"]["schedule"] == schedule


def test_underdetermined_schedule_file_is_refused_at_start(ros, tmp_path):
    schedule = short_schedule(tmp_path / "no_z.yaml", with_z=False)
    with pytest.raises(ParameterError, match=r"no_z.yaml is refused before it starts: gyro: 4 "
                       r"poses give the design rank 3 < 4: cannot separate reference z"):
        CalibrationNode(context=ros.context, **overrides({"schedule_file": schedule}))
    with pytest.raises(ParameterError, match=r"rank 6 < 7: cannot separate specific force x"):
        CalibrationNode(context=ros.context, **overrides({"estimate_g_sensitivity": True}))


def startup_failure(ros, probe_setup, **params) -> str:
    calib = ros.add(CalibrationNode(context=ros.context, **overrides({
        "startup_timeout_s": 1.5, **params})))
    probe_setup(ros.node("probe"))
    assert ros.spin_until(calib.done.done, timeout=15.0)
    assert calib.done.result() == 1
    return calib.failure


def test_startup_timeout_names_a_missing_publisher_and_the_qos_expected(ros):
    reason = startup_failure(ros, lambda probe: None)
    assert reason.startswith("timed out after 1.5 s waiting for service /turntable/move_axes")
    assert "service /turntable/get_status" in reason  # read before any resend
    assert "topic /imu/data (no publisher; expected sensor_msgs/msg/Imu (any QoS))" in reason
    reason = startup_failure(ros, lambda probe: None, stream_qos="reliable_transient_local")
    assert ("topic /imu/data (no publisher; expected sensor_msgs/msg/Imu with QoS RELIABLE, "
            "TRANSIENT_LOCAL, KEEP_LAST depth 4000)") in reason
    assert "topic /joint_states (no publisher; expected sensor_msgs/msg/JointState" in reason


def test_startup_timeout_names_a_publisher_with_incompatible_qos(ros):
    best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)

    def publishers(probe):
        probe.create_publisher(Imu, IMU_DATA, best_effort)
        probe.create_publisher(JointState, JOINT_STATES, rc.stream_qos(4000))  # compatible

    reason = startup_failure(ros, publishers, stream_qos="reliable_transient_local")
    assert ("topic /imu/data (publisher(s) with incompatible QoS: node '/probe' offers "
            "BEST_EFFORT, VOLATILE (reliability BEST_EFFORT, expected "
            "RELIABLE; durability VOLATILE, expected TRANSIENT_LOCAL); expected "
            "sensor_msgs/msg/Imu with QoS RELIABLE, TRANSIENT_LOCAL, KEEP_LAST depth 4000"
            ) in reason, reason
    assert "/joint_states" not in reason  # its publisher matches


def test_runner_refuses_a_bad_schedule_file_before_anything_starts(tmp_path):
    from labtwin_cli.scenario_check import validate_scenario

    schedule = short_schedule(tmp_path / "no_z.yaml", with_z=False)
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump({"calibration_node": {"ros__parameters": {
        "schedule_file": schedule}}}))
    with pytest.raises(ParameterError, match="no_z.yaml is refused before it starts"):
        validate_scenario(scenario)
    (tmp_path / "no_z.yaml").write_text("steps: [{label: p, move: {outer: 0}, spin: {x: 1}}]")
    with pytest.raises(ParameterError, match=r"step 1 \('p'\): spin.x = 1: expected an axis "
                       r"name, one of outer, middle, inner"):
        validate_scenario(scenario)


@pytest.mark.graph
def test_a_relative_schedule_file_next_to_the_scenario_travels_with_the_run(tmp_path,
                                                                           monkeypatch):
    """Started from another directory: the file is found next to the scenario, the run
    keeps a copy beside its scenario copy, and the bag calibrates offline from anywhere
    with the same estimates."""
    from calibration_node import offline
    from labtwin_cli.runner import run

    lab = tmp_path / "lab"
    (lab / "schedules").mkdir(parents=True)
    short_schedule(lab / "schedules" / "short.yaml")
    scenario = lab / "scenario.yaml"
    scenario.write_text((DATA / "tiny.yaml").read_text()
                        + "    schedule_file: schedules/short.yaml\n"
                        + yaml.safe_dump({"turntable_node": {"ros__parameters": FAST_TABLE}}))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    doc = run(scenario, tmp_path / "run")
    assert doc["run"]["schedule"] == str((lab / "schedules" / "short.yaml").resolve())
    copy = tmp_path / "run" / "schedules" / "short.yaml"
    assert copy.read_text() == (lab / "schedules" / "short.yaml").read_text()
    assert [p["label"] for p in doc["poses"]][:2] == ["+x rate", "-x rate"]

    (lab / "schedules" / "short.yaml").unlink()  # the run's copy is all that is left
    monkeypatch.chdir(tmp_path)
    params = offline.calibration_params(tmp_path / "run" / "scenario.yaml")
    assert params["schedule_file"] == str(copy.resolve())
    replayed, _, _ = offline.calibrate_bag(tmp_path / "run" / "bag", params)
    for sensor in ("gyro", "accel"):
        assert replayed[sensor] == doc[sensor]


def test_g_sensitivity_is_estimated_online_and_published_with_its_sigma(ros, tmp_path):
    """twelve_rate_g + 24 positions with estimate_g_sensitivity on an IMU without any: the
    estimate is zero to rounding, in results.yaml and on /calibration/result (3x3 each,
    row-major), beside the 12 + 12 parameters recovered as without it."""
    from lab_interfaces.msg import CalibrationResult

    calib = CalibrationNode(context=ros.context, **overrides({
        "use_sim_time": True, "schedule": "twelve_rate_g_twenty_four_position",
        "estimate_g_sensitivity": True, "rate_deg_s": 720.0, "rate_turns": 1,
        "static_window_s": 0.25, "settle_hold_s": 0.1, "credit_window_s": 0.25,
        "results_path": str(tmp_path / "results.yaml")}))
    results = []
    probe = ros.node("probe")
    probe.create_subscription(CalibrationResult, CALIBRATION_RESULT, results.append,
                              rc.latched_qos())
    run_with_the_graph(ros, calib, timeout=180.0)
    assert ros.spin_until(lambda: bool(results), timeout=5.0)
    doc = yaml.safe_load((tmp_path / "results.yaml").read_text())
    assert_recovers_truth(doc)
    g = doc["gyro"]["g_sensitivity"]
    assert len(g) == 3 and all(abs(v) < 1e-12 for row in g for v in row)
    msg = results[0]
    assert msg.success
    assert list(msg.gyro_g_sensitivity) == [v for row in g for v in row]
    sigma = list(msg.gyro_g_sensitivity_sigma)
    assert len(sigma) == 9 and all(s >= 0.0 for s in sigma)
    assert sigma == [v for row in doc["sigma"]["gyro"]["g_sensitivity"] for v in row]
