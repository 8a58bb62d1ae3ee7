"""One averaging window of the sequencer (pure, no rclpy): the 'window' phase of
calibration_node.sequencer, fed from the two streams' buffers.

A static window is [t_s, t_s + window_s]; a rate window ends at t_e where the measured,
unwrapped angle of the spinning axis has covered the step's whole turns since t_s
(interpolated between joint samples). The joint samples go in up to the first one at or
after both the end and the IMU's end sample, the IMU samples from the last one at or before
the start to the first one at or after the end (procedure.WindowMean weighs them). A window
being watched (a rate window, a retry's) ends early where the table leaves the pose.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from calibration_node.procedure import WindowMean
from calibration_node.settle import SettleDetector
from calibration_node.stream_buffer import StreamBuffer
from labtwin.cdr import parse_imu, parse_joint_states
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.lab_motion import Lab, Mount
from labtwin.schedule import AXES, Step
from labtwin.streams import Gap, StreamStats
from labtwin.topics import IMU_DATA, JOINT_STATES

# maps each IMU sample's (omega, force) before it is averaged (labtwin verify's correction)
ImuTransform = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
HISTORY = 16  # joint samples kept from before a window (the IMU's first interval needs them)


class JointHistory:
    """The last HISTORY joint samples (stamp, position, velocity) the sequencer consumed: a
    window opens with them, so its first IMU interval has the joint states around it."""

    def __init__(self) -> None:
        self._samples: deque[tuple[int, np.ndarray, np.ndarray]] = deque(maxlen=HISTORY)

    def keep(self, stamps: np.ndarray, position: np.ndarray, velocity: np.ndarray,
             count: int | None = None) -> None:
        """Remember the last of the first `count` samples (None: of all)."""
        count = len(stamps) if count is None else count
        for k in range(max(0, count - HISTORY), count):
            self._samples.append((int(stamps[k]), position[k], velocity[k]))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stamps, positions and velocities, oldest first."""
        samples = list(self._samples)
        return (np.array([s[0] for s in samples]), np.array([s[1] for s in samples]),
                np.array([s[2] for s in samples]))

    def last_position(self) -> np.ndarray:
        return self._samples[-1][1]


@dataclass
class PoseWindow:
    """The open window of a step: where it starts and (once known) ends, what its streams
    have fed, and whether the table left the pose during it."""

    step: Step
    start_ns: int
    end_ns: float | None  # None: a rate window whose turns are not yet covered
    mean: WindowMean
    spin_unwrapped: float = 0.0
    spin_last: float | None = None
    imu_end_ns: int | None = None  # the IMU's first sample at or after the end
    js_last_ns: int | None = None
    imu_first_ns: int | None = None
    imu_started: bool = False
    left_ns: int | None = None  # the stamp at which the table left the pose (ended early)

    @classmethod
    def open(cls, step: Step, start_ns: int, lab: Lab, mount: Mount, history: JointHistory
             ) -> PoseWindow:
        """The window of `step` settled at `start_ns`, fed the joint history before it."""
        end = None if step.kind == "rate" else start_ns + step.window_s * 1e9
        mean = WindowMean(step, start_ns, lab, mount)
        if end is not None:
            mean.set_end(end)
        mean.add_joints(*history.arrays())
        window = cls(step, start_ns, end, mean, js_last_ns=start_ns)
        if step.kind == "rate":
            window.spin_last = float(history.last_position()[AXES.index(step.spin_axis)])
        return window

    def planned_end_ns(self) -> int:
        """Where the window should end on the nominal table (a rate window: its turns at the
        commanded rate; exact for a static one)."""
        if self.end_ns is not None:
            return math.ceil(self.end_ns)
        return self.start_ns + round(self.step.window_s * 1e9)

    @property
    def end_covered(self) -> bool:
        """The IMU has its sample at or after the end, and the joint states reach it."""
        return (self.imu_end_ns is not None and self.js_last_ns is not None
                and self.js_last_ns >= self.imu_end_ns)

    def feed_joints(self, js: StreamBuffer, watch: SettleDetector | None,
                    history: JointHistory) -> bool:
        """Feed joint samples: until the end is known (a rate window's turns), then up to
        the first one at or after both the end and the IMU's end sample. `watch`: the
        detector that tells when the table leaves the pose (None: not watched)."""
        need = None if self.end_ns is None else max(self.end_ns, self.imu_end_ns or 0)
        if not js.available or (need is not None and self.js_last_ns >= need):
            return False
        end = js.chunk_end()
        stamps, position, velocity = parse_joint_states(js.raws[js.pos:end], JOINT_NAMES)
        off = watch.first_off_pose(position, velocity) if watch is not None else None
        count = limit = len(stamps) if off is None else off + 1
        if need is None:
            found = self._turns_end(stamps[:limit], position[:limit])
            if found is not None:
                count = found + 1
        else:
            count = min(count, int(np.searchsorted(stamps[:limit], need, side="left")) + 1)
        left = (off is not None and count == limit
                and (self.end_ns is None or stamps[off] < self.end_ns))
        if left:  # the table has gone before the window's end
            count = off
        if count:
            self.mean.add_joints(stamps[:count], position[:count], velocity[:count])
            history.keep(stamps, position, velocity, count)
            self.js_last_ns = int(stamps[count - 1])
            js.pos += count
        if left:
            self.left_ns = int(stamps[off])
        return True

    def _turns_end(self, stamps: np.ndarray, position: np.ndarray) -> int | None:
        """Track the spinning axis' measured angle; at the first sample past the step's whole
        turns set the window's end (interpolated) and return that sample's position."""
        angle = position[:, AXES.index(self.step.spin_axis)]
        steps = np.diff(np.concatenate([[self.spin_last], angle]))
        steps = np.mod(steps + np.pi, 2 * np.pi) - np.pi  # the short way: |rate| dt < pi
        # one running sum from the first step on: the same additions in the same order
        # however the joint states arrive in chunks (paced == flat out bit for bit)
        covered = np.cumsum(np.concatenate([[self.spin_unwrapped], steps]))[1:]
        target = 2 * np.pi * self.step.turns
        past = np.flatnonzero(np.abs(covered) >= target)
        if not len(past):
            self.spin_unwrapped, self.spin_last = float(covered[-1]), float(angle[-1])
            return None
        k = int(past[0])
        before = self.spin_unwrapped if k == 0 else float(covered[k - 1])
        t_before = self.js_last_ns if k == 0 else int(stamps[k - 1])
        fraction = (target - abs(before)) / (abs(float(covered[k])) - abs(before))
        self.end_ns = t_before + fraction * (int(stamps[k]) - t_before)
        self.mean.set_end(self.end_ns)
        return k

    def feed_imu(self, imu: StreamBuffer, correction: ImuTransform | None) -> bool:
        """Feed IMU samples the joints cover, from the last one at or before the start to
        the first one at or after the end; `correction` maps each (omega, force) first."""
        if self.imu_end_ns is not None or not imu.available:
            return False
        if not self.imu_started:  # the first interval starts at the last sample <= start
            ahead = int(np.searchsorted(imu.stamps, self.start_ns, side="right"))
            if ahead >= len(imu.stamps):
                return False  # the sample after the start has not come: wait for it
            imu.pos = max(imu.pos, ahead - 1)
            self.imu_started = True
            self.imu_first_ns = int(imu.stamps[imu.pos])
        stamps = imu.stamps
        if self.end_ns is None:  # a rate window: only as far as the joints tell it goes on
            stop = int(np.searchsorted(stamps, self.js_last_ns, side="right"))
        else:  # up to and including the first sample at or after the end
            stop = int(np.searchsorted(stamps, self.end_ns, side="left")) + 1
        stop = imu.chunk_end(stop)
        if stop <= imu.pos:
            return False
        t, omega, force = parse_imu(imu.raws[imu.pos:stop])
        if correction is not None:
            omega, force = correction(omega, force)
        self.mean.add_imu(t, omega, force)
        if self.end_ns is not None and t[-1] >= self.end_ns:
            self.imu_end_ns = int(t[-1])
        imu.pos = stop
        return True

    def left_message(self, seconds: Callable[[float | None], float]) -> str:
        """The refusal of a window the table left (`seconds`: a stamp as run time)."""
        step = self.step
        if self.end_ns is None:
            done = f"{abs(self.spin_unwrapped) / (2 * math.pi):.2f} turns of the {step.turns}"
        else:
            done = f"{(self.js_last_ns - self.start_ns) * 1e-9:.3f} s of the {step.window_s:g} s"
        return (f"pose '{step.label}': the table left the pose after {done} requested "
                f"(t = {seconds(self.left_ns):.4f} s): not averaged")

    def _frozen(self, imu: StreamStats, js: StreamStats) -> tuple[StreamStats, StreamStats]:
        """Both streams' stats, a period not yet frozen frozen from the samples up to the
        window's end (the same samples online and offline)."""
        imu.freeze(self.imu_end_ns)
        js.freeze(self.js_last_ns)
        return imu, js

    def undecided(self, imu: StreamStats, js: StreamStats) -> bool:
        """A stream may still catch up a long interval inside the window (wait for it:
        labtwin.streams.CATCHUP_S of its samples)."""
        imu, js = self._frozen(imu, js)
        return (imu.undecided(self.imu_first_ns, self.imu_end_ns)
                or js.undecided(self.start_ns, self.js_last_ns))

    def holes(self, imu: StreamStats, js: StreamStats) -> dict[str, list[Gap]]:
        """Each stream's holes in the span it averaged (streams.StreamStats: a period not
        yet frozen is frozen from the samples up to the window's end)."""
        imu, js = self._frozen(imu, js)
        return {IMU_DATA: imu.holes_between(self.imu_first_ns, self.imu_end_ns),
                JOINT_STATES: js.holes_between(self.start_ns, self.js_last_ns)}
