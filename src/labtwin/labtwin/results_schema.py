"""results.yaml: the one place that builds and writes it (pure, no rclpy), and every key
documented once (`KEYS`; docs/results.md is generated from it and a test keeps it fresh).

Who adds what: the calibration node (online) and `labtwin calibrate` (offline) build the
estimate, `poses` and `run` (`calibration`, `run_block`, then `online_run` / `offline_run`);
the runner adds what only the twin knows, read back from the bag (`twin_run`, `add_truth`,
`environment`). Later issues add keys, never rename them.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Protocol

import numpy as np

from labtwin.estimation import BLOCKS, TriadEstimate
from labtwin.params import dump_yaml

RESULTS_FILE = "results.yaml"
CALIBRATION_FILE = "calibration.yaml"  # the calibration node's part, before the runner's

KEYS: tuple[tuple[str, str], ...] = (
    ("gyro, accel", "estimate: `bias` (3; rad/s resp. m/s^2), `scale_factor` (3), "
     "`misalignment` (3x3, zero diagonal); `gyro.g_sensitivity` (3x3, rad/s per m/s^2) "
     "only with `estimate_g_sensitivity`"),
    ("sigma", "1-sigma of every estimate from the residuals and the design matrix (same "
     "shape)"),
    ("truth", "the UUT's injected errors, read back from `/imu/injected_errors` in the bag"),
    ("error", "estimate minus truth"),
    ("poses", "per pose: `label`, `kind`, `samples` averaged, `start_time_s` (from the run's "
     "first stamp), `duration_s`, `retries` (refused windows at that pose before the one "
     "averaged), `lost_samples` (per stream, inside its window), its residual "
     "(`gyro_residual` / `accel_residual`, 3) and `residual_rms` (rad/s for rate poses, "
     "m/s^2 for static ones)"),
    ("table", "only with `calibration_node.estimate_table_axes`: `non_orthogonality_arcsec` "
     "(outer-middle, middle-inner, inner-outer), `non_orthogonality_sigma_arcsec`, `pairs` "
     "(see \"[Compensating the table's axis errors](parameters-and-scenarios.md"
     "#compensating-the-tables-axis-errors-issue-17)\"); the accelerometer's `sigma` then "
     "includes the angles' uncertainty"),
    ("run.schedule", "built-in schedule name or schedule file"),
    ("run.sample_rate_hz", "the twin's sample rate"),
    ("run.sim_time_s, run.duration_s", "from the run's first stamp to the last window's "
     "close: a duration, never epoch seconds"),
    ("run.status", "`ok`, or `partial` (poses missing, warnings, a damaged or truncated bag), "
     "or `cancelled` (a `/calibration/run` goal cancelled: the poses done before the table "
     "was stopped; [calibration-action.md](calibration-action.md))"),
    ("run.warnings", "why the run is `partial` or `cancelled`, in order"),
    ("run.scenario, run.seed", "the twin's scenario file and seed (the runner)"),
    ("run.samples", "samples per recorded stream"),
    ("run.lost_samples", "per stream, the samples the stream did not deliver where they "
     "belong: missing, plus repeats, plus late (`labtwin.results_schema.lost_samples`). The "
     "runner counts the twin's bag whole, by sample index, so a reordered sample fills "
     "its hole and is not late; `labtwin calibrate` judges the streams by their stamps and "
     "reorders within 50 ms (`offline.REORDER_S`), "
     "so a sample later than that counts where it was missing and again as late"),
    ("run.imu_clock_drift_ppm", "the IMU clock's rate relative to the joint-state clock, "
     "from the receive times at wall time or a bag's log times; null where there are none"),
    ("run.streams.<topic>", "the calibration's own view of `/imu/data` and `/joint_states`, "
     "from their stamps alone (`labtwin.streams.StreamStats`): `samples`, `rate_hz` "
     "(measured), `period_s` (nominal: measured over the first 400 intervals, or "
     "`imu_rate_hz` / `joint_states_rate_hz`), `jitter_p99_s` and `jitter_max_s` (p99 and "
     "max of |interval - period| of the intervals that lost nothing), `lost_samples` and "
     "`gaps` (samples the stream did not catch up), `unjudged_gaps` (long intervals within "
     "`CATCHUP_S` of the stream's end: not judged, not counted lost), `duplicates`, `late` "
     "(out of order, left out), `clock_drift_ppm` (against the receive clock); "
     "[streams.md](streams.md)"),
    ("run.window_retries, run.refusals", "refused windows: how many, and every reason in "
     "order ([streams.md](streams.md))"),
    ("run.estimate_g_sensitivity", "true when the gyro's g-sensitivity was estimated"),
    ("run.table_requests", "online: table commands sent per service, resends counted"),
    ("run.source, run.bag", "`labtwin calibrate`: `offline` and the bag replayed"),
    ("run.recovered_messages, run.truncation", "`labtwin calibrate` of a truncated bag: the "
     "messages recovered and where it ends"),
    ("run.damaged_chunks", "`labtwin calibrate` of a bag with chunks whose CRC failed: one "
     "line per skipped chunk (status `partial`; [bags-and-ros-tools.md]"
     "(bags-and-ros-tools.md))"),
    ("environment", "when the bag has the UUT's true motion (a twin's run; a batch without the "
     "disturbance channels had the foundation at rest: zero): `peak_angular_rate_dph`, "
     "`peak_acceleration_mg` (peak magnitude of the UUT's disturbance), the same per UUT "
     "axis (`*_axes`), in deg/h and milli standard gravity, and `figure: environment.png` "
     "(the Figure 5/6/7 analogue: disturbance rate and acceleration over time) when the lab "
     "moved"),
    ("uut", "the unit under test as calibration_node's `uut.model` and `uut.serial` name it "
     "('' = not stated)"),
    ("lab", "`table` and `controller` (calibration_node `lab.table`, `lab.controller`) and "
     "the site as surveyed: `latitude_deg`, `gravity` (m/s^2; `survey.*`)"),
    ("run.date", "UTC date and time of the calibration (ISO 8601): the run's first stamp "
     "where that is a wall-clock time (a real lab, online or from its bag), else when the "
     "results were made (the twin's sim time starts at 0)"),
    ("influence", "`labtwin study influence` runs only: estimated minus true-motion "
     "calibration, per sensor and block"),
)


def documented_keys() -> set[str]:
    """Every key KEYS names ('run.sim_time_s, run.duration_s' names two; 'run.streams.<topic>'
    names run.streams; 'run.status' names run)."""
    keys = {key.strip().split(".<")[0] for names, _ in KEYS for key in names.split(",")}
    return keys | {key.split(".")[0] for key in keys}


def undocumented(doc: Mapping) -> list[str]:
    """The top-level and `run.*` keys of a results document that KEYS does not name."""
    known = documented_keys()
    names = [*doc, *(f"run.{key}" for key in doc.get("run", {}))]
    return [name for name in names if name not in known]


class AveragedPose(Protocol):
    """What a pose of results.yaml `poses` is made from (calibration_node.procedure.PoseMean)."""

    label: str
    kind: str
    samples: int
    start_ns: int
    duration_s: float
    retries: int
    lost_samples: Mapping[str, int] | None


def lost_samples(missing: int, repeats: int, late: int) -> int:
    """results.yaml `run.lost_samples` of one stream (KEYS), the one definition."""
    return missing + repeats + late


def _triad_block(est: TriadEstimate, suffix: str) -> dict:
    """The blocks of BLOCKS (and g_sensitivity when estimated) of `est`, its values
    (suffix '') or their 1-sigma ('_sigma')."""
    block = {name: getattr(est, name + suffix).tolist() for name in BLOCKS}
    g_sensitivity = getattr(est, "g_sensitivity" + suffix)
    if g_sensitivity is not None:
        block["g_sensitivity"] = g_sensitivity.tolist()
    return block


def estimate_block(est: TriadEstimate) -> dict:
    return _triad_block(est, "")


def sigma_block(est: TriadEstimate) -> dict:
    return _triad_block(est, "_sigma")


def _residuals(estimates: Mapping[str, TriadEstimate], poses: Sequence[AveragedPose]) -> dict:
    """label -> its residual (3, the sensor's unit) and RMS: gyro at rate poses, accel at
    static ones (the order in which each sensor's fit took them)."""
    residual = {}
    for name, est in estimates.items():
        kind = "rate" if name == "gyro" else "static"
        labels = [p.label for p in poses if p.kind == kind]
        residual.update({label: {f"{name}_residual": r.tolist(), "residual_rms": float(rms)}
                         for label, r, rms in zip(labels, est.residuals, est.residual_rms())})
    return residual


def calibration(estimates: Mapping[str, TriadEstimate], poses: Sequence[AveragedPose],
                origin_ns: int = 0, table: dict | None = None) -> dict:
    """The calibration itself: estimates, sigma, `poses` (start times from the run's first
    stamp `origin_ns`) and, with estimate_table_axes, `table`."""
    doc: dict = {name: estimate_block(est) for name, est in estimates.items()}
    doc["sigma"] = {name: sigma_block(est) for name, est in estimates.items()}
    residual = _residuals(estimates, poses)
    doc["poses"] = [{"label": p.label, "kind": p.kind, "samples": p.samples,
                     "start_time_s": (p.start_ns - origin_ns) * 1e-9,
                     "duration_s": p.duration_s, "retries": p.retries,
                     "lost_samples": dict(p.lost_samples or {}), **residual.get(p.label, {})}
                    for p in poses]
    if table is not None:
        doc["table"] = table
    return doc


def run_block(schedule: str, sample_rate_hz: float, duration_s: float, streams: dict,
              imu_clock_drift_ppm: float | None, window_retries: int,
              refusals: Iterable[str], g_sensitivity: bool) -> dict:
    """`run` of a finished calibration, online and offline alike (status `ok` until
    online_run / offline_run say otherwise)."""
    block = {"schedule": schedule, "sample_rate_hz": sample_rate_hz,
             "sim_time_s": duration_s, "duration_s": duration_s, "status": "ok",
             "streams": streams, "imu_clock_drift_ppm": imu_clock_drift_ppm,
             "window_retries": window_retries, "refusals": list(refusals)}
    if g_sensitivity:
        block["estimate_g_sensitivity"] = True
    return block


def online_run(run: dict, table_requests: Mapping[str, int], warnings: list[str],
               complete: bool, cancelled: bool = False) -> None:
    """The calibration node's additions: its table requests, `partial` (or, a goal
    cancelled, `cancelled`) with its warnings."""
    run["table_requests"] = dict(table_requests)
    if warnings or not complete or cancelled:
        run["status"] = "cancelled" if cancelled else "partial"
        run["warnings"] = warnings


def offline_run(run: dict, bag: Path, warnings: list[str], complete: bool) -> None:
    """`labtwin calibrate`'s additions: the bag, the sample counts as its streams judged them
    and the warnings (the caller adds the bag's recovery and damage)."""
    streams = run["streams"]
    run.update({"status": "ok" if complete and not warnings else "partial",
                "source": "offline", "bag": str(bag),
                "samples": {t: s["samples"] for t, s in streams.items()},
                "lost_samples": {t: lost_samples(s["lost_samples"], s["duplicates"], s["late"])
                                 for t, s in streams.items()},
                "warnings": list(warnings)})


WALL_CLOCK_AFTER_NS = 946_684_800 * 10**9  # 2000-01-01T00:00:00Z: an earlier stamp is sim time


def calibration_date(origin_ns: int) -> str:
    """`run.date` (KEYS): the first stamp's UTC time if it is a wall-clock time, else now."""
    seconds = origin_ns * 1e-9 if origin_ns >= WALL_CLOCK_AFTER_NS else time.time()
    return datetime.fromtimestamp(seconds, UTC).isoformat(timespec="seconds")


def identify(doc: dict, p: Mapping, origin_ns: int) -> None:
    """`uut`, `lab` and `run.date` (KEYS) from the calibration node's parameters, online and
    offline alike (after `run` is set)."""
    doc["uut"] = {"model": p["uut.model"], "serial": p["uut.serial"]}
    doc["lab"] = {"table": p["lab.table"], "controller": p["lab.controller"],
                  "latitude_deg": p["survey.latitude_deg"], "gravity": p["survey.gravity"]}
    doc["run"]["date"] = calibration_date(origin_ns)


def twin_run(doc: dict, scenario: Path, seed: int | None, samples: Mapping[str, int],
             lost: Mapping[str, int]) -> None:
    """The runner's additions to `run`: the scenario, the seed and the bag's sample counts."""
    doc["run"].update({"scenario": str(scenario), "seed": seed, "samples": dict(samples),
                       "lost_samples": dict(lost)})


def error_block(estimate: Mapping, truth: Mapping) -> dict:
    """`error`: estimate minus truth, per sensor both have."""
    return {name: {b: (np.array(estimate[name][b]) - np.array(truth[name][b])).tolist()
                   for b in BLOCKS} for name in truth if name in estimate}


def add_truth(doc: dict, truth: Mapping | None) -> None:
    """`truth` (when the bag had it) and `error` beside it."""
    if truth is not None:
        doc["truth"] = dict(truth)
    if "truth" in doc:
        doc["error"] = error_block(doc, doc["truth"])


def write(doc: dict, path: Path | str) -> Path:
    """Write a results document atomically (never half a results.yaml), keys in order."""
    return dump_yaml(doc, path)
