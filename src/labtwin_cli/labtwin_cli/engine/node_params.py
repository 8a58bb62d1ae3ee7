"""Each node's parameters of a twin run, as `labtwin run` gives them (apart from rclpy): the
scenario's block (with `/**` merged in), then the runner's overrides (typed as the
overrides file types them: spawn.Launch) and `--seed`, validated with the node's schema."""

from __future__ import annotations

from collections.abc import Mapping

import yaml

from calibration_node.plan import resolve_schedule_file
from labtwin.params import ParameterError, validate
from labtwin_cli.scenario_check import GRAPH, Scenario, schema_modules

ENGINE_NODES = ("lab_env_node", "turntable_node", "imu_node", "calibration_node")


def node_parameters(scenario: Scenario, overrides: Mapping[str, Mapping[str, str]] | None,
                    seed: int | None) -> dict[str, dict]:
    """node name -> its validated parameters; ParameterError for a scenario the engine
    cannot run (any graph but the twin's: the engine has no ACL driver and no real lab)."""
    if scenario.graph != GRAPH:
        raise ParameterError(f"{scenario.path}: the in-process engine runs the twin only "
                             "(no ACL server, no real lab): use --engine graph")
    modules = schema_modules()
    doc = scenario.doc
    out = {}
    for node in ENGINE_NODES:
        module = modules[node]
        given = dict(doc.get(node, doc["/**"]))
        given.update({name: yaml.safe_load(value)
                      for name, value in (overrides or {}).get(node, {}).items()})
        if seed is not None:
            given["seed"] = seed
        values = validate(node, module.SCHEMA, given, getattr(module, "OPEN_PREFIXES", ()))
        if node == "calibration_node":
            values = resolve_schedule_file(values, scenario.path)
        if hasattr(module, "validate_extra"):
            module.validate_extra(values)
        out[node] = values
    return out
