"""The channels of each truth stream (lab_interfaces/SampleBatch topics), with their units,
and the rule for a channel a batch leaves out (docs/topics-and-qos.md).

A non-empty batch may leave out a channel that is exactly zero throughout it: the motionless
lab publishes its ground motion and foundation state without channels, and turntable_node
leaves the disturbance channels out of /uut/true_motion while the foundation is at rest. In
ideal.yaml that is 264 of the 384 bytes of truth per sample, through DDS and into the bag.
Every reader takes an absent channel as zero: labtwin.bag_source.iter_batches fills it in
(`with_zeros`), the table's base_motion takes a foundation without channels as at rest.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from labtwin.topics import FOUNDATION_STATE, GROUND_MOTION, TRUE_JOINT_STATES, TRUE_UUT_MOTION

GROUND_CHANNELS = (("displacement", "m"), ("velocity", "m/s"), ("acceleration", "m/s^2"))
FOUNDATION_CHANNELS = (("attitude", "rad"), ("angular_rate", "rad/s"),
                       ("angular_acceleration", "rad/s^2"), ("position", "m"),
                       ("velocity", "m/s"), ("acceleration", "m/s^2"))
TRUE_JOINT_CHANNELS = (("position", "rad"), ("velocity", "rad/s"),
                       ("acceleration", "rad/s^2"))
# the UUT's true motion, then the foundation's part of it (zero on a foundation at rest)
UUT_MOTION_CHANNELS = (("angular_rate", "rad/s"), ("specific_force", "m/s^2"))
DISTURBANCE_CHANNELS = (("disturbance_angular_rate", "rad/s"),
                        ("disturbance_specific_force", "m/s^2"))
TRUE_MOTION_CHANNELS = (*UUT_MOTION_CHANNELS, *DISTURBANCE_CHANNELS)

CHANNELS = {GROUND_MOTION: GROUND_CHANNELS, FOUNDATION_STATE: FOUNDATION_CHANNELS,
            TRUE_JOINT_STATES: TRUE_JOINT_CHANNELS, TRUE_UUT_MOTION: TRUE_MOTION_CHANNELS}


def with_zeros(topic: str, count: int, channels: Mapping[str, np.ndarray]
               ) -> dict[str, np.ndarray]:
    """A batch's channels, every channel of `topic` it left out as zeros (count, 3), in the
    topic's order; channels the topic does not list are kept after them."""
    filled = {name: channels[name] if name in channels else np.zeros((count, 3))
              for name, _ in CHANNELS.get(topic, ())}
    filled.update((name, data) for name, data in channels.items() if name not in filled)
    return filled
