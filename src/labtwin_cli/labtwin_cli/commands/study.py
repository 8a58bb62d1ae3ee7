"""`labtwin study influence`: the paper's error-influence study (section 7, Figure 11), and
`labtwin study sensitivity`: the schedule check (labtwin_cli.sensitivity), and
`labtwin study montecarlo`: error statistics over seeded runs (labtwin_cli.montecarlo).

Runs each case's scenario (noise-free ideal IMU) in the in-process study engine
(labtwin_cli.engine; `--engine graph`: through the node graph), computes the
calibration from the true motion recorded in its bag (labtwin_cli.influence) and writes, per
case, an `influence` block into its results.yaml (same shape as `error`), and for the study
`influence.csv`, `influence.md` and the Figure 11 analogue `influence.png` (absolute influence
on bias, scale factor and misalignment per case, navigation-grade reference lines).
`--quick` shortens every schedule (one turn per rate pose, 1 s static windows) for a fast look.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path

import yaml

NAME = "study"
HELP = "error-influence study over the paper's lab cases (Figure 11 analogue)"
SCENARIOS = Path("scenarios")  # the project's, from its root (as the README's commands run)
# case -> scenario file: the table cases of section 7, then survey and environment cases.
CASES = {
    "controller_resolver": "controller_resolver.yaml", "uut_offset": "uut_offset.yaml",
    # the acentric UUT's load on the table alone (issue 17): servos (+ structure), bearings
    "uut_offset_servo": "uut_offset_servo.yaml", "uut_offset_bearing": "uut_offset_bearing.yaml",
    "wobble": "wobble.yaml", "non_orthogonality": "non_orthogonality.yaml",
    # the same lab with the axis-compensating schedule and the table's axes estimated
    "non_orthogonality_compensated": "non_orthogonality_compensated.yaml",
    "non_orthogonality_wobble": "non_orthogonality_wobble.yaml",
    "survey_errors": "survey_errors.yaml", "truck": "truck.yaml", "subway": "subway.yaml",
    "walking": "walking.yaml", "centrifugal": "centrifugal.yaml",
}
QUICK = {"rate_turns": "1", "static_window_s": "1.0", "settle_hold_s": "0.25"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="study", required=True)
    influence = sub.add_parser("influence", help="influence of each lab error on the "
                               "calibration (estimated-motion minus true-motion calibration)")
    influence.add_argument("--out", help="output directory (default runs/study-<time>)")
    influence.add_argument("--cases", nargs="+", choices=sorted(CASES), metavar="CASE",
                           help=f"cases to run (default all: {', '.join(CASES)})")
    influence.add_argument("--scenarios", type=Path, default=SCENARIOS,
                           help="folder of the case scenarios (default: the project's)")
    influence.add_argument("--quick", action="store_true",
                           help="short schedules (one turn per rate pose, 1 s static windows)")
    add_engine_argument(influence)
    monte = sub.add_parser("montecarlo", help="N runs with their own seeds (noisy sensor, "
                           "random lab errors within bounds) spread by dask; error statistics")
    monte.add_argument("scenario", type=Path, help="scenario file")
    monte.add_argument("--runs", type=int, default=20, help="number of runs (default 20)")
    monte.add_argument("--first-seed", type=int, default=0, help="seed of run 0 (default 0)")
    monte.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                       help="local dask workers (default: the machine's cores)")
    monte.add_argument("--scheduler", help="address of a dask scheduler to use instead")
    monte.add_argument("--no-lab-errors", action="store_true",
                       help="the scenario's lab only (no random lab errors)")
    monte.add_argument("--quick", action="store_true", help="short schedules, as for influence")
    monte.add_argument("--out", help="output directory (default runs/montecarlo-<time>)")
    add_engine_argument(monte)
    check = sub.add_parser("sensitivity", help="schedule check: linearised influence of each "
                           "table and levelling error on each estimate (pure cores)")
    check.add_argument("--schedule", default="six_rate_six_position",
                       help="built-in schedule name or schedule file")
    check.add_argument("--json", action="store_true", help="print one JSON document")
    check.add_argument("--estimate-table-axes", action="store_true",
                       help="estimate the table's non-orthogonality with the gyro "
                       "(calibration_node.estimate_table_axes; e.g. --schedule axis_compensating)")


def run_case(case: str, scenario: Path, out: Path, quick: bool, engine: str = "graph"
             ) -> dict:
    """One case through `engine` (montecarlo.ENGINES: the in-process engine or the graph);
    its results.yaml gains the `influence` block."""
    from labtwin_cli import influence
    from labtwin_cli.montecarlo import run_with

    def add_influence(doc: dict) -> None:
        doc["influence"] = influence.influence_block(
            doc, influence.true_motion_calibration(out / "bag", doc))

    overrides = {"calibration_node": dict(QUICK)} if quick else None
    return run_with(engine, scenario, out, overrides=overrides, augment=add_influence)


def add_engine_argument(parser: argparse.ArgumentParser) -> None:
    """--engine: each run in this process (labtwin_cli.engine) or through the node graph."""
    parser.add_argument("--engine", choices=("process", "graph"), default="process",
                        help="process: each run in-process without DDS (the graph's results "
                        "to the last bit, labtwin_cli.engine; default); graph: each run "
                        "through the node graph (labtwin run)")


def write_tables(rows: dict[str, dict], out: Path) -> None:
    """influence.csv (every parameter: xyz, or xy.. for misalignment; SI and display units)
    and influence.md (peaks)."""
    from labtwin.estimation import BLOCKS, SENSORS
    from labtwin_cli.influence import UNITS, peaks
    from labtwin_cli.report import components

    with open(out / "influence.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["case", "sensor", "block", "component", "influence_si",
                         "influence", "unit"])
        for case, block in rows.items():
            for sensor, values in block.items():
                for name in BLOCKS:
                    factor, unit = UNITS[(sensor, name)]
                    for label, v in components(name, values[name]):
                        writer.writerow([case, sensor, name, label, f"{v:.6e}",
                                         f"{v * factor:.6g}", unit])
    header = [f"{s} {b} [{UNITS[(s, b)][1]}]" for s in SENSORS for b in BLOCKS]
    lines = ["| case | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
    for case, block in rows.items():
        p = peaks(block)
        lines.append(f"| {case} | " + " | ".join(
            f"{p[(s, b)]:.3g}" if (s, b) in p else "-"  # a sensor the schedule cannot fit
            for s in SENSORS for b in BLOCKS) + " |")
    (out / "influence.md").write_text(
        "# Influence of the lab errors on the calibration (max |influence| per block)\n\n"
        + "\n".join(lines) + "\n")


def plot(rows: dict[str, dict], path: Path) -> Path:
    """Figure 11 analogue: bars per case, log scale, navigation-grade reference lines."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from labtwin.estimation import BLOCKS, SENSORS
    from labtwin_cli.influence import NAV_GRADE, UNITS, peaks

    cases = list(rows)
    fig = Figure(figsize=(14, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3)
    for r, sensor in enumerate(SENSORS):
        for c, block in enumerate(BLOCKS):
            ax = axes[r][c]
            ref = NAV_GRADE[(sensor, block)]
            values = np.array([peaks(rows[case]).get((sensor, block), 0.0) for case in cases])
            floor = ref * 1e-6  # zero influence drawn at the floor of the log axis
            ax.bar(range(len(cases)), np.maximum(values, floor), color="tab:blue")
            for i in np.flatnonzero(values < floor * 10):  # (nearly) no bar: its value as text
                ax.text(i, max(values[i], floor) * 1.5, f"{values[i]:.0e}", rotation=90,
                        fontsize=7, ha="center", va="bottom")  # above what bar there is
            ax.axhline(ref, color="tab:red", ls="--", label=f"navigation grade {ref:g}")
            ax.set_yscale("log")
            ax.set_ylim(floor, max(values.max(), ref) * 5)
            ax.set_xticks(range(len(cases)), cases, rotation=60, ha="right", fontsize=8)
            ax.set_title(f"{sensor} {block.replace('_', ' ')} [{UNITS[(sensor, block)][1]}]")
            ax.grid(True, axis="y", alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle("Influence of lab errors on the calibration (|estimated - true motion|)")
    fig.savefig(path, dpi=110)
    return path


def sensitivity_main(args: argparse.Namespace) -> int:
    """Per error (1 arcsec), max |d estimate| per sensor and block in display units."""
    import json
    import math

    from labtwin.estimation import BLOCKS
    from labtwin.schedule import BUILTIN_SCHEDULES, ScheduleError, builtin, load_schedule
    from labtwin.units import ARCSEC
    from labtwin_cli.influence import UNITS
    from labtwin_cli.sensitivity import sensitivity

    try:
        steps = (builtin(args.schedule, math.radians(40.0), 1, 1.0)
                 if args.schedule in BUILTIN_SCHEDULES else load_schedule(args.schedule))
    except (ScheduleError, OSError) as exc:
        print(f"labtwin study sensitivity: {exc}", file=sys.stderr)
        return 2
    axes = getattr(args, "estimate_table_axes", False)
    try:
        result = sensitivity(steps, table_axes=axes)
    except ValueError as exc:  # UnderdeterminedError: the schedule cannot separate the angles
        print(f"labtwin study sensitivity: {exc}", file=sys.stderr)
        return 2
    table = {error: {f"{sensor} {block} [{UNITS[(sensor, block)][1]}/arcsec]":
                     float(abs(values[block]).max() * ARCSEC * UNITS[(sensor, block)][0])
                     for sensor, values in by_sensor.items() if sensor != "table"
                     for block in BLOCKS}
             for error, by_sensor in result.items()}
    for error, by_sensor in result.items():  # the estimated angles, arcsec per arcsec
        if "table" in by_sensor:
            table[error]["table axes [arcsec/arcsec]"] = float(
                abs(by_sensor["table"]["non_orthogonality"]).max())
    if args.json:
        print(json.dumps({"schedule": args.schedule, "sensitivity": table}, indent=2))
        return 0
    columns = list(next(iter(table.values())))
    print(f"schedule {args.schedule}: max |change of estimate| per 1 arcsec of each error")
    print(f"{'error':32s}" + "".join(f"{c.split(' [')[0]:>22s}" for c in columns))
    for error, row in table.items():
        print(f"{error:32s}" + "".join(f"{row[c]:22.3g}" for c in columns))
    print("units: " + ", ".join(c.split(" [")[1].rstrip("]") for c in columns))
    return 0


def montecarlo_main(args: argparse.Namespace) -> int:
    """Run, gather, and write montecarlo.yaml / .md / .png."""
    from labtwin.estimation import BLOCKS, SENSORS
    from labtwin_cli import montecarlo
    from labtwin_cli.influence import UNITS

    if args.runs < 1 or args.workers < 1:
        print(f"labtwin study montecarlo: --runs {args.runs} and --workers {args.workers}: "
              "expected at least 1", file=sys.stderr)
        return 2
    if not args.scenario.is_file():
        print(f"labtwin study montecarlo: scenario {args.scenario} does not exist",
              file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / (
        f"montecarlo-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    try:
        results = montecarlo.run_all(args.scenario, out, args.runs, args.first_seed,
                                     not args.no_lab_errors, args.workers, args.scheduler,
                                     dict(QUICK) if args.quick else None, args.engine)
    except Exception as exc:  # a run's RunError arrives through dask as itself
        print(f"labtwin study montecarlo: FAILED: {exc}", file=sys.stderr)
        return 1
    stats = montecarlo.statistics(results)
    (out / "montecarlo.yaml").write_text(yaml.safe_dump(
        {"scenario": str(args.scenario), "runs": args.runs, "first_seed": args.first_seed,
         "statistics": stats, "lab_errors": [r["lab_errors"] for r in results]},
        sort_keys=False))
    lines = ["| parameter | unit | max abs(mean) | max std | max 95% of abs(error) |",
             "|---|---|---|---|---|"]
    for sensor in SENSORS:
        for block in BLOCKS:
            factor, unit = UNITS[(sensor, block)]
            row = stats[sensor][block]
            lines.append(f"| {sensor} {block} | {unit} | " + " | ".join(
                f"{max(abs(v) for v in row[k]) * factor:.3g}" for k in ("mean", "std", "abs_95"))
                + " |")
    montecarlo.plot(results, out / "montecarlo.png")
    report = (f"# Monte Carlo: {args.scenario.name}, {args.runs} runs from seed "
              f"{args.first_seed}\n\n" + "\n".join(lines) + "\n\n![errors](montecarlo.png)\n")
    (out / "montecarlo.md").write_text(report)
    (out / "report.md").write_text(report)
    print(report)
    return 0


@contextmanager
def case_runs(cases: list[str], args: argparse.Namespace, out: Path
              ) -> Iterator[list[tuple[str, Callable[[], dict]]]]:
    """(case, its results document when called) in case order. In-process engine runs go
    side by side, one per core (each case is independent); graph runs one after the other
    in this thread, each when asked for (five processes each already)."""
    def case_run(case: str) -> tuple:
        return (case, args.scenarios / CASES[case], out / case, args.quick, args.engine)

    workers = min(len(cases), len(os.sched_getaffinity(0)))
    if args.engine != "process" or workers < 2:
        yield [(case, partial(run_case, *case_run(case))) for case in cases]
        return
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [(case, pool.submit(run_case, *case_run(case))) for case in cases]
        try:
            yield [(case, future.result) for case, future in futures]
        finally:
            for _, future in futures:
                future.cancel()


def main(args: argparse.Namespace) -> int:
    if args.study == "sensitivity":
        return sensitivity_main(args)
    if args.study == "montecarlo":
        return montecarlo_main(args)
    from labtwin.params import ParameterError
    from labtwin_cli.influence import InfluenceError
    from labtwin_cli.run_errors import RunError

    out = Path(args.out) if args.out else Path("runs") / f"study-{time.strftime('%Y%m%d-%H%M%S')}"
    cases = args.cases or list(CASES)
    missing = [c for c in cases if not (args.scenarios / CASES[c]).is_file()]
    if missing:
        print(f"labtwin study: no scenario for {missing} in {args.scenarios}", file=sys.stderr)
        return 2
    rows = {}
    with case_runs(cases, args, out) as runs:
        for case, result in runs:
            print(f"study influence: {case} ...", flush=True)
            try:
                rows[case] = result()["influence"]
            except (RunError, ParameterError, InfluenceError) as exc:
                print(f"labtwin study: case {case} FAILED: {exc}", file=sys.stderr)
                return 1
    write_tables(rows, out)
    plot(rows, out / "influence.png")
    (out / "report.md").write_text((out / "influence.md").read_text() + "\nPer case: "
                                   + ", ".join(f"[{c}]({c}/report.md)" for c in rows)
                                   + ".\n\n![influence](influence.png)\n")
    print((out / "influence.md").read_text())
    print(f"study: {out / 'influence.csv'}, {out / 'influence.png'}")
    return 0
