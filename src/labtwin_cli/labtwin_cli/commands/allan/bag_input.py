"""`labtwin allan BAG`: the recording (labtwin.imu_recording), its model (--grade or the run's
scenario.yaml) and what of it is analysed: its static segments (imu_node.allan_segments), a
pose of the run's results.yaml (--pose) or a span (--range)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from labtwin.imu_recording import MIN_SAMPLES, NotABagError, Recording, read_bag
from labtwin.topics import IMU_DATA, JOINT_STATES
from labtwin_cli.commands.allan import (
    DEFAULT_GRADE,
    DEFAULT_REST_RATE_DEG_S,
    DEFAULT_SETTLE_S,
    AllanError,
)


def read_recording(path: str) -> Recording:
    """labtwin.imu_recording.read_bag; a path that is no bag at all suggests a scenario."""
    try:
        return read_bag(path)
    except NotABagError as exc:
        p = Path(path)
        looks_like_bag = p.is_dir() and ((p / "metadata.yaml").is_file() or any(p.glob("*.mcap")))
        if looks_like_bag:
            raise
        raise AllanError(f"{exc} (or give a scenario .yaml file)") from None


def run_file(args: argparse.Namespace, option: str, name: str) -> Path | None:
    """The run's copy of `name` beside the bag (BAG_DIR/../name), or the option's file."""
    given = getattr(args, option)
    if given:
        return Path(given)
    copy = Path(args.source).resolve().parent / name
    return copy if copy.is_file() else None


def bag_model(args: argparse.Namespace) -> tuple[str, Any, str, dict | None, list[str]]:
    """(grade, ImuModelParams or None, where it came from, the scenario's blocks, notes) of
    a bag: --grade > the run's scenario (imu_node.grade + model.*) > DEFAULT_GRADE."""
    from imu_node.grades import preset
    from labtwin.params import load_scenario
    from labtwin_cli.commands.allan.synthetic import imu_model

    path = run_file(args, "scenario", "scenario.yaml")
    scenario = load_scenario(path) if path is not None else None
    notes = []
    if args.grade:
        if scenario is not None:
            grade = scenario.get("imu_node", {}).get("grade", "ideal")
            if grade != args.grade:
                notes.append(f"note: --grade {args.grade} overrides the run's scenario {path} "
                             f"(grade {grade})")
        return args.grade, preset(args.grade), "--grade", scenario, notes
    if scenario is not None:
        grade, params = imu_model(scenario.get("imu_node", scenario["/**"]))
        return grade, params, f"scenario {path}", scenario, notes
    notes.append(f"note: no scenario.yaml beside the bag and no --grade: the model is the "
                 f"{DEFAULT_GRADE} preset (assumed)")
    return DEFAULT_GRADE, preset(DEFAULT_GRADE), "assumed", None, notes


def _rest_rate(args: argparse.Namespace, scenario: dict[str, dict[str, Any]] | None) -> float:
    """Joint rate tolerance of 'at rest' (rad/s): --rest-rate > the scenario's
    calibration_node settle_rate_tol_deg_s > DEFAULT_REST_RATE_DEG_S."""
    from imu_node.noise import check_range

    value = args.rest_rate
    if value is None:
        block = (scenario or {}).get("calibration_node", {})
        value = block.get("settle_rate_tol_deg_s", DEFAULT_REST_RATE_DEG_S)
    check_range("--rest-rate (deg/s)", value, 0.0)
    return math.radians(float(value))


def _parse_range(text: str) -> tuple[float, float]:
    try:
        start, end = (float(v) for v in text.split(":"))
    except ValueError:
        raise AllanError(f"--range {text!r}: expected START:END in seconds, e.g. 60:1800"
                         ) from None
    if not (math.isfinite(start) and math.isfinite(end) and 0.0 <= start < end):
        raise AllanError(f"--range {text!r}: expected finite 0 <= START < END (s)")
    return start, end


def _pose_spans(args: argparse.Namespace, origin_ns: int) -> tuple[list[tuple[int, int]], str]:
    """Stamp spans of every pose labelled --pose in the run's results.yaml."""
    from labtwin.params import ParameterError, load_yaml

    path = run_file(args, "results", "results.yaml")
    if path is None or not path.is_file():
        where = path or Path(args.source).resolve().parent / "results.yaml"
        raise AllanError(f"--pose {args.pose}: {where} does not exist: expected the run's "
                         "results.yaml (or give --results FILE)")
    try:
        poses = (load_yaml(path, "results file") or {}).get("poses") or []
        found = [p for p in poses if p.get("label") == args.pose]
        spans = [(origin_ns + int(round(float(p["start_time_s"]) * 1e9)),
                  origin_ns + int(round((float(p["start_time_s"]) + float(p["duration_s"]))
                                        * 1e9))) for p in found]
    except ParameterError as exc:  # the file itself: one line with line and column
        raise AllanError(str(exc)) from None
    except (AttributeError, KeyError, TypeError, ValueError) as exc:
        raise AllanError(f"{path}: cannot read its poses (label, start_time_s, duration_s): "
                         f"{type(exc).__name__}: {exc}") from None
    if not found:
        labels = ", ".join(dict.fromkeys(str(p.get("label")) for p in poses)) or "none"
        raise AllanError(f"--pose {args.pose!r} is not a pose of {path}; its poses: {labels}")
    kinds = sorted({str(p.get("kind")) for p in found})
    return spans, f"pose '{args.pose}' of {path} ({len(found)} window(s), kind {'/'.join(kinds)})"


def select(args: argparse.Namespace, rec: Recording,
           scenario: dict[str, dict[str, Any]] | None) -> tuple[list[tuple[int, int]], dict]:
    """IMU index ranges to analyse and a description (allan.json source.selection); notes
    and warnings go to rec.notes."""
    chosen = [o for o in ("pose", "range", "segment") if getattr(args, o) is not None]
    if len(chosen) > 1:
        raise AllanError(f"--{chosen[0]} and --{chosen[1]} exclude each other: give one")
    settle = DEFAULT_SETTLE_S if args.settle is None else args.settle
    if not (math.isfinite(settle) and settle >= 0.0):
        raise AllanError(f"--settle {settle!r}: expected a finite duration >= 0 s")
    if args.pose is not None or args.range is not None:
        return _window(args, rec, scenario)
    if rec.joint_stamps is None:
        if not any("cannot be used" in n for n in rec.notes):
            rec.notes.append(f"note: no {JOINT_STATES} in the bag: the whole record is analysed")
        return [(0, len(rec.stamps))], {"mode": "whole", "what": "the whole record"}
    return _static(args, rec, scenario, settle)


def _window(args: argparse.Namespace, rec: Recording,
            scenario: dict[str, dict[str, Any]] | None) -> tuple[list[tuple[int, int]], dict]:
    """The --pose or --range window(s), a warning in rec.notes when the table moves there."""
    from imu_node.allan_segments import joint_motion, usable_slices

    origin = rec.origin_ns
    if args.pose is not None:
        spans, what = _pose_spans(args, origin)
    else:
        start, end = _parse_range(args.range)
        spans = [(origin + int(round(start * 1e9)), origin + int(round(end * 1e9)))]
        what = f"--range {start:g}:{end:g} s"
    moving = max(joint_motion(rec, a, b) for a, b in spans)
    if moving > _rest_rate(args, scenario):
        rec.notes.append(f"warning: the table moves inside {what} (joint rates up to "
                         f"{math.degrees(moving):.3g} deg/s): the Allan deviation includes "
                         "the motion")
    slices = usable_slices(rec, spans)
    if not slices:
        length = (rec.stamps[-1] - rec.origin_ns) * 1e-9
        raise AllanError(f"{what} holds fewer than {MIN_SAMPLES} {IMU_DATA} samples (the "
                         f"bag spans 0-{length:.6g} s from its first stamp)")
    return slices, {"mode": "pose" if args.pose else "range", "what": what}


def _static(args: argparse.Namespace, rec: Recording,
            scenario: dict[str, dict[str, Any]] | None, settle: float
            ) -> tuple[list[tuple[int, int]], dict]:
    """The longest static segment of /joint_states, or with --segment all all of them."""
    from imu_node.allan_segments import span_info, static_slices

    rate_tol = _rest_rate(args, scenario)
    slices = static_slices(rec, rate_tol, settle)
    rule = (f"joints at rest within {math.degrees(rate_tol):.3g} deg/s, {settle:g} s settle "
            "margin")
    if not slices:
        raise AllanError(f"bag {args.source}: no static segment in {JOINT_STATES} ({rule}) "
                         f"holds {MIN_SAMPLES} IMU samples: give --range START:END or "
                         "--pose LABEL")
    found = [span_info(rec, s) for s in slices]
    if args.segment == "all":
        what = f"all {len(slices)} static segments pooled ({rule})"
    else:
        slices = [max(slices, key=lambda s: s[1] - s[0])]
        what = f"the longest of {len(found)} static segment(s) ({rule})"
    return slices, {"mode": args.segment or "longest", "what": what, "static_segments": found}


def load_bag(args: argparse.Namespace
             ) -> tuple[dict[str, Any], Any, list[np.ndarray], list[np.ndarray]]:
    """(description, model params or None, gyro segments, accel segments) of a bag."""
    from imu_node.allan_segments import span_info, static_warning

    grade, params, origin, scenario, notes = bag_model(args)
    rec = read_recording(args.source)
    slices, selection = select(args, rec, scenario)
    if selection["mode"] in ("whole", "range", "pose") and rec.joint_stamps is None:
        rec.notes.append(static_warning(
            np.concatenate([rec.gyro[a:b] for a, b in slices]), rec.rate_hz))
    used = sum(b - a for a, b in slices)
    info = {"kind": "bag", "path": str(args.source), "grade": grade, "model_from": origin,
            "rate_hz": rec.rate_hz, "samples": used, "duration_s": used / rec.rate_hz,
            "recorded_samples": len(rec.stamps), "selection": selection,
            "segments": [span_info(rec, s) for s in slices],
            "notes": notes + rec.notes}
    return (info, params, [rec.gyro[a:b] for a, b in slices],
            [rec.accel[a:b] for a, b in slices])
