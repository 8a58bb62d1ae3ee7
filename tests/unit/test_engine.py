"""The study engine's own parts (labtwin_cli.engine): its messages are the nodes' bytes, a
run is a function of its seed, and what it cannot run it refuses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from imu_node.node import imu_serializer as node_imu_serializer
from labtwin.params import ParameterError
from labtwin_cli.engine import messages
from labtwin_cli.engine.run import max_difference, run_scenario
from labtwin_cli.run_errors import RunError
from turntable_node.node import joint_state_serializer as node_joint_state_serializer

DATA = Path(__file__).resolve().parents[1] / "data"


def test_the_engines_messages_are_the_nodes_bytes():
    rng = np.random.default_rng(1)
    stamps = np.array([0, 2_500_000, 10**9 + 7])
    imu = {"angular_velocity": rng.normal(size=(3, 3)),
           "linear_acceleration": rng.normal(size=(3, 3))}
    assert (messages.imu_serializer("uut", 1e-6, 2e-5).build(stamps, imu)
            == node_imu_serializer("uut", 1e-6, 2e-5).build(stamps, imu))
    joints = {"position": rng.normal(size=(3, 3)), "velocity": rng.normal(size=(3, 3))}
    assert (messages.joint_state_serializer().build(stamps, joints)
            == node_joint_state_serializer().build(stamps, joints))


def test_a_run_is_a_function_of_its_seed():
    scenario = DATA / "tiny_tactical.yaml"
    first, again, other = (run_scenario(scenario, seed=s).doc for s in (3, 3, 4))
    assert first["gyro"] == again["gyro"] and first["accel"] == again["accel"]
    assert first["gyro"]["bias"] != other["gyro"]["bias"]
    assert first["run"]["seed"] == 3


def test_overrides_are_typed_as_the_runners():
    doc = run_scenario(DATA / "tiny.yaml", overrides={
        "calibration_node": {"static_window_s": "0.5"}}).doc
    assert {p["samples"] for p in doc["poses"] if p["kind"] == "static"} == {201}


def test_a_graph_without_the_twin_is_refused(tmp_path):
    doc = yaml.safe_load((DATA / "tiny.yaml").read_text())
    doc["turntable_node"] = {"ros__parameters": {"acl_server": {"enabled": True}}}
    doc["/**"]["ros__parameters"]["use_sim_time"] = False
    del doc["lab_env_node"]
    path = tmp_path / "acl.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match="twin only"):
        run_scenario(path)


def test_max_difference_names_the_largest_gap():
    assert max_difference({"a": [1.0, 2.0], "b": {"c": 3}}, {"a": [1.0, 2.5], "b": {"c": 3}}) \
        == 0.5
    assert max_difference({"a": [1.0]}, {"a": [1.0]}) == 0.0


def test_an_engine_case_is_laid_out_as_a_graph_run(tmp_path):
    """run_case by the engine over an ideal lab: no influence (to rounding), results.yaml with
    it and the report, read from the engine's bag as from a graph run's."""
    from labtwin_cli.commands.study import run_case

    out = tmp_path / "ideal"
    doc = run_case("ideal", DATA / "tiny.yaml", out, quick=False, engine="process")
    for sensor in ("gyro", "accel"):
        for block, value in doc["influence"][sensor].items():
            assert np.abs(value).max() < 1e-11, (sensor, block, value)
    written = yaml.safe_load((out / "results.yaml").read_text())
    assert written["influence"] == doc["influence"] and written["truth"] == doc["truth"]
    assert written["run"]["samples"]["/imu/data"] == 9529  # tiny_run's (the graph test)
    assert yaml.safe_load((out / "status.yaml").read_text())["status"] == "completed"
    report = (out / "report.md").read_text()
    assert "## Influence of the lab errors" in report and "(uut_motion.png)" in report
    with pytest.raises(RunError, match="exists"):  # a run directory is never reused
        run_case("ideal", DATA / "tiny.yaml", out, quick=False, engine="process")
