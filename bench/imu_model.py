"""Throughput of the IEEE 647 error + noise model with every term on: vectorised vs a loop.

Run: /tmp/probe/bin/python bench/imu_model.py   (any Python with numpy, scipy)

The vectorised path is imu_node.ieee647.ImuModel; the loop is the same model (eq 5/6 plus the
noise recursions of imu_node.noise_synthesis) written one sample at a time in plain Python/numpy.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

# A multi-threaded OpenBLAS makes the skinny (N, 3) @ (3, 3) products of eq (5)-(8) up to 30x
# slower on a busy 2-core machine; one thread is what a per-sensor ROS node should use too.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src" / "imu_node"))

from machine import print_reference  # noqa: E402  (bench/, beside this one)

from imu_node.grades import preset
from imu_node.ieee647 import ImuModel, ImuModelParams, SensorParams
from imu_node.noise import accel_noise, fit_bias_instability, gyro_noise
from imu_node.noise_synthesis import NoiseGenerator

RATE_HZ = 400.0
VECTOR_SAMPLES = 1_000_000
LOOP_SAMPLES = 20_000
CHUNK = 100


def every_term_on() -> ImuModelParams:
    """The tactical preset with all six noise terms switched on (datasheet units)."""
    return preset(
        "tactical",
        {
            "gyro.noise": gyro_noise(
                quantisation_arcsec=0.5,
                arw_deg_per_sqrt_h=0.1,
                bias_instability_deg_per_h=0.5,
                rrw_deg_per_h_per_sqrt_h=0.5,
                rate_ramp_deg_per_h2=1.0,
                markov_sigma_deg_per_h=1.0,
                markov_tau_s=10.0,
            ),
            "accel.noise": accel_noise(
                quantisation_m_per_s=1e-4,
                vrw_ug_per_sqrt_hz=50.0,
                bias_instability_ug=20.0,
                rrw_ug_per_sqrt_h=20.0,
                rate_ramp_ug_per_h=5.0,
                markov_sigma_ug=10.0,
                markov_tau_s=10.0,
            ),
            "gyro.nonlinearity": np.full(3, 1e-4),
            "accel.nonlinearity": np.full(3, 1e-5),
        },
    )


class LoopTriad:
    """One triad of the same model, advanced one sample per call."""

    def __init__(self, p: SensorParams, bias: np.ndarray, dt: float, rng: np.random.Generator):
        n = p.noise
        sigmas, taus = fit_bias_instability(n.bias_instability, n.bias_instability_taus)
        sigmas, taus = np.append(sigmas, n.markov_sigma), np.append(taus, n.markov_tau)
        self.p, self.bias, self.dt, self.rng, self.noise = p, bias, dt, rng, n
        self.matrix = np.eye(3) + np.diag(p.scale_factor) + np.asarray(p.misalignment)
        self.phi, self.drive = np.exp(-dt / taus), sigmas * np.sqrt(1.0 - np.exp(-2.0 * dt / taus))
        self.gm = [s * rng.standard_normal(3) for s in sigmas]
        self.angle, self.walk, self.k = n.quantisation * rng.standard_normal(3), np.zeros(3), 0

    def step(self, true: np.ndarray, coupling: np.ndarray) -> np.ndarray:
        n, dt, rng = self.noise, self.dt, self.rng
        angle = n.quantisation * rng.standard_normal(3)
        nu = (angle - self.angle) / dt + n.random_walk / math.sqrt(dt) * rng.standard_normal(3)
        self.angle = angle
        self.walk = self.walk + n.rate_random_walk * math.sqrt(dt) * rng.standard_normal(3)
        for i in range(len(self.gm)):
            self.gm[i] = self.phi[i] * self.gm[i] + self.drive[i] * rng.standard_normal(3)
            nu = nu + self.gm[i]
        nu = nu + self.walk + n.rate_ramp * self.k * dt
        self.k += 1
        y = self.bias + self.matrix @ true + coupling + np.asarray(self.p.nonlinearity) * true**2
        y = np.round((y + nu) / self.p.resolution) * self.p.resolution
        return np.clip(y, -self.p.measurement_range, self.p.measurement_range)


def rates(run: Callable[[], object], n: int) -> tuple[float, float]:
    """(wall-clock, CPU-time) samples/s of one call of run over n samples."""
    wall, cpu = time.perf_counter(), time.process_time()
    run()
    return n / (time.perf_counter() - wall), n / (time.process_time() - cpu)


def loop_model(params: ImuModelParams) -> Callable[[np.ndarray, np.ndarray], None]:
    """The per-sample loop over (omega, f) arrays, with the vectorised model's biases."""
    reference = ImuModel(params, RATE_HZ, seed=1)
    rng, dt = np.random.default_rng(1), 1.0 / RATE_HZ
    gyro = LoopTriad(params.gyro, reference.gyro.bias, dt, rng)
    accel = LoopTriad(params.accel, reference.accel.bias, dt, rng)
    a_w, zero = np.asarray(params.g_sensitivity), np.zeros(3)

    def run(omega: np.ndarray, force: np.ndarray) -> None:
        for w, f in zip(omega, force):
            gyro.step(w, a_w @ f)
            accel.step(f, zero)

    return run


def chunked(model: ImuModel, omega: np.ndarray, force: np.ndarray, size: int) -> None:
    """Stream the samples through the model size at a time, as a ROS node would."""
    for start in range(0, len(omega), size):
        model.apply(omega[start : start + size], force[start : start + size])


def main() -> None:
    print_reference()  # the machine, beside the figures (bench/machine.py)
    params = every_term_on()
    rng = np.random.default_rng(0)
    omega = rng.uniform(-1.0, 1.0, (VECTOR_SAMPLES, 3))
    force = np.array([0.0, 0.0, 9.80665]) + rng.normal(0.0, 0.1, (VECTOR_SAMPLES, 3))
    short_omega, short_force = omega[:LOOP_SAMPLES], force[:LOOP_SAMPLES]
    model, streamed = ImuModel(params, RATE_HZ, 1), ImuModel(params, RATE_HZ, 1)
    noise = NoiseGenerator(params.gyro.noise, RATE_HZ, seed=1)
    loop = loop_model(params)
    rows = [
        (
            f"vectorised ImuModel.apply, one call of {VECTOR_SAMPLES}",
            rates(lambda: model.apply(omega, force), VECTOR_SAMPLES),
        ),
        (
            f"vectorised ImuModel.apply, chunks of {CHUNK}",
            rates(lambda: chunked(streamed, short_omega, short_force, CHUNK), LOOP_SAMPLES),
        ),
        (
            "vectorised noise only, one triad (gyro)",
            rates(lambda: noise.generate(VECTOR_SAMPLES), VECTOR_SAMPLES),
        ),
        (
            f"per-sample Python loop, {LOOP_SAMPLES} samples",
            rates(lambda: loop(short_omega, short_force), LOOP_SAMPLES),
        ),
    ]
    print(f"IEEE 647 error + noise model, every term on, {RATE_HZ:.0f} Hz")
    print("one sample = gyro + accel triads unless stated; samples/s by wall clock | CPU time")
    for label, (wall, cpu) in rows:
        print(f"  {label:<48} {wall:>12,.0f} | {cpu:>12,.0f}")
    print(f"  speed-up vectorised/loop (CPU time): {rows[0][1][1] / rows[-1][1][1]:,.0f}x")


if __name__ == "__main__":
    main()
