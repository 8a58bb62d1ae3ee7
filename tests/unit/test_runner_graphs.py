"""Which processes `labtwin run` starts for a scenario, checked before any starts: the twin,
the twin behind its controller's ACL (adds the driver), the real lab (driver, calibration,
recorder only, the IMU topic remapped)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from labtwin.params import ParameterError
from labtwin_cli.scenario_check import (
    ACL_TWIN_GRAPH,
    GRAPH,
    REAL_LAB_GRAPH,
    graph_of,
    remaps,
    validate_scenario,
)
from labtwin_cli.spawn import Launch

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def nodes(graph) -> list[str]:
    return [node for _, _, node in graph]


def write(tmp_path: Path, doc: dict) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_each_scenario_names_its_graph():
    cases = {"ideal.yaml": GRAPH, "hardware/twin_acl.yaml": ACL_TWIN_GRAPH,
             "hardware/ac3350.yaml": REAL_LAB_GRAPH}
    for name, graph in cases.items():
        checked = validate_scenario(SCENARIOS / name).sections
        assert graph_of(checked) == graph, name
        assert set(checked) - {"labtwin_run"} == set(nodes(graph)), name
    assert nodes(REAL_LAB_GRAPH) == ["recorder_node", "calibration_node", "acutrol_driver"]
    assert "lab_env_node" not in nodes(ACL_TWIN_GRAPH)  # no clock master at wall time


def test_a_real_lab_remaps_the_imu_topic_for_calibration_and_recorder(tmp_path):
    doc = yaml.safe_load((SCENARIOS / "hardware" / "ac3350.yaml").read_text())
    assert remaps(validate_scenario(SCENARIOS / "hardware" / "ac3350.yaml")) == {}
    doc["labtwin_run"]["ros__parameters"]["imu_topic"] = "/xsens/imu/data"
    assert remaps(validate_scenario(write(tmp_path, doc))) == {
        "calibration_node": ["/imu/data:=/xsens/imu/data"],
        "recorder_node": ["/imu/data:=/xsens/imu/data"]}


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(imu_node={"ros__parameters": {"grade": "tactical"}}),
     r"\['imu_node'\] name nodes that graph 'real_lab' does not start"),
    (lambda d: d["labtwin_run"]["ros__parameters"].update(graph="lab"),
     r"labtwin_run.graph = 'lab'"),
    (lambda d: d["acutrol_driver"]["ros__parameters"].update(poll_rate_hz=0.0),
     r"acutrol_driver.poll_rate_hz = 0.0"),
    (lambda d: d["/**"]["ros__parameters"].update(use_sim_time=True),
     r"acutrol_driver: use_sim_time = true is refused"),
])
def test_a_real_lab_scenario_is_refused_before_anything_starts(tmp_path, change, message):
    doc = yaml.safe_load((SCENARIOS / "hardware" / "ac3350.yaml").read_text())
    change(doc)
    with pytest.raises(ParameterError, match=message):
        validate_scenario(write(tmp_path, doc))


def test_the_twin_takes_no_driver_block_and_no_imu_topic(tmp_path):
    doc = yaml.safe_load((SCENARIOS / "ideal_short.yaml").read_text())
    doc["acutrol_driver"] = {"ros__parameters": {"poll_rate_hz": 50.0}}
    with pytest.raises(ParameterError, match=r"\['acutrol_driver'\] name nodes that graph "
                                             "'twin' does not start"):
        validate_scenario(write(tmp_path, doc))
    del doc["acutrol_driver"]
    doc["labtwin_run"] = {"ros__parameters": {"imu_topic": "/other"}}
    with pytest.raises(ParameterError, match="applies to graph 'real_lab' only"):
        validate_scenario(write(tmp_path, doc))


def test_each_node_gets_its_own_sros2_enclave_after_its_parameters_and_remaps(tmp_path):
    """`--enclave /labtwin/<node>` (docs/security.md's keystore layout), after the scenario, the
    overrides and the remaps; every runner test then starts the nodes with it (rcl takes it
    without security enabled)."""
    scenario = SCENARIOS / "hardware" / "ac3350.yaml"
    doc = yaml.safe_load(scenario.read_text())
    doc["labtwin_run"]["ros__parameters"]["imu_topic"] = "/xsens/imu/data"
    checked = validate_scenario(write(tmp_path, doc))
    the_run = Launch(checked, tmp_path)  # the scenario's graph (real_lab) and remaps
    extra = tmp_path / "overrides.yaml"
    assert the_run.ros_args("calibration_node", extra) == [
        "--ros-args", "--params-file", str((tmp_path / "scenario.yaml").resolve()),
        "--params-file", str(extra.resolve()), "--remap", "/imu/data:=/xsens/imu/data",
        "--enclave", "/labtwin/calibration_node"]
    assert the_run.ros_args("acutrol_driver", extra)[-2:] == ["--enclave",
                                                              "/labtwin/acutrol_driver"]
