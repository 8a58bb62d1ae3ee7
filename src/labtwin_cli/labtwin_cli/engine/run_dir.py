"""An engine run's directory, laid out as `labtwin run`'s (runner.py): scenario.yaml,
status.yaml, results.yaml, report.md with its figures, and a bag. The bag holds what the
runner's and the studies' readers take from a graph run's bag: /uut/true_motion (truth and
disturbance: the environment block, the influence study's true-motion calibration, the
report's motion figure), /imu/data (the influence study, the report's Allan deviation) and
/imu/injected_errors, so every one of them reads an engine run unchanged."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from labtwin import results_schema
from labtwin.bag_types import typestore
from labtwin.batch_channels import TRUE_MOTION_CHANNELS
from labtwin.mcap_writer import BagWriter
from labtwin.sampling import sample_stamp_ns
from labtwin.topics import IMU_DATA, IMU_INJECTED_ERRORS, TOPIC_TYPES, TRUE_UUT_MOTION
from labtwin_cli import environment_report, runner
from labtwin_cli.engine.run import EngineRun
from labtwin_cli.engine.twin import Twin
from labtwin_cli.run_errors import RunError
from labtwin_cli.true_motion import read_true_motion

BAG_TOPICS = (TRUE_UUT_MOTION, IMU_DATA, IMU_INJECTED_ERRORS)
MOTION_UNITS = dict(TRUE_MOTION_CHANNELS)


def _time(stamp_ns: int) -> object:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return typestore().types["builtin_interfaces/msg/Time"](sec, nanosec)


def _header(stamp_ns: int, frame_id: str = "") -> object:
    return typestore().types["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=frame_id)


def _serialized(msg: object, topic: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, TOPIC_TYPES[topic]))


def motion_batch(first: int, rate_hz: float, channels: dict[str, np.ndarray]) -> bytes:
    """A /uut/true_motion SampleBatch as turntable_node publishes it (ros_common.pack_batch),
    with the disturbance channels also when they are zero (readers take either alike)."""
    values = np.concatenate([np.ascontiguousarray(channels[name], dtype=float).ravel()
                             for name in MOTION_UNITS])
    msg = typestore().types[TOPIC_TYPES[TRUE_UUT_MOTION]](
        header=_header(int(sample_stamp_ns(first, rate_hz))), rate_hz=float(rate_hz),
        first_index=first, count=len(channels["angular_rate"]), channels=list(MOTION_UNITS),
        units=list(MOTION_UNITS.values()), values=values)
    return _serialized(msg, TRUE_UUT_MOTION)


def injected_errors(twin: Twin, frame_id: str) -> bytes:
    """/imu/injected_errors of the twin's sensor (imu_node's message)."""
    types = typestore().types
    blocks = {name: types["lab_interfaces/msg/SensorErrors"](
        bias=np.asarray(bias, dtype=float), scale_factor=np.asarray(scale, dtype=float),
        misalignment=np.asarray(mis, dtype=float).ravel())
        for name, (bias, scale, mis) in twin.uut.errors.items()}
    msg = types[TOPIC_TYPES[IMU_INJECTED_ERRORS]](header=_header(0, frame_id), **blocks)
    return _serialized(msg, IMU_INJECTED_ERRORS)


def write_bag(path: Path, run: EngineRun) -> Path:
    """The run's bag of BAG_TOPICS (module docstring)."""
    twin = run.twin
    writer = BagWriter(path, [(t, TOPIC_TYPES[t]) for t in BAG_TOPICS],
                       latched=(IMU_INJECTED_ERRORS,))
    try:
        writer.write(IMU_INJECTED_ERRORS, 0,
                     injected_errors(twin, run.params["imu_node"]["frame_id"]))
        for first, channels in twin.recording.chunks:
            stamps = sample_stamp_ns(first + np.arange(len(channels["angular_rate"])),
                                     twin.rate_hz)
            writer.write(TRUE_UUT_MOTION, int(stamps[0]),
                         motion_batch(first, twin.rate_hz, channels))
            writer.write_stamped(IMU_DATA, twin.imu_serializer.build(stamps, {
                "angular_velocity": channels["imu_angular_velocity"],
                "linear_acceleration": channels["imu_linear_acceleration"]}))
    finally:
        writer.close()
    return path


def write_run(out: Path, run: EngineRun, augment: Callable[[dict], None] | None = None
              ) -> dict:
    """The run directory `out` (module docstring); returns the results document.
    `augment(doc)` adds to it before results.yaml and the report are written (the study's
    influence block), as runner.run's does."""
    runner.make_out_dir(out)
    lock = runner.take_out_dir(out)
    try:
        for stale in (results_schema.RESULTS_FILE, "bag"):
            if (out / stale).exists():
                raise RunError(f"{out / stale} exists: choose a new --out directory")
        if run.scenario.path.resolve() != (out / "scenario.yaml").resolve():
            shutil.copyfile(run.scenario.path, out / "scenario.yaml")
        write_bag(out / "bag", run)
        doc = dict(run.doc)
        motion = read_true_motion(out / "bag")  # as a graph run's: read back from its bag
        environment = environment_report.report(motion, out, run.scenario.path.stem)
        if environment is not None:
            doc["environment"] = environment
        if augment is not None:
            augment(doc)
        runner.write_results(out, doc, run.scenario, motion)
        runner.write_status(out, "completed", "in-process engine")
    finally:
        lock.close()
    return doc
