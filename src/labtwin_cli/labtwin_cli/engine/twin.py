"""The twin's three simulating nodes in one process: lab_env_node's environment, turntable_node's
table and imu_node's sensor, stepped sample by sample index as the graph steps them, without
DDS. Each calls the node's own pure core (lab_env_node.lab_model, turntable_node.table_motion,
imu_node.uut) in the node's order:

- the environment steps whole aligned blocks of `batch_size` samples (the node's rule: its
  floating-point results never depend on how credits split a block), with the table's true
  joints up to the sample before the block carried through it (the unbalance load);
- the table steps the samples the foundation has produced (per block where the lab moves, as
  the node steps per foundation batch; all at once on the motionless lab, where the base is
  none: the error models and eq (3)/(4) are chunk-invariant), and a command acts at the next
  sample to be produced (turntable_node.modes.Lockstep);
- the sensor measures the true motion of those samples (its noise streams are chunk-invariant).

`advance_to(limit)` produces up to sample `limit` (exclusive) and returns the serialized
/imu/data and /joint_states of the new samples, which the calibration's sequencer takes as
the node takes them from DDS. What the runner reads back from the bag (the true motion, the
disturbance, the measured IMU samples) is kept in `Recording`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from imu_node.uut import Uut, noise_variance
from lab_env_node.lab_model import carried_joints, lab_model
from lab_env_node.schema import environment_config
from labtwin.angles import wrap_angle
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.params import ParameterError
from labtwin.sampling import sample_stamp_ns
from labtwin.schedule import Step
from labtwin.table_interface import move_refusal, request_axes, spin_refusal
from labtwin_cli.engine.messages import imu_serializer, joint_state_serializer
from turntable_node import config
from turntable_node.schema import check_payload
from turntable_node.table_motion import table_joints, uut_motion_parts

RECORDED = ("angular_rate", "specific_force", "disturbance_angular_rate",
            "disturbance_specific_force", "imu_angular_velocity", "imu_linear_acceleration")


@dataclass
class Recording:
    """Per produced chunk: its first index and the channels of RECORDED, (n, 3) each."""

    chunks: list[tuple[int, dict[str, np.ndarray]]] = field(default_factory=list)

    def add(self, first: int, channels: dict[str, np.ndarray]) -> None:
        self.chunks.append((first, channels))

    def channel(self, name: str) -> np.ndarray:
        """One channel over every sample produced, (N, 3)."""
        if not self.chunks:
            return np.zeros((0, 3))
        return np.concatenate([channels[name] for _, channels in self.chunks])


class Twin:
    """Environment, table and sensor of a run's node parameters (engine.node_params)."""

    def __init__(self, params: Mapping[str, Mapping]) -> None:
        env, table, imu = (params[n] for n in ("lab_env_node", "turntable_node", "imu_node"))
        check_payload(dict(table))
        self.rate_hz = float(env["sample_rate_hz"])
        for node, values in params.items():
            if float(values["sample_rate_hz"]) != self.rate_hz:
                raise ParameterError(f"{node}.sample_rate_hz = {values['sample_rate_hz']}, "
                                     f"lab_env_node's is {self.rate_hz}: the engine runs one "
                                     "clock")
        self.batch = int(env["batch_size"])
        self.lab = lab_model(environment_config(dict(env)), self.rate_hz)
        self.moving = environment_config(dict(env)) is not None
        self.servos = config.servos_from_params(table)
        self.true_lab, self.gimbals, self.imperfections = config.build(table)
        self.unbalance = config.unbalance(table)
        self.mount = config.uut_mount(table)
        self.center_height = table["table.center_height_m"]
        self.uut = Uut(imu, self.rate_hz)
        self.imu_serializer = imu_serializer(imu["frame_id"],
                                             *noise_variance(self.uut.params, self.rate_hz))
        self.js_serializer = joint_state_serializer()
        self.produced = 0
        self.joints: tuple[int, tuple] = (-1, (np.zeros(3), np.zeros(3), np.zeros(3)))
        self.block: tuple[int, dict] | None = None  # the environment's block (start, foundation)
        self.recording = Recording()
        self.requests: dict[str, int] = {}  # table commands per service (run.table_requests)

    # --- the table's services ---------------------------------------------------------------
    def command(self, step: Step) -> None:
        """The step's table commands (move, then spin) as turntable_node serves them: each
        acts at the next sample to be produced. ParameterError for one the table refuses."""
        t0 = self.produced / self.rate_hz
        if step.positions:  # calibration_node: move_request(step.positions)
            axes = request_axes(list(step.positions), JOINT_NAMES)
            positions = [float(p) for p in step.positions.values()]
            self._refused(move_refusal(axes, positions, JOINT_NAMES))
            self.requests["move"] = self.requests.get("move", 0) + 1
            for axis, target in zip(axes, positions):
                self.servos[axis].move(t0, target)
        if step.spin_axis is not None:
            servo = self.servos.get(step.spin_axis)
            limit = servo.limits.max_rate if servo is not None else None
            self._refused(spin_refusal(step.spin_axis, float(step.spin_rate), limit,
                                       JOINT_NAMES))
            self.requests["spin"] = self.requests.get("spin", 0) + 1
            self.servos[step.spin_axis].spin(t0, float(step.spin_rate))

    @staticmethod
    def _refused(reason: str | None) -> None:
        if reason is not None:
            raise ParameterError(f"the table refused a command: {reason}")

    # --- stepping ---------------------------------------------------------------------------
    def advance_to(self, limit: int) -> tuple[np.ndarray, list[bytes], list[bytes]]:
        """Produce samples up to `limit` (exclusive): (stamps, /imu/data, /joint_states)."""
        parts = []
        while self.produced < limit:
            first = self.produced
            if self.moving:
                end = min(first - first % self.batch + self.batch, limit)
                base = config.base_motion(self._foundation(first, end), self.center_height)
            else:
                end, base = limit, None
            parts.append(self._step(first, end - first, base))
            self.produced = end
        if not parts:
            return np.zeros(0, dtype=np.int64), [], []
        return (np.concatenate([p[0] for p in parts]), [r for p in parts for r in p[1]],
                [r for p in parts for r in p[2]])

    def _foundation(self, first: int, end: int) -> dict[str, np.ndarray]:
        """The foundation state of samples first..end-1 (inside one aligned block)."""
        start = first - first % self.batch
        if self.block is None or self.block[0] != start:
            joints = (carried_joints(self.joints, start, self.batch, self.rate_hz)
                      if self.lab.needs_joints else None)
            _, foundation = self.lab.step(self.batch, joints)
            self.block = (start, foundation)
        part = slice(first - start, end - start)
        return {name: data[part] for name, (data, _) in self.block[1].items()}

    def _step(self, first: int, count: int, base: object
              ) -> tuple[np.ndarray, list[bytes], list[bytes]]:
        """The table and the sensor over samples first..first+count-1."""
        index = first + np.arange(count)
        times = index / self.rate_hz
        true, measured, tilts = table_joints(self.servos.values(), self.imperfections,
                                             self.unbalance, self.true_lab, times, first)
        omega, force, d_omega, d_force = uut_motion_parts(true, self.true_lab, self.mount,
                                                          self.gimbals, base, tilts)
        self.joints = (first + count - 1, tuple(np.array(getattr(true, name)[-1])
                                                for name in ("position", "velocity",
                                                             "acceleration")))
        imu_omega, imu_force = self.uut.measure(omega, force)
        stamps = sample_stamp_ns(index, self.rate_hz)
        self.recording.add(first, dict(zip(RECORDED, (omega, force, d_omega, d_force,
                                                      imu_omega, imu_force))))
        imu = self.imu_serializer.build(stamps, {"angular_velocity": imu_omega,
                                                 "linear_acceleration": imu_force})
        js = self.js_serializer.build(stamps, {"position": wrap_angle(measured.position),
                                               "velocity": measured.velocity})
        return stamps, imu, js
