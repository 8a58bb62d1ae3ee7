"""Influence of each table error on the six-rate / six-position calibration, through the pure
cores (issue 17, items 1 and 2): which mechanism makes the twin's gyro bias influence what it
is, whether a data-sheet-class table error brings it above 0.003 deg/h, and what the acentric
UUT's load (turntable_node.unbalance.Unbalance) does.

Each pose of the schedule is simulated at 400 Hz over its averaging window as the graph runs
it: commanded trajectory -> true joint motion (rate stability, tracking, the unbalance's
servo error and structural twist) -> resolver view (harmonics, seeded white noise) ->
true UUT motion (eq (3)/(4), true lab, axis errors, bearing tilts, the real lever arm) and
the calibration's reference motion (eq (3)/(4) of the resolver's joint states, ideal table,
centred UUT). An ideal IMU (measured = true) makes the least-squares estimate from the
trapezoid window means the influence itself (labtwin_cli.influence: estimate from estimated
motion minus estimate from true motion; the IMU's own errors change it at 1e-4 relative).
A rate window spans whole turns starting at a phase of the pose's start time; the noise and
tracking error are those of the absolute sample index and time (poses 100 s apart).

    .venv/bin/python bench/bias_influence.py [--quick] [--cases NAME ...]

prints per case the peak |influence| per block (gyro bias deg/h, scale factor ppm,
misalignment arcsec; accel bias ug) and each gyro bias component.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from machine import print_reference  # noqa: E402  (bench/, beside this one)

from labtwin.axis_errors import Gimbals
from labtwin.estimation import estimate_triad
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.schedule import AXES, Step, builtin
from labtwin.units import ARCSEC
from labtwin_cli.scenario_check import validate_scenario
from turntable_node import config
from turntable_node.imperfections import (
    AxisImperfections,
    Imperfections,
    RateStability,
    ResolverError,
    apply,
)
from turntable_node.unbalance import AxisCompliance, Unbalance

RATE_HZ = 400.0
LAB = Lab(math.radians(48.26675), 9.80745)
DEG_H = 180.0 / math.pi * 3600.0
UG = 1e6 / 9.80665
NAV_BIAS = 0.003  # deg/h, the study's ASSUMED navigation-grade reference line
POSE_SPACING_S = 100.0
SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


@dataclass(frozen=True)
class Case:
    """One table error set; `reference` = 'resolver' (the calibration node) or 'command'
    (a calibration that took the commanded motion as its reference)."""

    imperfections: Imperfections = Imperfections()
    gimbals: Gimbals | None = None
    unbalance: Unbalance | None = None
    lever_arm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reference: str = "resolver"


def _axes(**kw: object) -> Imperfections:
    """The same AxisImperfections on the three axes."""
    return Imperfections(*(AxisImperfections(**kw) for _ in range(3)))  # type: ignore[arg-type]


def scenario_case(name: str, reference: str = "resolver") -> Case:
    """The table of scenarios/<name>.yaml (validated as the runner does) as a Case."""
    p = validate_scenario(SCENARIOS / f"{name}.yaml").sections["turntable_node"]
    _, gimbals, imperfections = config.build(p)
    return Case(imperfections, gimbals, config.unbalance(p), tuple(p["uut.lever_arm_m"]),
                reference)


def _split(imp: Imperfections, part: str) -> Imperfections:
    """One mechanism of controller_resolver's per-axis errors."""
    def one(a: AxisImperfections) -> AxisImperfections:
        return {"resolver_harmonics": AxisImperfections(resolver=replace(a.resolver, noise=0.0)),
                "resolver_noise": AxisImperfections(resolver=ResolverError(
                    noise=a.resolver.noise, seed=a.resolver.seed)),
                "tracking": AxisImperfections(tracking=a.tracking),
                "rate_ripple": AxisImperfections(rate=replace(a.rate, mean_error=0.0)),
                "rate_mean": AxisImperfections(rate=RateStability(
                    mean_error=a.rate.mean_error))}[part]
    return Imperfections(*(one(a) for a in imp.axes))


def _without(unbalance: Unbalance, keep: str) -> Unbalance:
    """The unbalance with one mechanism: 'servo' (seen), 'structure' (unseen twist) or
    'bearing' (tilt)."""
    inf = math.inf
    axes = tuple(AxisCompliance(servo=a.servo if keep == "servo" else inf,
                                structural=a.structural if keep == "structure" else inf,
                                tilt=a.tilt if keep == "bearing" else inf,
                                bearing_offset=a.bearing_offset) for a in unbalance.axes)
    return replace(unbalance, axes=axes)


def cases() -> dict[str, Case]:
    out = {}
    cr = scenario_case("controller_resolver")
    out["controller_resolver"] = cr
    for part in ("resolver_harmonics", "resolver_noise", "tracking", "rate_ripple",
                 "rate_mean"):
        out[f"controller_resolver:{part}"] = replace(cr, imperfections=_split(
            cr.imperfections, part))
    for name in ("wobble", "non_orthogonality", "non_orthogonality_wobble"):
        out[name] = scenario_case(name)
    # data-sheet class (ASSUMED): resolver accuracy +/-2" (1st + 2nd harmonic), rate
    # stability 1e-6 over 360 deg (mean rate) and 1e-4 over 1 deg (ripple at order 32:
    # 0.64" of angle); what a resolver's white noise would have to be to reach 0.003 deg/h
    out["datasheet:resolver_2arcsec"] = Case(_axes(resolver=ResolverError(
        (1, 2), (2.0 * ARCSEC, 1.0 * ARCSEC), (0.3, 1.1))))
    out["datasheet:rate_1e-6_turn"] = Case(_axes(rate=RateStability(mean_error=1e-6)))
    out["datasheet:rate_1e-4_1deg"] = Case(_axes(rate=RateStability((32,), (1e-4,), (0.4,))))
    out["datasheet:rate_1e-6_command_ref"] = replace(out["datasheet:rate_1e-6_turn"],
                                                     reference="command")
    out["noise:resolver_1arcsec"] = Case(_axes(resolver=ResolverError(noise=1.0 * ARCSEC)))
    uut = scenario_case("uut_offset")  # the table part (lab_env_node's rocking: the graph)
    assert uut.unbalance is not None
    out["uut_offset:lever_arm_only"] = replace(uut, unbalance=None)
    for keep in ("servo", "structure", "bearing"):
        out[f"uut_offset:{keep}"] = replace(uut, unbalance=_without(uut.unbalance, keep))
    out["uut_offset:all"] = uut
    out["uut_offset:servo_command_ref"] = replace(out["uut_offset:servo"], reference="command")
    return out


def _commanded(step: Step, t0: float) -> Callable[[np.ndarray], JointMotion]:
    """The servo's commanded motion of a settled pose as a function of absolute time."""
    phase = (0.37 * t0) % (2 * math.pi)  # where the spinning axis happens to be at t0

    def at(t: np.ndarray) -> JointMotion:
        pos = np.zeros((len(t), 3))
        vel = np.zeros((len(t), 3))
        for axis, angle in step.positions.items():
            pos[:, AXES.index(axis)] = angle
        if step.spin_axis:
            i = AXES.index(step.spin_axis)
            pos[:, i] = phase + step.spin_rate * (t - t0)
            vel[:, i] = step.spin_rate
        return JointMotion(pos, vel, np.zeros_like(pos))
    return at


def pose_means(step: Step, case: Case, t0: float) -> tuple[np.ndarray, np.ndarray]:
    """(true, reference) trapezoid means over the pose's window: rate (rate poses) or
    specific force (static poses)."""
    first = round(t0 * RATE_HZ)
    n = step.window_samples(RATE_HZ)
    index = first + np.arange(n + 1)
    t = index / RATE_HZ
    trajectory = _commanded(step, t0)
    ideal = trajectory(t)
    load = None if case.unbalance is None else case.unbalance.response(t, trajectory, LAB)
    true, measured = apply(t, ideal, case.imperfections, first, load)
    tilts = None if load is None else load.tilts
    pick = 0 if step.kind == "rate" else 1
    truth = uut_motion(true, LAB, Mount(lever_arm_t1=np.array(case.lever_arm)),
                       gimbals=case.gimbals, tilts=tilts)[pick]
    ref_joints = ideal if case.reference == "command" else measured
    reference = uut_motion(ref_joints, LAB, Mount())[pick]
    w = np.ones(n + 1)
    w[[0, -1]] = 0.5
    return (truth * w[:, None]).sum(0) / w.sum(), (reference * w[:, None]).sum(0) / w.sum()


def influence(case: Case, steps: list[Step]) -> dict[str, dict[str, np.ndarray]]:
    means: dict[str, tuple[list, list]] = {"rate": ([], []), "static": ([], [])}
    for k, step in enumerate(steps):
        truth, ref = pose_means(step, case, POSE_SPACING_S * (k + 1))
        means[step.kind][0].append(truth)
        means[step.kind][1].append(ref)
    out = {}
    for sensor, kind in (("gyro", "rate"), ("accel", "static")):
        est = estimate_triad(*means[kind], sensor)
        out[sensor] = {"bias": est.bias, "scale_factor": est.scale_factor,
                       "misalignment": est.misalignment}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="1 turn, 1 s static windows "
                        "(as `labtwin study influence --quick`)")
    parser.add_argument("--cases", nargs="+", help="case names (default all)")
    args = parser.parse_args()
    print_reference()  # the machine, beside the figures (bench/machine.py)
    turns, window = (1, 1.0) if args.quick else (10, 10.0)
    steps = builtin("six_rate_six_position", math.radians(40.0), turns, window)
    table = cases()
    names = args.cases or list(table)
    print(f"six_rate_six_position, 40 deg/s, {turns} turn(s), {window:g} s static windows; "
          f"|influence| peaks, gyro bias per axis; * = above {NAV_BIAS} deg/h")
    print(f"{'case':34s}{'bias deg/h':>11s}{'SF ppm':>10s}{'mis arcsec':>11s}"
          f"{'acc bias ug':>12s}{'acc mis arcsec':>15s}   gyro bias x, y, z (deg/h)")
    start = time.perf_counter()
    for name in names:
        inf = influence(table[name], steps)
        g, a = inf["gyro"], inf["accel"]
        bias = np.abs(g["bias"]).max() * DEG_H
        flag = "*" if bias > NAV_BIAS else " "
        print(f"{name:34s}{bias:11.3g}{np.abs(g['scale_factor']).max() * 1e6:10.3g}"
              f"{np.abs(g['misalignment']).max() / ARCSEC:11.3g}"
              f"{np.abs(a['bias']).max() * UG:12.3g}"
              f"{np.abs(a['misalignment']).max() / ARCSEC:15.3g} {flag} "
              + ", ".join(f"{b * DEG_H:+.2e}" for b in g["bias"]))
    print(f"({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
