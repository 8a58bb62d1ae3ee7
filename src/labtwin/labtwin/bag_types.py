"""The twin's messages as rosbags knows them: the type store with the twin's own interfaces
(their .msg files from the ament index, or from src/ when the package is not installed), the
QoS a bag records for a latched topic, the errors and warnings of reading and writing bags,
and the injected IMU errors decoded for the results' truth block."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from labtwin.cdr import BatchSerializer, locate_double
from labtwin.share import share_candidates

INTERFACE_PACKAGE = "lab_interfaces"


class BagError(ValueError):
    """A bag path that is missing, empty, not a rosbag2 bag, or lacks a needed topic."""


class BagWarning(UserWarning):
    """A damaged chunk was skipped while reading: its messages are missing."""


def _interface_dir() -> Path:
    """lab_interfaces' .msg files: through the ament index, else in this Python's prefix (the
    pip venv is a ROS prefix, even with AMENT_PREFIX_PATH unset), else in the source tree."""
    candidates = share_candidates(INTERFACE_PACKAGE, "msg")
    for path in candidates:
        if path.is_dir():
            return path
    raise BagError(f"cannot find the {INTERFACE_PACKAGE} message definitions (looked in "
                   f"{', '.join(map(str, candidates))}): install the workspace (make install)")


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """ROS 2 Jazzy types plus lab_interfaces."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(_interface_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{INTERFACE_PACKAGE}/msg/{path.stem}"))
    for path in sorted((_interface_dir().parent / "action").glob("*.action")):
        types.update(action_feedback_types(path.read_text(), path.stem))
    store.register(types)
    return store


def action_feedback_types(text: str, action: str) -> dict:
    """An action's feedback as its topic carries it, `<pkg>/action/<action>_FeedbackMessage`
    (goal_id, feedback), as rosidl generates it; the feedback itself (the .action file's
    third part) is registered as `<pkg>/msg/<action>_Feedback`: the same CDR, under a name
    rosbags can write a ros2msg schema for (it names dependencies by msg/ only)."""
    feedback = text.split("\n---")[2].split("\n", 1)[1]
    inner = f"{INTERFACE_PACKAGE}/msg/{action}_Feedback"
    types = get_types_from_msg(feedback, inner)
    types.update(get_types_from_msg(f"unique_identifier_msgs/UUID goal_id\n{inner} feedback\n",
                                    f"{INTERFACE_PACKAGE}/action/{action}_FeedbackMessage"))
    return types


# rosbag2's offered QoS of a latched publisher (RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1),
# with its "infinite" deadline, lifespan and lease duration.
_INFINITE = QosTime(sec=9223372036, nsec=854775807)
LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                  _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


def zero_padding(raw: bytes, typename: str) -> bytes:
    """The same CDR message with its alignment padding zeroed: rmw's serializer leaves in
    the padding whatever was in memory, rosbags' writes zeros, so a template serialized
    this way makes equal messages equal bytes in every run (a bag a reviewer can compare
    byte for byte)."""
    store = typestore()
    return bytes(store.serialize_cdr(store.deserialize_cdr(raw, typename), typename))


def template_serializer(raw: bytes, typename: str, markers: dict[str, float]
                        ) -> BatchSerializer:
    """A BatchSerializer of a template message `raw` (rmw-serialized) whose float64 triples
    start with the marker values `markers` (field name -> marker), padding zeroed."""
    buf = zero_padding(raw, typename)
    return BatchSerializer(buf, {name: (locate_double(buf, marker), 3)
                                 for name, marker in markers.items()})


def imu_errors_block(raw: bytes) -> dict:
    """truth block (gyro/accel: bias, scale_factor, misalignment 3x3) of a serialized
    lab_interfaces/ImuErrors (/imu/injected_errors)."""
    msg = typestore().deserialize_cdr(raw, "lab_interfaces/msg/ImuErrors")
    return {name: {"bias": getattr(msg, name).bias.tolist(),
                   "scale_factor": getattr(msg, name).scale_factor.tolist(),
                   "misalignment": getattr(msg, name).misalignment.reshape(3, 3).tolist()}
            for name in ("gyro", "accel")}
