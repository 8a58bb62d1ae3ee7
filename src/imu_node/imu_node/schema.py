"""Parameters of imu_node (pure: the runner validates scenarios with it too).

`grade: ideal` (default) is the simplified model of eq (7)/(8) with the `gyro.*` / `accel.*`
errors below and no noise. Any other grade is a preset of imu_node.grades (eq (5)/(6):
turn-on bias, g-sensitivity, non-linearity, range, resolution, Allan-deviation noise), its
values overridable term by term in SI with `model.<dotted field>` parameters, e.g.
`model.gyro.noise.random_walk: 2.9e-5` (rad/sqrt(s)) or `model.accel.bias: [0.0, 0.0, 0.01]`.

Errors follow eq (7)/(8) with the errors on the true side (imu_node.error_model):
bias in rad/s (gyro) and m/s^2 (accel), scale factor and misalignment dimensionless,
misalignment row-major 3x3 with zero diagonal.

`hardware.*` (off by default, wall time only) makes /imu/data what a real IMU driver sends:
the device's own rate, clock (offset, drift, phase), stamps, drops and QoS (imu_node.hardware).
"""

from __future__ import annotations

from typing import Any

from imu_node.grades import PRESET_NAMES, preset
from imu_node.ieee647 import ImuModelParams
from labtwin import schema_entries as entries
from labtwin.params import Param, ParameterError, check_mode_block, refuse_unknown

ZERO9 = [0.0] * 9
MODEL_PREFIX = "model."
OPEN_PREFIXES = (MODEL_PREFIX,)

SCHEMA = {
    "frame_id": Param("str", "uut", "frame_id of /imu/data (the UUT body frame b)"),
    "grade": Param("str", "ideal", "sensor model: ideal (eq (7)/(8)) or a grade preset",
                   choices=("ideal", *PRESET_NAMES)),
    "batch_topic_depth": entries.batch_topic_depth("the batched input"),
    "sample_topic_depth": entries.sample_topic_depth("/imu/data"),
    "gyro.bias": Param("float[]", [0.0] * 3, "gyro bias b_w (rad/s)", -10.0, 10.0, length=3),
    "gyro.scale_factor": Param("float[]", [0.0] * 3, "gyro scale factor S_w (-)", -0.5, 0.5,
                               length=3),
    "gyro.misalignment": Param("float[]", ZERO9, "gyro misalignment M_w row-major (-)",
                               -0.5, 0.5, length=9),
    "accel.bias": Param("float[]", [0.0] * 3, "accelerometer bias b_f (m/s^2)", -100.0, 100.0,
                        length=3),
    "accel.scale_factor": Param("float[]", [0.0] * 3, "accelerometer scale factor S_f (-)",
                                -0.5, 0.5, length=3),
    "accel.misalignment": Param("float[]", ZERO9, "accelerometer misalignment M_f (-)",
                                -0.5, 0.5, length=9),
}

HARDWARE = {
    "hardware.enabled": entries.hardware_switch("IMU and its driver", "own rate, device "
                                                "clock, stamps, drops, QoS"),
    "hardware.rate_hz": entries.hardware_rate_hz(400.0, "the IMU's output rate (Hz), "
                                                 "independent of sample_rate_hz"),
    "hardware.clock_offset_s": Param("float", 0.0, "device clock offset: t_dev = t_host + "
                                     "(t_host - epoch) drift + offset, epoch = the second the "
                                     "IMU started in (s)", -1e5, 1e5),
    "hardware.clock_drift_ppm": Param("float", 0.0, "device clock drift (ppm; > 0: the IMU's "
                                      "clock runs fast)", -1000.0, 1000.0),
    "hardware.phase": Param("float", 0.0, "samples at device times (k + phase) / rate_hz "
                            "(fraction of a period)", 0.0, 1.0),
    "hardware.stamp": Param("str", "device", "header stamp: device (the sample's device time) "
                            "or host (host clock at publishing, as a driver stamping on "
                            "receipt)", choices=("device", "host")),
    "hardware.stamp_jitter_s": Param("float", 0.0, "Gaussian noise added to each stamp, 1 "
                                     "sigma (s)", 0.0, 1.0),
    "hardware.drop_probability": entries.hardware_drops("/imu/data"),
    "hardware.seed": entries.own_seed("seed of drops and stamp jitter"),
    "hardware.qos": entries.hardware_qos("/imu/data"),
}
SCHEMA.update(HARDWARE)


def check_hardware(values: dict[str, Any]) -> None:
    """Hardware mode at wall time only; hardware.* values without it refused
    (labtwin.params.check_mode_block)."""
    check_mode_block("imu_node", values, HARDWARE, "hardware.enabled", "IMU")


def model_params(values: dict[str, Any]) -> ImuModelParams | None:
    """The full sensor model of a graded scenario (None for `grade: ideal`); a bad
    `model.*` key or value raises ParameterError naming it."""
    overrides = {k.removeprefix(MODEL_PREFIX): _matrix_from_row_major(k, v)
                 for k, v in values.items() if k.startswith(MODEL_PREFIX)}
    check_model_names(overrides)  # a misspelt model.* name gets its "did you mean" first
    if values["grade"] == "ideal":
        if overrides:
            raise ParameterError(f"imu_node.{MODEL_PREFIX}{sorted(overrides)[0]}: model.* "
                                 f"parameters need a grade, one of {', '.join(PRESET_NAMES)}")
        return None
    ignored = sorted(name for name, spec in SCHEMA.items()
                     if name.startswith(("gyro.", "accel.")) and values[name] != spec.default)
    if ignored:
        raise ParameterError(f"imu_node.{ignored[0]} is for grade 'ideal'; with grade "
                             f"'{values['grade']}' write model.{ignored[0]} instead")
    try:
        return preset(values["grade"], overrides)
    except (ValueError, TypeError) as exc:
        raise ParameterError(f"imu_node.model.*: {exc}") from exc


def model_field_names(cls: type = ImuModelParams, prefix: str = "") -> list[str]:
    """Every dotted leaf field of the sensor model (gyro.noise.random_walk, ...)."""
    import dataclasses

    names = []
    for f in dataclasses.fields(cls):
        inner = f.default_factory if f.default_factory is not dataclasses.MISSING else None
        if isinstance(inner, type) and dataclasses.is_dataclass(inner):
            names += model_field_names(inner, f"{prefix}{f.name}.")
        else:
            names.append(f"{prefix}{f.name}")
    return names


def check_model_names(overrides: dict[str, Any]) -> None:
    """Unknown `model.*` names refused with a "did you mean", whatever the grade (the open
    prefix bypasses params.validate's own check)."""
    refuse_unknown("imu_node", MODEL_PREFIX, overrides, model_field_names())


MATRIX_FIELDS = ("misalignment", "g_sensitivity")


def _matrix_from_row_major(name: str, value: Any) -> Any:
    """ROS 2 parameters have no nested arrays: 3x3 fields come as 9 values, row-major."""
    if name.endswith(MATRIX_FIELDS) and isinstance(value, (list, tuple)) and len(value) == 9:
        return [list(value[i:i + 3]) for i in (0, 3, 6)]
    return value


def validate_extra(values: dict[str, Any]) -> None:
    """Runner hook: checks what the schema leaves open."""
    model_params(values)
    check_hardware(values)
