"""`labtwin foundation`: modal table of the floating foundation (paper section 3, Figure 4).

Per DOF stiffness, damping coefficient, natural frequency and damping ratio from
lab_env_node.foundation_report.foundation_table (Gazetas 1991 springs, disc-analogue radiation
damping, DGGT 1998) for the Table 1 foundation, or for the `lab_env_node` block of a scenario
(a ROS 2 parameters file; its `environment.*` parameters, environment.py's config keys).
`--sweep` writes the Figure 4 analogue (natural frequency and damping ratio against block mass)
as PNG.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from labtwin.params import ParameterError, load_scenario, validate

NAME = "foundation"
HELP = "natural frequencies and damping of the foundation per DOF (Figure 4 analogue)"
DEFAULT_SWEEP = "foundation_sweep.png"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO (optional), --json, --sweep, --out PNG."""
    parser.add_argument("scenario", nargs="?", metavar="SCENARIO",
                        help="scenario file (its lab_env_node block); default: Table 1")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--sweep", action="store_true",
                        help="write the Figure 4 analogue PNG (f_n, damping vs mass)")
    parser.add_argument("--out", metavar="PNG",
                        help=f"path of the --sweep PNG (default ./{DEFAULT_SWEEP})")


def scenario_config(path: str | None) -> dict[str, Any]:
    """Validated LabEnvironment config of a scenario's lab_env_node block (defaults without a
    scenario): the node's `environment.*` parameters, checked as the node checks them."""
    from lab_env_node.schema import OPEN_PREFIXES, SCHEMA, checked_config

    if path is None:
        return checked_config({})
    scenario = load_scenario(path)
    block = scenario.get("lab_env_node", scenario["/**"])
    return checked_config(validate("lab_env_node", SCHEMA, block, OPEN_PREFIXES))


def print_table(table: dict[str, Any], source: str) -> None:
    """Short rich table of the per-DOF figures on stdout."""
    from rich.console import Console
    from rich.table import Table

    out = Table(title=f"Foundation modal table ({source}), mass {table['mass_kg'] / 1e3:.1f} t")
    for column in ("DOF", "stiffness", "damping coeff.", "f_n [Hz]", "damping ratio"):
        out.add_column(column, justify="right")
    for dof, row in table["dofs"].items():
        unit = ("N m/rad", "N m s/rad") if dof.startswith("r") else ("N/m", "N s/m")
        out.add_row(dof, f"{row['stiffness']:.4g} {unit[0]}", f"{row['damping']:.4g} {unit[1]}",
                    f"{row['natural_frequency_hz']:.3f}", f"{row['damping_ratio']:.3f}")
    Console().print(out)


def _fail(message: str) -> int:
    print(f"labtwin foundation: {' '.join(message.split())}", file=sys.stderr)
    return 2


def main(args: argparse.Namespace) -> int:
    """Print the modal table (and write the sweep PNG); 2 with one line on stderr on error."""
    from lab_env_node.environment import foundation_params
    from lab_env_node.foundation_report import foundation_table, plot_sweep

    if args.out and not args.sweep:
        return _fail("--out is the path of the --sweep PNG: give --sweep too")
    try:
        config = scenario_config(args.scenario)
        table = foundation_table(config)
    except (ParameterError, ValueError) as exc:
        return _fail(str(exc))
    source = args.scenario or "Table 1"
    table["source"] = source
    if args.sweep:
        path = Path(args.out or DEFAULT_SWEEP)
        try:
            table["sweep_png"] = plot_sweep(str(path), base=foundation_params(config))
        except OSError as exc:
            return _fail(f"cannot write {path}: {exc}")
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    print_table(table, source)
    if args.sweep:
        print(table["sweep_png"])
    return 0
