"""What the live view sends (no rclpy): the topics, each a Foxglove channel with the bag's name,
type and schema (ros2msg text from rosbags' typestore, as labtwin.mcap_writer writes it) and
the serialized CDR passed through unchanged, so foxglove/labtwin.json shows a live run as it
shows its bag; and the AC3350's TF (labtwin.tf_tree, as lab_recorder.robot_tf makes it)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import foxglove

from labtwin.bag_types import typestore
from labtwin.cdr import CdrError, parse_joint_states
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.tf_tree import JointTfSerializer, Mount, robot_description, static_transforms
from labtwin.topics import (
    CALIBRATION_FEEDBACK,
    CALIBRATION_FEEDBACK_TYPE,
    CALIBRATION_PROGRESS,
    CALIBRATION_RESULT,
    DERIVED_TOPICS,
    DIAGNOSTICS,
    IMU_DATA,
    JOINT_STATES,
    ROBOT_DESCRIPTION,
    TF,
    TF_STATIC,
    TOPIC_TYPES,
)

# Per-sample streams, sampled at a viewer's rate (lab_viewer.decimation): topic -> the
# parameter that sets its rate. /joint_states also makes the /tf sent with it.
SAMPLED_TOPICS = {JOINT_STATES: "tf_rate_hz", IMU_DATA: "imu_rate_hz"}
# Forwarded message by message: topic -> latched (sent again to each new subscriber); the
# /calibration/run action's feedback (step, phase, time left) beside the progress.
FORWARDED_TOPICS = {CALIBRATION_PROGRESS: False, DIAGNOSTICS: False, CALIBRATION_RESULT: True,
                    CALIBRATION_FEEDBACK: False}
DERIVED_TYPES = {topic: type_name for topic, type_name, _ in DERIVED_TOPICS}
DERIVED_TYPES[CALIBRATION_FEEDBACK] = CALIBRATION_FEEDBACK_TYPE  # not recorded: the view's own
LATCHED_DERIVED = tuple(topic for topic, _, latched in DERIVED_TOPICS if latched)


def topic_type(topic: str) -> str:
    """The ROS type of a topic the view sends, as the bag records it (the action's feedback,
    which the bag does not hold, as ROS 2 publishes it)."""
    return TOPIC_TYPES.get(topic) or DERIVED_TYPES[topic]


def channel_schema(type_name: str) -> foxglove.Schema:
    """The bag's schema of a type: its ros2msg definition with its dependencies."""
    text, _ = typestore().generate_msgdef(type_name, ros_version=2)
    return foxglove.Schema(name=type_name, encoding="ros2msg", data=text.encode())


class ViewChannels:
    """One CDR channel per topic of the view, in a foxglove.Context of its own (two viewers
    in one process, as in a test, do not share channels); the latest message of each
    latched topic kept to be sent again to a client that subscribes later."""

    def __init__(self, context: foxglove.Context, topics: Sequence[str]) -> None:
        self.channels = {topic: foxglove.Channel(topic, message_encoding="cdr",
                                                 schema=channel_schema(topic_type(topic)),
                                                 context=context)
                         for topic in topics}
        self.latched = {*LATCHED_DERIVED, *(t for t, latched in FORWARDED_TOPICS.items()
                                            if latched)}
        self.held: dict[str, tuple[bytes, int]] = {}
        self.sent = dict.fromkeys(self.channels, 0)

    def send(self, topic: str, raw: bytes, log_ns: int) -> None:
        if topic in self.latched:
            self.held[topic] = (raw, log_ns)
        self.channels[topic].log(raw, log_time=log_ns)
        self.sent[topic] += 1

    def resend_latched(self) -> None:
        """The latched topics' last messages again (a client subscribed since)."""
        for topic, (raw, log_ns) in list(self.held.items()):
            self.channels[topic].log(raw, log_time=log_ns)


class RobotView:
    """The AC3350 as the bag has it: the URDF with the UUT mount, the fixed joints, and a
    /tf of the three gimbal joints per joint state."""

    def __init__(self, p: Mapping[str, Any], stamp_ns: int) -> None:
        """p: the viewer's parameters (uut.*, robot_description_file); `stamp_ns`: the
        stamp of /tf_static (0 in sim time, the start at wall time, as the recorder's)."""
        store = typestore()
        mount = Mount.from_parameters(p["uut.mount_rpy_deg"], p["uut.lever_arm_m"])
        urdf = robot_description(mount, p["robot_description_file"] or None)
        string = store.types["std_msgs/msg/String"](data=urdf)
        self.description = bytes(store.serialize_cdr(string, "std_msgs/msg/String"))
        self.static = static_transforms(store, mount, stamp_ns)
        self.serializer = JointTfSerializer(store)

    def tf(self, joint_state: bytes) -> tuple[int, bytes] | None:
        """(stamp ns, serialized /tf) of one serialized joint state; None if it does not
        carry the table's three joints."""
        try:
            stamps, angles, _ = parse_joint_states([joint_state], JOINT_NAMES)
        except CdrError:
            return None
        return int(stamps[0]), self.serializer.rows(stamps, angles)[0].tobytes()


VIEW_TOPICS = (ROBOT_DESCRIPTION, TF_STATIC, TF, *SAMPLED_TOPICS, *FORWARDED_TOPICS)
