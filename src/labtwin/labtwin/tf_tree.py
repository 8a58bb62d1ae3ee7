"""The AC3350 as a TF tree (the robot_state_publisher role, without rclpy or tf2_msgs).

Frames (README "Frames and units", kinematics.py): l (local level ENU, REP-103: x East,
y North, z Up) -> t0 (table base, fixed, identity: the base misalignment of a true lab is a few
arcseconds and is left out) -> t3 (outer gimbal, about z) -> t2 (middle gimbal, about x_t3)
-> t1 (inner gimbal, about z_t2) -> uut (fixed: the UUT mount). Every gimbal frame has its
origin at the table's centre of rotation, where the three axes meet.

A TF transform parent -> child carries the child frame's pose in the parent, i.e. the ACTIVE
rotation. kinematics.py uses passive matrices (R_t3_l = rot_z(gamma) etc., rotations.py), so
a joint at angle theta about the unit axis e is the quaternion (e sin(theta/2), cos(theta/2))
and R_active = R_passive^T; the UUT mount (uut.mount_rpy_deg: roll, pitch, yaw about the fixed
axes x, y, z, URDF's rpy) is R_active = Rz(yaw) Ry(pitch) Rx(roll) = rotations.rot_zyx^T.

Serialization: tf2_msgs/msg/TFMessage in little-endian CDR, N messages at once by patching a
template that rosbags serialized (stamps and quaternions at offsets found by marker values,
as labtwin.cdr does for the per-sample topics), so a /tf per joint state costs microseconds.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.typesys.store import Typestore

from labtwin import gimbals
from labtwin.cdr import CdrError, locate_double
from labtwin.share import share_candidates

WORLD = "l"
BASE = "t0"
UUT = "uut"
# (joint name as in /joint_states, parent frame, child frame, unit axis in the parent)
JOINTS = tuple(zip(gimbals.NAMES, (BASE, "t3", "t2"), ("t3", "t2", "t1"), gimbals.UNIT_AXES,
                   strict=True))
FRAMES = (WORLD, BASE, *(j[2] for j in JOINTS), UUT)
BASE_JOINT = "base_mount"  # URDF fixed joint l -> t0
UUT_JOINT = "uut_mount"  # URDF fixed joint t1 -> uut
URDF_PACKAGE = "turntable_node"
URDF_FILE = "ac3350.urdf"
TFMESSAGE = "tf2_msgs/msg/TFMessage"


def joint_quaternions(angles: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of the three gimbal joints: (N, 3) angles (rad; columns
    outer, middle, inner) -> (N, 3, 4), joint k's rotation about its axis (JOINTS)."""
    angles = np.asarray(angles, dtype=float)
    half = 0.5 * angles
    s, c = np.sin(half), np.cos(half)
    out = np.zeros(angles.shape + (4,))
    for k, (*_, axis) in enumerate(JOINTS):
        out[..., k, :3] = s[..., k, None] * np.asarray(axis)
    out[..., 3] = c
    return out


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll) (URDF rpy, rad): q = qz * qy * qx."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


@dataclass(frozen=True)
class Mount:
    """The UUT's pose in t1: rpy (rad, URDF order roll, pitch, yaw) and origin (m)."""

    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_parameters(cls, mount_rpy_deg: Sequence[float], lever_arm_m: Sequence[float]
                        ) -> Mount:
        """From turntable_node's / calibration_node's uut.mount_rpy_deg and uut.lever_arm_m."""
        return cls(tuple(float(a) for a in np.radians(mount_rpy_deg)),
                   tuple(float(x) for x in lever_arm_m))

    @property
    def quaternion(self) -> np.ndarray:
        return quaternion_from_rpy(*self.rpy)


# ---- URDF ------------------------------------------------------------------------------------

def urdf_path() -> Path:
    """The installed ac3350.urdf: through the ament index (a colcon or apt install), else in
    this Python's prefix (the pip venv is a ROS prefix), else in the source tree."""
    candidates = share_candidates(URDF_PACKAGE, f"urdf/{URDF_FILE}")
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(f"cannot find {URDF_FILE} (looked in "
                            f"{', '.join(map(str, candidates))}): install the workspace")


def _fmt(values: Sequence[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def robot_description(mount: Mount = Mount(), path: str | Path | None = None) -> str:
    """The URDF text with the UUT mount joint's origin set to `mount` (the file's other
    joints as they are); `path` None = the installed ac3350.urdf."""
    text = Path(path or urdf_path()).read_text()
    root = ET.fromstring(text, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    joint = root.find(f"joint[@name='{UUT_JOINT}']")
    if joint is None:
        raise ValueError(f"{path or urdf_path()}: no joint {UUT_JOINT!r} to carry the UUT mount")
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", _fmt(mount.xyz))
    origin.set("rpy", _fmt(mount.rpy))
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ---- TFMessage CDR ---------------------------------------------------------------------------

_SEC_MARK = 0x3A5C0000  # stamp markers (sec + k, nanosec = NSEC_MARK + k), unique in a template
_NSEC_MARK = 0x0BADC000
_ROT_MARK = 1.0e299  # quaternion x marker of transform k: _ROT_MARK * (1 + k)


def _transform(store: Typestore, parent: str, child: str, stamp: tuple[int, int],
               xyz: Sequence[float], quat: Sequence[float]):
    """A geometry_msgs/TransformStamped of rosbags' typestore."""
    names = "geometry_msgs/msg/"
    header = store.types["std_msgs/msg/Header"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=stamp[0], nanosec=stamp[1]),
        frame_id=parent)
    vec = store.types[names + "Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
    rot = store.types[names + "Quaternion"](x=float(quat[0]), y=float(quat[1]),
                                            z=float(quat[2]), w=float(quat[3]))
    return store.types[names + "TransformStamped"](
        header=header, child_frame_id=child,
        transform=store.types[names + "Transform"](translation=vec, rotation=rot))


def serialize_tf(store: Typestore, transforms: Sequence[tuple[str, str, int, Sequence[float],
                                                   Sequence[float]]]) -> bytes:
    """TFMessage CDR of (parent, child, stamp ns, xyz m, quaternion xyzw) transforms."""
    msg = store.types[TFMESSAGE](transforms=[
        _transform(store, parent, child, divmod(int(stamp), 1_000_000_000), xyz, quat)
        for parent, child, stamp, xyz, quat in transforms])
    return bytes(store.serialize_cdr(msg, TFMESSAGE))


def static_transforms(store: Typestore, mount: Mount, stamp_ns: int) -> bytes:
    """The /tf_static message: the fixed joints l -> t0 (identity) and t1 -> uut (mount)."""
    return serialize_tf(store, [(WORLD, BASE, stamp_ns, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
                                (JOINTS[-1][2], UUT, stamp_ns, mount.xyz, mount.quaternion)])


class JointTfSerializer:
    """/tf messages of the three gimbal joints for N joint states at once: a rosbags-made
    template (rows of bytes), the stamps and quaternions written in with numpy."""

    def __init__(self, store: Typestore) -> None:
        template = serialize_tf(store, [
            (parent, child, (_SEC_MARK + k) * 1_000_000_000 + _NSEC_MARK + k, (0.0, 0.0, 0.0),
             (_ROT_MARK * (1 + k), 0.0, 0.0, 1.0))
            for k, (_, parent, child, _) in enumerate(JOINTS)])
        if template[:2] != b"\x00\x01":
            raise CdrError(f"TFMessage template encapsulation {template[:2]!r}: expected "
                           "little-endian CDR")
        self.template = np.frombuffer(template, dtype=np.uint8)
        self.stamp_at = [self._locate_stamp(template, k) for k in range(len(JOINTS))]
        self.rotation_at = [locate_double(template, _ROT_MARK * (1 + k))
                            for k in range(len(JOINTS))]

    @staticmethod
    def _locate_stamp(buf: bytes, k: int) -> int:
        pattern = struct.pack("<iI", _SEC_MARK + k, _NSEC_MARK + k)
        first = buf.find(pattern)
        if first < 0 or buf.find(pattern, first + 1) >= 0:
            raise CdrError(f"stamp marker of transform {k} not found once in the template")
        return first

    @property
    def size(self) -> int:
        """Bytes per message (every message has the template's length)."""
        return len(self.template)

    def rows(self, stamps_ns: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """(N, size) uint8: row i = the TFMessage of joint angles[i] (rad, outer, middle,
        inner) stamped stamps_ns[i]; each row's bytes are one serialized message."""
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
        n = len(stamps_ns)
        rows = np.tile(self.template, (n, 1))
        stamp = np.empty((n, 2), dtype="<u4")
        stamp[:, 0] = stamps_ns // 1_000_000_000
        stamp[:, 1] = stamps_ns % 1_000_000_000
        stamp_bytes = stamp.view(np.uint8).reshape(n, 8)
        quats = np.ascontiguousarray(joint_quaternions(angles), dtype="<f8")
        for k in range(len(JOINTS)):
            rows[:, self.stamp_at[k]:self.stamp_at[k] + 8] = stamp_bytes
            at = self.rotation_at[k]
            rows[:, at:at + 32] = quats[:, k].view(np.uint8).reshape(n, 32)
        return rows


def decimate(stamps_ns: np.ndarray, rate_hz: float, last_slot: int | None
             ) -> tuple[np.ndarray, int | None]:
    """Which messages a /tf at `rate_hz` keeps (0 = every one): the first of each 1/rate_hz
    slot of stamps, a slot kept once across calls (`last_slot`: the previous call's result).
    Returns (mask, last slot kept)."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    if rate_hz <= 0.0 or not len(stamps_ns):
        return np.ones(len(stamps_ns), dtype=bool), last_slot
    slots = np.floor(stamps_ns * (rate_hz / 1e9)).astype(np.int64)
    start = np.iinfo(np.int64).min if last_slot is None else last_slot
    seen = np.maximum.accumulate(np.concatenate([[start], slots]))
    return slots > seen[:-1], int(seen[-1])
