"""A bag's IMU recording as arrays: the /imu/data stamps, gyro and accel samples and the
/joint_states velocities, each in stamp order, read by MCAP chunks (labtwin.bag_source.BagSource,
a bag killed before its index streamed) with the labtwin.cdr parsers. No rclpy.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.topics import IMU_DATA, JOINT_STATES, RECORDED_TOPICS

MIN_SAMPLES = 16  # the fewest IMU samples of a usable static record
PARSE_BLOCK = 1 << 16  # messages parsed at a time
TOPIC_TYPES = {topic: kind for topic, kind, _ in RECORDED_TOPICS}
IMU_TYPE, JOINT_TYPE = TOPIC_TYPES[IMU_DATA], TOPIC_TYPES[JOINT_STATES]


class RecordingError(ValueError):
    """A bag that gives no IMU recording (one line naming the bag and what is wrong)."""


class NotABagError(RecordingError):
    """A path labtwin.bag_source.BagSource refuses: missing, empty or not a rosbag2 bag."""


@dataclass
class Recording:
    """A bag's /imu/data and /joint_states, each in stamp order without repeated stamps."""

    rate_hz: float  # IMU rate from the median stamp step
    stamps: np.ndarray  # IMU header stamps, ns
    gyro: np.ndarray  # rad/s, (N, 3)
    accel: np.ndarray  # m/s^2, (N, 3)
    joint_stamps: np.ndarray | None  # ns; None: no usable /joint_states
    joint_velocity: np.ndarray | None  # rad/s, (M, 3)
    notes: list[str]

    @property
    def origin_ns(self) -> int:
        """The first stamp of either stream: where results.yaml's durations count from."""
        first = int(self.stamps[0])
        return first if self.joint_stamps is None else min(first, int(self.joint_stamps[0]))


def read_bag(path: str) -> Recording:
    """The IMU samples (at least MIN_SAMPLES) and joint velocities of a bag; a bag killed
    before its index is streamed (labtwin.bag_source.BagSource). NotABagError for a path that is no
    bag, RecordingError/BagError, one line, for a bag without such a recording."""
    from labtwin.bag_source import BagSource
    from labtwin.bag_types import BagError

    try:
        source = BagSource(path, warn=False)  # damaged chunks: in the notes
    except BagError as exc:
        raise NotABagError(str(exc)) from None
    try:
        types = source.topic_types()  # None: truncated, the topics are known once read
        if types is not None and types.get(IMU_DATA) != IMU_TYPE:
            raise RecordingError(_not_imu_bag(path, types))
        topics = [IMU_DATA]
        if types is None or types.get(JOINT_STATES) == JOINT_TYPE:
            topics.append(JOINT_STATES)
        try:
            imu, joints, joint_note = _parse_streams(source.batches(topics))
        except (RecordingError, BagError):
            raise
        except Exception as exc:  # rosbags/mcap errors of a damaged file
            raise RecordingError(f"bag {path} cannot be read: {type(exc).__name__}: {exc}"
                                 ) from exc
    finally:
        source.close()
    stamps, gyro, accel = _in_stamp_order(*imu)
    if len(stamps) < MIN_SAMPLES:
        what = "no" if len(stamps) == 0 else f"only {len(stamps)}"
        damaged = f" ({'; '.join(source.damaged)})" if source.damaged else ""
        raise RecordingError(f"bag {path} has {what} {IMU_DATA} messages{damaged}: need at "
                             f"least {MIN_SAMPLES} {IMU_TYPE} samples of a static IMU")
    step = float(np.median(np.diff(stamps)))
    if not step > 0:
        raise RecordingError(f"bag {path}: {IMU_DATA} stamps do not increase")
    notes = [joint_note] if joint_note else []
    notes += [f"warning: {line}" for line in source.damaged]
    if not source.complete:
        notes.append(f"note: bag {path} was not closed ({source.problem}); read "
                     f"{source.recovered} messages from its .mcap"
                     + (f", {source.truncation}" if source.truncation else ""))
    js_stamps = js_velocity = None
    if joints is not None and len(joints[0]):
        js_stamps, _, js_velocity = _in_stamp_order(*joints)
    return Recording(1e9 / step, stamps, gyro, accel, js_stamps, js_velocity, notes)


def _in_stamp_order(stamps: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """Sorted by stamp, a repeated stamp kept once (a recorder's duplicates, reordering)."""
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0]) if len(stamps) else np.array([], bool)
    return (stamps[keep], *(c[order][keep] for c in columns))


def _not_imu_bag(path: str, types: dict[str, str]) -> str:
    """The line for a bag without /imu/data of type sensor_msgs/msg/Imu."""
    if IMU_DATA in types:
        return f"bag {path}: {IMU_DATA} is {types[IMU_DATA]}: expected {IMU_TYPE}"
    names = sorted(types)
    listed = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    return (f"bag {path} has no {IMU_DATA} topic: expected a recording with {IMU_DATA} "
            f"({IMU_TYPE}); its topics: {listed or 'none'}")


def _parse_streams(batches: Iterable[Any]) -> tuple[
        tuple[np.ndarray, ...], tuple[np.ndarray, ...] | None, str | None]:
    """(IMU stamps, gyro, accel), (joint stamps, positions, velocities) or None, and a note
    when the joint states cannot be used, from labtwin.bag_batches.MessageBatch es (read by MCAP
    chunks); labtwin.cdr parsers in blocks of about PARSE_BLOCK messages, so a 2 h recording
    never sits in memory as Python bytes objects."""
    from labtwin.cdr import CdrError, parse_imu, parse_joint_states

    parsers = {IMU_DATA: parse_imu, JOINT_STATES: lambda b: parse_joint_states(b, JOINT_NAMES)}
    parts: dict[str, list] = {IMU_DATA: [], JOINT_STATES: []}
    blocks: dict[str, list[bytes]] = {IMU_DATA: [], JOINT_STATES: []}
    note = None

    def flush(topic: str) -> None:
        nonlocal note
        try:
            parts[topic].append(parsers[topic](blocks[topic]))
        except CdrError as exc:
            if topic == IMU_DATA:
                raise
            note = (f"note: {JOINT_STATES} cannot be used ({exc}): the static segments are "
                    "not known, the whole record is analysed")
            parsers[JOINT_STATES] = lambda b: None
        blocks[topic] = []

    for batch in batches:
        blocks[batch.topic] += batch.raws()
        if len(blocks[batch.topic]) >= PARSE_BLOCK:
            flush(batch.topic)
    for topic in blocks:
        if blocks[topic] or not parts[topic]:
            flush(topic)
    imu = tuple(np.concatenate(c) for c in zip(*parts[IMU_DATA]))
    joint_parts = [p for p in parts[JOINT_STATES] if p is not None]
    joints = (None if note or not joint_parts
              else tuple(np.concatenate(c) for c in zip(*joint_parts)))
    return imu, joints, note  # type: ignore[return-value]
