"""/joint_states the strict readers accept, and the project's readers' tolerance of what other
recorders write.

rmw_serialize (rclpy.serialization.serialize_message, the template of the twin's per-sample
fast path) pads a message that ends in an empty float64[] by 4 bytes; rosbags' deserializer
refuses a message with more than 3 bytes left over. The twin therefore fills JointState.effort
(NaN: not measured). A real driver that pre-serializes its messages the same way, with an
empty effort, leaves those 4 bytes in its bag: labtwin.cdr, labtwin.bag_source and the offline
calibration must read such a bag exactly as the unpadded one. The padded bag here is a
realistic lab recording (tests/hardware_bags.py, serialized by rosbags, unpadded) whose
/joint_states are re-serialized by rclpy with their empty effort.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hardware_bags import (
    JOINT_TOPIC,
    HardwareConfig,
    SensorErrors,
    TableProfile,
    write_hardware_bag,
)
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.serde import SerdeError
from sensor_msgs.msg import JointState

from calibration_node import offline
from calibration_node.schema import SCHEMA
from labtwin.bag_source import BagSource
from labtwin.bag_types import typestore
from labtwin.cdr import parse_joint_states
from labtwin.mcap_chunks import chunk_summary
from labtwin.params import validate
from labtwin.schedule import builtin
from turntable_node.node import joint_state_serializer

JS_TYPE = "sensor_msgs/msg/JointState"
JOINTS = ("outer", "middle", "inner")
DEG_H, UG, PPM = math.radians(1.0) / 3600.0, 9.80665e-6, 1e-6
GIVEN = {"schedule": "six_rate_six_position", "rate_deg_s": 90.0, "rate_turns": 1,
         "static_window_s": 1.0, "settle_hold_s": 0.3, "settle_timeout_s": 30.0,
         "use_sim_time": False}
GYRO = SensorErrors(bias=(1.5 * DEG_H, -2.0 * DEG_H, 0.8 * DEG_H),
                    scale_factor=(120 * PPM, -80 * PPM, 45 * PPM))
ACCEL = SensorErrors(bias=(250 * UG, -400 * UG, 150 * UG),
                     scale_factor=(300 * PPM, -150 * PPM, 90 * PPM))


def test_the_twins_joint_states_end_without_padding():
    """The fast path's messages: 3 NaN efforts, exactly the bytes rosbags would write."""
    stamps = np.array([5_000_000_000, 5_002_500_000])
    raws = joint_state_serializer().build(stamps, {
        "position": np.array([[0.1, -0.2, 3.0], [0.4, 0.5, -0.6]]),
        "velocity": np.array([[1.0, 0.0, -1.0], [2.0, 0.5, 0.25]])})
    store = typestore()
    for raw, stamp in zip(raws, stamps):
        msg = store.deserialize_cdr(raw, JS_TYPE)  # refuses more than 3 bytes left over
        assert len(raw) == len(store.serialize_cdr(msg, JS_TYPE))  # no byte left over at all
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
        assert msg.effort.shape == (3,) and np.isnan(msg.effort).all()
    assert store.deserialize_cdr(raws[1], JS_TYPE).velocity.tolist() == [2.0, 0.5, 0.25]


def padded(raw: bytes) -> bytes:
    """The same JointState as rclpy serializes it (empty effort: 4 bytes of padding)."""
    src = typestore().deserialize_cdr(raw, JS_TYPE)
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = src.header.stamp.sec, src.header.stamp.nanosec
    msg.header.frame_id = src.header.frame_id
    msg.name, msg.effort = list(src.name), []
    msg.position, msg.velocity = src.position.tolist(), src.velocity.tolist()
    return serialize_message(msg)


def pad_joint_states(src: Path, dst: Path) -> int:
    """Copy of bag `src` with every /joint_states message re-serialized by rclpy."""
    count = 0
    with Reader(src) as reader, Writer(dst, version=9,
                                       storage_plugin=StoragePlugin.MCAP) as writer:
        out = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=typestore(),
                                           offered_qos_profiles=c.ext.offered_qos_profiles)
               for c in reader.connections}
        for connection, log_ns, raw in reader.messages():
            if connection.topic == JOINT_TOPIC:
                raw = padded(raw)
                count += 1
            writer.write(out[connection.id], log_ns, raw)
    return count


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> tuple[Path, Path]:
    """(unpadded, padded): a noise-free six-rate six-position lab recording, ~75 s."""
    root = tmp_path_factory.mktemp("padding")
    steps = builtin("six_rate_six_position", math.radians(90.0), 1, 1.0)
    table = TableProfile(accel_deg_s2=100.0, move_rate_deg_s=90.0, settle_hold_s=0.3)
    rec = write_hardware_bag(root / "plain", steps, HardwareConfig(gyro=GYRO, accel=ACCEL),
                             table)
    assert pad_joint_states(rec.path, root / "padded") == rec.counts[JOINT_TOPIC]
    return rec.path, root / "padded"


def joint_raws(bag: Path) -> list[bytes]:
    with Reader(bag) as reader:
        return [raw for c, _, raw in reader.messages() if c.topic == JOINT_TOPIC]


def test_the_padded_bag_really_is_padded(bags):
    plain, padded_bag = (joint_raws(b) for b in bags)
    assert [len(p) - len(r) for r, p in zip(plain, padded_bag)] == [4] * len(plain)
    store = typestore()
    store.deserialize_cdr(plain[0], JS_TYPE)
    with pytest.raises(SerdeError, match="size mismatch"):  # the strict reader refuses it
        store.deserialize_cdr(padded_bag[0], JS_TYPE)


def test_labtwin_cdr_reads_padded_joint_states_as_the_unpadded(bags):
    plain, pad = (joint_raws(b) for b in bags)
    assert len(plain) > 1000
    mixed = slice(0, 100)  # padded and unpadded messages alternating
    cases = {"one layout: column-wise": (pad, plain),
             "fewer than COLUMN_WISE: one by one": (pad[:5], plain[:5]),
             "mixed lengths: one by one": ([p if k % 2 else r for k, (r, p) in enumerate(
                 zip(plain[mixed], pad[mixed]))], plain[mixed])}
    for case, (got_raws, want_raws) in cases.items():
        for got, want in zip(parse_joint_states(got_raws, JOINTS),
                             parse_joint_states(want_raws, JOINTS)):
            np.testing.assert_array_equal(got, want, err_msg=case)
    # and the values are the bag's own, as rosbags decodes the unpadded message
    first = typestore().deserialize_cdr(plain[0], JS_TYPE)
    np.testing.assert_array_equal(parse_joint_states(pad[:1], JOINTS)[1][0], first.position)


def chunk_raws(bag: Path) -> list[bytes]:
    """/joint_states as labtwin.bag_source's bulk path reads them (by MCAP chunks)."""
    chunk_summary(next(bag.glob("*.mcap")))  # readable by chunks (else BagError)
    source = BagSource(bag)
    try:
        return [raw for batch in source.batches([JOINT_TOPIC]) for raw in batch.raws()]
    finally:
        source.close()


def test_labtwin_bag_reads_padded_joint_states_by_chunks(bags):
    plain, pad = (chunk_raws(b) for b in bags)
    assert len(plain) == len(pad) > 1000
    assert {len(p) - len(r) for r, p in zip(plain, pad)} == {4}  # every byte handed on
    for got, want in zip(parse_joint_states(pad, JOINTS), parse_joint_states(plain, JOINTS)):
        np.testing.assert_array_equal(got, want)


def test_offline_calibration_of_a_padded_bag_equals_the_unpadded(bags):
    values = offline.calibration_params(None)
    values.update(validate("calibration_node", SCHEMA, GIVEN))
    (plain, plain_warnings, _), (pad, pad_warnings, _) = (offline.calibrate_bag(b, values)
                                                          for b in bags)
    assert pad_warnings == plain_warnings == []
    for sensor, truth in (("gyro", GYRO), ("accel", ACCEL)):
        assert pad[sensor] == plain[sensor]  # bit for bit
        # and right: noise-free, the injected errors (independent of both readers)
        np.testing.assert_allclose(pad[sensor]["bias"], truth.bias, rtol=0,
                                   atol={"gyro": 0.01 * DEG_H, "accel": UG}[sensor])
        np.testing.assert_allclose(pad[sensor]["scale_factor"], truth.scale_factor, rtol=0,
                                   atol=PPM)
    assert [p["label"] for p in pad["poses"]] == [p["label"] for p in plain["poses"]]
