"""The unit under test as imu_node applies it, apart from rclpy: the sensor model of its
parameters (eq (7)/(8) for `grade: ideal`, else imu_node.ieee647's), its deterministic
errors (what /imu/injected_errors tells) and the measurement of true rate and specific
force. The node and the in-process study engine (labtwin_cli.engine) use the same object."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from imu_node.error_model import apply_simplified
from imu_node.ieee647 import ImuModel, ImuModelParams
from imu_node.schema import model_params
from labtwin.estimation import SENSORS
from labtwin.params import ParameterError

Errors = dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


def ideal_errors(p: Mapping[str, Any]) -> Errors:
    """(bias, scale factor, misalignment) per triad from the gyro.* / accel.* parameters."""
    errors = {sensor: (np.array(p[f"{sensor}.bias"]), np.array(p[f"{sensor}.scale_factor"]),
                       np.array(p[f"{sensor}.misalignment"]).reshape(3, 3))
              for sensor in SENSORS}
    for sensor, (_, _, m) in errors.items():
        if np.any(np.diag(m) != 0.0):
            raise ParameterError(f"imu_node.{sensor}.misalignment diagonal is "
                                 f"{np.diag(m).tolist()}: expected zeros (scale factor "
                                 "errors go into scale_factor)")
    return errors


def noise_variance(params: ImuModelParams | None, rate_hz: float) -> tuple[float, float]:
    """Per-sample noise variance of gyro and accel at the output rate (white noise,
    quantisation, LSB rounding: SensorParams.sample_variance); 0 for the ideal sensor."""
    if params is None:
        return 0.0, 0.0
    return params.gyro.sample_variance(rate_hz), params.accel.sample_variance(rate_hz)


class Uut:
    """The sensor of imu_node parameters `p` at its output rate `out_rate_hz`."""

    def __init__(self, p: Mapping[str, Any], out_rate_hz: float) -> None:
        self.params = model_params(dict(p))
        self.model = None if self.params is None else ImuModel(self.params, out_rate_hz,
                                                               p["seed"])
        self.errors = ideal_errors(p) if self.model is None else self._model_errors()

    def _model_errors(self) -> Errors:
        """The graded model's deterministic errors, its turn-on bias included."""
        return {name: (sensor.bias, np.asarray(cfg.scale_factor, dtype=float),
                       np.asarray(cfg.misalignment, dtype=float))
                for name, sensor, cfg in (("gyro", self.model.gyro, self.params.gyro),
                                          ("accel", self.model.accel, self.params.accel))}

    def measure(self, omega: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's view of true rate and specific force, (N, 3) each."""
        if self.model is None:
            return (apply_simplified(omega, *self.errors["gyro"]),
                    apply_simplified(force, *self.errors["accel"]))
        return self.model.apply(omega, force)

    def truth(self) -> dict:
        """results.yaml `truth` of these errors (as bag_types.imu_errors_block decodes the
        /imu/injected_errors message the node publishes of them)."""
        return {name: {"bias": np.asarray(bias, dtype=float).tolist(),
                       "scale_factor": np.asarray(scale, dtype=float).tolist(),
                       "misalignment": np.asarray(mis, dtype=float).reshape(3, 3).tolist()}
                for name, (bias, scale, mis) in self.errors.items()}
