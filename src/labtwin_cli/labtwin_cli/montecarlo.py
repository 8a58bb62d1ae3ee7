"""Monte Carlo over a scenario (issue 7 "Beyond the paper"): N runs through the node graph,
each with its own seed for the noisy sensor and, drawn from the same seed, random lab errors
within their specified bounds; the distribution of every estimated parameter's error.
Each run goes through the in-process study engine (labtwin_cli.engine, `--engine process`,
the command's default: the graph's results to the last bit, without DDS) or the graph.

The runs are spread by dask.distributed (pure-Python wheels, no daemon, the same API on a
local cluster of this machine's cores and on a user's cluster given its scheduler address;
Ray would bring a large native runtime for what is here a map over independent runs). A
graph run is a `labtwin run` with its own ROS domain (spawn.DomainLease). A run's outcome depends
only on its seed, and the results are gathered by run index, so the statistics are the same
however many workers there are.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from labtwin.estimation import BLOCKS, SENSORS

# Lab errors drawn per run: turntable parameter -> (values, bound, unit) with each value
# uniform in [-bound, bound]: axis non-orthogonality (< 5", AC3350 typical), spirit-level
# levelling (1"), north alignment (10", ASSUMED).
LAB_ERRORS = {"gimbals.non_orthogonality_arcsec": (3, 5.0),
              "lab.levelling_error_arcsec": (2, 1.0),
              "lab.north_error_arcsec": (1, 10.0)}
OFF_DIAGONAL = [1, 2, 3, 5, 6, 7]  # the misalignment parameters of a row-major 3x3


def draw_lab_errors(seed: int) -> dict[str, object]:
    """The run's random lab errors (turntable_node parameters), a function of its seed."""
    rng = np.random.default_rng([seed, 647])
    out: dict[str, object] = {}
    for name, (size, bound) in LAB_ERRORS.items():
        values = rng.uniform(-bound, bound, size)
        out[name] = float(values[0]) if size == 1 else [float(v) for v in values]
    return out


ENGINES = ("process", "graph")  # labtwin_cli.engine in the worker's process, or `labtwin run`


def run_one(scenario: str, out: str, seed: int, lab_errors: bool,
            calibration: dict[str, str] | None = None, engine: str = "graph") -> dict:
    """One run (on a dask worker): its error block and the lab errors it was given.
    `engine`: the in-process study engine (labtwin_cli.engine, its run directory written
    as a graph run's) or the node graph."""
    drawn = draw_lab_errors(seed) if lab_errors else {}
    overrides = {"turntable_node": {k: repr(v) for k, v in drawn.items()}}
    if calibration:
        overrides["calibration_node"] = dict(calibration)
    doc = run_with(engine, Path(scenario), Path(out), seed=seed, overrides=overrides)
    if "error" not in doc:
        raise RuntimeError(f"run {out}: the bag holds no injected errors to compare with")
    return {"seed": seed, "lab_errors": drawn, "error": doc["error"]}


def run_with(engine: str, scenario: Path, out: Path, seed: int | None = None,
             overrides: dict[str, dict[str, str]] | None = None,
             augment: Callable[[dict], None] | None = None) -> dict:
    """One run of `scenario` into `out` by `engine` (ENGINES), as runner.run's arguments."""
    if engine == "graph":
        from labtwin_cli.runner import run

        seeded = {} if seed is None else {"seed": seed}  # runner.run's own default else
        return run(scenario, out, overrides=overrides, augment=augment, **seeded)
    if engine != "process":
        raise ValueError(f"engine {engine!r}: expected one of {', '.join(ENGINES)}")
    from labtwin_cli.engine.run import run_scenario
    from labtwin_cli.engine.run_dir import write_run

    return write_run(out, run_scenario(scenario, seed, overrides), augment)


def run_all(scenario: Path, out: Path, runs: int, first_seed: int, lab_errors: bool,
            workers: int, scheduler: str | None,
            calibration: dict[str, str] | None = None, engine: str = "graph") -> list[dict]:
    """All runs through dask: a LocalCluster of `workers` processes, or `scheduler`; each
    task one run by `engine` (run_one)."""
    from dask.distributed import Client, LocalCluster

    cluster = None if scheduler else LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(scheduler or cluster)
    try:
        futures = [client.submit(run_one, str(scenario.resolve()), str(out / f"run_{i:04d}"),
                                 first_seed + i, lab_errors, calibration, engine, pure=False)
                   for i in range(runs)]
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def statistics(results: list[dict]) -> dict:
    """Per sensor, block and component: mean, std and the 95% quantile of |error| (SI)."""
    out: dict = {}
    for sensor in SENSORS:
        for block in BLOCKS:
            stack = np.array([np.ravel(r["error"][sensor][block]) for r in results])
            out.setdefault(sensor, {})[block] = {
                "mean": stack.mean(0).tolist(), "std": stack.std(0, ddof=1).tolist()
                if len(results) > 1 else [0.0] * stack.shape[1],
                "abs_95": np.quantile(np.abs(stack), 0.95, axis=0).tolist()}
    return out


def plot(results: list[dict], path: Path) -> Path:
    """Histograms of the errors per sensor and block, all components, display units."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from labtwin_cli.influence import UNITS

    fig = Figure(figsize=(13, 7), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3)
    for r, sensor in enumerate(SENSORS):
        for c, block in enumerate(BLOCKS):
            factor, unit = UNITS[(sensor, block)]
            keep = OFF_DIAGONAL if block == "misalignment" else slice(None)
            values = np.concatenate([np.ravel(x["error"][sensor][block])[keep]
                                     for x in results])
            axes[r][c].hist(values * factor, bins=max(5, min(40, len(values) // 3)))
            axes[r][c].set_title(f"{sensor} {block.replace('_', ' ')} error [{unit}]")
            axes[r][c].grid(True, alpha=0.3)
    fig.suptitle(f"Monte Carlo: estimate minus truth over {len(results)} runs")
    fig.savefig(path, dpi=110)
    return path

