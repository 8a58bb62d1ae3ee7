"""`labtwin allan`: overlapping Allan deviation of static IMU data (paper Figure 10 analogue).

The data are either a recorded bag's /imu/data (sensor_msgs/Imu, gyro and accel, 3 axes) or
static data synthesised with the pure IEEE 647 model (imu_node.ieee647.ImuModel) of a grade
preset (imu_node.grades) at rest in the Table 1 lab (Earth rate and gravity, labtwin.earth).
The estimator is the overlapping ADEV of imu_node.allan (allantools.oadev, NIST SP 1065
eq 11) on a grid of ten taus per decade up to a quarter of the record (Stable32's stop ratio
for oadev); the model curves are the closed-form ADEV of each noise term (IEEE Std 952-1997
Annex C, imu_node.noise.expected_adev). Output: DIR/allan_gyro.png, DIR/allan_accel.png and
DIR/allan.json (taus, measured ADEV per axis and model curves, in the units named there).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

NAME = "allan"
HELP = "Allan deviation of a bag's /imu/data or of synthetic static data (Figure 10 analogue)"
DEFAULT_GRADE = "tactical"
DEFAULT_RATE_HZ = 400.0
DEFAULT_DURATION_S = 7200.0
MIN_SAMPLES = 16
MAX_SAMPLES = 10_000_000  # ~240 MB per (N, 3) float64 stream
CHUNK = 1 << 18  # samples per ImuModel.apply call (the model streams its noise state)
PARSE_BLOCK = 1 << 16  # /imu/data messages parsed at a time
IMU_TOPIC, IMU_TYPE = "/imu/data", "sensor_msgs/msg/Imu"
STOP_RATIO = 4  # largest tau = record / 4 (Stable32, oadev)
TAUS_PER_DECADE = 10
DEG_PER_H = 180.0 / math.pi * 3600.0  # (deg/h) per (rad/s)
UG = 1e-6 * 9.80665  # m/s^2 per micro-g (standard gravity, as imu_node.noise.G0)
STATIC_LIMIT = 0.1 * math.pi / 180.0  # rad/s: 1 s means varying more than this = moving
TERM_LABELS = {
    "gyro": {"random_walk": "angle random walk N", "rate_random_walk": "rate random walk K"},
    "accel": {"random_walk": "velocity random walk N",
              "rate_random_walk": "acceleration random walk K"},
    "common": {"quantisation": "quantisation Q", "bias_instability": "bias instability B",
               "rate_ramp": "rate ramp R", "markov": "Gauss-Markov"},
}


class AllanError(ValueError):
    """An input the command refuses (reported as one line on stderr, exit code 2)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO|BAG (optional), --out DIR, --duration, --rate, --grade."""
    parser.add_argument("source", nargs="?", metavar="SCENARIO|BAG",
                        help="a rosbag2 directory (with metadata.yaml) or a scenario .yaml "
                             "(its imu_node grade / sample_rate_hz); default: synthetic")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--duration", type=float, metavar="S",
                        help=f"synthetic record length (s, default {DEFAULT_DURATION_S:g})")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help=f"synthetic sample rate (Hz, default {DEFAULT_RATE_HZ:g})")
    parser.add_argument("--grade", metavar="NAME",
                        help=f"IEEE 647 grade preset (default {DEFAULT_GRADE}); for a bag "
                             "it gives the model curves")


def classify(path: str | None) -> str:
    """'synthetic' (no path), 'scenario' (a .yaml/.yml path that is no directory), else 'bag'
    (labtwin.bag.BagSource then names whatever is wrong with the path)."""
    if path is None:
        return "synthetic"
    p = Path(path)
    if p.suffix in (".yaml", ".yml") and not p.is_dir():
        return "scenario"
    return "bag"


def settings(args: argparse.Namespace, kind: str) -> dict[str, Any]:
    """grade, rate_hz, duration_s, seed: command line > scenario imu_node block > defaults."""
    block: dict[str, Any] = {}
    if kind == "scenario":
        from labtwin.params import load_scenario

        scenario = load_scenario(args.source)
        block = scenario.get("imu_node", scenario["/**"])
    chosen = {
        "grade": args.grade or block.get("grade", DEFAULT_GRADE),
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


def read_bag(path: str) -> tuple[float, np.ndarray, np.ndarray, str | None]:
    """(rate Hz from the median stamp step, gyro rad/s, accel m/s^2, a note on a truncated
    recording or None) of a bag's /imu/data; a bag killed before its index is streamed
    (labtwin.bag.BagSource). AllanError/BagError, one line, for anything not such a bag."""
    from labtwin.bag import BagError, BagSource

    try:
        source = BagSource(path)
    except BagError as exc:
        p = Path(path)
        looks_like_bag = p.is_dir() and ((p / "metadata.yaml").is_file() or any(p.glob("*.mcap")))
        raise AllanError(str(exc) if looks_like_bag
                         else f"{exc} (or give a scenario .yaml file)") from None
    try:
        types = source.topic_types()  # None: truncated, the topics are known once read
        if types is not None and types.get(IMU_TOPIC) != IMU_TYPE:
            raise AllanError(_not_imu_bag(path, types))
        try:
            stamps, gyro, accel = _parse_imu_stream(source.messages([IMU_TOPIC]))
        except (AllanError, BagError):
            raise
        except Exception as exc:  # rosbags/mcap errors of a damaged file
            raise AllanError(f"bag {path} cannot be read: {type(exc).__name__}: {exc}") from exc
    finally:
        source.close()
    if len(stamps) < MIN_SAMPLES:
        what = "no" if len(stamps) == 0 else f"only {len(stamps)}"
        raise AllanError(f"bag {path} has {what} {IMU_TOPIC} messages: need at least "
                         f"{MIN_SAMPLES} {IMU_TYPE} samples of a static IMU")
    step = float(np.median(np.diff(stamps)))
    if not step > 0:
        raise AllanError(f"bag {path}: {IMU_TOPIC} stamps do not increase")
    note = None
    if not source.complete:
        note = (f"note: bag {path} was not closed ({source.problem}); read "
                f"{source.recovered} messages from its .mcap"
                + (f", {source.truncation}" if source.truncation else ""))
    return 1e9 / step, gyro, accel, note


def _not_imu_bag(path: str, types: dict[str, str]) -> str:
    """The line for a bag without /imu/data of type sensor_msgs/msg/Imu."""
    if IMU_TOPIC in types:
        return f"bag {path}: {IMU_TOPIC} is {types[IMU_TOPIC]}: expected {IMU_TYPE}"
    names = sorted(types)
    listed = ", ".join(names[:8]) + (f" and {len(names) - 8} more" if len(names) > 8 else "")
    return (f"bag {path} has no {IMU_TOPIC} topic: expected a recording with {IMU_TOPIC} "
            f"({IMU_TYPE}); its topics: {listed or 'none'}")


def _parse_imu_stream(messages: Iterable[tuple[str, int, bytes]]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """labtwin.cdr.parse_imu in blocks of PARSE_BLOCK messages: a 2 h recording (2.9 M
    messages) never sits in memory as Python bytes objects."""
    from labtwin.cdr import parse_imu

    parts, block = [], []
    for _, _, raw in messages:
        block.append(raw)
        if len(block) == PARSE_BLOCK:
            parts.append(parse_imu(block))
            block = []
    if block or not parts:
        parts.append(parse_imu(block))
    return tuple(np.concatenate(column) for column in zip(*parts))  # type: ignore[return-value]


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


def sensor_block(sensor: str, data: np.ndarray, rate_hz: float, taus: np.ndarray,
                 noise: Any) -> dict[str, Any]:
    """Measured ADEV per axis and the model's expected ADEV per term (+ RSS total), in the
    display unit of the sensor (deg/h for the gyro, accel_unit for the accelerometer)."""
    from imu_node.allan import AXIS_LABELS, overlapping_adev
    from imu_node.noise import expected_adev

    used, adev = overlapping_adev(data, rate_hz, taus)
    unit, scale = ("deg/h", 1.0 / DEG_PER_H) if sensor == "gyro" else accel_unit(adev)
    terms = expected_adev(noise, used)
    expected = {t: (c / scale).tolist() for t, c in terms.items()}
    if terms:
        expected["total"] = (np.sqrt(sum(c**2 for c in terms.values())) / scale).tolist()
    return {"unit": unit, "taus_s": used.tolist(),
            "adev": {a: (adev[:, i] / scale).tolist() for i, a in enumerate(AXIS_LABELS)},
            "expected": expected}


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


def _load(args: argparse.Namespace, kind: str) -> tuple[dict[str, Any], Any, np.ndarray,
                                                       np.ndarray]:
    """(description, model params, gyro, accel) of the chosen source."""
    from imu_node.grades import preset

    if kind == "bag":
        grade = args.grade or DEFAULT_GRADE
        params = preset(grade)
        rate, gyro, accel, note = read_bag(args.source)
        info = {"kind": "bag", "path": str(args.source), "grade": grade, "rate_hz": rate,
                "samples": len(gyro), "duration_s": len(gyro) / rate, "note": note}
        return info, params, gyro, accel
    s = settings(args, kind)
    params = preset(s["grade"])
    gyro, accel = synthesise(params, s["rate_hz"], s["samples"], s["seed"])
    info = {"kind": kind, "path": args.source, **s}
    return info, params, gyro, accel


def _describe(info: dict[str, Any]) -> str:
    """One-line description of the data for the plot titles."""
    model = f"model: {info['grade']} preset"
    length = f"{info['duration_s']:g} s at {info['rate_hz']:.6g} Hz"
    if info["kind"] == "bag":
        return f"bag {Path(info['path']).name}, {length}; {model}"
    origin = f" ({Path(info['path']).name})" if info["path"] else ""
    return f"synthetic static {info['grade']} IMU{origin}, {length}, seed {info['seed']}"


def run(args: argparse.Namespace) -> list[Path]:
    """Compute and write DIR/allan_gyro.png, DIR/allan_accel.png, DIR/allan.json. Every input
    is checked before DIR is created or anything is printed."""
    kind = classify(args.source)
    info, params, gyro, accel = _load(args, kind)
    taus = tau_grid(info["rate_hz"], len(gyro))
    notes = [info.pop("note", None)]  # a truncated bag
    if kind == "bag":
        if args.rate is not None or args.duration is not None:
            notes.append("note: --rate/--duration are ignored for a bag")
        notes.append(_static_warning(gyro, info["rate_hz"]))
    for note in filter(None, notes):
        print(f"labtwin allan: {note}", file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"source": info, "estimator": "overlapping ADEV (allantools.oadev, "
                           "NIST SP 1065 eq 11); model: IEEE Std 952-1997 Annex C"}
    paths = []
    for sensor, data in (("gyro", gyro), ("accel", accel)):
        doc[sensor] = sensor_block(sensor, data, info["rate_hz"], taus,
                                   getattr(params, sensor).noise)
        paths.append(plot(sensor, doc[sensor], out / f"allan_{sensor}.png", _describe(info)))
    paths.append(out / "allan.json")
    paths[-1].write_text(json.dumps(doc, indent=2))
    return paths


def main(args: argparse.Namespace) -> int:
    """Write the plots and the JSON and print their paths; 2 with one line on stderr."""
    from labtwin.params import ParameterError

    try:
        paths = run(args)
    except (AllanError, ParameterError, ValueError, OSError) as exc:
        print(f"labtwin allan: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0
