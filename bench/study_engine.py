"""The in-process study engine (labtwin_cli.engine, issue 26 item 4): its speed and its
equality with the graph, in one run.

    .venv/bin/python bench/study_engine.py [--runs 100] [--workers 2] [--equality quick|full]
        [--only rate,montecarlo,influence,equal] [--skip static_2h.yaml ...]

Prints: runs per second and the CPU of one quick tactical run (scenarios/tactical.yaml with
the studies' --quick schedule; goal < 1 s), the wall time of `labtwin study montecarlo
scenarios/tactical.yaml --quick --runs N --workers K` (goal < 2 min for 100 on 2 cores), the
wall time of `labtwin study influence --quick` (goal < 15 s), and per shipped scenario
(scenarios/*.yaml, not hardware/) whether the engine's results equal a `labtwin run` of
it: `equal` (gyro, accel, sigma, truth, error, poses, run but its date: to the last bit) or
the largest difference. `--equality quick` runs every scenario with the --quick schedule
(both engines alike; static_2h.yaml takes ~2 h of sim time in full).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import yaml
from machine import print_reference  # noqa: E402  (bench/, beside this one)

from labtwin_cli.cli import main as labtwin
from labtwin_cli.commands.study import QUICK
from labtwin_cli.engine.run import max_difference, run_scenario
from labtwin_cli.runner import run

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
SAME = ("gyro", "accel", "sigma", "truth", "error", "poses", "table")


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def rate(runs: int) -> None:
    """Runs per second of the engine in this process, and one quick tactical run's CPU."""
    scenario = SCENARIOS / "tactical.yaml"
    overrides = {"calibration_node": dict(QUICK)}
    run_scenario(scenario, 0, overrides)  # imports and caches (scipy, the type store) once
    cpu, wall = time.process_time(), time.perf_counter()
    for seed in range(runs):
        run_scenario(scenario, seed, overrides)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    print(f"engine: {runs} quick tactical runs in {wall:.2f} s wall, {runs / wall:.2f} runs/s "
          f"in one process; CPU per run {cpu / runs:.3f} s (goal < 1 s)", flush=True)


def montecarlo(runs: int, workers: int, work: Path) -> None:
    wall = time.perf_counter()
    code = labtwin(["study", "montecarlo", str(SCENARIOS / "tactical.yaml"), "--quick",
                    "--runs", str(runs), "--workers", str(workers),
                    "--out", str(work / "montecarlo")])
    wall = time.perf_counter() - wall
    print(f"study montecarlo tactical.yaml --quick --runs {runs} --workers {workers}: "
          f"{wall:.1f} s wall (exit {code}; goal < 120 s for 100 runs on 2 cores)", flush=True)


def influence(work: Path) -> None:
    cpu, wall = time.process_time() + children_cpu(), time.perf_counter()
    code = labtwin(["study", "influence", "--quick", "--scenarios", str(SCENARIOS),
                    "--out", str(work / "influence")])
    cpu, wall = time.process_time() + children_cpu() - cpu, time.perf_counter() - wall
    print(f"study influence --quick: {wall:.1f} s wall, {cpu:.1f} s CPU with its case "
          f"processes (exit {code}; goal < 15 s)", flush=True)


def shipped() -> list[Path]:
    return sorted(SCENARIOS.glob("*.yaml"))


def equal(work: Path, quick: bool, skip: list[str]) -> None:
    """Per shipped scenario: the engine's document against a `labtwin run` of it."""
    overrides = {"calibration_node": dict(QUICK)} if quick else None
    print(f"engine == graph ({'--quick schedules' if quick else 'full schedules'}):",
          flush=True)
    for scenario in shipped():
        if scenario.name in skip:
            print(f"  {scenario.name:36s} skipped (--skip)", flush=True)
            continue
        graph_cpu, wall = children_cpu(), time.perf_counter()
        try:
            graph = run(scenario, work / "graph" / scenario.stem, overrides=overrides)
        except Exception as exc:  # noqa: BLE001 (a bench: report and go on)
            print(f"  {scenario.name:36s} graph FAILED: {exc}", flush=True)
            continue
        graph_wall, graph_cpu = time.perf_counter() - wall, children_cpu() - graph_cpu
        cpu = time.process_time()
        engine = yaml.safe_load(yaml.safe_dump(run_scenario(scenario, None, overrides).doc,
                                               sort_keys=False))
        cpu = time.process_time() - cpu
        graph = yaml.safe_load((work / "graph" / scenario.stem / "results.yaml").read_text())
        run_keys = [k for k in graph["run"] if k != "date"]
        differ = [k for k in SAME if graph.get(k) != engine.get(k)]
        differ += [f"run.{k}" for k in run_keys if graph["run"][k] != engine["run"].get(k)]
        worst = max(max_difference(graph.get(k), engine.get(k)) for k in SAME)
        verdict = "equal" if not differ else f"DIFFERENT {differ}, max |difference| {worst:.3g}"
        print(f"  {scenario.name:36s} {verdict}  (graph {graph_wall:.1f} s wall, "
              f"{graph_cpu:.1f} s CPU; engine {cpu:.2f} s CPU)", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=100, help="Monte Carlo runs (100)")
    parser.add_argument("--workers", type=int, default=2, help="dask workers (2)")
    parser.add_argument("--rate-runs", type=int, default=10, help="runs timed in-process")
    parser.add_argument("--equality", choices=("quick", "full"), default="quick")
    parser.add_argument("--only", default="rate,montecarlo,influence,equal")
    parser.add_argument("--skip", nargs="*", default=[], metavar="NAME",
                        help="scenario files left out of the equality check")
    args = parser.parse_args(argv)
    print_reference()  # the machine, beside the figures (bench/machine.py)
    parts = set(args.only.split(","))
    print(f"{time.strftime('%Y-%m-%d %H:%M')}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}", flush=True)
    with tempfile.TemporaryDirectory(prefix="study-engine-") as tmp:
        work = Path(tmp)
        if "rate" in parts:
            rate(args.rate_runs)
        if "montecarlo" in parts:
            montecarlo(args.runs, args.workers, work)
        if "influence" in parts:
            influence(work)
        if "equal" in parts:
            equal(work, args.equality == "quick", args.skip)
    return 0


if __name__ == "__main__":
    sys.exit(main())
