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

This module is the command line and the orchestration; the parts: synthetic.py (synthetic
static data), bag_input.py (a bag's model and what of it is analysed; the recording itself
is read by labtwin.imu_recording, its static segments found by imu_node.allan_segments),
deviation.py (taus and the per-sensor ADEV), plots.py, noise_table.py (the coefficients'
report), kalibr.py.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

NAME = "allan"
HELP = "Allan deviation of a bag's /imu/data or of synthetic static data (Figure 10 analogue)"
DEFAULT_GRADE = "tactical"
DEFAULT_RATE_HZ = 400.0
DEFAULT_DURATION_S = 7200.0
DEFAULT_SETTLE_S = 2.0  # s cut after the table comes to rest (foundation, servo ringing)
DEFAULT_REST_RATE_DEG_S = 1e-3  # calibration_node settle_rate_tol_deg_s default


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


def _load(args: argparse.Namespace, kind: str) -> tuple[dict[str, Any], Any, list[np.ndarray],
                                                       list[np.ndarray]]:
    """(description, model params or None, gyro segments, accel segments) of the source."""
    if kind == "bag":
        from labtwin_cli.commands.allan.bag_input import load_bag

        return load_bag(args)
    from labtwin_cli.commands.allan.synthetic import load_synthetic

    return load_synthetic(args, kind)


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
    from labtwin.estimation import SENSORS
    from labtwin_cli.commands.allan.deviation import sensor_block, tau_grid
    from labtwin_cli.commands.allan.noise_table import noise_report

    kind = classify(args.source)
    info, params, gyro, accel = _load(args, kind)
    rate = info["rate_hz"]
    taus = tau_grid(rate, max(len(g) for g in gyro))
    notes = [n for n in [*info.pop("notes"), *_ignored(args, kind)] if n]
    doc: dict[str, Any] = {"source": info, "estimator": "overlapping ADEV (allantools.oadev, "
                           "NIST SP 1065 eq 11) pooled over the segments; model: IEEE Std "
                           "952-1997 Annex C"}
    for sensor, data in zip(SENSORS, (gyro, accel)):
        doc[sensor] = sensor_block(sensor, data, rate, taus,
                                   None if params is None else getattr(params, sensor).noise)
    model_name = (f"{info['grade']} ({info['model_from']})" if params is not None
                  else f"none (grade {info['grade']}: no noise model)")
    fits = {sensor: doc[sensor]["fits"] for sensor in SENSORS}
    table, warnings = noise_report(doc, params, rate, model_name)
    for note in [*notes, *warnings]:
        print(f"labtwin allan: {note}", file=sys.stderr)
    return _write(args, doc, fits, _describe(info), rate), table


def _write(args: argparse.Namespace, doc: dict[str, Any], fits: dict, description: str,
           rate_hz: float) -> list[Path]:
    """DIR/allan_gyro.png, DIR/allan_accel.png, the kalibr file if asked, DIR/allan.json."""
    from labtwin.estimation import SENSORS
    from labtwin_cli.commands.allan.kalibr import write_kalibr
    from labtwin_cli.commands.allan.plots import plot

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot(sensor, doc[sensor], out / f"allan_{sensor}.png", description)
             for sensor in SENSORS]
    if args.kalibr:
        paths.append(write_kalibr(Path(args.kalibr), description, fits, rate_hz))
        doc["kalibr"] = str(args.kalibr)
    paths.append(out / "allan.json")
    paths[-1].write_text(json.dumps(doc, indent=2))
    return paths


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
