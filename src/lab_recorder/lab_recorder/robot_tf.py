"""The robot_state_publisher role of recorder_node: the AC3350 (labtwin.tf_tree) as
/robot_description (std_msgs/String, the URDF), /tf_static (the fixed joints) and /tf (the
three gimbal joints from the /joint_states the recorder writes, same log time, at most
`tf_rate_hz`: by default 20 Hz, robot_state_publisher's publish_frequency).

Into the bag always, serialized with rosbags' typestore: the pip install has no tf2_msgs.
Live as well: /robot_description always (std_msgs is there), /tf_static and /tf where
`tf2_msgs` imports (an apt install), as pre-serialized bytes, at the moment the joint states
are written (each WRITE_BATCH or flush, so up to flush_period_s late); /tf only while some
subscriber listens."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from labtwin import ros_common as rc
from labtwin.bag_batches import MessageBatch
from labtwin.bag_types import typestore
from labtwin.cdr import CdrError, parse_joint_states
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.mcap_writer import BagWriter
from labtwin.tf_tree import JointTfSerializer, Mount, decimate, robot_description, static_transforms
from labtwin.topics import JOINT_STATES, ROBOT_DESCRIPTION, TF, TF_STATIC

TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,  # tf2_ros' TransformBroadcaster
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)


class RobotTf:
    def __init__(self, node: Node, writer: BagWriter, p: Mapping[str, Any], stamp_ns: int
                 ) -> None:
        """Writes /robot_description and /tf_static at `stamp_ns` (log time and stamp) and
        publishes them latched; p: the recorder's parameters (tf_rate_hz, uut.*,
        robot_description_file)."""
        store = typestore()
        self.node, self.writer = node, writer
        self.rate_hz = p["tf_rate_hz"]
        self.last_slot: int | None = None
        self.refused = False
        self.serializer = JointTfSerializer(store)
        mount = Mount.from_parameters(p["uut.mount_rpy_deg"], p["uut.lever_arm_m"])
        self.urdf = robot_description(mount, p["robot_description_file"] or None)
        description = store.serialize_cdr(store.types["std_msgs/msg/String"](data=self.urdf),
                                          "std_msgs/msg/String")
        static = static_transforms(store, mount, stamp_ns)
        writer.write(ROBOT_DESCRIPTION, stamp_ns, bytes(description))
        writer.write(TF_STATIC, stamp_ns, static)
        self.pub_description = node.create_publisher(String, ROBOT_DESCRIPTION, rc.latched_qos())
        self.pub_description.publish(String(data=self.urdf))
        self.pub_tf = None
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:  # the pip venv: the bag only
            return
        rc.publish_serialized(node.create_publisher(TFMessage, TF_STATIC, rc.latched_qos()),
                              [static])
        self.pub_tf = node.create_publisher(TFMessage, TF, TF_QOS)

    def joint_states(self, raws: Sequence[bytes], log_ns: Sequence[int] | None) -> None:
        """/tf of these serialized joint states, each at its joint state's log time
        (`log_ns`; None = its stamp, as at sim time), decimated to tf_rate_hz."""
        try:
            if self.rate_hz > 0.0:  # the kept ones by their stamps alone: parse only those
                batch = MessageBatch.of(JOINT_STATES, raws, log_ns)
                keep, self.last_slot = decimate(batch.stamps_ns(), self.rate_hz,
                                                self.last_slot)
                picked = np.flatnonzero(keep)
                raws = batch.raws(picked)
                log_ns = None if batch.log_ns is None else batch.log_ns[picked]
            if not raws:
                return
            stamps, angles, _ = parse_joint_states(raws, JOINT_NAMES)
        except CdrError as exc:  # not the table's joints: record them, no /tf
            if not self.refused:
                self.node.get_logger().warning(f"no /tf from /joint_states: {exc}")
                self.refused = True
            return
        logs = stamps if log_ns is None else np.asarray(log_ns, dtype=np.int64)
        rows = self.serializer.rows(stamps, angles)
        self.writer.write_rows(TF, logs, rows)
        if self.pub_tf is not None and self.pub_tf.get_subscription_count():  # live, if heard
            rc.publish_serialized(self.pub_tf, [row.tobytes() for row in rows])
