"""The live view's pure parts: its decimation (rates out against rates in, hand numbers) and
how `labtwin run --view` adds viewer_node to any graph (first, with the recorder's remaps,
UUT mount and URDF), checked before anything starts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from lab_viewer.decimation import Decimator, tick_period_s
from labtwin.params import ParameterError
from labtwin_cli.scenario_check import (
    GRAPH,
    REAL_LAB_GRAPH,
    VIEWER,
    recorder_mount,
    validate_scenario,
    viewer_overrides,
)
from labtwin_cli.spawn import Launch

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
TICK_S = 0.005  # tick_period_s([30, 100])


def sampled(arrival_hz: float, rate_hz: float, seconds: float = 1.0,
            pause: tuple[float, float] | None = None) -> list[float]:
    """Arrival times of the messages forwarded: a stream arriving at `arrival_hz` into a
    depth-1 reader (the newest kept), ticks every TICK_S (none inside `pause`), the
    Decimator at `rate_hz` deciding, as ViewerNode.tick does."""
    decimator, fresh, forwarded = Decimator(rate_hz), None, []
    arrivals = iter(k / arrival_hz for k in range(int(seconds * arrival_hz) + 1))
    upcoming = next(arrivals)
    for k in range(round(seconds / TICK_S)):
        now = k * TICK_S
        while upcoming is not None and upcoming <= now:
            fresh, upcoming = upcoming, next(arrivals, None)
        if pause and pause[0] <= now < pause[1]:
            continue
        if decimator.due(now) and fresh is not None:
            forwarded.append(fresh)
            fresh = None
            decimator.sent_one(now)
    return forwarded


def test_the_timer_ticks_twice_per_slot_of_the_fastest_stream():
    assert tick_period_s([30.0, 100.0]) == TICK_S


@pytest.mark.parametrize("arrival_hz", [400.0, 1000.0, 12_000.0])  # paced to a flat-out RTF 30
def test_a_fast_stream_goes_out_at_the_viewers_rate_whatever_it_arrives_at(arrival_hz):
    """1 s of ticks: 100 slots of 10 ms give 100 IMU messages, 30 slots of 33 ms 30 /tf."""
    assert len(sampled(arrival_hz, 100.0)) == 100
    assert len(sampled(arrival_hz, 30.0)) == 30


def test_a_slow_stream_goes_out_message_by_message():
    """20 Hz in, a 100 Hz viewer: each of the 21 messages of [0, 1 s] once, none twice."""
    out = sampled(20.0, 100.0)
    assert out == [k / 20.0 for k in range(20)]  # the one at 1.0 s comes after the last tick


def test_a_stalled_viewer_does_not_burst_when_it_resumes():
    """No tick in [0.2, 0.7) s (a busy host): the 50 slots that passed are gone, not owed:
    20 messages before, 30 after, the first after the pause the newest sample then."""
    out = sampled(1000.0, 100.0, pause=(0.2, 0.7))
    assert len(out) == 20 + 30
    assert out[20] == pytest.approx(0.7)


def test_a_rate_must_be_positive():
    with pytest.raises(ValueError, match="expected > 0"):
        Decimator(0.0)


def nodes(launch: Launch) -> list[str]:
    return [node for _, _, node in launch.processes]


def test_view_starts_the_viewer_first_beside_any_graph(tmp_path):
    for name, graph in (("ideal.yaml", GRAPH), ("hardware/ac3350.yaml", REAL_LAB_GRAPH)):
        checked = validate_scenario(SCENARIOS / name)
        assert Launch(checked, tmp_path).processes == graph
        assert Launch(checked, tmp_path, view=True).processes == (VIEWER, *graph)


def test_on_a_real_lab_the_viewer_reads_the_imu_topic_the_recorder_records(tmp_path):
    doc = yaml.safe_load((SCENARIOS / "hardware" / "ac3350.yaml").read_text())
    doc["labtwin_run"]["ros__parameters"]["imu_topic"] = "/xsens/imu/data"
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    launch = Launch(validate_scenario(scenario), tmp_path, view=True)
    args = launch.ros_args("viewer_node", tmp_path / "overrides.yaml")
    assert args[args.index("--remap") + 1] == "/imu/data:=/xsens/imu/data"
    assert args[-2:] == ["--enclave", "/labtwin/viewer_node"]


def prepared(scenario: Path, port: int | None) -> dict[str, dict[str, str]]:
    """The overrides `labtwin run --view` gives the nodes (runner._prepare's mount step)."""
    checked = validate_scenario(scenario)
    node_overrides = {"recorder_node": {"bag_path": "bag"}}
    recorder_mount(checked, node_overrides)
    viewer_overrides(checked, node_overrides, port)
    return node_overrides


def test_the_viewer_shows_the_table_the_bag_has(tmp_path):
    """uut_offset.yaml's UUT 0.1 m off the centre (turntable_node's truth): the recorder's
    mount, so the viewer's too, with its URDF and the port asked for."""
    viewer = prepared(SCENARIOS / "uut_offset.yaml", 0)[VIEWER[2]]
    assert json.loads(viewer["uut.lever_arm_m"]) == [0.1, 0.0, 0.0]
    assert json.loads(viewer["uut.mount_rpy_deg"]) == [0.0, 0.0, 0.0]
    assert yaml.safe_load(viewer["robot_description_file"]) == ""
    assert viewer["port"] == "0"
    assert "port" not in prepared(SCENARIOS / "ideal.yaml", None)[VIEWER[2]]


def test_a_viewer_block_applies_with_view_and_is_checked_then(tmp_path):
    doc = yaml.safe_load((SCENARIOS / "ideal_short.yaml").read_text())
    doc["viewer_node"] = {"ros__parameters": {"imu_rate_hz": 50.0}}
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    validate_scenario(scenario)  # not a node the graph leaves idle: --view starts it
    prepared(scenario, 9000)
    with pytest.raises(ParameterError, match=r"viewer_node.port = 70000"):
        prepared(scenario, 70000)
    doc["viewer_node"]["ros__parameters"]["imu_rate_hz"] = 0.0
    scenario.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match=r"viewer_node.imu_rate_hz = 0.0"):
        prepared(scenario, None)


def test_the_overrides_file_has_a_viewer_block_only_with_view(tmp_path):
    checked = validate_scenario(SCENARIOS / "ideal_short.yaml")
    (tmp_path / "logs").mkdir()
    overrides = {"viewer_node": {"port": "0"}, "recorder_node": {"bag_path": "bag"}}
    with_view = Launch(checked, tmp_path, overrides=overrides, view=True).overrides_file()
    assert yaml.safe_load(with_view.read_text())["viewer_node"] == {"ros__parameters":
                                                                    {"port": 0}}
    without = Launch(checked, tmp_path, overrides=overrides).overrides_file()
    assert "viewer_node" not in yaml.safe_load(without.read_text())
