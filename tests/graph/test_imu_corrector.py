"""imu_corrector in-process (real rclpy, its own Context): raw sensor_msgs/Imu in, corrected
out, against hand numbers; QoS adapted to the publisher it finds (stream_qos: auto)."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest
import yaml
from sensor_msgs.msg import Imu

from harness import overrides
from imu_corrector.node import ImuCorrector
from labtwin import ros_common as rc
from labtwin.params import ParameterError
from labtwin.topics import IMU_DATA
from labtwin_cli.spawn import executable

# I + S + M = [[1.5, 0.5, 0], [0, 2, 0], [0.25, 0, 4]] and [[0.75, 0, 0.125], [0, 1.25, 0],
# [0, -0.5, 1]] (exact binary fractions; tests/unit/test_correction.py)
RESULTS = {
    "gyro": {"bias": [0.1, 0.2, 0.3], "scale_factor": [0.5, 1.0, 3.0],
             "misalignment": [[0.0, 0.5, 0.0], [0.0, 0.0, 0.0], [0.25, 0.0, 0.0]]},
    "accel": {"bias": [-1.0, 0.5, 9.0], "scale_factor": [-0.25, 0.25, 0.0],
              "misalignment": [[0.0, 0.0, 0.125], [0.0, 0.0, 0.0], [0.0, -0.5, 0.0]]},
    "sigma": {},
}
RAW_RATE, TRUE_RATE = (2.6, 4.2, 12.55), (1.0, 2.0, 3.0)  # raw = b + (I + S + M) true
RAW_FORCE, TRUE_FORCE = (-1.5, 5.5, 15.0), (-2.0, 4.0, 8.0)


def raw_imu() -> Imu:
    msg = Imu()
    msg.header.frame_id = "uut"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_000_000
    msg.orientation_covariance[0] = -1.0
    for i in (0, 4, 8):
        msg.angular_velocity_covariance[i] = 1e-6
        msg.linear_acceleration_covariance[i] = 4e-4
    w, f = msg.angular_velocity, msg.linear_acceleration
    w.x, w.y, w.z = RAW_RATE
    f.x, f.y, f.z = RAW_FORCE
    return msg


def corrector(ros, tmp_path, **params) -> ImuCorrector:
    path = tmp_path / "results.yaml"
    path.write_text(yaml.safe_dump(RESULTS))
    return ros.add(ImuCorrector(context=ros.context,
                                **overrides({"results_path": str(path), **params})))


@pytest.mark.parametrize("profile", ["reliable_transient_local", "best_effort"])
def test_raw_imu_comes_out_corrected_with_header_and_covariance_kept(ros, tmp_path, profile):
    node = corrector(ros, tmp_path)
    probe = ros.node("probe")
    got: list[Imu] = []
    probe.create_subscription(Imu, "/imu/corrected", got.append, 10)
    pub = probe.create_publisher(Imu, IMU_DATA, rc.named_qos(profile, 10))
    assert ros.spin_until(lambda: node.subscription is not None)  # discovered: auto QoS
    qos = node.subscription.qos_profile
    assert qos.reliability == pub.qos_profile.reliability
    assert qos.durability == pub.qos_profile.durability
    assert ros.spin_until(lambda: probe.count_subscribers(IMU_DATA) == 1)
    assert ros.spin_until(lambda: (got or pub.publish(raw_imu())) and bool(got))
    out = got[0]
    w, f = out.angular_velocity, out.linear_acceleration
    assert (w.x, w.y, w.z) == pytest.approx(TRUE_RATE, abs=1e-12)
    assert (f.x, f.y, f.z) == pytest.approx(TRUE_FORCE, abs=1e-12)
    assert out.header.frame_id == "uut"
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == (12, 345_000_000)
    assert out.angular_velocity_covariance.tolist() == [1e-6, 0, 0, 0, 1e-6, 0, 0, 0, 1e-6]
    assert out.linear_acceleration_covariance[8] == 4e-4
    assert out.orientation_covariance[0] == -1.0


def test_a_named_profile_and_topics_are_taken_as_given(ros, tmp_path):
    node = corrector(ros, tmp_path, stream_qos="reliable_volatile", input_topic="/raw",
                     output_topic="/fixed")
    assert node.subscription is not None  # no discovery wait with a named profile
    probe = ros.node("probe")
    got: list[Imu] = []
    probe.create_subscription(Imu, "/fixed", got.append, 10)
    pub = probe.create_publisher(Imu, "/raw", 10)
    assert ros.spin_until(lambda: (got or pub.publish(raw_imu())) and bool(got))
    assert got[0].angular_velocity.z == pytest.approx(3.0, abs=1e-12)


def test_a_missing_or_bad_results_file_is_refused_naming_it(ros, tmp_path):
    with pytest.raises(ParameterError, match="results_path is empty"):
        ImuCorrector(context=ros.context)
    with pytest.raises(ParameterError, match="nothing.yaml does not exist"):
        ImuCorrector(context=ros.context,
                     **overrides({"results_path": str(tmp_path / "nothing.yaml")}))
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"gyro": {**RESULTS["gyro"], "scale_factor": [0.0, 0.0]}}))
    with pytest.raises(ParameterError, match="gyro.scale_factor = "):
        ImuCorrector(context=ros.context, **overrides({"results_path": str(bad)}))


def test_the_installed_executable_corrects_across_processes_and_ends_on_sigint(ros, tmp_path):
    path = tmp_path / "results.yaml"
    path.write_text(yaml.safe_dump(RESULTS))
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros.context.get_domain_id())}
    proc = subprocess.Popen([str(executable("imu_corrector", "imu_corrector")), "--ros-args",
                             "-p", f"results_path:={path}"], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        probe = ros.node("probe")
        got: list[Imu] = []
        probe.create_subscription(Imu, "/imu/corrected", got.append, 10)
        pub = probe.create_publisher(Imu, IMU_DATA, 10)
        assert ros.spin_until(lambda: (got or pub.publish(raw_imu())) and bool(got), 20.0)
        w = got[0].angular_velocity
        assert (w.x, w.y, w.z) == pytest.approx(TRUE_RATE, abs=1e-12)
    finally:
        proc.send_signal(signal.SIGINT)
        output = proc.communicate(timeout=20)[0]
    assert proc.returncode == 0, output  # a filter ends on request
    assert "RESOURCES" in output
    bad = subprocess.run([str(executable("imu_corrector", "imu_corrector"))], env=env,
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and "imu_corrector.results_path is empty" in bad.stderr
