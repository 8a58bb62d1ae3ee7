"""Scenario parameter checking: every bad value is refused with the name and the range."""

import math

import pytest

from labtwin.params import (
    Param,
    ParameterError,
    credit_due,
    credit_step,
    flatten,
    load_scenario,
    stepped_credit,
    validate,
)

SCHEMA = {"rate_deg_s": Param("float", 40.0, "rate", 1e-3, 1000.0),
          "axes": Param("str[]", ["outer"], "axes", choices=("outer", "middle", "inner")),
          "bias": Param("float[]", [0.0] * 3, "bias", -1.0, 1.0, length=3)}


def test_defaults_and_int_to_float():
    values = validate("node", SCHEMA, {"rate_deg_s": 40})
    assert values["rate_deg_s"] == 40.0 and isinstance(values["rate_deg_s"], float)
    assert values["sample_rate_hz"] == 400.0 and values["axes"] == ["outer"]


@pytest.mark.parametrize(("given", "words"), [
    ({"rate_deg_s": math.nan}, ["node.rate_deg_s", "nan", "[0.001, 1000]"]),
    ({"rate_deg_s": -5.0}, ["node.rate_deg_s", "-5.0", "out of range", "[0.001, 1000]"]),
    ({"rate_deg_s": "fast"}, ["node.rate_deg_s", "'fast'", "float"]),
    ({"rate_degs": 40.0}, ["unknown parameter 'rate_degs'", "did you mean 'rate_deg_s'"]),
    ({"axes": ["outer", "roll"]}, ["node.axes[1]", "'roll'", "one of outer, middle, inner"]),
    ({"bias": [0.0, 0.0]}, ["node.bias has 2 values", "of length 3"]),
    ({"bias": [0.0, 2.0, 0.0]}, ["node.bias[1]", "[-1, 1]"]),
])
def test_bad_values_are_named(given, words):
    with pytest.raises(ParameterError) as info:
        validate("node", SCHEMA, given)
    for word in words:
        assert word in str(info.value)


def test_scenario_file_nesting_and_wildcard(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("/**:\n  ros__parameters:\n    seed: 3\n"
                    "a_node:\n  ros__parameters:\n    survey:\n      gravity: 9.8\n")
    scenario = load_scenario(path)
    assert scenario["a_node"] == {"seed": 3, "survey.gravity": 9.8}
    assert flatten({"x": {"y": {"z": 1}}}) == {"x.y.z": 1}


@pytest.mark.parametrize("text", ["a: [1, 2", "just text", "n:\n  params: {}\n"])
def test_malformed_scenario_files(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError, match="bad.yaml"):
        load_scenario(path)


def test_exponent_floats_without_a_dot_read_as_numbers_as_ros_2_does(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("lab_env_node:\n  ros__parameters:\n    a: 10e6\n    b: 2.5E-3\n"
                    "    c: 7\n    d: '10e6'\n")
    block = load_scenario(path)["lab_env_node"]
    assert block["a"] == 1.0e7 and isinstance(block["a"], float)
    assert block["b"] == 2.5e-3 and block["c"] == 7 and isinstance(block["c"], int)
    assert block["d"] == "10e6"  # quoted stays a string


def test_the_parameters_a_running_node_honours_are_the_ones_the_docs_name():
    """Param.runtime is the one place that makes a parameter writable (the list in
    docs/parameters-and-scenarios.md, "Parameters as ROS sees them"); the rest is read-only."""
    from acutrol_driver.schema import SCHEMA as DRIVER
    from calibration_node.schema import SCHEMA as CALIBRATION
    from lab_recorder.schema import SCHEMA as RECORDER
    from labtwin.ros_params import runtime_changes

    assert set(runtime_changes(CALIBRATION)) == {"stall_timeout_s", "startup_timeout_s",
                                                 "service_timeout_s", "service_retries"}
    assert set(runtime_changes(RECORDER)) == {"discovery_timeout_s", "drain_timeout_s"}
    assert set(runtime_changes(DRIVER)) == {"poll_rate_hz", "stop_timeout_s"}
    assert all(when for when in runtime_changes(CALIBRATION).values())


def test_a_consumers_credits_lie_on_the_grid_of_its_credit_step():
    """A 1600-sample window: steps of 800; processed 0..799 grant 1600, 800 grants 2400, and
    the next grant is due at 1600 (hand values). A 6-sample window: steps of 3; a 2-sample
    one: of 1."""
    assert credit_step(1600) == 800 and credit_step(6) == 3 and credit_step(2) == 1
    assert credit_step(1) == 1
    assert [stepped_credit(p, 1600) for p in (0, 799, 800, 801, 1599, 1600)] == [
        1600, 1600, 2400, 2400, 2400, 3200]
    assert [credit_due(p, 1600) for p in (0, 799, 800, 1599)] == [800, 800, 1600, 1600]
    assert [stepped_credit(p, 6) for p in (0, 2, 3, 5)] == [6, 6, 9, 9]
    assert credit_due(5, 6) == 6
