"""`labtwin allan`: overlapping Allan deviation of static IMU data (paper Figure 10 analogue).

The data are either a recorded bag's /imu/data (sensor_msgs/Imu, gyro and accel, 3 axes) or
static data synthesised with the pure IEEE 647 model (imu_node.ieee647.ImuModel) of a grade
preset (imu_node.grades) at rest in the Table 1 lab (Earth rate and gravity, labtwin.earth).
The estimator is the overlapping ADEV of imu_node.allan (allantools.oadev, NIST SP 1065
eq 11) on a grid of ten taus per decade up to a quarter of the record (Stable32's stop ratio
for oadev); the model curves are the closed-form ADEV of each noise term (IEEE Std 952-1997
Annex C, imu_node.noise.expected_adev). Output: DIR/allan_gyro.png, DIR/allan_accel.png and
DIR/allan.json (taus, measured ADEV per axis and model curves, in the units named there).

What of a bag is analysed (a table move inside the record would dominate every tau):
  default   the static segments found in /joint_states: every joint's |velocity| within
            --rest-rate (the run's calibration_node settle_rate_tol_deg_s, default 1e-3
            deg/s), from --settle seconds (2 s) after the table came to rest to its last rest
            sample; the longest one, or with `--segment all` all of them pooled (each tau's
            second differences from every segment long enough, none across a move). A bag
            without /joint_states is taken whole (a warning if the gyro shows motion).
  --pose    the averaging window(s) of a pose of the run's results.yaml (start_time_s,
            duration_s: durations from the run's first stamp of /imu/data or /joint_states).
  --range   START:END seconds from that same first stamp.
The model (curves and check) is the run's scenario (BAG_DIR/../scenario.yaml or --scenario:
imu_node.grade with its model.* overrides), else --grade, else the tactical preset, said so;
an explicit --grade wins over the scenario (a note names the scenario's grade).

Noise coefficients (stdout, allan.json "noise", `--kalibr FILE`): the white-noise density N
is the -1/2 slope line's sigma at tau = 1 s, the random walk K the +1/2 line's at tau = 3 s
(IEEE Std 952-1997 Annex C; kalibr wiki "IMU Noise Model"), each line fitted over the region
where its term dominates (imu_node.allan.noise_coefficients); where no such region lies in
the record the value is an upper bound. Each is printed beside the model's coefficient and
their ratio, with a warning when the model lies outside the estimate's 3-sigma band.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from labtwin.units import DEG, DEG_H_PER_RAD_S, UG

NAME = "allan"
HELP = "Allan deviation of a bag's /imu/data or of synthetic static data (Figure 10 analogue)"
DEFAULT_GRADE = "tactical"
DEFAULT_RATE_HZ = 400.0
DEFAULT_DURATION_S = 7200.0
DEFAULT_SETTLE_S = 2.0  # s cut after the table comes to rest (foundation, servo ringing)
DEFAULT_REST_RATE_DEG_S = 1e-3  # calibration_node settle_rate_tol_deg_s default
MIN_SAMPLES = 16
MAX_SAMPLES = 10_000_000  # ~240 MB per (N, 3) float64 stream
CHUNK = 1 << 18  # samples per ImuModel.apply call (the model streams its noise state)
PARSE_BLOCK = 1 << 16  # messages parsed at a time
IMU_TOPIC, IMU_TYPE = "/imu/data", "sensor_msgs/msg/Imu"
JOINT_TOPIC, JOINT_TYPE = "/joint_states", "sensor_msgs/msg/JointState"
STOP_RATIO = 4  # largest tau = record / 4 (Stable32, oadev)
TAUS_PER_DECADE = 10
STATIC_LIMIT = 0.1 * DEG  # rad/s: 1 s means varying more than this = moving
TERM_LABELS = {
    "gyro": {"random_walk": "angle random walk N", "rate_random_walk": "rate random walk K"},
    "accel": {"random_walk": "velocity random walk N",
              "rate_random_walk": "acceleration random walk K"},
    "common": {"quantisation": "quantisation Q", "bias_instability": "bias instability B",
               "rate_ramp": "rate ramp R", "markov": "Gauss-Markov"},
}
QUANTITY = {"noise_density": ("noise density", "N"), "random_walk": ("random walk", "K")}
KALIBR_UNITS = {("gyro", "noise_density"): "rad/s/sqrt(Hz)",
                ("gyro", "random_walk"): "rad/s^2/sqrt(Hz)",
                ("accel", "noise_density"): "m/s^2/sqrt(Hz)",
                ("accel", "random_walk"): "m/s^3/sqrt(Hz)"}


class AllanError(ValueError):
    """An input the command refuses (reported as one line on stderr, exit code 2)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO|BAG (optional), --out DIR, --duration, --rate, --grade; for a bag --pose,
    --range, --segment, --settle, --rest-rate, --scenario, --results; --kalibr FILE."""
    parser.add_argument("source", nargs="?", metavar="SCENARIO|BAG",
                        help="a rosbag2 directory (with metadata.yaml) or a scenario .yaml "
                             "(its imu_node grade / sample_rate_hz); default: synthetic")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--duration", type=float, metavar="S",
                        help=f"synthetic record length (s, default {DEFAULT_DURATION_S:g})")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help=f"synthetic sample rate (Hz, default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("--grade", metavar="NAME",
                        help="IEEE 647 grade preset of the model (for a bag: default the "
                             f"run's scenario.yaml, else {DEFAULT_GRADE})")
    parser.add_argument("--kalibr", metavar="FILE",
                        help="also write kalibr's imu.yaml (noise densities, random walks)")
    bag = parser.add_argument_group("bag")
    bag.add_argument("--pose", metavar="LABEL",
                     help="analyse the window(s) of this pose of the run's results.yaml")
    bag.add_argument("--range", metavar="START:END",
                     help="analyse this span (s from the bag's first IMU/joint stamp)")
    bag.add_argument("--segment", choices=("longest", "all"),
                     help="static segments from /joint_states: the longest (default) or "
                          "all of them pooled")
    bag.add_argument("--settle", type=float, metavar="S",
                     help=f"margin after the table comes to rest (s, default "
                          f"{DEFAULT_SETTLE_S:g})")
    bag.add_argument("--rest-rate", type=float, metavar="DEG_S",
                     help="joint rate tolerance of 'at rest' (deg/s; default the scenario's "
                          "calibration_node settle_rate_tol_deg_s, else "
                          f"{DEFAULT_REST_RATE_DEG_S:g})")
    bag.add_argument("--scenario", metavar="FILE",
                     help="the run's scenario (default BAG_DIR/../scenario.yaml if it exists)")
    bag.add_argument("--results", metavar="FILE",
                     help="results.yaml for --pose (default BAG_DIR/../results.yaml)")


def classify(path: str | None) -> str:
    """'synthetic' (no path), 'scenario' (a .yaml/.yml path that is no directory), else 'bag'
    (labtwin.bag_source.BagSource then names whatever is wrong with the path)."""
    if path is None:
        return "synthetic"
    p = Path(path)
    if p.suffix in (".yaml", ".yml") and not p.is_dir():
        return "scenario"
    return "bag"


def imu_model(block: dict[str, Any]) -> tuple[str, Any]:
    """(grade, ImuModelParams or None for grade ideal) of a scenario's imu_node block, its
    model.* overrides applied (imu_node.schema.model_params); ParameterError names a bad one."""
    from imu_node.schema import OPEN_PREFIXES, SCHEMA, model_params
    from labtwin.params import validate

    values = validate("imu_node", SCHEMA, block, OPEN_PREFIXES)
    return values["grade"], model_params(values)


def settings(args: argparse.Namespace, kind: str) -> dict[str, Any]:
    """grade, params, rate_hz, duration_s, seed: command line > scenario imu_node block >
    defaults."""
    from imu_node.grades import preset

    block: dict[str, Any] = {}
    grade, params = args.grade or DEFAULT_GRADE, None
    if kind == "scenario":
        from labtwin.params import load_scenario

        scenario = load_scenario(args.source)
        block = scenario.get("imu_node", scenario["/**"])
        if not args.grade:
            grade, params = imu_model(block)
            if params is None:
                raise AllanError(f"scenario {args.source}: imu_node grade 'ideal' has no noise "
                                 "model to synthesise: give --grade NAME")
    chosen = {
        "grade": grade,
        "params": params if params is not None else preset(grade),
        "rate_hz": args.rate if args.rate is not None
        else block.get("sample_rate_hz", DEFAULT_RATE_HZ),
        "duration_s": DEFAULT_DURATION_S if args.duration is None else args.duration,
        "seed": block.get("seed", 0),
    }
    return _checked(chosen)


def _checked(s: dict[str, Any]) -> dict[str, Any]:
    """Range checks with messages naming the value (imu_node.noise.check_range)."""
    from imu_node.noise import check_range

    check_range("rate", s["rate_hz"], 0.0, 1e6, low_open=True)
    check_range("duration", s["duration_s"], 0.0, low_open=True)
    n = int(round(float(s["duration_s"]) * float(s["rate_hz"])))
    if not MIN_SAMPLES <= n <= MAX_SAMPLES:
        raise AllanError(f"--duration {s['duration_s']:g} s at {s['rate_hz']:g} Hz gives {n} "
                         f"samples; allowed [{MIN_SAMPLES}, {MAX_SAMPLES}]")
    if not isinstance(s["seed"], int) or isinstance(s["seed"], bool) or s["seed"] < 0:
        raise AllanError(f"seed = {s['seed']!r}: expected an integer >= 0")
    return {**s, "rate_hz": float(s["rate_hz"]), "duration_s": float(s["duration_s"]),
            "samples": n}


def synthesise(params: Any, rate_hz: float, samples: int, seed: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """(gyro rad/s, accel m/s^2), (N, 3): ImuModel at rest in the Table 1 lab, body = ENU
    (true rate = Earth rate, true specific force = measured gravity up), in CHUNKs."""
    from imu_node.ieee647 import ImuModel
    from labtwin import earth

    site = earth.Site()
    omega = earth.earth_rate_enu(site.latitude)
    force = np.array([0.0, 0.0, earth.site_gravity(site)])
    model = ImuModel(params, rate_hz, seed)
    gyro, accel = np.empty((samples, 3)), np.empty((samples, 3))
    for start in range(0, samples, CHUNK):
        n = min(CHUNK, samples - start)
        gyro[start:start + n], accel[start:start + n] = model.apply(
            np.broadcast_to(omega, (n, 3)), np.broadcast_to(force, (n, 3)))
    return gyro, accel


# --- reading a bag ----------------------------------------------------------------------------


@dataclass
class Recording:
    """A bag's /imu/data and /joint_states, each in stamp order without repeated stamps."""

    rate_hz: float  # IMU rate from the median stamp step
    stamps: np.ndarray  # IMU header stamps, ns
    gyro: np.ndarray  # rad/s, (N, 3)
    accel: np.ndarray  # m/s^2, (N, 3)
    joint_stamps: np.ndarray | None  # ns; None: no usable /joint_states
    joint_velocity: np.ndarray | None  # rad/s, (M, 3)
    notes: list[str]

    @property
    def origin_ns(self) -> int:
        """The first stamp of either stream: where results.yaml's durations count from."""
        first = int(self.stamps[0])
        return first if self.joint_stamps is None else min(first, int(self.joint_stamps[0]))


def read_bag(path: str) -> Recording:
    """The IMU samples and joint velocities of a bag; a bag killed before its index is
    streamed (labtwin.bag_source.BagSource). AllanError/BagError, one line, for anything not such
    a bag."""
    from labtwin.bag_source import BagSource
    from labtwin.bag_types import BagError

    try:
        source = BagSource(path, warn=False)  # damaged chunks: in the notes
    except BagError as exc:
        p = Path(path)
        looks_like_bag = p.is_dir() and ((p / "metadata.yaml").is_file() or any(p.glob("*.mcap")))
        raise AllanError(str(exc) if looks_like_bag
                         else f"{exc} (or give a scenario .yaml file)") from None
    try:
        types = source.topic_types()  # None: truncated, the topics are known once read
        if types is not None and types.get(IMU_TOPIC) != IMU_TYPE:
            raise AllanError(_not_imu_bag(path, types))
        topics = [IMU_TOPIC]
        if types is None or types.get(JOINT_TOPIC) == JOINT_TYPE:
            topics.append(JOINT_TOPIC)
        try:
            imu, joints, joint_note = _parse_streams(source.batches(topics))
        except (AllanError, BagError):
            raise
        except Exception as exc:  # rosbags/mcap errors of a damaged file
            raise AllanError(f"bag {path} cannot be read: {type(exc).__name__}: {exc}") from exc
    finally:
        source.close()
    stamps, gyro, accel = _in_stamp_order(*imu)
    if len(stamps) < MIN_SAMPLES:
        what = "no" if len(stamps) == 0 else f"only {len(stamps)}"
        damaged = f" ({'; '.join(source.damaged)})" if source.damaged else ""
        raise AllanError(f"bag {path} has {what} {IMU_TOPIC} messages{damaged}: need at "
                         f"least {MIN_SAMPLES} {IMU_TYPE} samples of a static IMU")
    step = float(np.median(np.diff(stamps)))
    if not step > 0:
        raise AllanError(f"bag {path}: {IMU_TOPIC} stamps do not increase")
    notes = [joint_note] if joint_note else []
    notes += [f"warning: {line}" for line in source.damaged]
    if not source.complete:
        notes.append(f"note: bag {path} was not closed ({source.problem}); read "
                     f"{source.recovered} messages from its .mcap"
                     + (f", {source.truncation}" if source.truncation else ""))
    js_stamps = js_velocity = None
    if joints is not None and len(joints[0]):
        js_stamps, _, js_velocity = _in_stamp_order(*joints)
    return Recording(1e9 / step, stamps, gyro, accel, js_stamps, js_velocity, notes)


def _in_stamp_order(stamps: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """Sorted by stamp, a repeated stamp kept once (a recorder's duplicates, reordering)."""
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0]) if len(stamps) else np.array([], bool)
    return (stamps[keep], *(c[order][keep] for c in columns))


def _not_imu_bag(path: str, types: dict[str, str]) -> str:
    """The line for a bag without /imu/data of type sensor_msgs/msg/Imu."""
    if IMU_TOPIC in types:
        return f"bag {path}: {IMU_TOPIC} is {types[IMU_TOPIC]}: expected {IMU_TYPE}"
    names = sorted(types)
    listed = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    return (f"bag {path} has no {IMU_TOPIC} topic: expected a recording with {IMU_TOPIC} "
            f"({IMU_TYPE}); its topics: {listed or 'none'}")


def _parse_streams(batches: Iterable[Any]) -> tuple[
        tuple[np.ndarray, ...], tuple[np.ndarray, ...] | None, str | None]:
    """(IMU stamps, gyro, accel), (joint stamps, positions, velocities) or None, and a note
    when the joint states cannot be used, from labtwin.bag_batches.MessageBatch es (read by MCAP
    chunks); labtwin.cdr parsers in blocks of about PARSE_BLOCK messages, so a 2 h recording
    never sits in memory as Python bytes objects."""
    from labtwin.cdr import CdrError, parse_imu, parse_joint_states
    from labtwin.topics import JOINT_NAMES

    parsers = {IMU_TOPIC: parse_imu, JOINT_TOPIC: lambda b: parse_joint_states(b, JOINT_NAMES)}
    parts: dict[str, list] = {IMU_TOPIC: [], JOINT_TOPIC: []}
    blocks: dict[str, list[bytes]] = {IMU_TOPIC: [], JOINT_TOPIC: []}
    note = None

    def flush(topic: str) -> None:
        nonlocal note
        try:
            parts[topic].append(parsers[topic](blocks[topic]))
        except CdrError as exc:
            if topic == IMU_TOPIC:
                raise
            note = (f"note: {JOINT_TOPIC} cannot be used ({exc}): the static segments are "
                    "not known, the whole record is analysed")
            parsers[JOINT_TOPIC] = lambda b: None
        blocks[topic] = []

    for batch in batches:
        blocks[batch.topic] += batch.raws()
        if len(blocks[batch.topic]) >= PARSE_BLOCK:
            flush(batch.topic)
    for topic in blocks:
        if blocks[topic] or not parts[topic]:
            flush(topic)
    imu = tuple(np.concatenate(c) for c in zip(*parts[IMU_TOPIC]))
    joint_parts = [p for p in parts[JOINT_TOPIC] if p is not None]
    joints = (None if note or not joint_parts
              else tuple(np.concatenate(c) for c in zip(*joint_parts)))
    return imu, joints, note  # type: ignore[return-value]


# --- what of a bag: static segments, a pose, a range ------------------------------------------


def run_file(args: argparse.Namespace, option: str, name: str) -> Path | None:
    """The run's copy of `name` beside the bag (BAG_DIR/../name), or the option's file."""
    given = getattr(args, option)
    if given:
        return Path(given)
    copy = Path(args.source).resolve().parent / name
    return copy if copy.is_file() else None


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


def _slices(rec: Recording, spans_ns: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """IMU index ranges [lo, hi) of stamp spans [start, end]."""
    lo = np.searchsorted(rec.stamps, [a for a, _ in spans_ns], side="left")
    hi = np.searchsorted(rec.stamps, [b for _, b in spans_ns], side="right")
    return [(int(a), int(b)) for a, b in zip(lo, hi)]


def _joint_motion(rec: Recording, start_ns: int, end_ns: int) -> float:
    """Largest |joint velocity| (rad/s) inside a span, 0 without joint states."""
    if rec.joint_stamps is None:
        return 0.0
    inside = (rec.joint_stamps >= start_ns) & (rec.joint_stamps <= end_ns)
    return float(np.max(np.abs(rec.joint_velocity[inside]), initial=0.0))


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
    from imu_node.allan import static_segments

    chosen = [o for o in ("pose", "range", "segment") if getattr(args, o) is not None]
    if len(chosen) > 1:
        raise AllanError(f"--{chosen[0]} and --{chosen[1]} exclude each other: give one")
    settle = DEFAULT_SETTLE_S if args.settle is None else args.settle
    if not (math.isfinite(settle) and settle >= 0.0):
        raise AllanError(f"--settle {settle!r}: expected a finite duration >= 0 s")
    origin = rec.origin_ns
    if args.pose is not None or args.range is not None:
        if args.pose is not None:
            spans, what = _pose_spans(args, origin)
        else:
            start, end = _parse_range(args.range)
            spans = [(origin + int(round(start * 1e9)), origin + int(round(end * 1e9)))]
            what = f"--range {start:g}:{end:g} s"
        moving = max(_joint_motion(rec, a, b) for a, b in spans)
        if moving > _rest_rate(args, scenario):
            rec.notes.append(f"warning: the table moves inside {what} (joint rates up to "
                             f"{math.degrees(moving):.3g} deg/s): the Allan deviation includes "
                             "the motion")
        return _checked_slices(rec, spans, what), {"mode": "pose" if args.pose else "range",
                                                   "what": what}
    if rec.joint_stamps is None:
        if not any("cannot be used" in n for n in rec.notes):
            rec.notes.append(f"note: no {JOINT_TOPIC} in the bag: the whole record is analysed")
        return [(0, len(rec.stamps))], {"mode": "whole", "what": "the whole record"}
    rate_tol = _rest_rate(args, scenario)
    spans = static_segments(rec.joint_stamps, rec.joint_velocity, rate_tol, settle)
    slices = [s for s in _slices(rec, spans) if s[1] - s[0] >= MIN_SAMPLES]
    rule = (f"joints at rest within {math.degrees(rate_tol):.3g} deg/s, {settle:g} s settle "
            "margin")
    if not slices:
        raise AllanError(f"bag {args.source}: no static segment in {JOINT_TOPIC} ({rule}) "
                         f"holds {MIN_SAMPLES} IMU samples: give --range START:END or "
                         "--pose LABEL")
    found = [_span_info(rec, s) for s in slices]
    if args.segment == "all":
        what = f"all {len(slices)} static segments pooled ({rule})"
    else:
        slices = [max(slices, key=lambda s: s[1] - s[0])]
        what = f"the longest of {len(found)} static segment(s) ({rule})"
    return slices, {"mode": args.segment or "longest", "what": what, "static_segments": found}


def _checked_slices(rec: Recording, spans: list[tuple[int, int]], what: str
                    ) -> list[tuple[int, int]]:
    slices = [s for s in _slices(rec, spans) if s[1] - s[0] >= MIN_SAMPLES]
    if not slices:
        length = (rec.stamps[-1] - rec.origin_ns) * 1e-9
        raise AllanError(f"{what} holds fewer than {MIN_SAMPLES} {IMU_TOPIC} samples (the "
                         f"bag spans 0-{length:.6g} s from its first stamp)")
    return slices


def _span_info(rec: Recording, piece: tuple[int, int]) -> dict[str, float]:
    lo, hi = piece
    return {"start_s": (int(rec.stamps[lo]) - rec.origin_ns) * 1e-9,
            "end_s": (int(rec.stamps[hi - 1]) - rec.origin_ns) * 1e-9, "samples": hi - lo}


def bag_model(args: argparse.Namespace) -> tuple[str, Any, str, dict | None, list[str]]:
    """(grade, ImuModelParams or None, where it came from, the scenario's blocks, notes) of
    a bag: --grade > the run's scenario (imu_node.grade + model.*) > DEFAULT_GRADE."""
    from imu_node.grades import preset
    from labtwin.params import load_scenario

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


# --- the deviation, the coefficients, the outputs ---------------------------------------------


def tau_grid(rate_hz: float, samples: int) -> np.ndarray:
    """Taus (s, multiples of 1/rate) at 10**(k/10) s from 1/rate to samples/rate/STOP_RATIO."""
    low = math.ceil(TAUS_PER_DECADE * math.log10(1.0 / rate_hz) - 1e-9)
    high = math.floor(TAUS_PER_DECADE * math.log10(samples / rate_hz / STOP_RATIO) + 1e-9)
    taus = 10.0 ** (np.arange(low, high + 1) / TAUS_PER_DECADE)
    m = np.unique(np.round(taus * rate_hz))
    m = m[(m >= 1) & (m <= samples // STOP_RATIO)]
    if m.size == 0:
        raise AllanError(f"{samples} samples are too few for an Allan deviation")
    return m / rate_hz


def accel_unit(adev_si: np.ndarray) -> tuple[str, float]:
    """('ug', m/s^2 per ug) for ADEV below 10 mg, else ('m/s^2', 1)."""
    return ("ug", UG) if float(np.nanmax(adev_si)) < 1e4 * UG else ("m/s^2", 1.0)


def sensor_block(sensor: str, data: np.ndarray | list[np.ndarray], rate_hz: float,
                 taus: np.ndarray, noise: Any) -> dict[str, Any]:
    """Measured ADEV per axis (pooled over segments when data is a list of (N_s, 3)), its
    relative 1-sigma, the model's expected ADEV per term (+ RSS total; none without a model)
    in the display unit of the sensor (deg/h for the gyro, accel_unit for the accelerometer),
    and the noise coefficients in SI (imu_node.allan.noise_coefficients)."""
    from imu_node.allan import AXIS_LABELS, noise_coefficients, pooled_adev
    from imu_node.noise import expected_adev

    segments = data if isinstance(data, list) else [data]
    used, adev, rel = pooled_adev(segments, rate_hz, taus)
    unit, scale = ("deg/h", 1.0 / DEG_H_PER_RAD_S) if sensor == "gyro" else accel_unit(adev)
    terms = expected_adev(noise, used) if noise is not None else {}
    expected = {t: (c / scale).tolist() for t, c in terms.items()}
    if terms:
        expected["total"] = (np.sqrt(sum(c**2 for c in terms.values())) / scale).tolist()
    fits = noise_coefficients(used, adev, rel, rate_hz)
    return {"unit": unit, "taus_s": used.tolist(),
            "adev": {a: (adev[:, i] / scale).tolist() for i, a in enumerate(AXIS_LABELS)},
            "rel_error": rel.tolist(), "expected": expected, "fits": fits}


def plot(sensor: str, block: dict[str, Any], path: Path, source: str) -> Path:
    """PNG of measured vs model ADEV (imu_node.allan.plot_allan), titled and labelled."""
    from imu_node.allan import plot_allan

    labels = {**TERM_LABELS["common"], **TERM_LABELS[sensor]}
    terms = {labels[t]: c for t, c in block["expected"].items() if t != "total"}
    adev = np.column_stack(list(block["adev"].values()))
    what = "Gyroscope" if sensor == "gyro" else "Accelerometer"
    title = f"{what} overlapping Allan deviation (Figure 10 analogue)\n{source}"
    return plot_allan(block["taus_s"], adev, terms, path, title, block["unit"])


def _static_warning(gyro: np.ndarray, rate_hz: float) -> str | None:
    """A warning when 1 s means of the gyro vary by more than STATIC_LIMIT (not static)."""
    m = max(1, int(round(rate_hz)))
    blocks = len(gyro) // m
    if blocks < 2:
        return None
    means = gyro[: blocks * m].reshape(blocks, m, 3).mean(axis=1)
    spread = float(np.max(np.ptp(means, axis=0)))
    if spread <= STATIC_LIMIT:
        return None
    return (f"warning: /imu/data is not static (1 s mean rates vary by {spread * 180 / math.pi:.3g}"
            " deg/s); the Allan deviation includes the motion")


def model_coefficients(params: Any, sensor: str, rate_hz: float) -> dict[str, float] | None:
    """The model's N (white density, LSB rounding included) and K, SI; None without one."""
    from imu_node.allan import model_white_density

    if params is None:
        return None
    block = getattr(params, sensor)
    return {"noise_density": model_white_density(block.noise.random_walk, block.resolution,
                                                 rate_hz),
            "random_walk": block.noise.rate_random_walk}


def noise_report(doc: dict[str, Any], params: Any, rate_hz: float, model_name: str
                 ) -> tuple[list[str], list[str]]:
    """(table lines for stdout, warnings for stderr): every coefficient per axis beside the
    model's and their ratio (imu_node.allan.consistency); fills doc[sensor]['noise']."""
    from imu_node.allan import AXIS_LABELS, consistency

    lines = [f"noise coefficients (kalibr units) vs model {model_name}:",
             f"  {'':24} {'axis':4} {'measured':>11} {'1-sigma':>8} {'model':>11} "
             f"{'ratio':>7}  fitted over"]
    warnings = []
    for sensor in ("gyro", "accel"):
        model = model_coefficients(params, sensor, rate_hz)
        out: dict[str, Any] = {}
        for quantity, fits in doc[sensor].pop("fits").items():
            name, symbol = QUANTITY[quantity]
            unit = KALIBR_UNITS[(sensor, quantity)]
            out[quantity] = {"unit": unit, "model": None if model is None else model[quantity]}
            for axis, fit in zip(AXIS_LABELS, fits):
                entry = {"value": fit.value, "rel_sigma": fit.rel_sigma,
                         "resolved": fit.resolved, "region_s": list(fit.region)}
                where = (f"{fit.region[0]:.3g}-{fit.region[1]:.3g} s" if fit.resolved
                         else f"upper bound (lowest point, tau {fit.region[0]:.3g} s)")
                ratio_text, model_text = "-", "-"
                if model is not None:
                    m = model[quantity]
                    ok, low, high = consistency(fit, m)
                    entry.update(ratio=fit.value / m if m > 0 else None, consistent=ok,
                                 allowed_ratio=[low, high if math.isfinite(high) else None])
                    model_text = f"{m:.3e}"
                    ratio_text = f"{fit.value / m:.3g}" if m > 0 else "-"
                    if not ok:
                        warnings.append(_inconsistent(sensor, name, symbol, axis, fit, m,
                                                      low, high, unit, model_name))
                prefix = "<" if not fit.resolved else " "
                lines.append(f"  {sensor + ' ' + name + ' ' + symbol:24} {axis:4} "
                             f"{prefix}{fit.value:10.3e} {fit.rel_sigma:8.1%} {model_text:>11} "
                             f"{ratio_text:>7}  {where}")
                out[quantity][axis] = entry
        doc[sensor]["noise"] = out
    return lines, warnings


def _inconsistent(sensor: str, name: str, symbol: str, axis: str, fit: Any, model: float,
                  low: float, high: float, unit: str, model_name: str) -> str:
    if model <= 0.0:
        return (f"warning: {sensor} {name} {symbol} {axis}: the data show {fit.value:.3e} {unit} "
                f"(fitted over {fit.region[0]:.3g}-{fit.region[1]:.3g} s) but the model "
                f"{model_name} has no such term")
    bound = "" if fit.resolved else " (an upper bound: the model must lie below it)"
    band = f"[{low:.3g}, {high:.3g}]" if math.isfinite(high) else f">= {low:.3g}"
    return (f"warning: {sensor} {name} {symbol} {axis} = {fit.value:.3e} {unit}{bound} is "
            f"{fit.value / model:.3g} x the model's {model:.3e} of {model_name}: outside the "
            f"3-sigma ratio band {band} of the Allan estimate")


def write_kalibr(path: Path, doc: dict[str, Any], fits: dict, rate_hz: float) -> Path:
    """kalibr's imu.yaml (imu_node.allan.kalibr_yaml) with a header naming the data."""
    from imu_node.allan import kalibr_yaml

    header = ["kalibr IMU noise model (github.com/ethz-asl/kalibr/wiki/IMU-Noise-Model), "
              "written by labtwin allan",
              f"data: {_describe(doc['source'])}",
              "noise density: the -1/2 slope line of the overlapping Allan deviation at "
              "tau = 1 s; random walk: the +1/2 line at tau = 3 s (IEEE Std 952-1997 Annex C),",
              "each fitted where its term dominates; per sensor the largest of the three "
              "axes. Inflate them for a calibration as the kalibr wiki advises."]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(kalibr_yaml(fits, IMU_TOPIC, rate_hz, header))
    return path


def _load(args: argparse.Namespace, kind: str) -> tuple[dict[str, Any], Any, list[np.ndarray],
                                                       list[np.ndarray]]:
    """(description, model params or None, gyro segments, accel segments) of the source."""
    if kind == "bag":
        grade, params, origin, scenario, notes = bag_model(args)
        rec = read_bag(args.source)
        slices, selection = select(args, rec, scenario)
        if selection["mode"] in ("whole", "range", "pose") and rec.joint_stamps is None:
            rec.notes.append(_static_warning(
                np.concatenate([rec.gyro[a:b] for a, b in slices]), rec.rate_hz))
        used = sum(b - a for a, b in slices)
        info = {"kind": "bag", "path": str(args.source), "grade": grade, "model_from": origin,
                "rate_hz": rec.rate_hz, "samples": used, "duration_s": used / rec.rate_hz,
                "recorded_samples": len(rec.stamps), "selection": selection,
                "segments": [_span_info(rec, s) for s in slices],
                "notes": notes + rec.notes}
        return (info, params, [rec.gyro[a:b] for a, b in slices],
                [rec.accel[a:b] for a, b in slices])
    s = settings(args, kind)
    params = s.pop("params")
    gyro, accel = synthesise(params, s["rate_hz"], s["samples"], s["seed"])
    info = {"kind": kind, "path": args.source, "model_from": "synthetic", "notes": [], **s}
    return info, params, [gyro], [accel]


def _describe(info: dict[str, Any]) -> str:
    """One-line description of the data for the plot titles."""
    source = str(info.get("model_from", ""))
    model = f"model: {info['grade']} ({'scenario' if source.startswith('scenario') else source})"
    length = f"{info['duration_s']:g} s at {info['rate_hz']:.6g} Hz"
    if info["kind"] == "bag":
        bag = Path(info["path"]).resolve()
        name = f"{bag.parent.name}/{bag.name}" if bag.name == "bag" else bag.name
        return f"bag {name}, {info['selection']['what']}, {length}; {model}"
    origin = f" ({Path(info['path']).name})" if info["path"] else ""
    return f"synthetic static {info['grade']} IMU{origin}, {length}, seed {info['seed']}"


def _ignored(args: argparse.Namespace, kind: str) -> list[str]:
    if kind == "bag":
        given = [o for o in ("rate", "duration") if getattr(args, o) is not None]
        return [f"note: --{'/--'.join(given)} ignored for a bag"] if given else []
    given = [o.replace("_", "-") for o in ("pose", "range", "segment", "settle", "rest_rate",
                                           "scenario", "results") if getattr(args, o)]
    return [f"note: --{'/--'.join(given)} ignored: for a bag only"] if given else []


def run(args: argparse.Namespace) -> tuple[list[Path], list[str]]:
    """Compute and write DIR/allan_gyro.png, DIR/allan_accel.png, DIR/allan.json (and the
    kalibr file); returns the paths and the noise table. Every input is checked before DIR
    is created or anything is printed."""
    kind = classify(args.source)
    info, params, gyro, accel = _load(args, kind)
    rate = info["rate_hz"]
    taus = tau_grid(rate, max(len(g) for g in gyro))
    notes = [n for n in [*info.pop("notes"), *_ignored(args, kind)] if n]
    doc: dict[str, Any] = {"source": info, "estimator": "overlapping ADEV (allantools.oadev, "
                           "NIST SP 1065 eq 11) pooled over the segments; model: IEEE Std "
                           "952-1997 Annex C"}
    for sensor, data in (("gyro", gyro), ("accel", accel)):
        doc[sensor] = sensor_block(sensor, data, rate, taus,
                                   None if params is None else getattr(params, sensor).noise)
    model_name = (f"{info['grade']} ({info['model_from']})" if params is not None
                  else f"none (grade {info['grade']}: no noise model)")
    fits = {sensor: doc[sensor]["fits"] for sensor in ("gyro", "accel")}
    table, warnings = noise_report(doc, params, rate, model_name)
    for note in [*notes, *warnings]:
        print(f"labtwin allan: {note}", file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot(sensor, doc[sensor], out / f"allan_{sensor}.png", _describe(info))
             for sensor in ("gyro", "accel")]
    if args.kalibr:
        paths.append(write_kalibr(Path(args.kalibr), doc, fits, rate))
        doc["kalibr"] = str(args.kalibr)
    paths.append(out / "allan.json")
    paths[-1].write_text(json.dumps(doc, indent=2))
    return paths, table


def main(args: argparse.Namespace) -> int:
    """Write the plots and the JSON, print the noise table and the paths; 2 with one line on
    stderr."""
    from labtwin.params import ParameterError

    try:
        paths, table = run(args)
    except (AllanError, ParameterError, ValueError, OSError) as exc:
        print(f"labtwin allan: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    for line in table:
        print(line)
    for path in paths:
        print(path)
    return 0
