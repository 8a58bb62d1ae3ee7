"""The lab environment as lab_env_node steps it, apart from rclpy: the model behind the two
published streams (the motionless lab or lab_env_node.environment's), and the true joint
state carried through a block for the unbalance load. The node and the in-process study
engine (labtwin_cli.engine) step the same code."""

from __future__ import annotations

import numpy as np

from labtwin.batch_channels import FOUNDATION_CHANNELS, GROUND_CHANNELS


class MotionlessLab:
    """The ideal lab: no ground motion, the foundation at rest; its batches carry no
    channels, every one zero (labtwin.batch_channels)."""

    needs_joints = False

    def step(self, n: int, joints: tuple | None = None) -> tuple[dict, dict]:
        return {}, {}


class SimulatedLab:
    """LabEnvironment's outputs as the two published streams."""

    def __init__(self, config: dict, rate_hz: float) -> None:
        from lab_env_node.environment import LabEnvironment  # scipy: only for a moving lab

        self.env = LabEnvironment(config, 1.0 / rate_hz)
        self.needs_joints = self.env.needs_gimbals

    def step(self, n: int, joints: tuple | None = None) -> tuple[dict, dict]:
        out = self.env.step(n, *(joints or ()))
        return ({name: (out[f"ground_{name}"], unit) for name, unit in GROUND_CHANNELS},
                {name: (out[name], unit) for name, unit in FOUNDATION_CHANNELS})


def lab_model(config: dict | None, rate_hz: float) -> MotionlessLab | SimulatedLab:
    """The model of a validated environment config (None: the motionless lab)."""
    return MotionlessLab() if config is None else SimulatedLab(config, rate_hz)


def propagate(state: tuple[np.ndarray, np.ndarray, np.ndarray], steps: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint (position, velocity, acceleration), each (3,), carried `steps` (n,) sample
    periods of dt ahead at constant acceleration; steps already multiplied by dt (s)."""
    position, velocity, acceleration = state
    t = steps[:, None]
    return (position + velocity * t + 0.5 * acceleration * t * t, velocity + acceleration * t,
            np.broadcast_to(acceleration, (len(steps), 3)).copy())


def carried_joints(joints: tuple[int, tuple], first: int, count: int, rate_hz: float) -> tuple:
    """True joints over samples first.. first + count - 1: the last known state `joints`
    (its sample index, (position, velocity, acceleration)) carried forward; before any is
    known (index < 0) the table is at rest at zero."""
    last, state = joints
    if last < 0:
        return propagate(state, np.zeros(count))
    return propagate(state, (first + np.arange(count) - last) / rate_hz)
