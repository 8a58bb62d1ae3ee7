"""Schema entries that several nodes declare alike (pure, no rclpy): each builder holds the
one default, range and wording of its kind of parameter; a node's schema passes what is its
own (the topic, the device, what the seed drives)."""

from __future__ import annotations

from labtwin.params import CREDIT_WINDOW_SAMPLES, PUBLISHER_QOS, SEED_MAX, Param


def own_seed(what: str) -> Param:
    """A random process' own seed; -1 derives it from the common `seed`."""
    return Param("int", -1, f"{what} (-1 = seed)", -1, SEED_MAX)


def sample_topic_depth(queues: str) -> Param:
    """The KEEP_LAST depth of per-sample topics: 0 = auto (labtwin.params.sample_queue_depth),
    else bounded below by check_window_fits_queue."""
    return Param("int", 0, f"queue depth of {queues}; 0 = auto: 2 x the credit window + 10 "
                 "samples, at least 4000 (follows sample_rate_hz)", 0, 1000000)


def credit_window_s(whom: str) -> Param:
    """A flow-credit consumer's window: how far the twin's clock may run ahead of it."""
    return Param("float", 0.0, f"sim time the clock may run ahead of {whom} (s; 0 = auto: "
                 f"{CREDIT_WINDOW_SAMPLES} samples at any sample_rate_hz, 4 s at 400 Hz)",
                 0.0, 3600.0)


def batch_topic_depth(queues: str) -> Param:
    """The KEEP_LAST depth of batched topics (lab_env_node's streams)."""
    return Param("int", 200, f"queue depth of {queues}", 10, 100000)


def hardware_switch(device: str, behaviour: str) -> Param:
    """`hardware.enabled`: a node that stands in for a real device and its driver, at wall
    time only (check_mode_block)."""
    return Param("bool", False, f"behave like a real {device} (wall time only): {behaviour}")


def hardware_rate_hz(default: float, description: str) -> Param:
    """The output rate of a device in hardware mode (Hz)."""
    return Param("float", default, description, 1.0, 5000.0)


def hardware_drops(messages: str) -> Param:
    """`hardware.drop_probability`: the fraction of a device's messages lost on the way."""
    return Param("float", 0.0, f"fraction of {messages} messages lost (-)", 0.0, 0.5)


def hardware_qos(topic: str) -> Param:
    """`hardware.qos`: the publisher QoS of a device's topic in hardware mode."""
    return Param("str", "reliable_volatile", f"QoS of {topic} in hardware mode (reliable_volatile: "
                 "the ROS default a stock driver offers)", choices=PUBLISHER_QOS)
