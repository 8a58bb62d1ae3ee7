"""Fast paths for the per-sample messages (sensor_msgs/Imu, sensor_msgs/JointState) in CDR.

Publishing builds a whole batch of serialized messages at once by patching a template that
rclpy serialized (stamps and float64 fields at offsets found by marker values), and reading
parses serialized bytes straight into numpy. Both are ~10x cheaper than Python message objects
(ros2-pip-notes: ~20 us per Imu object) and give bit-identical values. Little-endian plain CDR
(XCDR1, what Fast DDS uses for these types) only; anything else is refused.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence

import numpy as np

CDR_LE = b"\x00\x01"
COLUMN_WISE = 8  # from this many messages on, numpy column reads beat struct per message
_HEADER = 4  # encapsulation header; alignment is relative to the byte after it
STAMP = struct.Struct("<iI")  # a std_msgs/Header stamp (sec, nanosec), at offset 4


class CdrError(ValueError):
    """Serialized bytes that are not the expected little-endian CDR message."""


def locate_double(buf: bytes, value: float) -> int:
    """Byte offset of the unique float64 `value` in `buf` (a marker placed in a template)."""
    pattern = struct.pack("<d", value)
    first = buf.find(pattern)
    if first < 0 or buf.find(pattern, first + 1) >= 0:
        raise CdrError(f"marker {value!r} not found exactly once in the template")
    return first


class BatchSerializer:
    """Builds N serialized copies of a template with per-sample stamps and float64 fields.

    `fields` maps a name to (offset, width): `width` consecutive float64 at `offset`.
    """

    def __init__(self, template: bytes, fields: Mapping[str, tuple[int, int]]) -> None:
        if template[:2] != CDR_LE:
            raise CdrError(f"template encapsulation {template[:2]!r}, expected {CDR_LE!r}")
        self._template = np.frombuffer(template, dtype=np.uint8)
        self._fields = dict(fields)

    def build(self, stamps_ns: np.ndarray, values: Mapping[str, np.ndarray]) -> list[bytes]:
        n = len(stamps_ns)
        rows = np.tile(self._template, (n, 1))
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        stamp = np.empty((n, 2), dtype="<u4")
        stamp[:, 0] = stamps_ns // 1_000_000_000
        stamp[:, 1] = stamps_ns % 1_000_000_000
        rows[:, _HEADER:_HEADER + 8] = stamp.view(np.uint8).reshape(n, 8)
        for name, (offset, width) in self._fields.items():
            data = np.ascontiguousarray(values[name], dtype="<f8").reshape(n, width)
            rows[:, offset:offset + 8 * width] = data.view(np.uint8).reshape(n, 8 * width)
        return [row.tobytes() for row in rows]


def _align(pos: int, size: int) -> int:
    rel = pos - _HEADER
    return _HEADER + (rel + size - 1) // size * size


def _check(buf: bytes, what: str) -> None:
    if buf[:2] != CDR_LE:
        raise CdrError(f"{what}: encapsulation {buf[:2]!r}, expected little-endian CDR {CDR_LE!r}")


def header_stamp_ns(buf: bytes) -> int:
    """Stamp of a serialized message that starts with a std_msgs/Header or a Time."""
    try:
        sec, nsec = STAMP.unpack_from(buf, _HEADER)
    except struct.error:
        raise CdrError(f"a message of {len(buf)} bytes has no header stamp: expected at "
                       f"least {_HEADER + 8}") from None
    return sec * 1_000_000_000 + nsec


def header_stamps_ns(buffer: bytes, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """header_stamp_ns of the messages buffer[starts[k]:ends[k]] at once (int64 ns)."""
    if len(starts) and int((ends - starts).min()) < _HEADER + 8:
        short = int(np.argmin(ends - starts))
        raise CdrError(f"message {short} of a batch has {int(ends[short] - starts[short])} "
                       f"bytes, expected at least {_HEADER + 8} (encapsulation and stamp)")
    u8 = np.frombuffer(buffer, dtype=np.uint8)
    return row_stamps_ns(u8[starts[:, None] + np.arange(_HEADER + 8)])


def _stamp_and_frame_end(buf: bytes) -> tuple[int, int]:
    sec, nsec, length = _unpack("<iII", buf, _HEADER, "header")
    _fits(buf, _HEADER + 12, length, "frame_id")
    return sec * 1_000_000_000 + nsec, _HEADER + 12 + length


def _unpack(fmt: str, buf: bytes, pos: int, what: str) -> tuple:
    """struct.unpack_from, a short message raising CdrError (not struct.error)."""
    try:
        return struct.unpack_from(fmt, buf, pos)
    except struct.error:
        raise CdrError(f"{what} at byte {pos} runs past the message's {len(buf)} bytes: "
                       "expected a complete message") from None


def _fits(buf: bytes, pos: int, size: int, what: str) -> None:
    """A sequence or string length read from the message must fit in what is left of it (a
    corrupt count of 4e9 otherwise asks struct for gigabytes)."""
    if size > len(buf) - pos:
        raise CdrError(f"{what} of {size} bytes at byte {pos} does not fit the message's "
                       f"{len(buf)} bytes: expected a length within the message")


def _indexed(what: str, index: int, exc: CdrError) -> CdrError:
    return CdrError(f"{what} message {index}: {exc}")


def same_length(messages: Sequence[bytes]) -> bool:
    """Whether every message has the first one's length (True for none): in C, ~10x faster
    than a generator over them, and the per-sample streams' hot path asks it per batch."""
    return len(set(map(len, messages))) <= 1


def _rows(messages: Sequence[bytes], fixed: int) -> np.ndarray | None:
    """The messages as an (N, L) byte array when they share their length and their first
    `fixed` bytes after the stamp (encapsulation, frame_id, names...): then every field sits
    at the same offset in every message and can be read column-wise. None otherwise."""
    if len(messages) < COLUMN_WISE or not same_length(messages):
        return None
    rows = np.frombuffer(b"".join(messages), dtype=np.uint8).reshape(len(messages), -1)
    layout = np.concatenate([rows[:, :_HEADER], rows[:, _HEADER + 8:fixed]], axis=1)
    return rows if bool((layout == layout[0]).all()) else None


def row_stamps_ns(rows: np.ndarray) -> np.ndarray:
    """header_stamp_ns of messages given as the rows of an (N, L) byte array."""
    sec_nsec = np.ascontiguousarray(rows[:, _HEADER:_HEADER + 8]).view("<i4").astype(np.int64)
    return sec_nsec[:, 0] * 1_000_000_000 + (sec_nsec[:, 1] & 0xFFFFFFFF)


def _doubles(rows: np.ndarray, offset: int, count: int) -> np.ndarray:
    return np.ascontiguousarray(rows[:, offset:offset + 8 * count]).view("<f8").astype(float)


def parse_imu(messages: Sequence[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (ns), angular velocity (N,3) and linear acceleration (N,3) of serialized Imu."""
    if messages:
        try:
            _check(messages[0], "sensor_msgs/Imu")
            _, pos = _stamp_and_frame_end(messages[0])
        except CdrError as exc:
            raise _indexed("sensor_msgs/Imu", 0, exc) from None
        start = _align(pos, 8) + 13 * 8  # after orientation (4) and its covariance (9)
        rows = _rows(messages, pos)
        # one layout (and long enough): read the columns (the same doubles, ~20x faster)
        if rows is not None and rows.shape[1] >= start + 15 * 8:
            return (row_stamps_ns(rows), _doubles(rows, start, 3),
                    _doubles(rows, start + 12 * 8, 3))
    n = len(messages)
    stamps = np.empty(n, dtype=np.int64)
    data = np.empty((n, 6))
    for i, buf in enumerate(messages):
        try:
            _check(buf, "sensor_msgs/Imu")
            stamps[i], pos = _stamp_and_frame_end(buf)
            start = _align(pos, 8) + 13 * 8
            data[i, :3] = _unpack("<3d", buf, start, "angular_velocity")
            data[i, 3:] = _unpack("<3d", buf, start + 12 * 8, "linear_acceleration")
        except CdrError as exc:
            raise _indexed("sensor_msgs/Imu", i, exc) from None
    return stamps, data[:, :3], data[:, 3:]


def _parse_strings(buf: bytes, pos: int) -> tuple[list[str], int]:
    (count,) = _unpack("<I", buf, _align(pos, 4), "name count")
    pos = _align(pos, 4) + 4
    _fits(buf, pos, 4 * count, f"name sequence of {count} strings")
    names = []
    for k in range(count):
        pos = _align(pos, 4)
        (length,) = _unpack("<I", buf, pos, f"name[{k}] length")
        _fits(buf, pos + 4, length, f"name[{k}]")
        raw = buf[pos + 4:pos + 3 + length]
        try:
            names.append(raw.decode())
        except UnicodeDecodeError as exc:
            raise CdrError(f"name[{k}] {raw!r} is not UTF-8 (byte {exc.start}): expected a "
                           "UTF-8 joint name") from None
        pos += 4 + length
    return names, pos


def _parse_doubles(buf: bytes, pos: int) -> tuple[tuple[float, ...], int]:
    pos = _align(pos, 4)
    (count,) = _unpack("<I", buf, pos, "double sequence count")
    pos = _align(pos + 4, 8) if count else pos + 4
    _fits(buf, pos, 8 * count, f"double sequence of {count} values")
    return struct.unpack_from(f"<{count}d", buf, pos), pos + 8 * count


def parse_joint_states(messages: Sequence[bytes], joints: Sequence[str]
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (ns), positions and velocities (N, len(joints)) of serialized JointState, the
    columns in the order of `joints` whatever order the publisher used."""
    try:
        fast = _joint_columns(messages, joints)
    except CdrError:
        fast = None  # the per-message path names the message
    if fast is not None:
        return fast
    n = len(messages)
    stamps = np.empty(n, dtype=np.int64)
    pos_out = np.empty((n, len(joints)))
    vel_out = np.empty((n, len(joints)))
    for i, buf in enumerate(messages):
        try:
            _check(buf, "sensor_msgs/JointState")
            stamps[i], pos = _stamp_and_frame_end(buf)
            names, pos = _parse_strings(buf, pos)
            position, pos = _parse_doubles(buf, pos)
            velocity, pos = _parse_doubles(buf, pos)
        except CdrError as exc:
            raise _indexed("sensor_msgs/JointState", i, exc) from None
        try:
            order = [names.index(j) for j in joints]
        except ValueError as exc:
            raise CdrError(f"sensor_msgs/JointState names {names}, expected {list(joints)}"
                           ) from exc
        if len(position) != len(names) or len(velocity) != len(names):
            raise CdrError(f"sensor_msgs/JointState with {len(names)} names has "
                           f"{len(position)} positions and {len(velocity)} velocities")
        pos_out[i] = [position[k] for k in order]
        vel_out[i] = [velocity[k] for k in order]
    return stamps, pos_out, vel_out


def _joint_columns(messages: Sequence[bytes], joints: Sequence[str]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """parse_joint_states for messages of one layout (same names, same lengths), or None."""
    if not messages:
        return None
    buf = messages[0]
    _check(buf, "sensor_msgs/JointState")
    _, pos = _stamp_and_frame_end(buf)
    names, pos = _parse_strings(buf, pos)
    if any(j not in names for j in joints):
        return None  # the per-message path names the problem
    position, pos_end = _parse_doubles(buf, pos)
    velocity, _ = _parse_doubles(buf, pos_end)
    if len(position) != len(names) or len(velocity) != len(names):
        return None
    rows = _rows(messages, pos)  # names and the position count are part of the layout
    if rows is None:
        return None
    order = [names.index(j) for j in joints]
    n_names = len(names)
    p_at = _align(_align(pos, 4) + 4, 8) if n_names else _align(pos, 4) + 4
    v_count_at = _align(p_at + 8 * n_names, 4)
    if not bool((rows[:, v_count_at:v_count_at + 4] == rows[0, v_count_at:v_count_at + 4]).all()):
        return None
    v_at = _align(v_count_at + 4, 8) if n_names else v_count_at + 4
    return (row_stamps_ns(rows), _doubles(rows, p_at, n_names)[:, order],
            _doubles(rows, v_at, n_names)[:, order])


def parse_batch_header(buf: bytes) -> tuple[int, int]:
    """(first_index, count) of a serialized lab_interfaces/SampleBatch."""
    _check(buf, "lab_interfaces/SampleBatch")
    _, pos = _stamp_and_frame_end(buf)
    pos = _align(pos, 8) + 8  # rate_hz
    first, count = _unpack("<QI", buf, pos, "first_index and count")
    return first, count
