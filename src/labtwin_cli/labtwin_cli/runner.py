"""`labtwin run`: the node graph as separate OS processes (the executables `ros2 run` would
start), each with the scenario as its --params-file, on a ROS domain of its own with
discovery kept on this machine. No rclpy here: the runner only starts, watches and stops.

This module is the run itself: the scenario is read and checked once (scenario_check), the
--out directory taken, the processes started (spawn) and watched (supervise), and status.yaml,
results.yaml and the report written."""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

from labtwin import diskspace, results_schema
from labtwin.params import ParameterError
from labtwin_cli import report, results, rundir, shm
from labtwin_cli.run_errors import RunError, RunInterrupted
from labtwin_cli.scenario_check import (
    REAL_LAB_GRAPH,
    Scenario,
    check_disk_before,
    check_seed,
    flat_out,
    keep_schedule_file,
    publisher_depths,
    recorder_mount,
    validate_scenario,
    viewer_overrides,
)
from labtwin_cli.spawn import DomainLease, Launch, graph_env
from labtwin_cli.supervise import Liveness, Run
from labtwin_cli.true_motion import TrueMotion


def write_status(out: Path, status: str, reason: str = "") -> None:
    """DIR/status.yaml: running, stopping (a fault was noticed, the nodes are being stopped),
    completed, failed or interrupted, and why. Only a completed run has a results.yaml."""
    doc = {"status": status, "reason": reason, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
           **rundir.me()}  # the runner's pid: a later command tells a dead run (rundir)
    rundir.write_status_file(out, doc)


def make_out_dir(out: Path) -> None:
    """--out as a writable directory (made with its parents), or RunError in one line: an
    existing file in the way, a parent that cannot be made, no write permission."""
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} exists and is not a directory: expected a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"--out {out} cannot be made: {exc.strerror} "
                       f"({exc.filename or out}): expected a writable directory") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise RunError(f"--out {out} is not writable: expected a writable directory")


def run(scenario: Path, out: Path, seed: int | None = None,
        on_progress: Callable[[dict], None] | None = None,
        overrides: dict[str, dict[str, str]] | None = None,
        augment: Callable[[dict], None] | None = None, view: bool = False,
        view_port: int | None = None) -> dict:
    """Run one scenario end to end; returns the results document. Raises RunError.
    `augment(doc)` adds to the document before results.yaml and the report are written
    (labtwin study: the influence block), so they are written once. `view`: also the live
    view in Foxglove (lab_viewer) on `view_port` (None: viewer_node.port)."""
    check_seed(seed)
    checked = validate_scenario(scenario)  # the one reading of the file
    make_out_dir(out)
    lock = take_out_dir(out)  # before any process starts, held until the run ends
    try:
        return _run_in(checked, out, seed, on_progress, overrides, lock.fileno(), augment,
                       (view, view_port))
    finally:
        lock.close()


def take_out_dir(out: Path) -> IO[str]:
    """The --out directory's lock (labtwin_cli.rundir), and a word on a dead runner's run."""
    try:
        lock = rundir.take(out)
    except rundir.DirectoryBusy as exc:
        raise RunError(str(exc)) from None
    note = rundir.dead_run(out)
    if note:
        print(f"labtwin run: {note}", file=sys.stderr)
    return lock


def _run_in(scenario: Scenario, out: Path, seed: int | None,
            on_progress: Callable[[dict], None] | None,
            overrides: dict[str, dict[str, str]] | None, lock_fd: int,
            augment: Callable[[dict], None] | None = None,
            live_view: tuple[bool, int | None] = (False, None)) -> dict:
    """run() once the directory is held (`lock_fd`: the nodes inherit it, so the directory
    stays taken until the last of them is gone, even after the runner's death);
    `live_view`: run()'s (view, view_port)."""
    view, view_port = live_view
    node_overrides = _prepare(scenario, out, overrides)
    if view:
        viewer_overrides(scenario, node_overrides, view_port)
    write_status(out, "running")
    launch = Launch(scenario, out, seed, node_overrides,
                    batch=flat_out(scenario, node_overrides), hold_fds=(lock_fd,), view=view)
    the_run = Run(launch, on_progress, liveness=Liveness.of(scenario, out))
    graph_done = False
    try:
        doc, motion = _run_graph(the_run)
        graph_done = True
        if augment is not None:
            augment(doc)
        write_results(out, doc, scenario, motion)
    except KeyboardInterrupt:
        what = ("after every node had finished: the bag is complete, the report may not be"
                if graph_done else "every node stopped, the bag closed"
                if (out / "bag").exists() else "every node stopped before the bag was begun")
        write_status(out, "interrupted", f"Ctrl-C: {what}")
        raise RunInterrupted(f"interrupted (Ctrl-C): {what}") from None
    except (RunError, results.ResultsError) as exc:
        write_status(out, "failed", str(exc))
        raise
    except OSError as exc:  # results.yaml or the report could not be written
        reason = diskspace.disk_error(exc) or exc.strerror or str(exc)
        message = f"cannot write {exc.filename or out}: {reason}"
        write_status(out, "failed", message)
        raise RunError(message) from None
    note = the_run.stuck_note()  # the bag and results are complete: not a failed run
    if note:
        print(f"labtwin run: warning: {note}", file=sys.stderr)
    write_status(out, "completed", note)
    return doc


def _prepare(scenario: Scenario, out: Path,
             overrides: dict[str, dict[str, str]] | None) -> dict[str, dict[str, str]]:
    """The run directory made ready before any process starts (no earlier run's results or
    bag in it, the scenario copied in, disk enough); the nodes' overrides: the run's paths,
    the per-sample publishers' queue depths, the caller's `overrides`, the recorder's
    mount."""
    for stale in (results_schema.RESULTS_FILE, "bag"):
        if (out / stale).exists():
            raise RunError(f"{out / stale} exists: choose a new --out directory")
    calibration_yaml = out / results_schema.CALIBRATION_FILE
    node_overrides = {"recorder_node": {"bag_path": str(out / "bag")},
                      "calibration_node": {"results_path": str(calibration_yaml),
                                           # at wall time: the bag holds the streams from
                                           # before the first command (calibration_node)
                                           "wait_for_recorder": "true",
                                           **keep_schedule_file(scenario, out)}}
    for node, values in (*publisher_depths(scenario).items(), *(overrides or {}).items()):
        node_overrides.setdefault(node, {}).update(values)
    recorder_mount(scenario, node_overrides)
    # The scenario travels with its bag: `labtwin calibrate` reads the surveyed lab from it.
    if scenario.path.resolve() != (out / "scenario.yaml").resolve():
        shutil.copyfile(scenario.path, out / "scenario.yaml")
    check_disk_before(out, scenario)
    return node_overrides


def write_results(out: Path, doc: dict, scenario: Scenario,
                  motion: TrueMotion | None = None) -> None:
    """A run's results.yaml and report (report.md and its figures); `motion`: its true
    motion, as read with the results (None: the report reads it from the bag)."""
    results_schema.write(doc, out / results_schema.RESULTS_FILE)
    report.write(out, doc, scenario.path.name, scenario.doc, motion)


def _run_graph(the_run: Run) -> tuple[dict, TrueMotion | None]:
    """Start, watch and stop the processes; the results document of a clean run and its
    true motion (results.assemble)."""
    scenario = the_run.launch.scenario
    # a real lab runs on the user's ROS domain, where the IMU driver publishes
    lease = None if scenario.graph == REAL_LAB_GRAPH else DomainLease()
    try:
        the_run.start(graph_env(lease and lease.domain, the_run.out / "logs"))
        the_run.watch()
    except BaseException as exc:  # a dead node, a timeout or Ctrl-C: stop every process first
        write_status(the_run.out, "stopping", str(exc) or type(exc).__name__)
        the_run.stop(graceful=False)
        raise
    else:
        the_run.stop(graceful=True)
    finally:
        # a killed node leaves its shared-memory segments behind: removed while the domain is
        # still this run's (a run that leases it next would open its ports and lock them),
        # those of a run shorter than the age guard too
        shm.clean(wait_young=True)
        if lease is not None:
            lease.release()
    failures = the_run.stop_failures()
    if failures:
        raise RunError(failures)
    out = the_run.out
    return results.assemble(out / results_schema.CALIBRATION_FILE, out / "bag", scenario.path,
                            the_run.launch.seed)


def main_run(scenario: str, out: str | None, seed: int | None, spec: str | None = None,
             view: bool = False, view_port: int | None = None) -> int:
    """CLI entry of `labtwin run`: progress on the terminal, one line per error; with `spec`
    the certificate too (the spec read before the run starts); `view`: the live view."""
    from labtwin_cli import certificate_files
    from labtwin_cli.progress import ProgressView
    from labtwin_cli.spec import load_spec

    try:
        if spec is not None:
            load_spec(spec)
    except ParameterError as exc:
        print(f"labtwin run: {exc}", file=sys.stderr)
        return 2
    scenario_path = Path(scenario)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out_path = Path(out) if out else Path("runs") / f"{scenario_path.stem}-{stamp}"
    progress = ProgressView()
    try:
        with progress:
            doc = run(scenario_path, out_path, seed, progress.update, view=view,
                      view_port=view_port)
    except RunInterrupted as exc:
        partial = f"; partial bag in {out_path / 'bag'}" if (out_path / "bag").exists() else ""
        print(f"labtwin run: INTERRUPTED: {exc}{partial}", file=sys.stderr)
        return 130
    except (RunError, ParameterError, results.ResultsError) as exc:
        print(f"labtwin run: FAILED: {exc}", file=sys.stderr)
        return 1
    print(results.summary(doc, out_path))
    if spec is not None:
        print("certificate: " + ", ".join(map(str, certificate_files.write(out_path, spec))))
    return 0
