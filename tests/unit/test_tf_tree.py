"""The AC3350's TF tree (labtwin.tf_tree) against hand-computed rotations and the twin's own
kinematics, its /tf serialization through rosbags' deserializer, and the URDF."""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from labtwin import tf_tree as tt
from labtwin.bag_types import typestore
from labtwin.kinematics import gimbal_rates
from labtwin.lab_motion import JointMotion, Lab
from labtwin.rotations import rot_zyx
from labtwin.topics import DERIVED_TOPICS, RECORDED_TOPICS
from labtwin_cli.scenario_check import recorder_mount, validate_scenario

H = math.sqrt(0.5)  # sin 45 deg = cos 45 deg
ROOT = Path(__file__).resolve().parents[2]


def matrix(q) -> np.ndarray:
    """Active rotation matrix of a unit quaternion (x, y, z, w) (Shuster 1993, eq (97) with
    the Hamilton sign convention)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def chain(angles, mount: tt.Mount | None = None) -> np.ndarray:
    """R_l_uut (active: the UUT's axes as columns in l) from the TF quaternions."""
    mount = mount or tt.Mount()
    q = tt.joint_quaternions(np.array([angles]))[0]
    return matrix(q[0]) @ matrix(q[1]) @ matrix(q[2]) @ matrix(mount.quaternion)


def test_outer_at_90_deg_turns_the_middle_frame_about_z():
    q = tt.joint_quaternions(np.array([[math.pi / 2, 0.0, 0.0]]))[0]
    np.testing.assert_allclose(q[0], [0.0, 0.0, H, H], atol=1e-15)
    np.testing.assert_allclose(q[1:], [[0, 0, 0, 1], [0, 0, 0, 1]], atol=1e-15)
    # x_t3 points North, y_t3 West (counter-clockwise from above, ENU)
    np.testing.assert_allclose(matrix(q[0]), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_middle_turns_about_x_and_inner_about_z():
    q = tt.joint_quaternions(np.array([[0.0, math.pi / 2, -math.pi / 2]]))[0]
    np.testing.assert_allclose(q[1], [H, 0, 0, H], atol=1e-15)  # y_t2 -> z_t3
    np.testing.assert_allclose(matrix(q[1]) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(q[2], [0, 0, -H, H], atol=1e-15)  # x_t1 -> -y_t2
    np.testing.assert_allclose(matrix(q[2]) @ [1, 0, 0], [0, -1, 0], atol=1e-15)


def test_a_hand_pose_of_the_uut():
    """Outer 90, middle 90: the UUT's x points North, z East, y Up (the outer turn takes
    x_t3 to North; the middle turn about it takes z_t2 to -y_t3 = East)."""
    r = chain([math.pi / 2, math.pi / 2, 0.0])
    np.testing.assert_allclose(r.T, [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-15)
    # with inner 180 on top: x South, z still East
    r = chain([math.pi / 2, math.pi / 2, math.pi])
    np.testing.assert_allclose(r[:, 0], [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(r[:, 2], [1, 0, 0], atol=1e-15)


def test_uut_frame_matches_the_twins_kinematics_for_random_angles():
    rng = np.random.default_rng(16)
    angles = rng.uniform(-math.pi, math.pi, (50, 3))
    rpy = rng.uniform(-math.pi, math.pi, (50, 3))
    zeros = np.zeros_like(angles)
    _, _, r_t1_l = gimbal_rates(JointMotion(angles, zeros, zeros), Lab(0.8, 9.81))
    for k in range(len(angles)):
        mount = tt.Mount(tuple(rpy[k]))
        r_b_t1 = rot_zyx(rpy[k, 2], rpy[k, 1], rpy[k, 0])  # passive, (yaw, pitch, roll)
        np.testing.assert_allclose(chain(angles[k], mount), (r_b_t1 @ r_t1_l[k]).T, atol=1e-13)


def test_mount_quaternion_of_urdf_rpy():
    np.testing.assert_allclose(tt.quaternion_from_rpy(0, 0, math.pi / 2), [0, 0, H, H],
                               atol=1e-15)
    np.testing.assert_allclose(tt.quaternion_from_rpy(math.pi / 2, 0, 0), [H, 0, 0, H],
                               atol=1e-15)
    # roll 90 then yaw 90 (fixed axes): x -> y, z (-> -y after the roll) -> x
    r = matrix(tt.quaternion_from_rpy(math.pi / 2, 0, math.pi / 2))
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(r @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    mount = tt.Mount.from_parameters([0.0, 0.0, 90.0], [0.1, 0.0, 0.0])
    assert mount.rpy == pytest.approx((0.0, 0.0, math.pi / 2)) and mount.xyz == (0.1, 0.0, 0.0)


def test_tf_rows_decode_with_rosbags_to_the_joint_rotations():
    store = typestore()
    serializer = tt.JointTfSerializer(store)
    angles = np.array([[0.3, -1.2, 2.9], [math.pi / 2, 0.0, -math.pi / 2]])
    stamps = np.array([1_700_000_000_123_456_789, 2_500_000])
    rows = serializer.rows(stamps, angles)
    assert rows.shape == (2, serializer.size)
    edges = [("t0", "t3"), ("t3", "t2"), ("t2", "t1")]
    axes = [(0, 0, 1), (1, 0, 0), (0, 0, 1)]
    for i, row in enumerate(rows):
        msg = store.deserialize_cdr(row.tobytes(), "tf2_msgs/msg/TFMessage")
        assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == edges
        for k, t in enumerate(msg.transforms):
            assert (t.header.stamp.sec, t.header.stamp.nanosec) == divmod(int(stamps[i]), 10**9)
            rot, xyz = t.transform.rotation, t.transform.translation
            half = angles[i, k] / 2
            want = [*(math.sin(half) * a for a in axes[k]), math.cos(half)]
            assert [rot.x, rot.y, rot.z, rot.w] == pytest.approx(want, abs=1e-15)
            assert (xyz.x, xyz.y, xyz.z) == (0.0, 0.0, 0.0)


def test_static_transforms_carry_the_mount():
    store = typestore()
    mount = tt.Mount.from_parameters([0.0, 0.0, 90.0], [0.1, -0.02, 0.03])
    msg = store.deserialize_cdr(tt.static_transforms(store, mount, 5_000_000_000),
                                "tf2_msgs/msg/TFMessage")
    base, uut = msg.transforms
    assert (base.header.frame_id, base.child_frame_id) == ("l", "t0")
    r = base.transform.rotation
    assert (r.x, r.y, r.z, r.w) == (0.0, 0.0, 0.0, 1.0)
    assert (uut.header.frame_id, uut.child_frame_id) == ("t1", "uut")
    assert uut.header.stamp.sec == 5
    r, t = uut.transform.rotation, uut.transform.translation
    assert [r.x, r.y, r.z, r.w] == pytest.approx([0, 0, H, H], abs=1e-15)
    assert (t.x, t.y, t.z) == (0.1, -0.02, 0.03)


def test_decimation_keeps_the_first_joint_state_of_each_slot_across_calls():
    stamps = np.arange(400) * 2_500_000  # 400 Hz for 1 s
    keep, _ = tt.decimate(stamps, 50.0, None)
    assert np.flatnonzero(keep).tolist() == list(range(0, 400, 8))
    first, last = tt.decimate(stamps[:100], 50.0, None)  # the same in two calls
    second, _ = tt.decimate(stamps[100:], 50.0, last)
    assert np.concatenate([first, second]).tolist() == keep.tolist()
    assert tt.decimate(stamps, 0.0, None)[0].all()  # 0: every joint state


def test_urdf_names_the_frames_and_the_joints_axes():
    root = ET.fromstring(tt.robot_description(tt.Mount.from_parameters([10.0, 0.0, 90.0],
                                                                       [0.1, 0.0, 0.0])))
    assert root.tag == "robot"
    assert {link.get("name") for link in root.iter("link")} == {"l", "t0", "t3", "t2", "t1",
                                                                 "uut"}
    joints = {j.get("name"): j for j in root.iter("joint")}
    want = {"base_mount": ("fixed", "l", "t0", None), "outer": ("continuous", "t0", "t3", "0 0 1"),
            "middle": ("continuous", "t3", "t2", "1 0 0"),
            "inner": ("continuous", "t2", "t1", "0 0 1"), "uut_mount": ("fixed", "t1", "uut", None)}
    for name, (kind, parent, child, axis) in want.items():
        joint = joints[name]
        assert (joint.get("type"), joint.find("parent").get("link"),
                joint.find("child").get("link")) == (kind, parent, child)
        if axis:
            assert joint.find("axis").get("xyz") == axis
    origin = joints["uut_mount"].find("origin")
    assert [float(v) for v in origin.get("rpy").split()] == pytest.approx(
        [math.radians(10.0), 0.0, math.pi / 2])
    assert [float(v) for v in origin.get("xyz").split()] == [0.1, 0.0, 0.0]
    for link in root.iter("link"):  # every visual a box or cylinder with a size
        for geometry in link.iter("geometry"):
            shape = geometry[0]
            assert shape.tag in ("box", "cylinder")
            assert shape.get("size") or (shape.get("radius") and shape.get("length"))


def _leaves(node) -> list[str]:
    return [node] if isinstance(node, str) else _leaves(node["first"]) + _leaves(node["second"])


def test_the_foxglove_layout_plots_fields_the_bag_has():
    """foxglove/labtwin.json: every panel placed once, the 3D view on frame l with the URDF
    from /robot_description, and every message path a field of a recorded topic's type."""
    layout = json.loads((ROOT / "foxglove" / "labtwin.json").read_text())
    panels = layout["configById"]
    assert sorted(_leaves(layout["layout"])) == sorted(panels)
    view = panels["3D!ac3350"]
    assert view["followTf"] == "l" and view["topics"]["/robot_description"]["visible"]
    types = {topic: msgtype for topic, msgtype, _ in (*RECORDED_TOPICS, *DERIVED_TOPICS)}
    fields = typestore().fielddefs
    paths = [p["value"] for c in panels.values() for p in c.get("paths", [])]
    assert {p.split(".")[0] for p in paths} == {"/imu/data", "/joint_states",
                                                "/calibration/progress"}
    for path in paths:
        topic, *names = path.split(".")
        msgtype = types[topic]
        for name in names:
            name = re.sub(r"\[\d+\]$", "", name)
            kind = dict(fields[msgtype][1])[name]
            if kind[0].name == "NAME":  # a nested message
                msgtype = kind[1]
            elif kind[0].name == "SEQUENCE" or kind[0].name == "ARRAY":
                msgtype = kind[1][0][1]


def test_labtwin_run_hands_the_recorder_the_mount_of_the_uut(tmp_path):
    """The twin's true mount (turntable_node), on a real lab the calibration's assumed one,
    an override of either, and a recorder_node block's own mount left alone."""

    def mount_of(doc: dict, overrides: dict | None = None) -> dict:
        path = tmp_path / "scenario.yaml"
        path.write_text(yaml.safe_dump(doc))
        node_overrides = overrides or {}
        recorder_mount(validate_scenario(path), node_overrides)
        return {k: yaml.safe_load(v) for k, v in node_overrides["recorder_node"].items()}

    lab = yaml.safe_load((ROOT / "scenarios" / "hardware" / "ac3350.yaml").read_text())
    lab["calibration_node"]["ros__parameters"]["uut"] = {"mount_rpy_deg": [1.0, 2.0, 3.0],
                                                         "lever_arm_m": [0.01, 0.0, 0.0]}
    assert mount_of(lab) == {"uut.mount_rpy_deg": [1.0, 2.0, 3.0],
                             "uut.lever_arm_m": [0.01, 0.0, 0.0]}
    twin = yaml.safe_load((ROOT / "tests" / "data" / "tiny.yaml").read_text())
    twin["turntable_node"] = {"ros__parameters": {"uut": {"mount_rpy_deg": [0, 0, 90]}}}
    assert mount_of(twin) == {"uut.mount_rpy_deg": [0.0, 0.0, 90.0],
                              "uut.lever_arm_m": [0.0, 0.0, 0.0]}
    given = {"turntable_node": {"uut.mount_rpy_deg": "[0, 90, 0]"}}
    assert mount_of(twin, given)["uut.mount_rpy_deg"] == [0.0, 90.0, 0.0]
    twin["recorder_node"] = {"ros__parameters": {"uut": {"mount_rpy_deg": [0.0, 0.0, 45.0]}}}
    assert "uut.mount_rpy_deg" not in mount_of(twin)  # the scenario's own value stays
