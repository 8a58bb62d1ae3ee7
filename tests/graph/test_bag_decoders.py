"""Every message of every topic of a twin's bag decodes with the readers a ROS 2 user brings:
rosbags' strict CDR deserializer, mcap's ROS 2 decoder and Foxglove's readers (@mcap/core +
@foxglove/rosmsg2-serialization, tests/foxglove/, installed pinned by scripts/install.sh),
each message with at most the 3 bytes of end padding CDR allows (rosbags' own limit), and
the decoders agree on every decoded value (a digest of all fields per topic)."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from labtwin.bag_types import typestore
from labtwin.topics import RECORDED_TOPICS

FOXGLOVE = Path(__file__).resolve().parents[1] / "foxglove"
EXACT = ("/joint_states", "/imu/data")  # the per-sample topics: not one byte left over


@dataclasses.dataclass
class Digest:
    """What a decoded message holds, summed over a topic: the same for any correct decoder."""

    numbers: int = 0
    nan: int = 0
    sum: float = 0.0
    strings: int = 0
    chars: int = 0

    def add(self, value: object) -> None:
        if isinstance(value, (bool, int, float, np.number, np.bool_)):
            self.numbers += 1
            if math.isnan(float(value)):
                self.nan += 1
            else:
                self.sum += float(value)
        elif isinstance(value, str):
            self.strings += 1
            self.chars += len(value)
        elif isinstance(value, (bytes, bytearray, np.ndarray, list, tuple)):
            for item in (value.ravel().tolist() if isinstance(value, np.ndarray) else value):
                self.add(item)
        elif dataclasses.is_dataclass(value):  # rosbags' messages: fields, no constants
            for name, _ in typestore().fielddefs[value.__msgtype__][1]:
                self.add(getattr(value, name))
        elif hasattr(value, "__slots__"):  # mcap_ros2's messages
            for name in value.__slots__:
                self.add(getattr(value, name))
        else:
            raise TypeError(f"cannot digest {type(value).__name__}: {value!r}")

    def assert_equals(self, other: dict | Digest, what: str) -> None:
        other = other if isinstance(other, dict) else dataclasses.asdict(other)
        mine = dataclasses.asdict(self)
        for key in ("numbers", "nan", "strings", "chars"):
            assert mine[key] == other[key], (what, key, mine, other)
        assert mine["sum"] == pytest.approx(other["sum"], rel=1e-12, abs=1e-9), (what, mine, other)


@pytest.fixture(scope="module")
def twin_bag(tactical_run) -> Path:
    """tiny_tactical.yaml through the whole graph (graded IMU: non-zero covariances)."""
    return tactical_run / "bag"


@pytest.fixture(scope="module")
def rosbags_view(twin_bag) -> tuple[dict[str, Digest], Counter]:
    """rosbags' decode of every message: per topic digest, and the largest leftover."""
    store = typestore()
    digests: dict[str, Digest] = {}
    leftover: Counter = Counter()
    with Reader(twin_bag) as reader:
        for connection, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)  # raises on > 3 bytes left
            digests.setdefault(connection.topic, Digest()).add(msg)
            extra = len(raw) - len(store.serialize_cdr(msg, connection.msgtype))
            leftover[connection.topic] = max(leftover[connection.topic], extra)
    return digests, leftover


@pytest.mark.graph
def test_rosbags_decodes_every_message_of_every_topic(rosbags_view):
    digests, leftover = rosbags_view
    assert {t for t, _, _ in RECORDED_TOPICS} <= set(digests)  # everything the twin records
    assert all(0 <= extra <= 3 for extra in leftover.values()), leftover
    assert all(leftover[t] == 0 for t in EXACT), leftover
    # /joint_states: three NaN efforts per message (not measured), nothing else NaN
    samples = digests["/imu/data"].strings  # one frame_id per message
    assert digests["/joint_states"].nan == 3 * samples > 0
    assert sum(d.nan for d in digests.values()) == 3 * samples


@pytest.mark.graph
def test_mcap_ros2_decodes_every_message_alike(twin_bag, rosbags_view):
    digests: dict[str, Digest] = {}
    with (twin_bag / "bag.mcap").open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            digests.setdefault(channel.topic, Digest()).add(msg)
    assert set(digests) == set(rosbags_view[0])
    for topic, digest in digests.items():
        digest.assert_equals(rosbags_view[0][topic], topic)


@pytest.mark.graph
@pytest.mark.skipif(shutil.which("node") is None or shutil.which("npm") is None,
                    reason="Node.js / npm not installed: Foxglove's readers cannot run")
def test_foxglove_readers_decode_every_message_alike(twin_bag, rosbags_view):
    assert (FOXGLOVE / "node_modules" / "@foxglove" / "rosmsg2-serialization").is_dir(), (
        "Foxglove's readers are not installed: run scripts/install.sh (npm ci in tests/foxglove)")
    done = subprocess.run(["node", str(FOXGLOVE / "decode_bag.js"), str(twin_bag / "bag.mcap")],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    topics = json.loads(done.stdout)
    assert set(topics) == set(rosbags_view[0])
    for topic, entry in topics.items():
        assert entry["errors"] == 0, (topic, entry["firstError"])
        assert entry["trailingBytes"] <= (0 if topic in EXACT else 3), (topic, entry)
        rosbags_view[0][topic].assert_equals(entry["digest"], topic)
