"""The AC3350 in TF in a recorded bag: /robot_description, /tf_static and one /tf per
/joint_states (recorder_node, lab_recorder.robot_tf), through the whole graph at sim time
and through an in-process recorder at wall time (a real driver's receive times)."""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from sensor_msgs.msg import Imu, JointState

import slowness
from harness import DATA, overrides
from lab_recorder.node import RecorderNode
from labtwin import ros_common as rc
from labtwin.bag_source import iter_raw, open_bag
from labtwin.bag_types import typestore
from labtwin.cdr import parse_joint_states
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.topics import IMU_DATA, JOINT_STATES
from labtwin_cli.runner import run

EDGES = [("t0", "t3"), ("t3", "t2"), ("t2", "t1")]
AXES = [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)]  # kinematics.py: z, x_t3, z_t2
H = math.sqrt(0.5)


def read(bag: Path, topics: list[str]) -> dict[str, list[tuple[int, bytes]]]:
    """(log time, raw) per topic of a closed bag, in log-time order."""
    reader = open_bag(bag)
    out: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
    for topic, log_ns, raw in iter_raw(reader, topics):
        out[topic].append((log_ns, raw))
    reader.close()
    return out


def assert_tf_follows_the_joint_states(bag: Path, rate_hz: float) -> None:
    """A /tf for the first joint state of each 1/rate_hz slot of stamps (every one at 0),
    same log time and stamp, each joint's rotation the half-angle quaternion about its axis
    (hand formula), decoded by rosbags' deserializer."""
    got = read(bag, ["/joint_states", "/tf"])
    joints, tfs = got["/joint_states"], got["/tf"]
    stamps, angles, _ = parse_joint_states([raw for _, raw in joints], JOINT_NAMES)
    if rate_hz:
        slots = stamps // round(1e9 / rate_hz)  # the slot periods here are whole ns
        first = np.concatenate([[True], slots[1:] > slots[:-1]])
        joints = [joints[i] for i in np.flatnonzero(first)]
        stamps, angles = stamps[first], angles[first]
    assert len(tfs) == len(joints) > 0
    assert [t for t, _ in tfs] == [t for t, _ in joints]  # the same log times
    store = typestore()
    for i in np.linspace(0, len(tfs) - 1, 200).astype(int):
        msg = store.deserialize_cdr(tfs[i][1], "tf2_msgs/msg/TFMessage")
        assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == EDGES
        for k, t in enumerate(msg.transforms):
            stamp = t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
            assert stamp == stamps[i]
            r = t.transform.rotation
            half = angles[i, k] / 2
            want = [*(math.sin(half) * a for a in AXES[k]), math.cos(half)]
            assert [r.x, r.y, r.z, r.w] == pytest.approx(want, abs=1e-15)


def latched_topics(bag: Path) -> set[str]:
    reader = open_bag(bag)
    latched = {c.topic for c in reader.connections
               if [q.durability.name for q in c.ext.offered_qos_profiles] == ["TRANSIENT_LOCAL"]}
    reader.close()
    return latched


@pytest.mark.graph
def test_a_run_records_the_table_in_tf(tmp_path):
    """tiny.yaml with a UUT mounted yawed 90 deg, 5 cm along x_t1 (the calibration told so)."""
    doc = yaml.safe_load((DATA / "tiny.yaml").read_text())
    for node in ("turntable_node", "calibration_node"):  # a copy each (YAML: no aliases)
        mount = {"mount_rpy_deg": [0.0, 0.0, 90.0], "lever_arm_m": [0.05, 0.0, 0.0]}
        doc.setdefault(node, {"ros__parameters": {}})["ros__parameters"]["uut"] = mount
    scenario = tmp_path / "mounted.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    result = run(scenario, tmp_path / "run")
    bag = tmp_path / "run" / "bag"
    assert_tf_follows_the_joint_states(bag, rate_hz=20.0)  # recorder_node's default
    sim_s = result["run"]["samples"]["/joint_states"] / 400.0
    assert len(read(bag, ["/tf"])["/tf"]) == pytest.approx(20.0 * sim_s, abs=2)
    assert latched_topics(bag) >= {"/tf_static", "/robot_description"}

    store = typestore()
    fixed = read(bag, ["/tf_static", "/robot_description"])
    assert len(fixed["/tf_static"]) == len(fixed["/robot_description"]) == 1
    static = store.deserialize_cdr(fixed["/tf_static"][0][1], "tf2_msgs/msg/TFMessage")
    base, uut = static.transforms
    assert (base.header.frame_id, base.child_frame_id, uut.header.frame_id,
            uut.child_frame_id) == ("l", "t0", "t1", "uut")
    r, t = uut.transform.rotation, uut.transform.translation
    assert [r.x, r.y, r.z, r.w] == pytest.approx([0.0, 0.0, H, H], abs=1e-15)
    assert (t.x, t.y, t.z) == (0.05, 0.0, 0.0)
    urdf = store.deserialize_cdr(fixed["/robot_description"][0][1], "std_msgs/msg/String").data
    root = ET.fromstring(urdf)
    assert {link.get("name") for link in root.iter("link")} == {"l", "t0", "t3", "t2", "t1",
                                                                 "uut"}
    origin = root.find("joint[@name='uut_mount']/origin")
    assert [float(v) for v in origin.get("rpy").split()] == pytest.approx([0, 0, math.pi / 2])

    # mcap's own ROS 2 decoder (the schemas embedded in the file, as Foxglove reads them)
    with next(bag.glob("*.mcap")).open("rb") as stream:
        decoded = {}
        for _, channel, _, msg in make_reader(stream, decoder_factories=[DecoderFactory()]
                                              ).iter_decoded_messages(
                topics=["/tf", "/tf_static", "/robot_description"]):
            decoded.setdefault(channel.topic, msg)
    assert decoded["/tf"].transforms[2].child_frame_id == "t1"
    assert decoded["/tf_static"].transforms[1].child_frame_id == "uut"
    assert decoded["/robot_description"].data == urdf


@pytest.mark.graph
def test_a_wall_time_recording_has_tf_at_the_receive_times(ros, tmp_path):
    """A driver's joint states at wall time (host stamps, receive times as log times), every
    5 ms; tf_rate_hz 50 keeps the first of each 20 ms slot of stamps."""
    bag = tmp_path / "bag"
    recorder = ros.add(RecorderNode(context=ros.context, **overrides(
        {"bag_path": str(bag), "use_sim_time": False, "discovery_timeout_s": 0.2,
         "tf_rate_hz": 50.0})))
    probe = ros.node("driver")
    qos = rc.named_qos("best_effort", 100)
    pub = probe.create_publisher(JointState, JOINT_STATES, qos)
    probe.create_publisher(Imu, IMU_DATA, qos)
    assert ros.spin_until(lambda: len(recorder.stream_subs) == 2 and
                          recorder.stream_subs[JOINT_STATES].get_publisher_count(), 10.0)
    start = 1_700_000_000 * 10**9
    for i in range(60):
        msg = JointState(name=list(JOINT_NAMES), position=[0.01 * i, -0.02 * i, 0.5],
                         velocity=[0.0, 0.0, 0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(start + i * 5_000_000, 10**9)
        pub.publish(msg)
        ros.spin_for(0.005)
    ros.spin_for(slowness.scaled(0.3))  # the last ones on their way (best effort: no count)
    recorder.close(0)
    joints = read(bag, ["/joint_states", "/tf"])["/joint_states"]
    assert len(joints) >= 50  # best effort, in process: hardly any loss
    stamps, _, _ = parse_joint_states([raw for _, raw in joints], JOINT_NAMES)
    slots = (stamps - start) // 20_000_000
    first_of_slot = np.concatenate([[True], slots[1:] > slots[:-1]])
    tfs = read(bag, ["/tf"])["/tf"]
    assert [t for t, _ in tfs] == [joints[i][0] for i in np.flatnonzero(first_of_slot)]
    assert all(abs(t - time.time_ns()) < 60 * 10**9 for t, _ in tfs)  # host receive times
    store = typestore()
    last = store.deserialize_cdr(tfs[-1][1], "tf2_msgs/msg/TFMessage").transforms
    k = int(np.flatnonzero(first_of_slot)[-1])
    assert last[0].header.stamp.sec * 10**9 + last[0].header.stamp.nanosec == stamps[k]
    assert latched_topics(bag) >= {"/tf_static", "/robot_description"}
