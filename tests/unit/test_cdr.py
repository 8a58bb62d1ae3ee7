"""CDR fast paths give exactly what rclpy's own (de)serialization gives."""

import warnings

import numpy as np
import pytest

warnings.filterwarnings("ignore", category=DeprecationWarning)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

from imu_node.node import imu_serializer  # noqa: E402
from labtwin.cdr import CdrError, parse_imu, parse_joint_states, same_length  # noqa: E402
from turntable_node.node import joint_state_serializer  # noqa: E402


@pytest.mark.parametrize("frame", ["uut", "a", "imu_link_0", "abcdefg"])
def test_imu_batch_roundtrip(frame):
    rng = np.random.default_rng(0)
    omega, force = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    stamps = np.array([0, 2_500_000, 1_000_000_001, 7_999_999_999, 10**12])
    bufs = imu_serializer(frame).build(stamps, {"angular_velocity": omega,
                                                "linear_acceleration": force})
    msg = deserialize_message(bufs[2], Imu)
    assert msg.header.frame_id == frame
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 1)
    assert msg.angular_velocity.y == omega[2, 1] and msg.linear_acceleration.z == force[2, 2]
    assert msg.orientation_covariance[0] == -1.0
    got_stamps, got_omega, got_force = parse_imu(bufs)
    np.testing.assert_array_equal(got_stamps, stamps)
    np.testing.assert_array_equal(got_omega, omega)
    np.testing.assert_array_equal(got_force, force)


def test_joint_states_any_order_and_foreign_messages():
    msg = JointState(name=["inner", "outer", "middle"], position=[3.0, 1.0, 2.0],
                     velocity=[30.0, 10.0, 20.0])
    msg.header.frame_id = "x"
    _, pos, vel = parse_joint_states([serialize_message(msg)], ("outer", "middle", "inner"))
    np.testing.assert_array_equal(pos, [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(vel, [[10.0, 20.0, 30.0]])
    ours = joint_state_serializer().build(np.array([5]), {"position": [[1, 2, 3]],
                                                          "velocity": [[4, 5, 6]]})
    decoded = deserialize_message(ours[0], JointState)
    assert list(decoded.name) == ["outer", "middle", "inner"]
    assert list(decoded.velocity) == [4.0, 5.0, 6.0]
    with pytest.raises(CdrError, match="expected"):
        parse_joint_states([serialize_message(JointState(name=["a"], position=[1.0],
                                                         velocity=[1.0]))], ("outer",))
    with pytest.raises(CdrError, match="little-endian"):
        parse_imu([b"\x00\x00" + ours[0][2:]])


def _joint_message(names, position, velocity, stamp_ns, frame="base"):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity))
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return serialize_message(msg)


def test_joint_states_of_mixed_layouts_read_message_by_message():
    # one layout is read column-wise, mixed ones one by one: the same values either way
    a = _joint_message(["outer", "middle", "inner"], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], 10)
    b = _joint_message(["inner", "outer", "middle"], [9.0, 7.0, 8.0], [0.3, 0.1, 0.2], 20)
    c = _joint_message(["outer", "middle", "inner"], [1.5, 2.5, 3.5], [4.5, 5.5, 6.5], 30,
                       frame="a_longer_frame")
    assert len(a) == len(b) != len(c)  # a and b differ only in the order of the names
    for batch in ([a, b] * 6, [a, c] * 6):
        stamps, pos, vel = parse_joint_states(batch, ("outer", "middle", "inner"))
        other = [7, 8, 9] if batch[1] is b else [1.5, 2.5, 3.5]
        np.testing.assert_array_equal(stamps, [10, 20 if batch[1] is b else 30] * 6)
        np.testing.assert_array_equal(pos, [[1, 2, 3], other] * 6)
    np.testing.assert_array_equal(parse_joint_states([b] * 12, ("outer", "middle", "inner"))[2],
                                  [[0.1, 0.2, 0.3]] * 12)  # one layout, reordered columns


def test_many_messages_of_one_layout_read_back_exactly():
    rng = np.random.default_rng(3)
    n = 1000
    stamps = 10**9 * 1234 + np.arange(n) * 2_500_000
    values = {"position": rng.normal(size=(n, 3)), "velocity": rng.normal(size=(n, 3))}
    got = parse_joint_states(joint_state_serializer().build(stamps, values),
                             ("outer", "middle", "inner"))
    np.testing.assert_array_equal(got[0], stamps)
    np.testing.assert_array_equal(got[1], values["position"])
    np.testing.assert_array_equal(got[2], values["velocity"])
    omega = rng.normal(size=(n, 3))
    imu = parse_imu(imu_serializer("uut").build(stamps, {"angular_velocity": omega,
                                                         "linear_acceleration": -omega}))
    np.testing.assert_array_equal(imu[0], stamps)
    np.testing.assert_array_equal(imu[1], omega)
    np.testing.assert_array_equal(imu[2], -omega)


# The CDR alignment padding of the twin's JointState template (frame 'turntable_base', joints
# outer, middle, inner), by hand: alignment is relative to byte 4 (after the encapsulation);
# frame_id ends at 30, the names at 45, 58 and 69, each double array starts on 8 (rel.).
JOINT_STATE_PADDING = (31, 46, 47, 59, 70, 71, 104, 105, 106, 107, 136, 137, 138, 139)


def test_the_joint_state_template_pads_with_zeros():
    """rmw leaves in the padding whatever was in memory (the bags of two runs differed
    there); the template zeroes it (labtwin.bag_types.zero_padding), so equal joint states
    are equal bytes in every run."""
    template = joint_state_serializer().build(np.array([0]), {"position": np.zeros((1, 3)),
                                                              "velocity": np.zeros((1, 3))})[0]
    assert len(template) == 164
    assert [template[k] for k in JOINT_STATE_PADDING] == [0] * len(JOINT_STATE_PADDING)


def test_zero_padding_clears_dirty_padding_and_nothing_else():
    """Positive control: padding set to 0xAA (as a dirty buffer leaves it) comes back zero,
    every other byte unchanged."""
    from labtwin.bag_types import zero_padding

    clean = joint_state_serializer().build(np.array([12_345]), {
        "position": np.array([[0.1, 0.2, 0.3]]), "velocity": np.array([[1.0, 2.0, 3.0]])})[0]
    dirty = bytearray(clean)
    for k in JOINT_STATE_PADDING:
        dirty[k] = 0xAA
    assert zero_padding(bytes(dirty), "sensor_msgs/msg/JointState") == clean


def test_same_length_tells_one_layout_from_mixed_lengths():
    assert same_length([]) and same_length([b"ab"]) and same_length([b"ab", b"cd", b"ef"])
    assert not same_length([b"ab", b"abc", b"cd"])
    assert not same_length([b"ab"] * 1000 + [b"a"])  # the odd one last


def test_the_stamps_of_separate_messages_at_once_are_rclpys():
    """MessageBatch.of(...).stamps_ns() of JointStates of different lengths (names of their
    own), as recorder_node's /tf decimation reads them, is each header stamp as rclpy
    serialized it."""
    from labtwin.bag_batches import MessageBatch

    raws, want = [], []
    for k, (sec, nsec) in enumerate([(0, 0), (1, 2_500_000), (1797196691, 999_999_999)]):
        msg = JointState(name=["j" * (8 * k + 1)], position=[0.1 * k])
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        raws.append(serialize_message(msg))
        want.append(sec * 10**9 + nsec)
    assert len({len(r) for r in raws}) == 3
    assert MessageBatch.of("/joint_states", raws).stamps_ns().tolist() == want
