"""A wall-time lab as real drivers present it, run as its own process: a turntable driver
(the /turntable/* services, /joint_states) and an IMU driver (/imu/data), independent of the
twin's nodes and of labtwin's stream code.

Why: the twin's hardware-like mode is the twin's own code; a test of what real hardware
sends must not be produced by the code it tests. Here each stream is published from its own
OS-timer thread (absolute deadlines with time.sleep: a wake-up that comes late is followed
by a catch-up, as host timers and USB/serial drivers do), each sample is stamped with the
host clock when it is read and its value computed at that stamp; a sender thread publishes
what was read every SEND_PERIOD_S (as a USB driver's transfers). Services answer after a
random delay. Optionally samples are really dropped: each with probability 1/`drop_every`,
and one burst of `burst_s` of /imu/data starting `burst_after_s` into the first static
window (the start /calibration/progress stamps).

Table: each axis either holds a position (moves there at `move_rate` deg/s, braking a spin
first at `accel` deg/s^2) or spins at a rate it ramps to at `accel`. IMU: eq (7)/(8)
errors (tests/hardware_bags.SensorErrors) of the true UUT motion (labtwin.kinematics,
tested on its own) at the stamp, with optional white noise. Prints `READY` once serving,
and on exit one JSON line `STATS {...}` with what it published and dropped.

Usage: python wall_lab.py --imu-rate 400 --joint-rate 100 [--answer-delay 0.2]
       [--noise] [--drop-every 500] [--burst-s 0.05] [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import math
import random
import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

sys.path.insert(0, str(Path(__file__).parent))
from hardware_bags import GRAVITY, LATITUDE_DEG, SensorErrors  # noqa: E402

from lab_interfaces.msg import CalibrationProgress  # noqa: E402
from lab_interfaces.srv import GetAxesStatus, MoveAxes, SpinAxis, StopAxes  # noqa: E402
from labtwin.kinematics import uut_motion  # noqa: E402
from labtwin.lab_motion import JointMotion, Lab, Mount  # noqa: E402
from labtwin.params import SAMPLE_QUEUE_DEPTH  # noqa: E402
from labtwin.topics import SRV_MOVE, SRV_SPIN, SRV_STATUS, SRV_STOP  # noqa: E402

AXES = ("outer", "middle", "inner")
DEG = math.pi / 180.0
SEND_PERIOD_S = 0.005  # what was read is sent this often (a USB driver's transfers)
IMU_ERRORS = {  # the same values as tests/graph/test_nodes.IMU_ERRORS (row-major M)
    "gyro": SensorErrors((1e-5, -2e-5, 3e-5), (1e-4, -2e-4, 3e-4),
                         ((0.0, 1e-4, -2e-4), (3e-4, 0.0, -1e-4), (2e-4, -3e-4, 0.0))),
    "accel": SensorErrors((1e-3, -2e-3, 3e-3), (2e-4, -1e-4, 5e-5),
                          ((0.0, -1e-4, 2e-4), (1e-4, 0.0, -3e-4), (-2e-4, 3e-4, 0.0))),
}


class Table:
    """Three axes advanced to each read's host time (thread-safe): position or rate mode."""

    def __init__(self, move_rate: float, accel: float) -> None:
        self.move_rate, self.accel = move_rate, accel
        self.mode = ["position"] * 3
        self.target = [0.0] * 3  # rad (position) or rad/s (rate)
        self.p, self.v, self.a = [0.0] * 3, [0.0] * 3, [0.0] * 3
        self.t_ns: int | None = None
        self.lock = threading.Lock()

    def read(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """(host stamp now, position, velocity, acceleration), the state at that stamp."""
        with self.lock:
            now = time.time_ns()
            if self.t_ns is not None:
                self._advance((now - self.t_ns) * 1e-9)
            self.t_ns = now
            return now, np.array(self.p), np.array(self.v), np.array(self.a)

    def _advance(self, dt: float) -> None:
        for i in range(3):
            v0 = self.v[i]
            if self.mode[i] == "rate":
                v1 = v0 + float(np.clip(self.target[i] - v0, -self.accel * dt, self.accel * dt))
                self.p[i] += 0.5 * (v0 + v1) * dt
            elif abs(v0) > self.move_rate + 1e-9:  # brake a spin before moving
                v1 = v0 - math.copysign(min(abs(v0), self.accel * dt), v0)
                self.p[i] += 0.5 * (v0 + v1) * dt
            else:
                error = math.remainder(self.target[i] - self.p[i], 2 * math.pi)
                step = math.copysign(min(abs(error), self.move_rate * dt), error)
                self.p[i] += step
                v1 = step / dt if dt > 0 and abs(error) > self.move_rate * dt else 0.0
            self.a[i] = (v1 - v0) / dt if dt > 0 else 0.0
            self.v[i] = v1

    def command(self, axis: int, mode: str, target: float) -> None:
        with self.lock:
            self.mode[axis], self.target[axis] = mode, target

    def status(self) -> GetAxesStatus.Response:
        with self.lock:
            settled = [abs(self.v[i] - (self.target[i] if self.mode[i] == "rate" else 0.0))
                       < 1e-9 for i in range(3)]
            return GetAxesStatus.Response(axes=list(AXES), modes=list(self.mode),
                                          settled=settled, position=list(self.p),
                                          velocity=list(self.v), all_settled=all(settled))


def timer_thread(period_s: float, tick, stop: threading.Event, stats: dict
                 ) -> threading.Thread:
    """Call tick() every period on absolute deadlines (a late wake-up catches up). The
    largest lateness of a read goes to stats['max_late_s'], and the longest span in which
    every read came half a period late or more to stats['late_run_s'] (a stream judged by
    its stamps cannot tell that from a loss until it has an on-time read again)."""
    def loop() -> None:
        deadline = time.monotonic()
        late_since = None
        while not stop.is_set():
            deadline += period_s
            delay = deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            now = time.monotonic()
            late = now - deadline
            stats["max_late_s"] = max(stats["max_late_s"], late)
            if late < 0.5 * period_s:
                late_since = None
            else:
                late_since = now if late_since is None else late_since
                stats["late_run_s"] = max(stats["late_run_s"], now - late_since)
            tick()
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    return thread


class WallLab(Node):
    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__("wall_lab")
        self.args = args
        self.rng = np.random.default_rng(args.seed)
        self.delays = random.Random(args.seed)
        self.table = Table(args.move_rate * DEG, args.accel * DEG)
        self.lab = Lab(math.radians(LATITUDE_DEG), GRAVITY)
        self.mount = Mount(np.eye(3), np.zeros(3))
        # RELIABLE with KEEP_LAST drops what a subscriber has not acknowledged once the
        # writer holds `depth` newer samples: 10 s at 400 Hz (the calibration node's own
        # queue, SAMPLE_QUEUE_DEPTH), so a subscriber that a loaded host starves for a few
        # seconds still gets every sample the lab read (with 1000, a starved subscriber
        # lost 170 samples while the lab's timers were at most 0.11 s late)
        qos = QoSProfile(depth=SAMPLE_QUEUE_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT
                         if args.best_effort else ReliabilityPolicy.RELIABLE)
        self.pub_imu = self.create_publisher(Imu, "/imu/data", qos)
        self.pub_js = self.create_publisher(JointState, "/joint_states", qos)
        self.create_service(MoveAxes, SRV_MOVE, self.on_move)
        self.create_service(SpinAxis, SRV_SPIN, self.on_spin)
        self.create_service(StopAxes, SRV_STOP, self.on_stop)
        self.create_service(GetAxesStatus, SRV_STATUS, self.on_status)
        self.create_subscription(CalibrationProgress, "/calibration/progress",
                                 self.on_progress, 10)
        self.burst: tuple[int, int] | None = None  # host ns span of the IMU burst drop
        self.stats = {"imu": 0, "joint_states": 0, "dropped_imu": 0, "dropped_joints": 0,
                      "dropped_burst": 0, "answers": 0, "stops": 0, "max_late_s": 0.0,
                      "late_run_s": 0.0}
        self.stop_event = threading.Event()
        # read by the timers (stamp and state only: cheap), sent by the sender thread
        self.imu_reads: deque[tuple] = deque()
        self.joint_reads: deque[tuple] = deque()
        if args.joint_rate == args.imu_rate:  # one tick reads both drivers
            timer_thread(1.0 / args.imu_rate, self.tick_both, self.stop_event, self.stats)
        else:
            timer_thread(1.0 / args.imu_rate, self.tick_imu, self.stop_event, self.stats)
            timer_thread(1.0 / args.joint_rate, self.tick_joints, self.stop_event, self.stats)
        threading.Thread(target=self.sender, daemon=True).start()

    # --- streams ----------------------------------------------------------------------------
    def dropped(self) -> bool:
        return self.args.drop_every > 0 and self.rng.random() < 1.0 / self.args.drop_every

    def tick_both(self) -> None:
        state = self.table.read()
        self.read_imu(state)
        self.read_joints(state)

    def tick_imu(self) -> None:
        self.read_imu(self.table.read())

    def tick_joints(self) -> None:
        self.read_joints(self.table.read())

    def read_imu(self, state: tuple) -> None:
        """A sample read: its stamp and the state at that stamp (sent by `sender`)."""
        stamp = state[0]
        in_burst = self.burst is not None and self.burst[0] <= stamp < self.burst[1]
        if in_burst or self.dropped():
            self.stats["dropped_imu"] += 1
            self.stats["dropped_burst"] += in_burst
        else:
            self.imu_reads.append(state)

    def read_joints(self, state: tuple) -> None:
        if self.dropped():
            self.stats["dropped_joints"] += 1
        else:
            self.joint_reads.append(state)

    def sender(self) -> None:
        """Send what was read every SEND_PERIOD_S (the IMU's in bursts, as USB transfers)."""
        while not self.stop_event.is_set():
            time.sleep(SEND_PERIOD_S)
            imu = [self.imu_reads.popleft() for _ in range(len(self.imu_reads))]
            joints = [self.joint_reads.popleft() for _ in range(len(self.joint_reads))]
            if imu:
                self.send_imu(imu)
            for state in joints:
                self.publish_joints(state)

    def send_imu(self, reads: list[tuple]) -> None:
        stamps = [r[0] for r in reads]
        p, v, a = (np.array([r[k] for r in reads]) for k in (1, 2, 3))
        omega, force = uut_motion(JointMotion(p, v, a), self.lab, self.mount)
        gyro = IMU_ERRORS["gyro"].apply(omega)
        accel = IMU_ERRORS["accel"].apply(force)
        if self.args.noise:
            gyro = gyro + self.rng.normal(0.0, 2e-5, gyro.shape)
            accel = accel + self.rng.normal(0.0, 2e-4, accel.shape)
        for stamp, w, f in zip(stamps, gyro.tolist(), accel.tolist()):
            msg = Imu()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.header.frame_id = "uut"
            msg.orientation_covariance[0] = -1.0
            g, acc = msg.angular_velocity, msg.linear_acceleration
            g.x, g.y, g.z = w
            acc.x, acc.y, acc.z = f
            self.pub_imu.publish(msg)
            self.stats["imu"] += 1

    def publish_joints(self, state: tuple) -> None:
        stamp, p, v, _ = state
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.name = list(AXES)
        msg.position = [math.remainder(x, 2 * math.pi) for x in p]
        msg.velocity = [float(x) for x in v]
        self.pub_js.publish(msg)
        self.stats["joint_states"] += 1

    def on_progress(self, msg: CalibrationProgress) -> None:
        """The burst: `burst_after_s` after the first static window's start (its stamp, on
        this host's clock), or at once if that has passed when the message comes."""
        if (self.args.burst_s > 0 and self.burst is None and msg.phase == "window"
                and "up" in msg.label):
            opened = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            start = max(time.time_ns(), opened + round(self.args.burst_after_s * 1e9))
            self.burst = (start, start + round(self.args.burst_s * 1e9))
            self.get_logger().info(f"dropping {self.args.burst_s} s of /imu/data in "
                                   f"'{msg.label}'")

    # --- services (answered late) -------------------------------------------------------------
    def answer_late(self) -> None:
        time.sleep(self.delays.uniform(0.0, self.args.answer_delay))
        self.stats["answers"] += 1

    def on_move(self, request: MoveAxes.Request, response: MoveAxes.Response):
        axes = list(request.axes) or list(AXES)
        for axis, position in zip(axes, request.positions):
            self.table.command(AXES.index(axis), "position", position)
        self.answer_late()
        response.success = True
        return response

    def on_spin(self, request: SpinAxis.Request, response: SpinAxis.Response):
        self.table.command(AXES.index(request.axis), "rate", request.rate)
        self.answer_late()
        response.success = True
        return response

    def on_stop(self, request: StopAxes.Request, response: StopAxes.Response):
        self.stats["stops"] += 1
        for axis in list(request.axes) or list(AXES):
            self.table.command(AXES.index(axis), "rate", 0.0)
        response.success = True
        return response

    def on_status(self, request: GetAxesStatus.Request, response: GetAxesStatus.Response):
        self.answer_late()
        return self.table.status()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--imu-rate", type=float, default=400.0)
    parser.add_argument("--joint-rate", type=float, default=100.0)
    parser.add_argument("--answer-delay", type=float, default=0.2, help="max (s)")
    parser.add_argument("--move-rate", type=float, default=360.0, help="deg/s")
    parser.add_argument("--accel", type=float, default=1000.0, help="deg/s^2")
    parser.add_argument("--noise", action="store_true")
    parser.add_argument("--best-effort", action="store_true")
    parser.add_argument("--drop-every", type=float, default=0.0)
    parser.add_argument("--burst-s", type=float, default=0.0)
    parser.add_argument("--burst-after-s", type=float, default=0.3)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rclpy.init()
    lab = WallLab(args)
    executor = SingleThreadedExecutor()
    executor.add_node(lab)
    signal.signal(signal.SIGTERM, lambda *_: lab.stop_event.set())
    print("READY", flush=True)
    try:
        while not lab.stop_event.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    lab.stop_event.set()
    print("STATS " + json.dumps(lab.stats), flush=True)
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
