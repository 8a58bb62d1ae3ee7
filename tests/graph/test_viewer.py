"""The live view beside a run: `labtwin run tiny.yaml --view-port 0` (lab_viewer's
viewer_node on a free port), a WebSocket client connected as the Foxglove app connects; what
it decodes is what the bag of the same run holds, at a viewer's rate."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness import DATA
from lab_viewer.client import ViewClient
from lab_viewer.schema import SCHEMA
from labtwin.bag_source import iter_raw, open_bag
from labtwin.bag_types import typestore
from labtwin.topics import (
    CALIBRATION_FEEDBACK,
    CALIBRATION_FEEDBACK_TYPE,
    CALIBRATION_PROGRESS,
    CALIBRATION_RESULT,
    IMU_DATA,
    JOINT_STATES,
    ROBOT_DESCRIPTION,
    TF,
    TF_STATIC,
)

pytestmark = pytest.mark.graph
LABTWIN = [sys.executable, "-m", "labtwin_cli.cli"]
SERVING = re.compile(r"serving (ws://\S+)")


def serving_url(log: Path, proc: subprocess.Popen, timeout_s: float) -> str:
    """The viewer's URL from its log line, once written (its port is any free one)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        found = SERVING.search(log.read_text()) if log.exists() else None
        if found:
            return found.group(1)
        time.sleep(0.02)
    raise AssertionError(f"no `serving ws://...` in {log} (run exit {proc.poll()})")


@pytest.fixture(scope="module")
def live_run(tmp_path_factory, host_slowness):
    """tiny.yaml with the live view, a client subscribed to every channel from the moment
    the viewer serves until it stops: (client, the run's directory). Paced at 5x real time
    (2000 samples per wall second, ~5 s of flow): flat out the samples flowed for 0.5-2.3 s,
    and in a suite beside two busy loops the viewer once took no /joint_states in those
    2.3 s (its /imu/data came), so no /tf: its subscription, best effort and late to join,
    had not matched the table's publisher yet (not reproduced in 4 runs beside two busy
    loops alone)."""
    out = tmp_path_factory.mktemp("view") / "run"
    scenario = out.parent / "tiny_every_tf.yaml"  # the bag's /tf at every joint state, to
    doc = yaml.safe_load((DATA / "tiny.yaml").read_text())  # hold each one the viewer sent
    doc["recorder_node"] = {"ros__parameters": {"tf_rate_hz": 0.0}}
    doc["lab_env_node"]["ros__parameters"]["pace_rtf"] = 5.0
    scenario.write_text(yaml.safe_dump(doc))
    proc = subprocess.Popen([*LABTWIN, "run", str(scenario), "--view-port", "0",
                             "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        client = ViewClient(serving_url(out / "logs" / "viewer_node.log", proc,
                                        30 * host_slowness))
        output, _ = proc.communicate(timeout=120 * host_slowness)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    client.reader.join(timeout=10)  # the server closes the connection when the viewer ends
    client.close()
    return client, out


def bag_messages(bag: Path, topic: str) -> list[tuple[int, bytes]]:
    """(log time, raw) of a topic of the bag, in the order written."""
    reader = open_bag(bag)
    try:
        return [(log_ns, raw) for _, log_ns, raw in iter_raw(reader, [topic])]
    finally:
        reader.close()


def decoded(client: ViewClient, topic: str) -> list[tuple[int, object]]:
    store = typestore()
    return [(log_ns, store.deserialize_cdr(raw, client.schema_name(topic)))
            for _, log_ns, raw in client.messages.get(topic, [])]


def test_imu_and_tf_are_the_bags_messages_at_a_viewers_rate(live_run):
    """Every /imu/data and /tf received is the bag's message of the same stamp, field by
    field; the run sent 2000 samples per wall second and the client got at most one per
    1/imu_rate_hz and 1/tf_rate_hz of wall time."""
    client, out = live_run
    store = typestore()
    for topic, fields in ((IMU_DATA, ("angular_velocity", "linear_acceleration")),
                          (TF, ("transforms",))):
        got, bag = decoded(client, topic), dict(bag_messages(out / "bag", topic))  # stamps
        assert len(got) >= 5, f"{topic}: {len(got)} messages received"
        assert len(got) < len(bag) / 5  # decimated: the bag has every sample
        for log_ns, msg in got:
            want = store.deserialize_cdr(bag[log_ns], client.schema_name(topic))
            for field in fields:
                assert repr(getattr(msg, field)) == repr(getattr(want, field)), topic
        arrivals = [t for t, _, _ in client.messages[topic]]
        rate = SCHEMA["imu_rate_hz" if topic == IMU_DATA else "tf_rate_hz"].default
        assert len(arrivals) <= rate * (arrivals[-1] - arrivals[0] + 0.25) + 1, topic
    joints = {log_ns for log_ns, _ in decoded(client, JOINT_STATES)}
    assert joints == {log_ns for log_ns, _ in decoded(client, TF)}  # a /tf per joint state sent


def test_progress_and_result_are_the_bags(live_run):
    """/calibration/progress message by message, and the latched /calibration/result,
    decode to what the bag holds."""
    client, out = live_run
    store = typestore()
    bag = [store.deserialize_cdr(raw, "lab_interfaces/msg/CalibrationProgress")
           for _, raw in bag_messages(out / "bag", CALIBRATION_PROGRESS)]
    key = ("header", "step", "steps", "label", "phase")
    want = [tuple(repr(getattr(m, k)) for k in key) for m in bag]
    got = [tuple(repr(getattr(m, k)) for k in key)
           for _, m in decoded(client, CALIBRATION_PROGRESS)]
    assert len(got) >= 3 and got == want[len(want) - len(got):]  # the last ones, in order
    (_, result), = decoded(client, CALIBRATION_RESULT)
    ((_, raw),) = bag_messages(out / "bag", CALIBRATION_RESULT)
    want_result = store.deserialize_cdr(raw, "lab_interfaces/msg/CalibrationResult")
    assert result.success and repr(result.gyro) == repr(want_result.gyro)
    np.testing.assert_array_equal(result.accel.bias, want_result.accel.bias)


def test_the_table_model_and_the_clock_are_the_bags(live_run):
    """/robot_description and /tf_static as in the bag, with the bag's schemas; the server's
    time (Foxglove's `time` capability) follows the sim time of the samples sent."""
    client, out = live_run
    for topic in (ROBOT_DESCRIPTION, TF_STATIC):
        (_, _, raw), *_ = client.messages[topic]
        ((_, want),) = bag_messages(out / "bag", topic)
        store = typestore()
        name = client.schema_name(topic)
        assert repr(store.deserialize_cdr(raw, name)) == repr(store.deserialize_cdr(want, name))
    assert client.server_info["capabilities"] == ["time"]
    reader = open_bag(out / "bag")
    bag_types = {c.topic: c.msgtype for c in reader.connections}
    schemas = {c.topic: c.msgdef.data for c in reader.connections}
    reader.close()
    # the action's feedback is the one channel the bag has no topic for (the run had no goal)
    bag_types[CALIBRATION_FEEDBACK] = CALIBRATION_FEEDBACK_TYPE
    schemas[CALIBRATION_FEEDBACK] = typestore().generate_msgdef(CALIBRATION_FEEDBACK_TYPE,
                                                                ros_version=2)[0]
    for channel in client.channels.values():
        assert channel["schemaName"] == bag_types[channel["topic"]]
        assert channel["schema"] == schemas[channel["topic"]]
        assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg")
    assert client.times == sorted(client.times) and client.times[-1] > 10**9
    sent = max(log_ns for _, log_ns, _ in client.messages[IMU_DATA])
    assert client.times[-1] >= sent
