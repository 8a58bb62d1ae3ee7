"""An emulator of a real lab's recording: a turntable and an IMU, each with its own clock,
recorded by rosbag2 into an MCAP bag, independent of the code under test.

Why: the twin's own bags share one sample grid (every stream stamped k / rate, log time =
stamp), so they cannot show whether the offline calibration copes with what a real lab's
bag looks like: two streams at different rates, an IMU sampling on its own drifting
oscillator, host-timer stamps with jitter, receive-time log times, dropped, repeated and
reordered messages, BEST_EFFORT QoS. Nothing here comes from labtwin.mcap_writer.BagWriter,
labtwin.cdr or labtwin.sampling: messages are built with rosbags' type store and written
with rosbags' Writer; the only twin code used is the kinematics model eq (3)/(4)
(labtwin.kinematics.uut_motion, tested on its own) and the schedule data (labtwin.schedule).

Model (times in seconds of TRUE time from the start of the recording):
  table    executes the schedule step by step with its own trajectory: each axis that is
           commanded a position brakes first if it turns, then moves the short way round
           with constant-acceleration ramps (`TableProfile.accel_deg_s2`) and a cruise
           rate limit; a spinning axis ramps its rate at the same acceleration. Once every
           axis is at its command the table holds (or spins) for
           settle_hold + window_factor x window + margin, then the next step begins.
           A real recording does not know when the calibration closes its window.
  joints   /joint_states at `joint_rate_hz` on the host timer: sample j taken at j / J,
           stamped with host time j / J + N(0, joint_jitter_s) (+ the epoch).
  IMU      samples regular on the device clock t_dev = t (1 + drift) + offset: sample k at
           t_dev = (k + phase) / I, i.e. at true time ((k + phase) / I - offset) / (1 + drift);
           stamped with t_dev (+ N(0, imu_jitter_s)) (+ the epoch): the driver maps the
           device clock to host time once, at the start. Values: eq (7)/(8),
           measured = bias + (I + diag(scale_factor) + M) @ true (+ white noise), of the
           true UUT motion at the sample's true time.
  timer    (`timer_lateness`, optional) both drivers stamp each sample with the host clock
           when their timer wakes them to read it, which is also when it is taken: the
           wake-up is late by an exponential amount (mean `mean_s`) and, now and then
           (`spike_probability`), by up to `spike_max_s`; a timer that woke late fires at
           once for the deadlines it missed (a catch-up, 10 us apart), as host timers with
           absolute deadlines and USB/serial drivers do. Nothing is lost: late is not loss.
           The IMU then has no device clock (drift, offset and phase are not applied).
  recorder log time = true time + receive latency (uniform in `latency_s`), in order per
           stream (a message never overtakes the one before it on the same connection),
           messages written in log-time order; then the injected faults: drops, duplicates
           (the same bytes again, a little later) and out-of-order writes (a message written
           after the next one of its stream).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

from labtwin.bag_types import typestore
from labtwin.kinematics import uut_motion
from labtwin.lab_motion import JointMotion, Lab, Mount
from labtwin.schedule import Step

IMU_TOPIC = "/imu/data"
JOINT_TOPIC = "/joint_states"
IMU_TYPE = "sensor_msgs/msg/Imu"
JOINT_TYPE = "sensor_msgs/msg/JointState"
AXES = ("outer", "middle", "inner")
# calibration_node's survey defaults (src/calibration_node/calibration_node/schema.py): the
# emulated lab IS the surveyed lab, so a perfect survey is assumed.
LATITUDE_DEG = 48.26675
GRAVITY = 9.80745
EPOCH_S = 1_700_000_000  # a realistic host clock value at the start of the recording
NS = 1_000_000_000
_INFINITE = QosTime(sec=9223372036, nsec=854775807)  # rosbag2's "no deadline / lifespan"


def qos(reliability: str = "reliable", durability: str = "volatile", depth: int = 10) -> Qos:
    """An offered QoS profile as rosbag2 (Jazzy) records it in metadata.yaml; rosbags
    0.11.9's Writer.add_connection takes these as Qos tuples (not a YAML string)."""
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability[reliability.upper()],
               QosDurability[durability.upper()], _INFINITE, _INFINITE,
               QosLiveliness.AUTOMATIC, _INFINITE, False)


@dataclass(frozen=True)
class SensorErrors:
    """eq (7)/(8) errors of one triad, SI: measured = bias + (I + diag(scale) + M) @ true
    (M[i][j] couples true axis j into measured axis i, zero diagonal), plus white noise of
    `noise_std` per sample and axis."""

    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale_factor: tuple[float, float, float] = (0.0, 0.0, 0.0)
    misalignment: tuple[tuple[float, float, float], ...] = ((0.0,) * 3,) * 3
    noise_std: float = 0.0

    def __post_init__(self) -> None:
        m = np.asarray(self.misalignment, dtype=float)
        if m.shape != (3, 3) or np.any(np.diag(m) != 0.0):
            raise ValueError(f"misalignment {self.misalignment!r}: expected 3x3, zero diagonal")

    @property
    def matrix(self) -> np.ndarray:
        """I + S + M."""
        return np.eye(3) + np.diag(self.scale_factor) + np.asarray(self.misalignment, float)

    def apply(self, true: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Measured values (N, 3) of the true values (N, 3)."""
        out = np.asarray(self.bias, float) + true @ self.matrix.T
        if self.noise_std > 0.0:
            rng = rng if rng is not None else np.random.default_rng(0)
            out = out + rng.normal(0.0, self.noise_std, out.shape)
        return out


@dataclass(frozen=True)
class TableProfile:
    """The emulated table's own motion rule (not the twin's servo model): limits of its
    moves and how long it holds a pose. Angles in degrees at this boundary. With these
    defaults six_rate_six_position (90 deg/s, 1 turn, 1 s static) takes 89 s; 100 deg/s^2
    and 90 deg/s moves take 74 s."""

    accel_deg_s2: float = 50.0  # every ramp, positions and spin-up/down alike
    move_rate_deg_s: float = 60.0  # cruise rate limit of a positioning move
    settle_hold_s: float = 0.3  # what the calibration waits before averaging
    window_factor: float = 1.3  # hold = settle_hold + window_factor x window + margin
    margin_s: float = 0.5
    lead_in_s: float = 1.0  # recording before the first command
    start_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # outer, middle, inner at rest


@dataclass(frozen=True)
class Hold:
    """One step as the table ran it (true time, s): command at `command_s`, every axis at its
    command from `arrive_s`, held until `end_s` (the next step's command)."""

    label: str
    kind: str
    command_s: float
    arrive_s: float
    end_s: float
    settle_hold_s: float
    window_s: float

    @property
    def window(self) -> tuple[float, float]:
        """The averaging window of a calibration that settles on arrival: [arrive + settle
        hold, + window]; one joint period later at most for a real settle detector."""
        start = self.arrive_s + self.settle_hold_s
        return start, start + self.window_s


class Motion:
    """Piecewise constant-acceleration trajectory of the three axes (unwrapped rad), and
    the holds of the schedule's steps."""

    def __init__(self, segments: list[list[tuple[float, float, float, float]]],
                 holds: list[Hold], duration_s: float) -> None:
        self.holds, self.duration_s = holds, duration_s
        # per axis: segment start times and (position, rate, acceleration) at that start
        self._t0 = [np.array([s[0] for s in axis]) for axis in segments]
        self._pva = [np.array([s[1:] for s in axis]) for axis in segments]

    def state(self, t: np.ndarray) -> JointMotion:
        """True joint position, rate and acceleration at the true times t (N,)."""
        t = np.asarray(t, dtype=float)
        pos, vel, acc = (np.empty((len(t), 3)) for _ in range(3))
        for i in range(3):
            k = np.searchsorted(self._t0[i], t, side="right") - 1
            k = np.clip(k, 0, len(self._t0[i]) - 1)
            dt = t - self._t0[i][k]
            p0, v0, a = self._pva[i][k].T
            pos[:, i] = p0 + v0 * dt + 0.5 * a * dt * dt
            vel[:, i] = v0 + a * dt
            acc[:, i] = a
        return JointMotion(pos, vel, acc)

    def hold(self, label: str) -> Hold:
        """The hold of the step with this label."""
        for h in self.holds:
            if h.label == label:
                return h
        raise KeyError(f"no step {label!r}: expected one of {[h.label for h in self.holds]}")


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class _Axis:
    """One axis' segment list, planned forward in time."""

    def __init__(self, position: float) -> None:
        self.segments = [(0.0, position, 0.0, 0.0)]
        self.p, self.v = position, 0.0  # state at the end of the plan so far

    def _ramp(self, t: float, a: float, duration: float) -> float:
        self.segments.append((t, self.p, self.v, a))
        self.p += self.v * duration + 0.5 * a * duration * duration
        self.v += a * duration
        return t + duration

    def _coast(self, t: float, p: float, v: float) -> None:
        self.p, self.v = p, v
        self.segments.append((t, p, v, 0.0))

    def spin(self, t: float, rate: float, accel: float) -> float:
        """Ramp to `rate`; returns the time the rate is reached."""
        if self.v != rate:
            t = self._ramp(t, math.copysign(accel, rate - self.v), abs(rate - self.v) / accel)
        self._coast(t, self.p, rate)
        return t

    def move(self, t: float, target: float, accel: float, vmax: float) -> float:
        """Brake if turning, then rest to rest to `target` the short way round."""
        if self.v != 0.0:
            t = self._ramp(t, -math.copysign(accel, self.v), abs(self.v) / accel)
        start = self.p
        d = _wrap(target - start)
        if d != 0.0:
            s, dist = math.copysign(1.0, d), abs(d)
            self.v = 0.0
            if dist <= vmax * vmax / accel:  # triangular
                ramp, cruise = math.sqrt(dist / accel), 0.0
            else:
                ramp, cruise = vmax / accel, (dist - vmax * vmax / accel) / vmax
            t = self._ramp(t, s * accel, ramp)
            if cruise > 0.0:
                self.segments.append((t, self.p, self.v, 0.0))
                self.p += self.v * cruise
                t += cruise
            t = self._ramp(t, -s * accel, ramp)
        self._coast(t, start + d, 0.0)  # exactly at the command (up to whole turns)
        return t


def plan_motion(steps: Sequence[Step], table: TableProfile = TableProfile()) -> Motion:
    """The table's trajectory through the schedule: the truth behind both streams."""
    accel = math.radians(table.accel_deg_s2)
    vmax = math.radians(table.move_rate_deg_s)
    axes = [_Axis(math.radians(p)) for p in table.start_deg]
    t, holds = table.lead_in_s, []
    for step in steps:
        arrive = t
        for name, axis in zip(AXES, axes):
            if name == step.spin_axis:
                arrive = max(arrive, axis.spin(t, step.spin_rate, accel))
            elif name in step.positions:
                arrive = max(arrive, axis.move(t, step.positions[name], accel, vmax))
            else:
                raise ValueError(f"step {step.label!r} gives axis {name!r} no command")
        end = arrive + table.settle_hold_s + table.window_factor * step.window_s + table.margin_s
        holds.append(Hold(step.label, step.kind, t, arrive, end, table.settle_hold_s,
                          step.window_s))
        t = end
    return Motion([a.segments for a in axes], holds, t)


@dataclass(frozen=True)
class Drop:
    """Messages of `topic` taken at true times in [start_s, end_s) are lost; end_s None:
    the one message taken nearest start_s."""

    topic: str
    start_s: float
    end_s: float | None = None


@dataclass(frozen=True)
class Lateness:
    """Wake-up lateness of a host timer (the issue's measured host: mean 0.11 ms, p99
    0.62 ms, max 6.9 ms at 400 Hz)."""

    mean_s: float = 0.11e-3
    spike_probability: float = 1e-3
    spike_max_s: float = 7e-3

    def read_times(self, nominal_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """When each sample of a timer with deadlines `nominal_s` is read: late by the
        lateness, never before the previous read + 10 us (the catch-up)."""
        late = rng.exponential(self.mean_s, len(nominal_s))
        spikes = rng.random(len(nominal_s)) < self.spike_probability
        late[spikes] = rng.uniform(0.5 * self.spike_max_s, self.spike_max_s, spikes.sum())
        read = nominal_s + late
        gap = 10e-6 * np.arange(len(read))  # strictly later than the read before it
        return np.maximum.accumulate(read - gap) + gap


@dataclass(frozen=True)
class HardwareConfig:
    """What the real devices and the recorder do (see the module docstring)."""

    imu_rate_hz: float = 200.0
    joint_rate_hz: float = 100.0
    imu_phase: float = 0.0  # fraction of an IMU period of the device grid
    imu_drift_ppm: float = 0.0  # device clock rate error: t_dev = t (1 + drift) + offset
    imu_offset_s: float = 0.0
    imu_jitter_s: float = 0.0  # std of the IMU stamps about the device grid
    joint_jitter_s: float = 0.0  # std of the host timer's stamps
    epoch_s: float = EPOCH_S  # host clock at the start of the recording
    latency_s: tuple[float, float] = (0.3e-3, 2.0e-3)  # receive latency, uniform
    gyro: SensorErrors = SensorErrors()
    accel: SensorErrors = SensorErrors()
    drops: tuple[Drop, ...] = ()
    duplicates: tuple[tuple[str, float], ...] = ()  # (topic, true time): written twice
    reorders: tuple[tuple[str, float], ...] = ()  # (topic, true time): after the next one
    qos: Mapping[str, Qos] = field(default_factory=lambda: {IMU_TOPIC: qos(),
                                                            JOINT_TOPIC: qos()})
    latitude_deg: float = LATITUDE_DEG
    gravity: float = GRAVITY
    timer_lateness: Lateness | None = None  # host-timer stamps of both streams
    seed: int = 0

    @property
    def epoch_ns(self) -> int:
        """Host clock (ns) at true time 0: the offset of every stamp and log time."""
        return int(round(self.epoch_s * 1e9))

    def imu_true_times(self, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(device grid times t_dev, true times) of the IMU samples taken in [0, duration]."""
        d, rate = self.imu_drift_ppm * 1e-6, self.imu_rate_hz
        first = math.ceil(self.imu_offset_s * rate - self.imu_phase)
        last = math.floor((duration_s * (1 + d) + self.imu_offset_s) * rate - self.imu_phase)
        t_dev = (np.arange(first, last + 1) + self.imu_phase) / rate
        return t_dev, (t_dev - self.imu_offset_s) / (1 + d)

    def imu_stamp_ns(self, t_true: np.ndarray | float) -> np.ndarray:
        """The IMU's (jitter-free) stamp of a sample taken at true time t_true."""
        t_dev = np.asarray(t_true) * (1 + self.imu_drift_ppm * 1e-6) + self.imu_offset_s
        return self.epoch_ns + np.rint(t_dev * 1e9).astype(np.int64)

    def joint_true_times(self, duration_s: float) -> np.ndarray:
        """True times j / J of the joint samples taken in [0, duration]."""
        return np.arange(math.floor(duration_s * self.joint_rate_hz) + 1) / self.joint_rate_hz


@dataclass
class BagRecord:
    """What the emulator did: the truth a test compares a calibration with."""

    path: Path
    config: HardwareConfig
    motion: Motion
    duration_s: float
    counts: dict[str, int]  # messages written per topic (duplicates included)
    dropped: dict[str, list[float]]  # true times of the lost messages
    duplicated: dict[str, list[float]]
    reordered: dict[str, list[float]]

    @property
    def gyro(self) -> SensorErrors:
        """The injected gyro errors (the truth of a calibration)."""
        return self.config.gyro

    @property
    def accel(self) -> SensorErrors:
        """The injected accelerometer errors."""
        return self.config.accel

    @property
    def holds(self) -> list[Hold]:
        """When each step's pose was reached and held (true time)."""
        return self.motion.holds


# --- messages ---------------------------------------------------------------------------
def _stamp(ns: int):
    t = typestore().types
    sec, nanosec = divmod(int(ns), NS)
    return t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def imu_message(stamp_ns: int, rate: np.ndarray, force: np.ndarray, gyro_var: float = 0.0,
                accel_var: float = 0.0) -> bytes:
    """sensor_msgs/Imu CDR as an IMU driver publishes it: frame uut, no orientation."""
    t = typestore().types
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t[IMU_TYPE](
        header=t["std_msgs/msg/Header"](stamp=_stamp(stamp_ns), frame_id="uut"),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=vec(x=float(rate[0]), y=float(rate[1]), z=float(rate[2])),
        angular_velocity_covariance=np.diag([gyro_var] * 3).ravel(),
        linear_acceleration=vec(x=float(force[0]), y=float(force[1]), z=float(force[2])),
        linear_acceleration_covariance=np.diag([accel_var] * 3).ravel())
    return bytes(typestore().serialize_cdr(msg, IMU_TYPE))


def joint_message(stamp_ns: int, position: np.ndarray, velocity: np.ndarray) -> bytes:
    """sensor_msgs/JointState CDR as a table driver publishes it: wrapped positions."""
    t = typestore().types
    wrapped = (np.asarray(position, float) + math.pi) % (2 * math.pi) - math.pi
    msg = t[JOINT_TYPE](
        header=t["std_msgs/msg/Header"](stamp=_stamp(stamp_ns), frame_id=""),
        name=list(AXES), position=wrapped, velocity=np.asarray(velocity, float),
        effort=np.zeros(0))
    return bytes(typestore().serialize_cdr(msg, JOINT_TYPE))


# --- the recording ----------------------------------------------------------------------
def _nearest(times: np.ndarray, t: float) -> int:
    return int(np.argmin(np.abs(times - t)))


def _log_times(true_s: np.ndarray, cfg: HardwareConfig, rng: np.random.Generator
               ) -> np.ndarray:
    """Receive time (ns) of each message of one stream: true time + latency, at least 1 us
    after the previous message of the same stream (one connection delivers in order), so
    a duplicate or a reordered message logged 0.5 us after another lands right there."""
    lo, hi = cfg.latency_s
    raw = cfg.epoch_ns + np.rint((true_s + rng.uniform(lo, hi, len(true_s))) * 1e9).astype(
        np.int64)
    step = np.arange(len(raw), dtype=np.int64) * 1000
    return np.maximum.accumulate(raw - step) + step


def write_hardware_bag(path: str | Path, steps: Sequence[Step],
                       config: HardwareConfig = HardwareConfig(),
                       table: TableProfile = TableProfile()) -> BagRecord:
    """Run the schedule on the emulated lab and write the recording as a rosbag2 MCAP bag
    (metadata.yaml with the offered QoS); returns what was done."""
    path = Path(path)
    motion = plan_motion(steps, table)
    duration = motion.duration_s
    lab = Lab(math.radians(config.latitude_deg), config.gravity)
    mount = Mount(np.eye(3), np.zeros(3))
    rngs = {name: np.random.default_rng([config.seed, i]) for i, name in enumerate(
        ("imu_jitter", "joint_jitter", "imu_latency", "joint_latency", "gyro", "accel",
         "imu_timer", "joint_timer"))}

    # IMU: device grid, true motion at the true sample times, eq (7)/(8)
    t_dev, t_imu = config.imu_true_times(duration)
    if config.timer_lateness is not None:  # read (= taken, stamped) when the timer wakes
        grid = np.arange(math.floor(duration * config.imu_rate_hz) + 1) / config.imu_rate_hz
        t_dev = t_imu = config.timer_lateness.read_times(grid, rngs["imu_timer"])
    omega, force = uut_motion(motion.state(t_imu), lab, mount)
    gyro = config.gyro.apply(omega, rngs["gyro"])
    accel = config.accel.apply(force, rngs["accel"])
    imu_stamps = config.epoch_ns + np.rint(
        (t_dev + rngs["imu_jitter"].normal(0.0, 1.0, len(t_dev)) * config.imu_jitter_s) * 1e9
    ).astype(np.int64)

    # joints: host timer, true state, jittered stamps
    t_js = config.joint_true_times(duration)
    if config.timer_lateness is not None:
        t_js = config.timer_lateness.read_times(t_js, rngs["joint_timer"])
    joints = motion.state(t_js)
    js_stamps = config.epoch_ns + np.rint(
        (t_js + rngs["joint_jitter"].normal(0.0, 1.0, len(t_js)) * config.joint_jitter_s)
        * 1e9).astype(np.int64)

    streams = {IMU_TOPIC: (t_imu, _log_times(t_imu, config, rngs["imu_latency"])),
               JOINT_TOPIC: (t_js, _log_times(t_js, config, rngs["joint_latency"]))}
    keep = {topic: np.ones(len(times), bool) for topic, (times, _) in streams.items()}
    dropped: dict[str, list[float]] = {IMU_TOPIC: [], JOINT_TOPIC: []}
    for drop in config.drops:
        times = streams[drop.topic][0]
        if drop.end_s is None:
            hit = np.zeros(len(times), bool)
            hit[_nearest(times, drop.start_s)] = True
        else:
            hit = (times >= drop.start_s) & (times < drop.end_s)
        dropped[drop.topic] += times[hit & keep[drop.topic]].tolist()
        keep[drop.topic] &= ~hit

    gyro_var, accel_var = config.gyro.noise_std ** 2, config.accel.noise_std ** 2
    # (log time, topic, message index) of every write
    writes: list[tuple[int, str, int]] = []
    for topic, (_, logs) in streams.items():
        writes += [(int(logs[k]), topic, int(k)) for k in np.flatnonzero(keep[topic])]
    duplicated: dict[str, list[float]] = {IMU_TOPIC: [], JOINT_TOPIC: []}
    for topic, t in config.duplicates:
        times, logs = streams[topic]
        k = _nearest(times, t)
        if keep[topic][k]:
            writes.append((int(logs[k]) + 500, topic, k))  # the same bytes, right after
            duplicated[topic].append(float(times[k]))
    reordered: dict[str, list[float]] = {IMU_TOPIC: [], JOINT_TOPIC: []}
    for topic, t in config.reorders:
        times, logs = streams[topic]
        k = _nearest(times, t)
        after = np.flatnonzero(keep[topic][k + 1:])
        if not keep[topic][k] or not len(after):
            continue
        k_next = k + 1 + int(after[0])
        i = writes.index((int(logs[k]), topic, k))
        writes[i] = (int(logs[k_next]) + 500, topic, k)  # logged right after the next one
        reordered[topic].append(float(times[k]))
    writes.sort(key=lambda w: w[0])

    def message(topic: str, k: int) -> bytes:  # a duplicate serializes to the same bytes
        if topic == IMU_TOPIC:
            return imu_message(imu_stamps[k], gyro[k], accel[k], gyro_var, accel_var)
        return joint_message(js_stamps[k], joints.position[k], joints.velocity[k])

    counts = {IMU_TOPIC: 0, JOINT_TOPIC: 0}
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {
            topic: writer.add_connection(topic, msgtype, typestore=store,
                                         offered_qos_profiles=[config.qos[topic]])
            for topic, msgtype in ((IMU_TOPIC, IMU_TYPE), (JOINT_TOPIC, JOINT_TYPE))}
        for log_ns, topic, k in writes:
            writer.write(connections[topic], log_ns, message(topic, k))
            counts[topic] += 1
    return BagRecord(path, config, motion, duration, counts, dropped, duplicated, reordered)


__all__ = ["AXES", "EPOCH_S", "GRAVITY", "IMU_TOPIC", "JOINT_TOPIC", "LATITUDE_DEG",
           "BagRecord", "Drop", "HardwareConfig", "Hold", "Lateness", "Motion", "SensorErrors",
           "TableProfile", "imu_message", "joint_message", "plan_motion", "qos",
           "write_hardware_bag"]
