"""`labtwin calibrate BAG_DIR`: the calibration of a recorded bag, offline (issue 7).

The same sequencing and estimator as the online calibration_node (calibration_node.offline),
so the twin's own bag gives the online estimates bit for bit. Parameters (surveyed lab,
mount, schedule, settle rule) from `--scenario FILE`, default the run's copy
`BAG_DIR/../scenario.yaml` if there is one, else the calibration_node schema defaults.
`--schedule` takes a built-in schedule name or a schedule YAML file (format:
labtwin.schedule.parse_schedule; examples in scenarios/schedules/).

Writes OUT/results.yaml (the online document plus truth and error when the bag has
/imu/injected_errors); refuses to overwrite one. Exit 0: a calibration, possibly partial
(warnings on stderr, run.status 'partial'); 1: the bag gives no calibration; 2: bad input
(one line on stderr naming the value and what was expected).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from labtwin_cli.options import add_spec_argument

NAME = "calibrate"
HELP = "calibrate offline from a recorded bag (same estimator as the online node)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """BAG_DIR, --out DIR, --schedule FILE|NAME, --scenario FILE, --spec SPEC."""
    parser.add_argument("bag", metavar="BAG_DIR", help="rosbag2 MCAP bag directory")
    parser.add_argument("--out", metavar="DIR",
                        help="output directory (default runs/calibrate-<bag>-<time>)")
    parser.add_argument("--schedule", metavar="FILE|NAME",
                        help="schedule YAML file or built-in schedule name (default: the "
                             "scenario's calibration_node schedule / schedule_file)")
    parser.add_argument("--scenario", metavar="FILE",
                        help="scenario with the calibration_node parameters (default "
                             "BAG_DIR/../scenario.yaml if it exists, else defaults)")
    add_spec_argument(parser, "also write OUT/certificate.html and .pdf")


def scenario_path(args: argparse.Namespace) -> Path | None:
    if args.scenario:
        return Path(args.scenario)
    copy = Path(args.bag).resolve().parent / "scenario.yaml"
    return copy if copy.is_file() else None


def out_dir(args: argparse.Namespace, command: str = NAME) -> Path:
    """--out, else runs/<command>-<bag's run>-<time>."""
    if args.out:
        return Path(args.out)
    bag = Path(args.bag).resolve()
    name = bag.parent.name if bag.name == "bag" else bag.name
    return Path("runs") / f"{command}-{name}-{time.strftime('%Y%m%d-%H%M%S')}"


def replay(command: str, calibrate: Callable[[], tuple], refused: tuple[type, ...] = ()
           ) -> tuple[dict, object] | int:
    """Run `calibrate()` (-> results document, warnings, bag source) for `labtwin COMMAND`:
    (document, source), its warnings printed; or the exit code after one line: 2 for bad
    input (a bag, a parameter, or `refused`), 1 for a calibration that failed."""
    from calibration_node import offline
    from labtwin.params import ParameterError

    try:
        doc, warnings, source = calibrate()
    except (offline.BagError, ParameterError, *refused) as exc:
        print(f"labtwin {command}: {exc}", file=sys.stderr)
        return 2
    except offline.OfflineError as exc:
        for line in exc.notes:
            print(f"labtwin {command}: warning: {line}", file=sys.stderr)
        print(f"labtwin {command}: FAILED: {exc}", file=sys.stderr)
        return 1
    for line in offline.iter_warnings(source, warnings):
        print(f"labtwin {command}: warning: {line}", file=sys.stderr)
    return doc, source


def main(args: argparse.Namespace) -> int:
    from calibration_node import offline
    from labtwin import results_schema
    from labtwin.params import ParameterError
    from labtwin_cli import certificate_files, rundir
    from labtwin_cli.spec import load_spec

    note = rundir.dead_run(Path(args.bag).resolve().parent)  # a run whose runner died
    if note:
        print(f"labtwin calibrate: {note}", file=sys.stderr)
    out = out_dir(args)
    results_yaml = out / results_schema.RESULTS_FILE
    if results_yaml.exists():
        print(f"labtwin calibrate: {results_yaml} exists already: expected a new "
              "output directory", file=sys.stderr)
        return 2
    try:
        if args.spec:
            load_spec(args.spec)  # a bad spec refused before the replay
    except ParameterError as exc:
        print(f"labtwin calibrate: {exc}", file=sys.stderr)
        return 2
    replayed = replay("calibrate", lambda: offline.calibrate_bag(
        args.bag, offline.calibration_params(scenario_path(args), args.schedule)))
    if isinstance(replayed, int):
        return replayed
    doc, source = replayed
    results_schema.add_truth(doc, None)  # the bag's truth, when it had one: `error` beside it
    path = results_schema.write(doc, results_yaml)
    print(f"results: {path}  ({len(doc['poses'])} poses, status {doc['run']['status']})")
    if not source.complete:
        print(f"recovered {source.recovered} messages")
    if args.spec:
        print("certificate: " + ", ".join(map(str, certificate_files.write(
            out, args.spec, scenario_path(args)))))
    return 0
