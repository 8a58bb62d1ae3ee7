"""Bags and messages several unit tests write (no test module imports another): IMU
messages of the twin's kind for the writer tests, and a six-position run of an ideal table
for the offline-calibration tests."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from calibration_node.schema import SCHEMA
from imu_node.node import imu_serializer
from labtwin.angles import wrap_angle
from labtwin.bag_types import typestore
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.mcap_writer import BagWriter
from labtwin.params import validate
from labtwin.sampling import sample_stamp_ns
from labtwin.schedule import six_position
from labtwin.topics import IMU_DATA, IMU_INJECTED_ERRORS, JOINT_STATES, RECORDED_TOPICS, TOPIC_TYPES

ALL_TOPICS = [(t, m) for t, m, _ in RECORDED_TOPICS]


def imu_messages(first: int, n: int) -> list[tuple[int, bytes]]:
    stamps = sample_stamp_ns(first + np.arange(n), 400.0)
    rng = np.random.default_rng(first)
    bufs = imu_serializer("uut").build(stamps, {"angular_velocity": rng.normal(size=(n, 3)),
                                                "linear_acceleration": rng.normal(size=(n, 3))})
    return [(int(s), bytes(b)) for s, b in zip(stamps, bufs)]


# --- a six-position run of an ideal table -------------------------------------------------
RATE = 400.0
HOLD = 40  # settle_hold_s 0.1 s
WINDOW = 100  # static_window_s 0.25 s
BIAS = np.array([1e-3, -2e-3, 3e-3])  # accelerometer bias injected into the generated bag
PARAMS = {"schedule": "six_position", "static_window_s": WINDOW / RATE,
          "settle_hold_s": HOLD / RATE}
SIX_POSITION_TOPICS = [(t, TOPIC_TYPES[t]) for t in (IMU_DATA, JOINT_STATES, IMU_INJECTED_ERRORS)]


def params(**extra) -> dict:
    return validate("calibration_node", SCHEMA, {**PARAMS, **extra})


def _time(stamp_ns: int):
    sec, nsec = divmod(int(stamp_ns), 10**9)
    return typestore().types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)


def _header(stamp_ns: int, frame: str):
    return typestore().types["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=frame)


def imu_cdr(stamp_ns: int, omega: np.ndarray, force: np.ndarray) -> bytes:
    t = typestore().types
    vec = t["geometry_msgs/msg/Vector3"]
    cov = np.zeros(9)
    msg = t["sensor_msgs/msg/Imu"](
        header=_header(stamp_ns, "uut"), orientation=t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0, *[0.0] * 8]),
        angular_velocity=vec(x=omega[0], y=omega[1], z=omega[2]), angular_velocity_covariance=cov,
        linear_acceleration=vec(x=force[0], y=force[1], z=force[2]),
        linear_acceleration_covariance=cov)
    return bytes(typestore().serialize_cdr(msg, "sensor_msgs/msg/Imu"))


def joints_cdr(stamp_ns: int, position: np.ndarray, names=JOINT_NAMES) -> bytes:
    msg = typestore().types["sensor_msgs/msg/JointState"](
        header=_header(stamp_ns, "turntable_base"), name=list(names),
        position=np.asarray(wrap_angle(position), dtype=float), velocity=np.zeros(3),
        effort=np.zeros(0))
    return bytes(typestore().serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def errors_cdr() -> bytes:
    t = typestore().types
    zero = t["lab_interfaces/msg/SensorErrors"](bias=np.zeros(3), scale_factor=np.zeros(3),
                                                misalignment=np.zeros(9))
    accel = t["lab_interfaces/msg/SensorErrors"](bias=BIAS, scale_factor=np.zeros(3),
                                                 misalignment=np.zeros(9))
    msg = t["lab_interfaces/msg/ImuErrors"](header=_header(0, ""), gyro=zero, accel=accel)
    return bytes(typestore().serialize_cdr(msg, "lab_interfaces/msg/ImuErrors"))


def write_bag(path: Path, *, window: int = WINDOW, drop: set[tuple[str, int]] = frozenset(),
              topics=SIX_POSITION_TOPICS, tail: int = 20, names=JOINT_NAMES,
              joints_late: bool = False) -> list[tuple[str, int, bytes]]:
    """A static six-position run of an ideal table (each pose reached at its command sample)
    and an IMU with only an accelerometer bias; `drop` removes (topic, sample) pairs;
    `joints_late` writes every joint state after the last IMU sample (as a recorder that
    logs receive time might). Returns what was written, in write order."""
    p = params(static_window_s=window / RATE)
    lab = Lab(math.radians(p["survey.latitude_deg"]), p["survey.gravity"])
    mount = Mount(np.eye(3), np.zeros(3))
    poses = [np.array([s.positions[a] for a in JOINT_NAMES])
             for s in six_position(window / RATE)]
    n_pose = HOLD + window
    kept = {t for t, _ in topics}
    writer, written = BagWriter(path, topics), []
    if IMU_INJECTED_ERRORS in kept:
        written.append((IMU_INJECTED_ERRORS, 0, errors_cdr()))
    zeros = np.zeros((len(poses), 3))
    omega, force = uut_motion(JointMotion(np.array(poses), zeros, zeros), lab, mount)
    for k in range(len(poses) * n_pose + tail):
        i = min(k // n_pose, len(poses) - 1)
        stamp = int(sample_stamp_ns(k, RATE))
        for topic, raw in ((JOINT_STATES, joints_cdr(stamp, poses[i], names)),
                           (IMU_DATA, imu_cdr(stamp, omega[i], force[i] + BIAS))):
            if topic in kept and (topic, k) not in drop:
                written.append((topic, stamp, raw))
    if joints_late:
        written.sort(key=lambda message: message[0] == JOINT_STATES)
    for topic, stamp, raw in written:
        writer.write(topic, stamp, raw)
    writer.close()
    return written


def scenario_next_to(bag: Path, window: int) -> None:
    """The run's copy of the scenario, where `labtwin calibrate` looks by default."""
    block = {"schedule": "six_position", "static_window_s": window / RATE,
             "settle_hold_s": HOLD / RATE}
    (bag.parent / "scenario.yaml").write_text(yaml.safe_dump(
        {"calibration_node": {"ros__parameters": block}}))
