"""What calibration_node waits for before its first command, named when it does not come: a
publisher of each stream that it can match (type and QoS, as discovery shows them), and the
recorder (`wait_for_recorder`); and its stream subscriptions, made once the publishers are
known (QoS auto) or at once."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import QoSProfile, qos_policy_name_from_kind
from sensor_msgs.msg import Imu, JointState

from calibration_node.sequencer import STREAMS
from labtwin import ros_common as rc
from labtwin.topics import IMU_DATA, JOINT_STATES, RECORDER_NODE, RECORDER_STATUS, TOPIC_TYPES

if TYPE_CHECKING:
    from calibration_node.node import CalibrationNode

STREAM_TYPES = {topic: TOPIC_TYPES[topic] for topic in STREAMS}


def subscribe(node: CalibrationNode) -> None:
    """The stream subscriptions, raw: QoS `stream_qos` (auto: adapted to the publishers
    discovered now, as rosbag2's recorder does)."""
    for msg_type, topic in ((Imu, IMU_DATA), (JointState, JOINT_STATES)):
        qos = rc.subscription_qos(node, topic, node.p["stream_qos"], node.depth)
        node.stream_qos[topic] = qos
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda status, topic=topic: on_incompatible(node, topic, status))
        node.create_subscription(msg_type, topic, node.sample_callback(topic), qos,
                                 raw=True, event_callbacks=events)
        node.get_logger().info(f"subscribed to {topic} with {rc.qos_text(qos)}")


def on_incompatible(node: CalibrationNode, topic: str, status: object) -> None:
    """DDS found a publisher on `topic` whose QoS cannot match ours: say so at once."""
    policy = qos_policy_name_from_kind(status.last_policy_kind)
    node.qos_events[topic] = policy
    node.get_logger().warning(f"{topic}: a publisher offers an incompatible {policy} QoS "
                              f"policy: expected {rc.qos_text(node.stream_qos[topic])}")


def expected_qos(node: CalibrationNode, topic: str) -> QoSProfile | None:
    """The QoS a publisher must be compatible with (None: auto adapts to any)."""
    if node.p["stream_qos"] == "auto":
        return node.stream_qos.get(topic)
    return rc.named_qos(node.p["stream_qos"], node.depth)


def stream_problem(node: CalibrationNode, topic: str) -> str | None:
    """None if `topic` has a publisher `node` can match, else what is wrong with it: no
    publisher, or only publishers of another type or incompatible QoS (named)."""
    wanted = expected_qos(node, topic)
    expected = STREAM_TYPES[topic] + (f" with QoS {rc.qos_text(wanted)}"
                                      if wanted is not None else " (any QoS)")
    infos = node.get_publishers_info_by_topic(node.resolve_topic_name(topic))  # remaps
    bad = []
    for info in infos:
        why = None if wanted is None else rc.incompatibility(info.qos_profile, wanted)
        if info.topic_type != STREAM_TYPES[topic]:
            why = f"type {info.topic_type}"
        if why is None:
            return None
        offered = info.qos_profile  # discovery carries no history / depth
        bad.append(f"node '{info.node_namespace.rstrip('/')}/{info.node_name}' offers "
                   f"{offered.reliability.name}, {offered.durability.name} ({why})")
    if not infos:
        return f"topic {topic} (no publisher; expected {expected})"
    event = node.qos_events.get(topic)
    return (f"topic {topic} (publisher(s) with incompatible QoS: {'; '.join(bad)}; "
            f"expected {expected}" + (f"; DDS reports incompatible {event}" if event
                                      else "") + ")")


def recorder_ready(node: CalibrationNode) -> bool:
    """Whether the first command may go with `wait_for_recorder` (labtwin run sets it):
    once the recorder (RECORDER_NODE, not any subscriber: the live viewer subscribes too)
    has subscribed to what the node publishes for the bag (progress and result: DDS
    discovery on a loaded host can take seconds, and a latched result whose publisher has
    exited is never delivered) and, at wall time, has written both streams (so the bag
    holds them from before the first command). In lockstep the clock produces nothing
    before every consumer's credit, the recorder's included, so the bag holds the streams
    from the first sample anyway. Fails the node after recorder_timeout_s."""
    if not node.p["wait_for_recorder"]:
        return True
    written = set(node.recorder_streams)
    streams = node.lockstep or written >= set(STREAM_TYPES)
    unheard = [pub.topic_name for pub in (node.pub_progress, node.pub_result)
               if not recorder_subscribed(node, pub.topic_name)]
    if streams and not unheard:
        return True
    if node.recorder_since is None:
        node.recorder_since = time.monotonic()
    elif time.monotonic() - node.recorder_since > node.p["recorder_timeout_s"]:
        node.fail(recorder_timeout(node.p, written, streams, unheard))
    return False


def recorder_subscribed(node: CalibrationNode, topic: str) -> bool:
    """Whether the bag's recorder (RECORDER_NODE) has subscribed to `topic`: any other
    subscriber (the live viewer, a user's tool) does not make the bag hold it."""
    return any(info.node_name == RECORDER_NODE
               for info in node.get_subscriptions_info_by_topic(topic))


def recorder_timeout(p: Mapping, written: set[str], streams: bool, unheard: list[str]) -> str:
    """Why the wait for the recorder timed out: what it has not written, or which of the
    node's topics it has not subscribed to."""
    waited = f"timed out after {p['recorder_timeout_s']} s waiting for the recorder"
    if not streams:
        missing = ", ".join(t for t in STREAM_TYPES if t not in written)
        return (f"{waited} to write {missing} ({RECORDER_STATUS}: "
                + (f"it has written {', '.join(sorted(written))}" if written else
                   "no status from a recorder") + "): the bag would miss the start")
    return (f"{waited} to subscribe to {', '.join(unheard)}: the bag would miss the "
            "calibration's progress and result")
