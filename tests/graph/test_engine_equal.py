"""The in-process study engine (labtwin_cli.engine, issue 26 item 4) is the graph: the same
results document as `labtwin run` of the same scenario, to the last bit (the session runs of
tests/graph/conftest.py; every shipped scenario: bench/study_engine.py)."""

from __future__ import annotations

import pytest
import yaml

from harness import DATA
from labtwin_cli.engine.run import run_scenario

SAME = ("gyro", "accel", "sigma", "poses", "truth", "error")


def as_written(doc: dict) -> dict:
    """The document as results.yaml holds it (YAML's reading of the runner's dump)."""
    return yaml.safe_load(yaml.safe_dump(doc, sort_keys=False))


@pytest.mark.graph
@pytest.mark.parametrize(("fixture", "scenario"), [("tiny_run", "tiny.yaml"),
                                                   ("tactical_run", "tiny_tactical.yaml")])
def test_the_engine_gives_the_graphs_results_to_the_last_bit(fixture, scenario, request):
    graph = yaml.safe_load((request.getfixturevalue(fixture) / "results.yaml").read_text())
    engine = as_written(run_scenario(DATA / scenario).doc)
    for key in SAME:
        assert engine[key] == graph[key], key
    environment = {k: v for k, v in graph["environment"].items() if k != "figure"}
    assert engine["environment"] == environment
    assert {k: v for k, v in engine["run"].items() if k != "date"} == \
        {k: v for k, v in graph["run"].items() if k != "date"}
