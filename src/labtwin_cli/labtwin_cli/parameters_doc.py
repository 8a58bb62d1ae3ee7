"""docs/parameters.md, generated from the schemas: every node's parameters with type,
default, range or choices, when a runtime change applies, and the description (unit
included), in the spirit of generate_parameter_library. The schemas are the one home; the
page is checked against them (tests/unit/test_parameters_doc.py).

    make docs    (python -m labtwin_cli.parameters_doc > docs/parameters.md)
"""

from __future__ import annotations

import importlib
import json
import sys

from labtwin.params import COMMON, Param
from labtwin_cli.scenario_check import DRIVER, GRAPH, RUN_SCHEMA, RUN_SECTION, VIEWER

# Every node with a schema, (package, node): the twin's graph, the ACL driver, the corrector,
# the live view.
NODES = tuple((pkg, node) for pkg, _, node in (*GRAPH, DRIVER)) + (("imu_corrector",
                                                                    "imu_corrector"),
                                                                   (VIEWER[0], VIEWER[2]))
HEADER = ("| name | type | default | range | runtime change | description |\n"
          "| --- | --- | --- | --- | --- | --- |")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _range(spec: Param) -> str:
    parts = []
    if spec.low is not None or spec.high is not None:
        lo = "-inf" if spec.low is None else f"{spec.low:.12g}"
        hi = "inf" if spec.high is None else f"{spec.high:.12g}"
        parts.append(f"[{lo}, {hi}]")
    if spec.choices:
        parts.append(", ".join(f"`{c}`" for c in spec.choices))
    if spec.length is not None:
        parts.append(f"length {spec.length}")
    return "; ".join(parts)


def table(schema: dict[str, Param]) -> str:
    """One markdown table, a row per parameter, in the schema's order."""
    rows = [HEADER]
    for name, spec in schema.items():
        default = f"`{json.dumps(spec.default)}`"
        rows.append(f"| `{name}` | {spec.kind} | {_cell(default)} | {_cell(_range(spec))} | "
                    f"{_cell(spec.runtime or 'read-only')} | {_cell(spec.description)} |")
    return "\n".join(rows)


def _node_section(package: str, node: str) -> str:
    module = importlib.import_module(f"{package}.schema")
    lines = [f"## {node}", "", f"`src/{package}/{package}/schema.py`", "", table(module.SCHEMA)]
    for prefix in getattr(module, "OPEN_PREFIXES", ()):
        lines += ["", f"Names under `{prefix}*` are an open prefix: checked by the node's model, "
                  "not declared with a unit or range."]
    return "\n".join(lines)


def render() -> str:
    """The whole page."""
    parts = [
        "# Parameters", "",
        "Generated from the schemas by `make docs` (`labtwin_cli.parameters_doc`); do not "
        "edit by hand. `tests/unit/test_parameters_doc.py` fails when this page and the "
        "schemas differ. How ROS sees these (descriptors, read-only, runtime sets) and how "
        "scenarios set them: [parameters-and-scenarios.md](parameters-and-scenarios.md).", "",
        "## Every node", "", "In the `/**` block of a scenario, or per node.", "",
        table(COMMON), "",
        f"## {RUN_SECTION}", "",
        "`labtwin run`'s own section of a scenario (not a node).", "",
        table(RUN_SCHEMA)]
    for package, node in NODES:
        parts += ["", _node_section(package, node)]
    return "\n".join(parts) + "\n"


def main() -> None:
    sys.stdout.write(render())


if __name__ == "__main__":
    main()
