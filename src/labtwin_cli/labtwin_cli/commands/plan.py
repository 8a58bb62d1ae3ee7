"""`labtwin plan (--grade G | --scenario FILE | --allan FILE) [--target TERM=VALUE ...]
[--spec FILE] [--base SCHEDULE] [--rate DEG_S] [--out FILE.yaml]`: the shortest schedule
that reaches target 1-sigma per term (labtwin_cli.planning; docs/planning.md), printed as
a table (term, target, planned sigma, floor, limiting noise term) with the total table time,
and written as a schedule file calibration_node runs as it is (`schedule_file:`).

Targets: each --target TERM=VALUE ('gyro.bias=0.005deg/h', units of labtwin_cli.spec); with
no --target, or with --spec, the defaults come from the spec (a term's `uncertainty` U gives
sigma = U / 2; a bare limit L gives sigma = L / (2 x TEST_UNCERTAINTY_RATIO), the 4:1 test
uncertainty ratio) or, without --spec, from the grade's data sheet (spec.grade_spec), and
--target overrides them term by term. Exit 0, or 2 with one line for bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

NAME = "plan"
HELP = "the shortest schedule reaching target 1-sigma per term (and the noise floor)"
DEFAULT_BASE = "six_rate_six_position"
TEST_UNCERTAINTY_RATIO = 4.0  # a bare spec limit L: plan U = k sigma <= L / 4


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """--grade | --scenario | --allan, --target (repeatable), --spec, --base, --rate, --out."""
    from labtwin.schedule import BUILTIN_SCHEDULES

    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--grade", help="sensor model: an imu_node grade preset")
    source.add_argument("--scenario", metavar="FILE", help="sensor model, table limits, lab "
                        "and settle hold of a scenario (imu_node grade + model.*)")
    source.add_argument("--allan", metavar="FILE", help="sensor model: allan.json of "
                        "`labtwin allan` (white noise, random walk, its flicker floor)")
    parser.add_argument("--target", action="append", default=[], metavar="TERM=VALUE",
                        help="target 1-sigma of a term, e.g. gyro.bias=0.005deg/h "
                             "(repeatable)")
    parser.add_argument("--spec", metavar="SPEC", help="spec YAML file: default targets "
                        "(docs/planning.md)")
    parser.add_argument("--base", default=DEFAULT_BASE, choices=BUILTIN_SCHEDULES,
                        help=f"built-in pose set to size (default {DEFAULT_BASE})")
    parser.add_argument("--rate", type=float, metavar="DEG_S",
                        help="rate of the rate poses (deg/s; default: the fastest plan)")
    parser.add_argument("--out", metavar="FILE.yaml", help="write the schedule file here")


def _model_from_preset(params: Any, source: str) -> Any:
    from labtwin_cli.planning import SensorModel

    gyro_range = params.gyro.measurement_range
    return SensorModel(params.gyro.noise, params.accel.noise, source,
                       math.inf if gyro_range is None else float(gyro_range))


def _scenario_blocks(path: str) -> tuple[Any, dict, dict | None]:
    """(model params, turntable parameters, calibration parameters) of a scenario."""
    from calibration_node.offline import calibration_params
    from imu_node.schema import OPEN_PREFIXES, model_params
    from imu_node.schema import SCHEMA as IMU_SCHEMA
    from labtwin.params import ParameterError, load_scenario, validate
    from turntable_node.schema import SCHEMA as TABLE_SCHEMA

    blocks = load_scenario(path)
    if "imu_node" not in blocks:
        raise ParameterError(f"scenario {path} has no imu_node: no sensor model to plan for")
    values = validate("imu_node", IMU_SCHEMA, blocks["imu_node"], OPEN_PREFIXES)
    params = model_params(values)
    if params is None:
        raise ParameterError(f"scenario {path}: imu_node grade ideal has no noise: expected "
                             "a grade preset")
    table = validate("turntable_node", TABLE_SCHEMA, blocks.get("turntable_node", {}))
    return params, table, calibration_params(path)


def allan_model(path: str) -> Any:
    """The noise model of an allan.json: per sensor the worst axis's white density N and
    random walk K (an unresolved one is an upper bound: kept, conservative), and a bias
    instability B of what the measured ADEV minimum leaves above those two lines there,
    0.664 B = sqrt(adev^2 - N^2/tau - K^2 tau/3), assumed flat a decade either side of it."""
    from imu_node.noise import BIAS_INSTABILITY_FLOOR, NoiseParams
    from labtwin.params import ParameterError
    from labtwin.units import DEG_H, UG
    from labtwin_cli.planning import SensorModel

    try:
        doc = json.loads(Path(path).read_text())
        noise = {}
        for sensor in ("gyro", "accel"):
            block = doc[sensor]
            n = max(block["noise"]["noise_density"][a]["value"] for a in "xyz")
            k = max(block["noise"]["random_walk"][a]["value"] for a in "xyz")
            scale = {"deg/h": DEG_H, "ug": UG, "m/s^2": 1.0}[block["unit"]]
            taus = [float(t) for t in block["taus_s"]]
            excess = []
            for axis in "xyz":
                adev = [scale * v for v in block["adev"][axis]]
                i = min(range(len(adev)), key=adev.__getitem__)
                excess.append((max(0.0, adev[i]**2 - n**2 / taus[i] - k**2 * taus[i] / 3.0),
                               taus[i]))
            floor, tau = max(excess)
            noise[sensor] = NoiseParams(random_walk=n, rate_random_walk=k,
                                        bias_instability=math.sqrt(floor)
                                        / BIAS_INSTABILITY_FLOOR,
                                        bias_instability_taus=(tau / 10.0, tau * 10.0))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ParameterError(f"--allan {path}: not an allan.json of `labtwin allan` "
                             f"({type(exc).__name__}: {exc})") from None
    return SensorModel(noise["gyro"], noise["accel"], f"Allan fit {path}")


def load_inputs(args: argparse.Namespace) -> tuple[Any, Any, dict, dict]:
    """(sensor model, model params or None, turntable parameters, calibration parameters)."""
    from calibration_node.offline import calibration_params
    from imu_node.grades import preset
    from labtwin.params import ParameterError, validate
    from turntable_node.schema import SCHEMA as TABLE_SCHEMA

    if args.scenario:
        params, table, calibration = _scenario_blocks(args.scenario)
        return (_model_from_preset(params, f"scenario {args.scenario}"), params, table,
                calibration)
    table, calibration = validate("turntable_node", TABLE_SCHEMA, {}), calibration_params()
    if args.allan:
        return allan_model(args.allan), None, table, calibration
    try:
        params = preset(args.grade)
    except ValueError as exc:
        raise ParameterError(f"--grade: {exc}") from None
    return _model_from_preset(params, f"grade {args.grade}"), params, table, calibration


def default_targets(args: argparse.Namespace, params: Any) -> dict[str, float]:
    """Targets from --spec, else (no --target) the grade's data sheet; SI sigma."""
    from labtwin.params import ParameterError
    from labtwin_cli import spec
    from labtwin_cli.certificate import DISPLAY, K
    from labtwin_cli.planning import estimated_terms

    if args.spec:
        limits = spec.load_spec(args.spec)
    elif args.target:
        return {}
    elif params is None:
        raise ParameterError("an Allan fit names no grade: give --target TERM=VALUE or "
                             "--spec FILE")
    else:
        limits = spec.grade_spec(params, DISPLAY)
    return {term: (limit.uncertainty / K if limit.uncertainty is not None
                   else limit.limit / (K * TEST_UNCERTAINTY_RATIO))
            for term, limit in limits.items() if term in estimated_terms() and limit.limit > 0}


def parse_targets(texts: list[str]) -> dict[str, float]:
    """TERM=VALUE pairs (spec.quantity units) to SI; ParameterError naming the bad one."""
    from labtwin.params import ParameterError
    from labtwin_cli import spec
    from labtwin_cli.planning import estimated_terms

    out = {}
    for text in texts:
        term, sep, value = text.partition("=")
        term = term.strip()
        if not sep or term not in estimated_terms():
            raise ParameterError(f"--target {text!r}: unknown term {term!r}: expected "
                                 f"TERM=VALUE with TERM one of {', '.join(estimated_terms())}")
        number = spec.quantity(term, value)
        if number <= 0:
            raise ParameterError(f"--target {text!r}: {value.strip()} is not a target: "
                                 "expected a 1-sigma > 0")
        out[term] = number
    return out


def schedule_document(plan: Any, description: str) -> dict:
    """The plan as a schedule file (labtwin.schedule.parse_schedule's format)."""
    def deg(value: float) -> float:
        return round(math.degrees(value), 9) + 0.0

    steps = []
    for step in plan.steps:
        entry: dict[str, Any] = {"label": step.label,
                                 "move": {a: deg(v) for a, v in step.positions.items()}}
        if step.spin_axis is not None:
            entry["spin"] = {step.spin_axis: deg(step.spin_rate)}
            entry["average"] = {"turns": step.turns}
        else:
            entry["average"] = {"seconds": step.window_s}
        steps.append(entry)
    return {"description": description, "steps": steps}


def table_lines(plan: Any) -> list[str]:
    """The plan's table in display units, then the schedule and its table time."""
    from labtwin_cli.certificate import DISPLAY

    lines = [f"{'term':20} {'target':>10} {'planned':>10} {'floor':>10} unit    limiting "
             "noise term"]
    for term in plan.terms:
        factor, unit = DISPLAY[term.term]
        target = "-" if term.target is None else f"{term.target * factor:.3g}"
        note = "" if term.reachable else "   BELOW THE FLOOR: best reachable planned"
        lines.append(f"{term.term:20} {target:>10} {term.sigma * factor:10.3g} "
                     f"{term.floor * factor:10.3g} {unit:7} {term.limiting}{note}")
    rate = (f"rate poses {math.degrees(plan.rate):g} deg/s x {plan.turns} turn(s), "
            if any(s.spin_axis for s in plan.steps) else "")
    static = (f"static windows {plan.static_window_s:g} s, "
              if any(not s.spin_axis for s in plan.steps) else "")
    lines.append(f"schedule {plan.base} ({len(plan.steps)} poses): {rate}{static}table time "
                 f"{plan.table_time_s:.1f} s (windows {plan.window_time_s:.1f} s, motion "
                 f"{plan.motion_time_s:.1f} s, settle {plan.hold_time_s:.1f} s)")
    return lines


def run(args: argparse.Namespace) -> tuple[Any, list[str]]:
    """The plan and its table; writes --out. ParameterError / PlanError for bad input."""
    from calibration_node.plan import check_schedule, lab_and_mount
    from labtwin.params import dump_yaml
    from labtwin.schedule import parse_schedule
    from labtwin_cli.planning import Planner, plan

    model, params, table, calibration = load_inputs(args)
    targets = {**default_targets(args, params), **parse_targets(args.target)}
    lab, mount = lab_and_mount(calibration)
    planner = Planner(model, args.base, table, lab, mount, calibration["settle_hold_s"],
                      targets)
    result = plan(planner, None if args.rate is None else math.radians(args.rate))
    lines = table_lines(result)
    if args.out:
        doc = schedule_document(result, f"labtwin plan: {args.base} sized for {model.source}"
                                f"; table time {result.table_time_s:.1f} s")
        steps = parse_schedule(doc, f"planned schedule {args.out}")  # what the node reads
        check_schedule(steps, calibration, f"planned schedule {args.out}")
        dump_yaml(doc, args.out)
        lines.append(f"schedule file: {args.out} (calibration_node schedule_file)")
    return result, lines


def main(args: argparse.Namespace) -> int:
    from labtwin.params import ParameterError
    from labtwin_cli.certificate import DISPLAY
    from labtwin_cli.planning import PlanError

    try:
        result, lines = run(args)
    except (ParameterError, PlanError, OSError) as exc:
        print(f"labtwin plan: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    for line in lines:
        print(line)
    for term in result.terms:
        if not term.reachable:
            factor, unit = DISPLAY[term.term]
            print(f"labtwin plan: {term.term}: target {term.target * factor:.3g} {unit} is "
                  f"below the noise floor {term.floor * factor:.3g} {unit} (limited by "
                  f"{term.limiting}): planned at the best reachable sigma "
                  f"{term.sigma * factor:.3g} {unit}", file=sys.stderr)
    return 0
