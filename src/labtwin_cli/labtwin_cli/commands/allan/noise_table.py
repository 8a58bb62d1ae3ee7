"""The noise report of `labtwin allan`: every fitted coefficient (kalibr's N and K) per axis
beside the model's and their ratio, for stdout and allan.json, with a warning for each that
lies outside the Allan estimate's 3-sigma band (imu_node.allan.consistency)."""

from __future__ import annotations

import math
from typing import Any

from imu_node.allan import AXIS_LABELS, KALIBR_KEYS, consistency, model_white_density
from labtwin.estimation import SENSORS

QUANTITY = {"noise_density": ("noise density", "N"), "random_walk": ("random walk", "K")}
KALIBR_UNITS = {(sensor, quantity): unit for sensor, quantity, _, unit in KALIBR_KEYS}


def model_coefficients(params: Any, sensor: str, rate_hz: float) -> dict[str, float] | None:
    """The model's N (white density, LSB rounding included) and K, SI; None without one."""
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
    lines = [f"noise coefficients (kalibr units) vs model {model_name}:",
             f"  {'':24} {'axis':4} {'measured':>11} {'1-sigma':>8} {'model':>11} "
             f"{'ratio':>7}  fitted over"]
    warnings: list[str] = []
    for sensor in SENSORS:
        model = model_coefficients(params, sensor, rate_hz)
        out: dict[str, Any] = {}
        for quantity, fits in doc[sensor].pop("fits").items():
            unit = KALIBR_UNITS[(sensor, quantity)]
            out[quantity] = {"unit": unit, "model": None if model is None else model[quantity]}
            for axis, fit in zip(AXIS_LABELS, fits):
                out[quantity][axis] = _row(sensor, quantity, axis, fit,
                                           None if model is None else model[quantity],
                                           model_name, lines, warnings)
        doc[sensor]["noise"] = out
    return lines, warnings


def _row(sensor: str, quantity: str, axis: str, fit: Any, model: float | None,
         model_name: str, lines: list[str], warnings: list[str]) -> dict[str, Any]:
    """allan.json's entry of one fitted coefficient; its table line into lines, a warning
    into warnings when the model is outside the estimate's band."""
    name, symbol = QUANTITY[quantity]
    entry = {"value": fit.value, "rel_sigma": fit.rel_sigma,
             "resolved": fit.resolved, "region_s": list(fit.region)}
    where = (f"{fit.region[0]:.3g}-{fit.region[1]:.3g} s" if fit.resolved
             else f"upper bound (lowest point, tau {fit.region[0]:.3g} s)")
    ratio_text, model_text = "-", "-"
    if model is not None:
        ok, low, high = consistency(fit, model)
        entry.update(ratio=fit.value / model if model > 0 else None, consistent=ok,
                     allowed_ratio=[low, high if math.isfinite(high) else None])
        model_text = f"{model:.3e}"
        ratio_text = f"{fit.value / model:.3g}" if model > 0 else "-"
        if not ok:
            warnings.append(_inconsistent(sensor, name, symbol, axis, fit, model, low, high,
                                          KALIBR_UNITS[(sensor, quantity)], model_name))
    prefix = "<" if not fit.resolved else " "
    lines.append(f"  {sensor + ' ' + name + ' ' + symbol:24} {axis:4} "
                 f"{prefix}{fit.value:10.3e} {fit.rel_sigma:8.1%} {model_text:>11} "
                 f"{ratio_text:>7}  {where}")
    return entry


def _inconsistent(sensor: str, name: str, symbol: str, axis: str, fit: Any, model: float,
                  low: float, high: float, unit: str, model_name: str) -> str:
    """The warning line of a model coefficient outside the estimate's 3-sigma ratio band."""
    if model <= 0.0:
        return (f"warning: {sensor} {name} {symbol} {axis}: the data show {fit.value:.3e} {unit} "
                f"(fitted over {fit.region[0]:.3g}-{fit.region[1]:.3g} s) but the model "
                f"{model_name} has no such term")
    bound = "" if fit.resolved else " (an upper bound: the model must lie below it)"
    band = f"[{low:.3g}, {high:.3g}]" if math.isfinite(high) else f">= {low:.3g}"
    return (f"warning: {sensor} {name} {symbol} {axis} = {fit.value:.3e} {unit}{bound} is "
            f"{fit.value / model:.3g} x the model's {model:.3e} of {model_name}: outside the "
            f"3-sigma ratio band {band} of the Allan estimate")
