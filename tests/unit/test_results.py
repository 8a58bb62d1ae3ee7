"""labtwin_cli.results.stream_counts: the sample accounting of results.yaml, against hand
counts of bags with a gap and a repeat, and with two samples swapped."""

from __future__ import annotations

import numpy as np

from imu_node.node import imu_serializer
from labtwin.bag_source import BagSource
from labtwin.mcap_writer import BagWriter
from labtwin.sampling import sample_stamp_ns
from labtwin.topics import IMU_DATA, RECORDED_TOPICS
from labtwin_cli.results import stream_counts


def imu_bag(path, indices) -> None:
    stamps = sample_stamp_ns(np.array(indices), 400.0)
    raws = imu_serializer("uut").build(stamps, {"angular_velocity": np.zeros((len(stamps), 3)),
                                                "linear_acceleration": np.zeros((len(stamps), 3))})
    writer = BagWriter(path, [(t, m) for t, m, _ in RECORDED_TOPICS])
    for stamp, raw in zip(stamps, raws):
        writer.write(IMU_DATA, int(stamp), raw)
    writer.close()


def test_a_reordered_stream_loses_nothing(tmp_path):
    indices = [*range(0, 50), 51, 50, *range(52, 100)]  # 50 arrived after 51
    imu_bag(tmp_path / "bag", indices)
    source = BagSource(tmp_path / "bag")
    samples, lost = stream_counts(source, 400.0)
    source.close()
    assert samples[IMU_DATA] == 100 and lost[IMU_DATA] == 0


def test_stream_counts_count_a_gap_and_a_repeat(tmp_path):
    indices = [*range(0, 10), *range(12, 3000), 50]  # 10 and 11 missing, 50 twice
    imu_bag(tmp_path / "bag", indices)
    source = BagSource(tmp_path / "bag")
    samples, lost = stream_counts(source, 400.0)
    source.close()
    assert samples[IMU_DATA] == 2999  # 3000 - 2 + 1
    assert lost[IMU_DATA] == 3  # two missing, one repeated
    assert all(n == 0 for topic, n in samples.items() if topic != IMU_DATA)


def test_identity_and_date_of_a_calibration():
    """`uut`, `lab` from the node's parameters; `run.date` the first stamp where it is a
    wall-clock time (2021-01-01T00:00:00Z = 1609459200 s), else now (sim time from 0)."""
    from calibration_node.schema import SCHEMA
    from labtwin import results_schema
    from labtwin.params import validate

    p = validate("calibration_node", SCHEMA, {"uut.serial": "SN 42"})
    doc = {"run": {}}
    results_schema.identify(doc, p, 1_609_459_200 * 10**9)
    assert doc["uut"] == {"model": "", "serial": "SN 42"}
    assert doc["lab"] == {"table": "ACUTRONIC AC3350", "controller": "ACUTROL3000",
                          "latitude_deg": 48.26675, "gravity": 9.80745}
    assert doc["run"]["date"] == "2021-01-01T00:00:00+00:00"
    assert results_schema.calibration_date(5 * 10**9)[:4] >= "2025"
    assert results_schema.undocumented(doc) == []
