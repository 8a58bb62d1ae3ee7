"""`labtwin allan` without a bag: static IMU data synthesised with the pure IEEE 647 model
(imu_node.ieee647.ImuModel) of a grade preset or a scenario's imu_node block, at rest in the
Table 1 lab, and the settings (grade, rate, duration, seed) it is synthesised with."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from labtwin.imu_recording import MIN_SAMPLES
from labtwin.lab_motion import earth_rate_enu
from labtwin_cli.commands.allan import (
    DEFAULT_DURATION_S,
    DEFAULT_GRADE,
    DEFAULT_RATE_HZ,
    AllanError,
)

MAX_SAMPLES = 10_000_000  # ~240 MB per (N, 3) float64 stream
CHUNK = 1 << 18  # samples per ImuModel.apply call (the model streams its noise state)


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
    omega = earth_rate_enu(site.latitude)
    force = np.array([0.0, 0.0, earth.site_gravity(site)])
    model = ImuModel(params, rate_hz, seed)
    gyro, accel = np.empty((samples, 3)), np.empty((samples, 3))
    for start in range(0, samples, CHUNK):
        n = min(CHUNK, samples - start)
        gyro[start:start + n], accel[start:start + n] = model.apply(
            np.broadcast_to(omega, (n, 3)), np.broadcast_to(force, (n, 3)))
    return gyro, accel


def load_synthetic(args: argparse.Namespace, kind: str
                   ) -> tuple[dict[str, Any], Any, list[np.ndarray], list[np.ndarray]]:
    """(description, model params, [gyro], [accel]) of the synthetic or scenario source."""
    s = settings(args, kind)
    params = s.pop("params")
    gyro, accel = synthesise(params, s["rate_hz"], s["samples"], s["seed"])
    info = {"kind": kind, "path": args.source, "model_from": "synthetic", "notes": [], **s}
    return info, params, [gyro], [accel]
