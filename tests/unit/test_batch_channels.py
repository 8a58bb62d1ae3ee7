"""Truth batches may leave out a channel that is zero throughout (labtwin.batch_channels):
every reader of a bag takes it as zero."""

from __future__ import annotations

import numpy as np

from labtwin.bag_source import BagSource, iter_batches
from labtwin.bag_types import typestore
from labtwin.batch_channels import FOUNDATION_CHANNELS, TRUE_MOTION_CHANNELS, with_zeros
from labtwin.mcap_writer import BagWriter
from labtwin.sampling import sample_stamp_ns
from labtwin.topics import FOUNDATION_STATE, TOPIC_TYPES, TRUE_UUT_MOTION
from labtwin_cli.environment_report import disturbance, environment_block
from labtwin_cli.results import stream_counts
from labtwin_cli.true_motion import MotionCollector, read_true_motion

RATE_HZ = 400.0


def _batch(topic: str, first: int, count: int, channels: dict[str, np.ndarray]) -> bytes:
    types = typestore().types
    sec, nanosec = divmod(int(sample_stamp_ns(first, RATE_HZ)), 1_000_000_000)
    values = (np.concatenate([np.ravel(v) for v in channels.values()]) if channels
              else np.zeros(0))
    msg = types[TOPIC_TYPES[topic]](
        header=types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](
            sec, nanosec), frame_id=""),
        rate_hz=RATE_HZ, first_index=first, count=count, channels=list(channels),
        units=["rad/s"] * len(channels), values=values)
    return bytes(typestore().serialize_cdr(msg, TOPIC_TYPES[topic]))


def test_a_batch_without_channels_reads_as_zeros_of_every_channel_in_order():
    filled = with_zeros(FOUNDATION_STATE, 5, {})
    assert list(filled) == [name for name, _ in FOUNDATION_CHANNELS]
    for values in filled.values():
        assert values.shape == (5, 3) and not values.any()


def test_the_channels_a_batch_has_are_kept_as_they_are():
    rate = np.arange(12.0).reshape(4, 3)
    filled = with_zeros(TRUE_UUT_MOTION, 4, {"specific_force": -rate, "angular_rate": rate,
                                             "extra": rate})
    assert list(filled) == [name for name, _ in TRUE_MOTION_CHANNELS] + ["extra"]
    assert filled["angular_rate"] is rate and filled["extra"] is rate
    assert np.array_equal(filled["specific_force"], -rate)
    assert not filled["disturbance_angular_rate"].any()
    assert filled["disturbance_specific_force"].shape == (4, 3)


def test_a_bag_of_batches_without_channels_reads_as_zeros(tmp_path):
    """What the motionless lab and a table on a foundation at rest record."""
    rate = np.full((3, 3), 0.25)  # rad/s
    writer = BagWriter(tmp_path / "bag", [(t, TOPIC_TYPES[t])
                                          for t in (FOUNDATION_STATE, TRUE_UUT_MOTION)])
    writer.write(FOUNDATION_STATE, 0, _batch(FOUNDATION_STATE, 0, 3, {}))
    writer.write(TRUE_UUT_MOTION, 0, _batch(TRUE_UUT_MOTION, 0, 3, {
        "angular_rate": rate, "specific_force": 2 * rate}))
    writer.write(TRUE_UUT_MOTION, 1, _batch(TRUE_UUT_MOTION, 3, 0, {}))  # end of stream
    writer.close()
    source = BagSource(tmp_path / "bag")
    try:
        [(first, _, foundation)] = list(iter_batches(source, FOUNDATION_STATE))
        [(_, _, motion)] = list(iter_batches(source, TRUE_UUT_MOTION))
        time_s, rate_dph, accel_mg = disturbance(read_true_motion(tmp_path / "bag"))
        collector = MotionCollector()  # the runner's one pass: the counts and the motion
        samples, lost = stream_counts(source, RATE_HZ, collector)
    finally:
        source.close()
    assert first == 0 and len(foundation) == len(FOUNDATION_CHANNELS)
    assert all(v.shape == (3, 3) and not v.any() for v in foundation.values())
    assert np.array_equal(motion["angular_rate"], rate)
    assert np.array_equal(motion["specific_force"], 2 * rate)
    assert not motion["disturbance_angular_rate"].any()
    # results.yaml keeps its environment block for a motionless lab: zero peaks
    assert np.allclose(time_s, [0.0, 0.0025, 0.005])
    block = environment_block(rate_dph, accel_mg)
    assert block["peak_angular_rate_dph"] == 0.0 and block["peak_acceleration_mg"] == 0.0
    one_pass = collector.result()
    assert np.array_equal(one_pass.time_s, time_s)
    assert np.array_equal(one_pass.specific_force, 2 * rate)
    assert not one_pass.disturbance_force.any()
    assert samples[TRUE_UUT_MOTION] == samples[FOUNDATION_STATE] == 3
    assert lost[TRUE_UUT_MOTION] == lost[FOUNDATION_STATE] == 0
