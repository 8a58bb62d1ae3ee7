"""The shortest calibration schedule that reaches target 1-sigma per estimated term (`labtwin
plan`, docs/planning.md): pure, no rclpy.

Model. Every pose mean y_p = truth + e_p, the noise e_p of one sensor axis with covariance
Sigma (labtwin_cli.plan_noise: exact for each Allan-variance term of IEEE Std 952-1997 Annex
C / IEEE Std 647 over the schedule's real windows; white noise alone gives the textbook
Sigma = N^2 / T I). The estimator is labtwin.estimation's least squares with the design
A = [1, x_p] of the base schedule's poses (x_p the nominal mean rate or specific force,
calibration_node.plan.nominal_mean), so the error of the four unknowns of each output axis
has the covariance
    C = G Sigma G^T,  G = (A^T A)^-1 A^T,       (= (A^T A)^-1 N^2 / T for white noise),
the same for the three axes: sigma(bias_i) = sqrt(C_00), sigma(scale_factor_i) =
sqrt(C_ii), sigma(misalignment_ij) = sqrt(C_jj) (i, j = 1..3). A term's sigma is its worst
component's; its "limiting noise term" is the noise term with the largest share of its
variance at the floor.

Correlated noise: bias instability and Markov noise stop the variance falling with the
window (their part of the bias is common to all poses: no window removes it), rate random
walk and rate ramp make it rise again. The floor of a term is its smallest sigma over
windows up to labtwin.schedule.MAX_WINDOW_S (at the fastest rate for the gyro); a target
below it is unreachable: planned at FLOOR_MARGIN x the floor, reported as such.

Time. Each step is commanded when the previous window ends; the table's motion is the servo
model of the twin (turntable_node.servo, the table's rate and acceleration limits), then the
settle hold (the step's or calibration_node settle_hold_s), then the window. Rate poses
average whole turns at a rate from RATE_CANDIDATES_DEG_S within the table's limit and
RANGE_MARGIN of the gyro's range (a faster rate shortens a turn and improves scale factor
and misalignment, but spins up and down longer): the fastest total wins. Static windows are
bisected and rounded up to three significant digits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from calibration_node.plan import nominal_mean
from imu_node.noise import NoiseParams
from labtwin.estimation import BLOCKS, design_matrix
from labtwin.gimbals import NAMES as AXES
from labtwin.lab_motion import Lab, Mount
from labtwin.schedule import MAX_RATE_DEG_S, MAX_TURNS, MAX_WINDOW_S, Step, builtin
from labtwin.units import DEG
from labtwin_cli.plan_noise import window_covariance
from turntable_node.config import servos_from_params
from turntable_node.servo import AxisServo

RATE_CANDIDATES_DEG_S = (1, 2, 5, 10, 15, 20, 30, 40, 50, 60, 80, 100, 120, 150, 200, 250,
                         300, 400, 500, 600, 800, 1000)
RANGE_MARGIN = 0.8  # a rate pose uses at most this share of the gyro's measurement range
FLOOR_MARGIN = 1.05  # an unreachable target is planned at this multiple of its floor
MIN_STATIC_S = 0.1  # shortest static window planned (40 samples at 400 Hz)
UNTARGETED = {"static": 1.0, "rate": 1}  # window of a pose whose sensor has no target
_GRID_POINTS = 80
KINDS = {"gyro": "rate", "accel": "static"}  # which poses estimate which sensor


class PlanError(ValueError):
    """An input the planner cannot plan (one line naming the value and the limit)."""


@dataclass(frozen=True)
class SensorModel:
    """The noise of both triads (SI) and the gyro's range (rad/s; inf when not known)."""

    gyro: NoiseParams
    accel: NoiseParams
    source: str
    gyro_range: float = math.inf


@dataclass(frozen=True)
class TermPlan:
    """One estimated term: target and planned sigma, its floor and what limits it (SI)."""

    term: str
    target: float | None
    sigma: float
    floor: float
    limiting: str

    @property
    def reachable(self) -> bool:
        return self.target is None or self.floor <= self.target


@dataclass(frozen=True)
class Plan:
    """The planned schedule and its figures (rate rad/s, times s)."""

    base: str
    steps: list[Step]
    rate: float
    turns: int
    static_window_s: float
    table_time_s: float
    window_time_s: float
    motion_time_s: float
    hold_time_s: float
    terms: list[TermPlan]


@dataclass(frozen=True)
class Timeline:
    """When every window starts and ends (s from the first command), and the time split."""

    starts: np.ndarray
    ends: np.ndarray
    motion_s: float
    hold_s: float

    @property
    def total_s(self) -> float:
        return float(self.ends[-1]) if len(self.ends) else 0.0


def timeline(steps: list[Step], table: Mapping, hold_s: float) -> Timeline:
    """Each step commanded at the end of the previous window, from rest at 0: the servos'
    motion (turntable_node.servo), then the hold, then the window."""
    servos: dict[str, AxisServo] = servos_from_params(table)
    t, motion, holds, starts, ends = 0.0, 0.0, 0.0, [], []
    for step in steps:
        for axis, position in step.positions.items():
            servos[axis].move(t, position)
        if step.spin_axis is not None:
            servos[step.spin_axis].spin(t, step.spin_rate)
        settled = max([t] + [s.settle_time for s in servos.values()])
        hold = step.settle.hold_s if step.settle.hold_s is not None else hold_s
        motion, holds = motion + settled - t, holds + hold
        starts.append(settled + hold)
        t = settled + hold + step.window_s
        ends.append(t)
    return Timeline(np.array(starts), np.array(ends), motion, holds)


def term_variances(noise: NoiseParams, reference: np.ndarray, starts: np.ndarray,
                   ends: np.ndarray) -> dict[str, tuple[float, dict[str, float]]]:
    """block -> (variance of its worst component, that variance per noise term) of the least
    squares over pose means `reference` (poses x 3) in windows [starts, ends]."""
    design = design_matrix(reference)
    gain = np.linalg.solve(design.T @ design, design.T)
    parts = {term: np.diag(gain @ cov @ gain.T) for term, cov in
             window_covariance(noise, starts, ends).items()}
    total = sum(parts.values()) if parts else np.zeros(design.shape[1])
    out = {}
    for block, index in (("bias", 0), ("scale_factor", None), ("misalignment", None)):
        worst = index if index is not None else 1 + int(np.argmax(total[1:4]))
        out[block] = (float(total[worst]), {t: float(v[worst]) for t, v in parts.items()})
    return out


class Planner:
    """Sizes one base schedule for one sensor model on one table (module docstring)."""

    def __init__(self, model: SensorModel, base: str, table: Mapping, lab: Lab, mount: Mount,
                 hold_s: float, targets: Mapping[str, float]) -> None:
        self.model, self.base, self.table, self.hold_s = model, base, table, hold_s
        self.lab, self.mount = lab, mount
        probe = builtin(base, 10 * DEG, 1, 1.0)
        self.spin_axes = sorted({s.spin_axis for s in probe if s.spin_axis})
        self.sensors = [s for s, kind in KINDS.items() if any(p.kind == kind for p in probe)]
        for term, value in targets.items():
            sensor, block = term.split(".", 1)
            if block not in BLOCKS:
                raise PlanError(f"--target {term}: not estimated by the planned schedules: "
                                f"expected one of {', '.join(estimated_terms())}")
            if sensor not in self.sensors:
                raise PlanError(f"--target {term}: schedule '{base}' has no "
                                f"{KINDS[sensor]} pose to estimate the {sensor}")
            if not value > 0 or not math.isfinite(value):
                raise PlanError(f"--target {term} = {value!r}: expected a finite sigma > 0")
        self.targets = dict(targets)
        self._references: dict[float, dict[str, np.ndarray]] = {}

    def rate_limit(self) -> tuple[float, str]:
        """The fastest rate a rate pose may use (rad/s) and what sets it."""
        limits = [(math.radians(MAX_RATE_DEG_S), "the calibration node's rate_deg_s bound")]
        for axis in self.spin_axes:
            limits.append((math.radians(self.table["max_rate_deg_s"][AXES.index(axis)]),
                           f"the table's {axis} max_rate_deg_s"))
        limits.append((RANGE_MARGIN * self.model.gyro_range,
                       f"{RANGE_MARGIN:g} x the gyro's measurement range"))
        return min(limits)

    def rates(self, fixed: float | None) -> list[float]:
        """The candidate rates (rad/s): `fixed` if given (checked), else the nice ones."""
        limit, why = self.rate_limit()
        if fixed is not None:
            if not 0 < fixed <= limit * (1 + 1e-12):
                raise PlanError(f"--rate {math.degrees(fixed):g} deg/s: "
                                + (f"above the limit {math.degrees(limit):g} deg/s ({why})"
                                   if fixed > 0 else "expected a rate > 0 deg/s"))
            return [fixed]
        rates = [r * DEG for r in RATE_CANDIDATES_DEG_S if r * DEG <= limit * (1 + 1e-12)]
        return rates or [limit]

    def steps(self, rate: float, turns: int, window: float) -> list[Step]:
        return builtin(self.base, rate, turns, window)

    def _reference(self, rate: float, steps: list[Step]) -> dict[str, np.ndarray]:
        """Nominal mean rate (rate poses) and specific force (static poses), cached per rate."""
        if rate not in self._references:
            means = [nominal_mean(s, self.lab, self.mount) for s in steps]
            self._references[rate] = {
                "gyro": np.array([m[0] for s, m in zip(steps, means) if s.kind == "rate"]),
                "accel": np.array([m[1] for s, m in zip(steps, means) if s.kind == "static"])}
        return self._references[rate]

    def evaluate(self, rate: float, turns: int, window: float
                 ) -> tuple[dict[str, tuple[float, dict[str, float]]], Timeline]:
        """term -> (variance, per noise term) for every estimated term, and the timeline."""
        steps = self.steps(rate, turns, window)
        times = timeline(steps, self.table, self.hold_s)
        reference = self._reference(rate, steps)
        out = {}
        for sensor in self.sensors:
            chosen = np.array([s.kind == KINDS[sensor] for s in steps])
            for block, value in term_variances(getattr(self.model, sensor), reference[sensor],
                                               times.starts[chosen], times.ends[chosen]).items():
                out[f"{sensor}.{block}"] = value
        return out, times

    def worst_ratio(self, rate: float, turns: int, window: float, sensor: str,
                    targets: Mapping[str, float]) -> float:
        """max sigma / target over the sensor's targets (0 without one)."""
        variances, _ = self.evaluate(rate, turns, window)
        return max([math.sqrt(variances[t][0]) / v for t, v in targets.items()
                    if t.startswith(sensor + ".")], default=0.0)


def estimated_terms() -> list[str]:
    """The terms a plan sizes: bias, scale factor and misalignment of both triads."""
    return [f"{sensor}.{block}" for sensor in KINDS for block in BLOCKS]


def _turns_grid(rate: float) -> np.ndarray:
    most = min(MAX_TURNS, int(MAX_WINDOW_S * rate / (2 * math.pi)))
    return np.unique(np.round(np.geomspace(1, max(most, 1), _GRID_POINTS)).astype(int))


def _window_grid() -> np.ndarray:
    return np.geomspace(MIN_STATIC_S, MAX_WINDOW_S, _GRID_POINTS)


def _floors(planner: Planner, sensor: str, sizes: np.ndarray, evaluate
            ) -> dict[str, tuple[float, str]]:
    """term -> (floor sigma, limiting noise term) over the window sizes of one sensor."""
    best: dict[str, tuple[float, str]] = {}
    for size in sizes:
        variances, _ = evaluate(size)
        for term, (variance, parts) in variances.items():
            if term.startswith(sensor + ".") and (term not in best
                                                  or variance < best[term][0] ** 2):
                best[term] = (math.sqrt(variance), max(parts, key=parts.get, default="none"))
    return best


def _first_meeting(sizes: np.ndarray, ratio, integer: bool) -> tuple[float, bool]:
    """The smallest size with ratio(size) <= 1 (grid, then bisection below it), and whether
    any met; else the size of the smallest ratio."""
    ratios = []
    for size in sizes:
        ratios.append(ratio(size))
        if ratios[-1] <= 1.0:
            break
    else:
        return sizes[int(np.argmin(ratios))], False
    i = len(ratios) - 1
    low, high = (sizes[i - 1] if i else (1 if integer else MIN_STATIC_S) * 0.999), sizes[i]
    for _ in range(40):
        if (high - low <= 1) if integer else (high / low < 1.0 + 1e-3):
            break
        mid = (low + high) // 2 if integer else math.sqrt(low * high)
        low, high = (low, mid) if ratio(mid) <= 1.0 else (mid, high)
    return high, True


def _round_up(value: float, digits: int = 3) -> float:
    scale = 10.0 ** (math.floor(math.log10(value)) - digits + 1)
    return math.ceil(value / scale - 1e-9) * scale


def _effective(targets: Mapping[str, float], floors: Mapping[str, tuple[float, str]]
               ) -> dict[str, float]:
    return {t: max(v, FLOOR_MARGIN * floors[t][0]) for t, v in targets.items() if t in floors}


def _plan_gyro(planner: Planner, rates: list[float], window: float
               ) -> tuple[float, int, dict[str, tuple[float, str]]]:
    """(rate, turns, floors) of the fastest rate poses meeting the gyro targets."""
    top = max(rates)
    floors = _floors(planner, "gyro", _turns_grid(top),
                     lambda n: planner.evaluate(top, int(n), window))
    targets = _effective(planner.targets, floors)
    if not any(t.startswith("gyro.") for t in targets):
        return top, UNTARGETED["rate"], floors
    best = None
    for rate in rates:
        turns, met = _first_meeting(
            _turns_grid(rate), lambda n, r=rate: planner.worst_ratio(r, int(n), window, "gyro",
                                                                     targets), True)
        if met:
            total = planner.evaluate(rate, int(turns), window)[1].total_s
            if best is None or total < best[0]:
                best = (total, rate, int(turns))
    if best is None:  # several floors at different windows: the best compromise at top
        turns, _ = _first_meeting(_turns_grid(top), lambda n: planner.worst_ratio(
            top, int(n), window, "gyro", targets), True)
        return top, int(turns), floors
    return best[1], best[2], floors


def _plan_accel(planner: Planner, rate: float, turns: int
                ) -> tuple[float, dict[str, tuple[float, str]]]:
    """(static window, floors) of the shortest static poses meeting the accel targets."""
    floors = _floors(planner, "accel", _window_grid(),
                     lambda w: planner.evaluate(rate, turns, float(w)))
    targets = _effective(planner.targets, floors)
    if not any(t.startswith("accel.") for t in targets):
        return UNTARGETED["static"], floors
    window, _ = _first_meeting(_window_grid(), lambda w: planner.worst_ratio(
        rate, turns, float(w), "accel", targets), False)
    return _round_up(float(window)), floors


def plan(planner: Planner, rate: float | None = None) -> Plan:
    """The shortest schedule of planner.base meeting planner.targets (module docstring)."""
    rates = planner.rates(rate) if "gyro" in planner.sensors else [10 * DEG]
    floors: dict[str, tuple[float, str]] = {}
    chosen_rate, turns = rates[-1], UNTARGETED["rate"]
    if "gyro" in planner.sensors:
        chosen_rate, turns, floors = _plan_gyro(planner, rates, UNTARGETED["static"])
    window = UNTARGETED["static"]
    if "accel" in planner.sensors:
        window, accel_floors = _plan_accel(planner, chosen_rate, turns)
        floors.update(accel_floors)
    variances, times = planner.evaluate(chosen_rate, turns, window)
    terms = [TermPlan(term, planner.targets.get(term), math.sqrt(variances[term][0]),
                      *floors[term]) for term in estimated_terms() if term in variances]
    steps = planner.steps(chosen_rate, turns, window)
    return Plan(planner.base, steps, chosen_rate, turns, window, times.total_s,
                float(sum(s.window_s for s in steps)), times.motion_s, times.hold_s, terms)
