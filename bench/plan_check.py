"""`labtwin plan` against the twin itself: plan a schedule for a graded scenario, run it
`--runs` times through `labtwin study montecarlo` (the node graph; with `--engine NAME` where
the command has that option), and print per term the planned sigma beside the observed
scatter (the std over runs, pooled over the term's components) and their ratio.

    .venv/bin/python bench/plan_check.py [--scenario scenarios/tactical.yaml] [--runs 30]
        [--target gyro.bias=2deg/h --target ...] [--workers 2] [--engine NAME] [--out DIR]

The twin adds what the planner leaves out (the output LSB, g-sensitivity and non-linearity,
the trapezoid window means, the start-up time before the first command): a ratio near 1
says the plan's noise model is the twin's. The std has a relative standard error of
1 / sqrt(2 x runs x components) (13 % for 30 runs of one 3-component term).
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time
from pathlib import Path

import yaml
from machine import print_reference  # noqa: E402  (bench/, beside this one)

from labtwin.estimation import BLOCKS, SENSORS
from labtwin_cli.certificate import DISPLAY
from labtwin_cli.cli import main as labtwin

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_TARGETS = ("gyro.bias=2deg/h", "gyro.scale_factor=50ppm", "accel.bias=30ug")


def _arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "tactical.yaml")
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--target", action="append", help="as labtwin plan --target "
                        f"(default {' '.join(DEFAULT_TARGETS)})")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--engine", help="labtwin study montecarlo --engine, if it has one")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / time.strftime(
        "plan-check-%Y%m%d-%H%M%S"))
    return parser.parse_args()


def _planned(args: argparse.Namespace, schedule: Path) -> dict[str, float]:
    """Run `labtwin plan` on the scenario; term -> planned sigma (SI) from its table."""
    from labtwin_cli.commands import plan as plan_command

    argv = ["plan", "--scenario", str(args.scenario), "--out", str(schedule)]
    for target in args.target or DEFAULT_TARGETS:
        argv += ["--target", target]
    parsed = argparse.ArgumentParser()
    plan_command.add_arguments(parsed)
    result, lines = plan_command.run(parsed.parse_args(argv[1:]))
    print("\n".join(lines))
    return {term.term: term.sigma for term in result.terms}


def _scenario_with(args: argparse.Namespace, schedule: Path) -> Path:
    """A copy of the scenario whose calibration_node runs the planned schedule file."""
    doc = yaml.safe_load(args.scenario.read_text())
    block = doc.setdefault("calibration_node", {}).setdefault("ros__parameters", {})
    block["schedule_file"] = str(schedule.resolve())
    path = args.out / "scenario.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _montecarlo(args: argparse.Namespace, scenario: Path) -> dict:
    argv = ["study", "montecarlo", str(scenario), "--runs", str(args.runs), "--no-lab-errors",
            "--workers", str(args.workers), "--out", str(args.out / "montecarlo")]
    if args.engine:
        help_text = subprocess.run([sys.executable, "-m", "labtwin_cli", "study",
                                    "montecarlo", "--help"], capture_output=True,
                                   text=True).stdout
        if "--engine" in help_text:
            argv += ["--engine", args.engine]
        else:
            print("note: labtwin study montecarlo has no --engine yet: the graph runs")
    started = time.monotonic()
    code = labtwin(argv)
    print(f"montecarlo: exit {code}, {time.monotonic() - started:.0f} s wall")
    if code != 0:
        raise SystemExit(code)
    return yaml.safe_load((args.out / "montecarlo" / "montecarlo.yaml").read_text())


def main() -> None:
    args = _arguments()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    args.out.mkdir(parents=True, exist_ok=True)
    schedule = args.out / "planned_schedule.yaml"
    planned = _planned(args, schedule)
    stats = _montecarlo(args, _scenario_with(args, schedule))["statistics"]
    print(f"\n{'term':20} {'planned':>10} {'observed':>10} {'ratio':>7} unit  "
          f"(std over {args.runs} runs, pooled over components)")
    for sensor in SENSORS:
        for block in BLOCKS:
            term = f"{sensor}.{block}"
            std = stats[sensor][block]["std"]
            if block == "misalignment" and len(std) == 9:
                std = [s for i, s in enumerate(std) if i % 4]  # the off-diagonal ones
            observed = math.sqrt(sum(s * s for s in std) / len(std))
            factor, unit = DISPLAY[term]
            print(f"{term:20} {planned[term] * factor:10.3g} {observed * factor:10.3g} "
                  f"{observed / planned[term]:7.2f} {unit}")


if __name__ == "__main__":
    main()
