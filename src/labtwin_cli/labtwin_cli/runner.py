"""`labtwin run`: the node graph as separate OS processes (the executables `ros2 run` would
start), each with the scenario as its --params-file, on a ROS domain of its own with
discovery kept on this machine. No rclpy here: the runner only starts, watches and stops.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import yaml

from calibration_node.plan import resolve_schedule_file
from labtwin import diskspace, early_signals, heartbeat, log_lines
from labtwin.params import COMMON, Param, ParameterError, load_scenario, validate
from labtwin.topics import IMU_DATA
from labtwin_cli import report, results, rundir, shm

# (package, executable, node name): consumers first so they are up before data flows.
RECORDER = ("lab_recorder", "recorder_node", "recorder_node")
CALIBRATION = ("calibration_node", "calibration_node", "calibration_node")
IMU = ("imu_node", "imu_node", "imu_node")
TABLE = ("turntable_node", "turntable_node", "turntable_node")
LAB_ENV = ("lab_env_node", "lab_env_node", "lab_env_node")
DRIVER = ("acutrol_driver", "acutrol_driver", "acutrol_driver")
GRAPH = (RECORDER, CALIBRATION, IMU, TABLE, LAB_ENV)  # the twin
# The twin behind its controller (turntable_node.acl_server.enabled, wall time): the driver
# talks ACL to the twin's table and publishes /joint_states and the services in its place.
ACL_TWIN_GRAPH = (RECORDER, CALIBRATION, IMU, TABLE, DRIVER)
# The real lab: the real table through the driver, the user's own IMU driver on `imu_topic`.
REAL_LAB_GRAPH = (RECORDER, CALIBRATION, DRIVER)
# The runner's own section of a scenario: a block no node is named after, so rcl ignores it.
RUN_SECTION = "labtwin_run"
RUN_SCHEMA = {
    "graph": Param("str", "twin", "which nodes to start: twin (the digital twin; with "
                   "turntable_node.acl_server.enabled also the ACL driver) or real_lab (driver, "
                   "calibration and recorder only, on the environment's ROS domain)",
                   choices=("twin", "real_lab")),
    "imu_topic": Param("str", IMU_DATA, "the IMU driver's sensor_msgs/Imu topic (real_lab): "
                       "calibration and recorder are remapped to it"),
}
ENCLAVE_ROOT = "/labtwin"  # each node's SROS2 enclave: /labtwin/<node name>
DOMAIN_LOCK_DIR = Path(os.environ.get("LABTWIN_LOCK_DIR", "/tmp"))
# In the pip venv the venv itself is the ROS prefix; a sourced apt install sets its own.
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)


class RunError(RuntimeError):
    """The run failed: a node died, the calibration failed, or it was interrupted."""


class RunInterrupted(RunError):
    """Ctrl-C: the run was stopped cleanly before it finished."""


def schema_modules() -> dict:
    """node name -> its schema module (SCHEMA, optional OPEN_PREFIXES and validate_extra)."""
    import importlib

    return {node: importlib.import_module(f"{pkg}.schema")
            for pkg, _, node in (*GRAPH, DRIVER)}


def graph_of(scenario: dict[str, dict]) -> tuple[tuple[str, str, str], ...]:
    """The processes a scenario runs (RUN_SECTION.graph, turntable_node.acl_server.enabled)."""
    if scenario[RUN_SECTION]["graph"] == "real_lab":
        return REAL_LAB_GRAPH
    if scenario.get("turntable_node", {}).get("acl_server.enabled") is True:
        return ACL_TWIN_GRAPH
    return GRAPH


def validate_scenario(path: Path) -> dict[str, dict]:
    """Every started node's block checked before any process starts, with the same rules
    (rcl's reading, each schema's validate_extra, the cross-node ones) the nodes apply; unknown
    node names refused, and blocks of nodes this graph does not start (a real lab has no
    imu_node). A ParameterError names the file."""
    try:
        return _validate_scenario(path)
    except ParameterError as exc:
        if str(path) in str(exc):
            raise
        raise ParameterError(f"{path}: {exc}") from None


def _validate_scenario(path: Path) -> dict[str, dict]:
    scenario = load_scenario(path)
    check_rcl_reading(path, scenario)
    known = schema_modules()
    unknown = sorted(set(scenario) - set(known) - {"/**", RUN_SECTION})
    if unknown:
        raise ParameterError(f"{path}: unknown node section(s) {unknown}; known: "
                             f"{sorted([*known, RUN_SECTION])}")
    own = {k: v for k, v in scenario.get(RUN_SECTION, {}).items()
           if k in RUN_SCHEMA or k not in scenario["/**"]}  # without the merged `/**` values
    run_values = validate(RUN_SECTION, RUN_SCHEMA, own)
    checked = {RUN_SECTION: run_values}
    graph = graph_of({**scenario, RUN_SECTION: run_values})
    nodes = [node for _, _, node in graph]
    idle = sorted(set(scenario) & set(known) - set(nodes))
    if idle:
        raise ParameterError(f"{path}: section(s) {idle} name nodes that graph "
                             f"'{run_values['graph']}' does not start (it starts {nodes})")
    if run_values["imu_topic"] != IMU_DATA and graph != REAL_LAB_GRAPH:
        raise ParameterError(f"{path}: {RUN_SECTION}.imu_topic = {run_values['imu_topic']!r} "
                             "applies to graph 'real_lab' only (the twin's IMU is on "
                             f"{IMU_DATA})")
    for node in nodes:
        module = known[node]
        values = validate(node, module.SCHEMA, scenario.get(node, scenario["/**"]),
                          getattr(module, "OPEN_PREFIXES", ()))
        if node == "calibration_node":
            values = resolve_schedule_file(values, path)
        if hasattr(module, "validate_extra"):
            module.validate_extra(values)
        checked[node] = values
    check_clock(path, run_values["graph"], checked, nodes)
    check_consumer_windows(known, checked)
    return checked


def check_rcl_reading(path: Path, scenario: dict[str, dict]) -> None:
    """The nodes read the file with rcl's parser, not PyYAML's YAML 1.1: a value the two
    read differently, or a file rcl refuses, is refused here (labtwin.rcl_yaml)."""
    from labtwin.rcl_yaml import rcl_mismatch

    mismatch = rcl_mismatch(path, scenario)
    if mismatch:
        raise ParameterError(mismatch)


def check_clock(path: Path, graph: str, checked: dict[str, dict], nodes: list[str]) -> None:
    """One clock for the whole graph: with lab_env_node (the twin) every node runs on its
    /clock (use_sim_time true), without it (ACL twin, real lab) every node at wall time. A
    scenario without a `/**` block leaves use_sim_time false everywhere, so a twin scenario
    without `/**: {ros__parameters: {use_sim_time: true}}` is refused, never started."""
    sim = "lab_env_node" in nodes
    wrong = [node for node in nodes if bool(checked[node]["use_sim_time"]) != sim]
    if not wrong:
        return
    if sim:
        raise ParameterError(f"{path}: {wrong[0]}.use_sim_time = false, but graph '{graph}' "
                             "runs on lab_env_node's /clock: set use_sim_time: true in the "
                             "scenario's `/**` block (without one every node runs at wall time)")
    raise ParameterError(f"{path}: {wrong[0]}.use_sim_time = true, but this graph has no clock "
                         f"master (it starts {nodes}): set use_sim_time: false")


def check_consumer_windows(known: dict, checked: dict[str, dict]) -> None:
    """Cross-node: each flow-credit consumer's window (its own schema's
    credit_window_samples) must fit lab_env_node's batch history, or lab_env_node refuses
    the first credit (lab_env_node.schema.check_consumer_windows)."""
    if "lab_env_node" not in checked:
        return
    from calibration_node.plan import checked_steps

    windows = {}
    if "recorder_node" in checked:
        windows["recorder_node"] = known["recorder_node"].credit_window_samples(
            checked["recorder_node"])
    if "calibration_node" in checked:
        values = checked["calibration_node"]
        windows["calibration_node"] = known["calibration_node"].credit_window_samples(
            values, checked_steps(values))
    known["lab_env_node"].check_consumer_windows(checked["lab_env_node"], windows)


def check_seed(seed: int | None) -> None:
    """`--seed` within the range every node's `seed` parameter takes (params.COMMON), before
    anything starts: it is written into every node's parameters."""
    spec = COMMON["seed"]
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                             or not spec.low <= seed <= spec.high):
        raise ParameterError(f"--seed {seed!r} is out of range: expected an integer in "
                             f"[{spec.low:.0f}, {spec.high:.0f}] (every node's `seed`)")


class DomainLease:
    """A ROS_DOMAIN_ID no other labtwin run on this machine holds (an flock per id), so two
    runs never see each other; released when the run ends, even by a crash."""

    def __init__(self, first: int = 1, last: int = 101) -> None:
        for domain in range(first, last + 1):
            handle = open(DOMAIN_LOCK_DIR / f"labtwin-domain-{domain}.lock", "w")  # noqa: SIM115
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            self.domain, self._handle = domain, handle
            return
        raise RunError(f"no free ROS domain in [{first}, {last}]: too many labtwin runs")

    def release(self) -> None:
        self._handle.close()


def executable(package: str, name: str) -> Path:
    """<prefix>/lib/<package>/<name>, found through the ament index like `ros2 run`."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        path = Path(get_package_prefix(package)) / "lib" / package / name
    except PackageNotFoundError as exc:
        raise RunError(f"package {package} is not installed (run `make install`)") from exc
    if not path.is_file():
        raise RunError(f"{path} does not exist: package {package} is not built")
    return path


def graph_env(domain: int | None, log_dir: Path) -> dict[str, str]:
    """The nodes' environment: a leased domain seen on this machine only, or (domain None,
    a real lab) the user's own ROS_DOMAIN_ID and discovery settings, where the IMU driver is."""
    env = dict(os.environ)
    (log_dir / "heartbeat").mkdir(parents=True, exist_ok=True)
    env.update(ROS_LOG_DIR=str(log_dir / "ros"), RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
               PYTHONUNBUFFERED="1", **{heartbeat.ENV: str(log_dir / "heartbeat")})
    if domain is not None:
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; it would override the range
    if "FASTRTPS_DEFAULT_PROFILES_FILE" not in env:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(fastdds_profile())
    return env


def fastdds_profile() -> Path:
    """The graph's Fast DDS transport profile (larger shared-memory queues)."""
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("labtwin")) / "config" / "fastdds_shm.xml"


def _die_with_parent() -> None:
    """Child side: SIGTERM when the runner dies, so no orphan keeps a domain busy."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def batch_scheduling() -> None:
    """SCHED_BATCH for this process and the threads it starts later (DDS's own included).

    A flat-out run is a batch job. Under SCHED_BATCH a woken thread waits for the running
    one's time slice instead of preempting it, so DDS's receive threads and the executors
    take messages in bursts rather than with a wake-up each (bench/graph_rtf.py). The call
    needs no privilege; where it is refused (some containers) the run goes on without it."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (OSError, AttributeError):
        pass


def _child_setup(batch: bool) -> Callable[[], None]:
    def setup() -> None:
        # SIGINT / SIGTERM stay blocked (Run.start holds them) through the node's python
        # start-up, which could lose one (labtwin.early_signals): its package's import
        # unblocks them, and one sent meanwhile ends it then. Default dispositions, not an
        # ignore inherited from the runner's parent (`&` in sh ignores SIGINT), which exec
        # keeps and which would discard a stop instead of holding it.
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_DFL)
        _die_with_parent()
        if batch:
            batch_scheduling()
    return setup


STOP_SIGNALS = set(early_signals.STOP_SIGNALS)


@contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT / SIGTERM wait (blocked, then delivered) while the processes start: a Ctrl-C
    between a fork and its Proc record would leave a node no stop reaches."""
    before = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def flat_out(checked: dict[str, dict], overrides: dict[str, dict[str, str]]) -> bool:
    """The graph runs as fast as it can: sim time, clock master not paced."""
    if "lab_env_node" not in checked:  # a wall-time graph without the clock master
        return False
    pace = overrides.get("lab_env_node", {}).get("pace_rtf")
    pace = checked["lab_env_node"]["pace_rtf"] if pace is None else float(yaml.safe_load(pace))
    return bool(checked["lab_env_node"]["use_sim_time"]) and pace == 0.0


PR_SET_PDEATHSIG = 1


@dataclass
class Proc:
    node: str
    popen: subprocess.Popen
    log: IO[str]
    log_path: Path
    started: float = field(default_factory=time.time)  # wall time, as the beats' mtimes


def nest(values: dict[str, object]) -> dict:
    """Dotted parameter names as the nested mappings of a ROS 2 parameters file."""
    out: dict = {}
    for name, value in values.items():
        *parents, leaf = name.split(".")
        level = out
        for part in parents:
            level = level.setdefault(part, {})
        level[leaf] = value
    return out


@dataclass
class Run:
    scenario: Path
    out: Path
    seed: int | None = None
    overrides: dict[str, dict[str, str]] = field(default_factory=dict)
    on_progress: Callable[[dict], None] | None = None
    batch: bool = False  # flat out: every node under SCHED_BATCH (batch_scheduling)
    timeout_s: float = 3600.0
    graph: tuple[tuple[str, str, str], ...] = GRAPH
    remaps: dict[str, list[str]] = field(default_factory=dict)  # node -> ROS remap rules
    procs: list[Proc] = field(default_factory=list)
    stuck: list[str] = field(default_factory=list)  # nodes killed after their work was done
    hold_fds: tuple[int, ...] = ()  # the --out lock: every node holds it too (rundir)
    liveness: Liveness | None = None  # None: no heartbeat watch (a test's own graph)

    def overrides_file(self) -> Path:
        """A second parameters file with the runner's values (seed, paths, overrides) in
        node blocks: it comes after the scenario, so it wins even over the scenario's own node
        block (a `-p name:=value` would not: rcl applies it as `/**`, below a node block)."""
        doc = {}
        for _, _, node in self.graph:
            values = {name: yaml.safe_load(value)  # typed as `-p name:=value` would be
                      for name, value in self.overrides.get(node, {}).items()}
            if self.seed is not None:
                values["seed"] = self.seed
            if values:
                doc[node] = {"ros__parameters": nest(values)}
        path = self.out / "logs" / "runner_overrides.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return path

    def start(self, env: dict[str, str]) -> None:
        (self.out / "logs").mkdir(parents=True, exist_ok=True)
        extra = self.overrides_file()
        with signals_held():
            self._start_all(env, extra)

    def _start_all(self, env: dict[str, str], extra: Path) -> None:
        for package, exe, node in self.graph:
            args = [str(executable(package, exe)), *self.ros_args(node, extra)]
            log_path = self.out / "logs" / f"{node}.log"
            log = open(log_path, "w")  # noqa: SIM115
            popen = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True,  # Ctrl-C reaches the runner only
                                     pass_fds=self.hold_fds,
                                     preexec_fn=_child_setup(self.batch))
            self.procs.append(Proc(node, popen, log, log_path))

    def ros_args(self, node: str, extra: Path) -> list[str]:
        """A node's --ros-args: the scenario, then the runner's overrides, its remaps and its
        SROS2 enclave (used where security is enabled: ROS_SECURITY_ENABLE=true with a
        keystore, on an apt install; the pip Fast DDS has no security plugins)."""
        args = ["--ros-args", "--params-file", str(self.scenario.resolve()),
                "--params-file", str(extra.resolve())]
        for rule in self.remaps.get(node, []):
            args += ["--remap", rule]
        return [*args, "--enclave", f"{ENCLAVE_ROOT}/{node}"]

    def proc(self, node: str) -> Proc:
        return next(p for p in self.procs if p.node == node)

    def watch(self) -> None:
        """Until the calibration node exits: progress, and any other node's death."""
        calibration = self.proc("calibration_node")
        deadline = time.monotonic() + self.timeout_s
        offset = 0
        disk = DiskWatch(self.out)
        while True:
            early_signals.raise_if_interrupted()  # one an import swallowed while starting
            offset = self._read_progress(calibration.log_path, offset)
            code = calibration.popen.poll()
            if code is not None:
                self._read_progress(calibration.log_path, offset)
                if code != 0 and disk.full():  # which node's write fails first is a race
                    raise RunError(self._death(calibration, disk_full=True))
                if code != 0:
                    raise RunError(f"calibration_node failed (exit {code}): "
                                   f"{self._last_error(calibration.log_path)}"
                                   + self._driver_report() + disk.note())
                return
            for p in self.procs:
                if p is not calibration and p.popen.poll() is not None:
                    raise RunError(self._death(p, disk.full()) + disk.note())
            if self.liveness is not None:
                self.liveness.check(self.procs)
            disk.check()
            if time.monotonic() > deadline:
                raise RunError(f"run timed out after {self.timeout_s} s")
            time.sleep(0.1)

    def _death(self, p: Proc, disk_full: bool = False) -> str:
        """One line on a node that ended during the run: a full disk (its exit code says so,
        or the disk is full now) first, as its log may be empty, being on that disk."""
        code = p.popen.returncode
        if code == diskspace.EXIT_DISK_FULL or (disk_full and code != 0):
            return (f"disk full: {p.node} could not write under {self.out} and stopped (exit "
                    f"{code}: {self._last_error(p.log_path)}); what it wrote before stays "
                    f"readable; see {p.log_path}")
        return (f"{p.node} died (exit {code}) during the run: {self._last_error(p.log_path)}; "
                f"see {p.log_path}")

    def _read_progress(self, path: Path, offset: int) -> int:
        with open(path) as fh:
            fh.seek(offset)
            text = fh.read()
        end = text.rfind("\n") + 1
        for line in text[:end].splitlines():
            progress = log_lines.parse_progress(line)
            if progress and self.on_progress:
                self.on_progress(progress)
        return offset + len(text[:end].encode())

    def _driver_report(self) -> str:
        """The table driver's last error, if it logged one: a calibration that fails for
        want of data often fails because the controller went away."""
        driver = [p for p in self.procs if p.node == "acutrol_driver"]
        if not driver:
            return ""
        lines = driver[0].log_path.read_text(errors="replace").splitlines()
        errors = [ln.strip() for ln in lines if "[ERROR]" in ln or "Traceback" in ln]
        return f"; acutrol_driver: {errors[-1]}" if errors else ""

    @staticmethod
    def _last_error(path: Path) -> str:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
        errors = [ln for ln in lines if "error" in ln.lower() or "Traceback" in ln]
        return (errors or lines or ["(no output)"])[-1].strip()

    def stop(self, graceful: bool) -> None:
        """Graceful: the sources end first and each node drains and exits: in sim time
        through the clock master's end of stream, at wall time (no clock master) by a SIGTERM
        to each source, the recorder last. Otherwise SIGTERM to all. Whatever is still alive
        after the timeout is killed."""
        recorder = [p for p in self.procs if p.node == "recorder_node"]
        if not graceful:
            self._end(self.procs, self.procs)
        elif any(p.node == "lab_env_node" for p in self.procs):
            self._end([self.proc("lab_env_node")], self.procs)
        else:
            sources = [p for p in self.procs if p not in recorder]
            self._end(sources, sources)
            self._end(recorder, recorder)
        for p in self.procs:
            p.log.close()

    def _end(self, signalled: list[Proc], waited: list[Proc], timeout_s: float = 20.0) -> None:
        """SIGTERM to `signalled`, then wait for `waited` (SIGTERM again, then SIGKILL). A node
        whose log ends its work (`RESOURCES ... exit=0`, printed after its bag or results
        were closed) but whose process does not go is killed after STUCK_EXIT_S and noted
        in `stuck`: a teardown that hangs, not a failed node."""
        for p in signalled:
            _stop_signal(p)
        deadline = time.monotonic() + timeout_s
        for p in waited:
            while p.popen.poll() is None and time.monotonic() < deadline:
                finished = finished_at(p.log_path)
                if finished is not None and time.monotonic() - finished > STUCK_EXIT_S:
                    p.popen.kill()
                    p.popen.wait()
                    self.stuck.append(p.node)
                    break
                time.sleep(0.05)
            if p.popen.poll() is None:
                _stop_signal(p)
                try:
                    p.popen.wait(timeout=3.0)
                except subprocess.TimeoutExpired:
                    p.popen.kill()
                    p.popen.wait()

    def stuck_note(self) -> str:
        what = {"recorder_node": "its bag was closed"}
        return "; ".join(f"{node} did not exit after {what.get(node, 'its work was done')}: "
                         "killed" for node in self.stuck)


def _stop_signal(p: Proc) -> None:
    """SIGTERM, then SIGCONT: a node ends gracefully on either SIGINT or SIGTERM (run_node;
    from its package's import on, labtwin.early_signals holds it), and a process still in the
    interpreter's start-up has it pending (blocked since its fork: _child_setup) until its
    package's import, which then ends it at once. SIGCONT wakes a stopped node so that it
    can end too."""
    if p.popen.poll() is None:
        p.popen.send_signal(signal.SIGTERM)
        p.popen.send_signal(signal.SIGCONT)


class Liveness:
    """Every node's heartbeat (labtwin.heartbeat, once a second from its executor): a node
    whose last beat is older than `lease_s` (`startup_s` before its first) has stopped
    making progress, and the run fails naming it and its process state. A node that has
    printed its final line is ending (the stuck-exit rule of Run._end applies instead)."""

    def __init__(self, directory: Path, lease_s: float, startup_s: float) -> None:
        self.directory, self.lease_s, self.startup_s = directory, lease_s, startup_s
        self.stopped_since: dict[str, float] = {}  # node -> when its process was seen stopped

    @classmethod
    def of(cls, checked: dict[str, dict], out: Path) -> Liveness:
        """The calibration's own stall rule: a node is named within stall_timeout_s (the
        lease is half of it, at least LEASE_MIN_S), before the calibration's data watchdog
        (which names topics, not processes) fires."""
        calibration = checked["calibration_node"]
        lease = max(LEASE_MIN_S, 0.5 * calibration["stall_timeout_s"])
        return cls(out / "logs" / "heartbeat", lease,
                   max(lease, calibration["startup_timeout_s"]))

    def check(self, procs: list[Proc]) -> None:
        now = time.time()
        for p in procs:
            if p.popen.poll() is not None:
                continue
            silent, limit, what = self._silence(p, now)
            if silent > limit and finished_at(p.log_path) is None:  # not ending: stuck
                raise RunError(f"{p.node} stopped making progress: {what} for {silent:.1f} s "
                               f"(limit {limit:g} s, from calibration_node.stall_timeout_s / "
                               f"startup_timeout_s); process {p.popen.pid} is "
                               f"{heartbeat.process_state(p.popen.pid)}; see {p.log_path}")

    def _silence(self, p: Proc, now: float) -> tuple[float, float, str]:
        """(seconds without progress, their limit, what is missing). A stopped process
        (SIGSTOP) counts from when it was first seen stopped, even before its first beat."""
        if heartbeat.process_state(p.popen.pid).startswith("stopped"):
            return now - self.stopped_since.setdefault(p.node, now), self.lease_s, "stopped"
        self.stopped_since.pop(p.node, None)
        beat = heartbeat.last_beat(self.directory, p.node)
        if beat is None:
            return now - p.started, self.startup_s, "no first heartbeat"
        return now - beat, self.lease_s, "no heartbeat"


LEASE_MIN_S = 2.0  # two missed beats: below that a loaded host's timer jitter would count


class DiskWatch:
    """The free space under --out, once a second: the run stops while
    diskspace.RESERVE_BYTES are still free, so the recorder can close its bag whole."""

    def __init__(self, out: Path, period_s: float = 1.0) -> None:
        self.out, self.period_s, self.next = out, period_s, 0.0

    def check(self) -> None:
        if time.monotonic() < self.next:
            return
        self.next = time.monotonic() + self.period_s
        free = diskspace.free_bytes(self.out)
        if free < diskspace.RESERVE_BYTES:
            raise RunError(f"disk full: {diskspace.mib(free)} left under {self.out} (the run "
                           f"stops below {diskspace.mib(diskspace.RESERVE_BYTES)}, so that the "
                           "bag closes whole)")

    def full(self) -> bool:
        """Below the reserve now (a node's failed write is then the full disk's doing)."""
        return diskspace.free_bytes(self.out) < diskspace.RESERVE_BYTES

    def note(self) -> str:
        """A word on the disk for a node's death: its log may say nothing, being on it."""
        free = diskspace.free_bytes(self.out)
        if free >= diskspace.RESERVE_BYTES:
            return ""
        return f"; the disk is full ({diskspace.mib(free)} left under {self.out})"


STUCK_EXIT_S = 8.0  # after a node's final RESOURCES line (its own exit guard: 5 s)
_FINISHED: dict[Path, float] = {}  # log -> when the runner first saw its final line


def finished_at(log_path: Path) -> float | None:
    """When (monotonic) the runner first saw `RESOURCES ... exit=0` in this node's log:
    the node finished its work cleanly; None while it has not."""
    if log_path in _FINISHED:
        return _FINISHED[log_path]
    try:
        with open(log_path, "rb") as fh:
            fh.seek(max(0, fh.seek(0, os.SEEK_END) - 4096))
            tail = fh.read().decode(errors="replace")
    except OSError:
        return None
    if log_lines.finished_cleanly(tail):
        _FINISHED[log_path] = time.monotonic()
        return _FINISHED[log_path]
    return None


def write_status(out: Path, status: str, reason: str = "") -> None:
    """DIR/status.yaml: running, stopping (a fault was noticed, the nodes are being stopped),
    completed, failed or interrupted, and why. Only a completed run has a results.yaml."""
    doc = {"status": status, "reason": reason, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
           **rundir.me()}  # the runner's pid: a later command tells a dead run (rundir)
    rundir.write_status_file(out, doc)


def make_out_dir(out: Path) -> None:
    """--out as a writable directory (made with its parents), or RunError in one line: an
    existing file in the way, a parent that cannot be made, no write permission."""
    if out.exists() and not out.is_dir():
        raise RunError(f"--out {out} exists and is not a directory: expected a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"--out {out} cannot be made: {exc.strerror} "
                       f"({exc.filename or out}): expected a writable directory") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise RunError(f"--out {out} is not writable: expected a writable directory")


def run(scenario: Path, out: Path, seed: int | None = None,
        on_progress: Callable[[dict], None] | None = None,
        overrides: dict[str, dict[str, str]] | None = None,
        augment: Callable[[dict], None] | None = None) -> dict:
    """Run one scenario end to end; returns the results document. Raises RunError.
    `augment(doc)` adds to the document before results.yaml and the report are written
    (labtwin study: the influence block), so they are written once."""
    check_seed(seed)
    checked = validate_scenario(scenario)
    make_out_dir(out)
    lock = take_out_dir(out)  # before any process starts, held until the run ends
    try:
        return _run_in(scenario, out, checked, seed, on_progress, overrides, lock.fileno(),
                       augment)
    finally:
        lock.close()


def take_out_dir(out: Path) -> IO[str]:
    """The --out directory's lock (labtwin_cli.rundir), and a word on a dead runner's run."""
    try:
        lock = rundir.take(out)
    except rundir.DirectoryBusy as exc:
        raise RunError(str(exc)) from None
    note = rundir.dead_run(out)
    if note:
        print(f"labtwin run: {note}", file=sys.stderr)
    return lock


def _run_in(scenario: Path, out: Path, checked: dict[str, dict], seed: int | None,
            on_progress: Callable[[dict], None] | None,
            overrides: dict[str, dict[str, str]] | None, lock_fd: int,
            augment: Callable[[dict], None] | None = None) -> dict:
    """run() once the directory is held (`lock_fd`: the nodes inherit it, so the directory
    stays taken until the last of them is gone, even after the runner's death)."""
    for stale in ("results.yaml", "bag"):
        if (out / stale).exists():
            raise RunError(f"{out / stale} exists: choose a new --out directory")
    node_overrides = {"recorder_node": {"bag_path": str(out / "bag")},
                      "calibration_node": {"results_path": str(out / "calibration.yaml"),
                                           # at wall time: the bag holds the streams from
                                           # before the first command (calibration_node)
                                           "wait_for_recorder": "true",
                                           **keep_schedule_file(scenario, checked, out)}}
    for node, values in (overrides or {}).items():
        node_overrides.setdefault(node, {}).update(values)
    recorder_mount(scenario, checked, node_overrides)
    # The scenario travels with its bag: `labtwin calibrate` reads the surveyed lab from it.
    if scenario.resolve() != (out / "scenario.yaml").resolve():
        shutil.copyfile(scenario, out / "scenario.yaml")
    check_disk_before(out, checked)
    write_status(out, "running")
    the_run = Run(scenario, out, seed, node_overrides, on_progress,
                  batch=flat_out(checked, node_overrides), graph=graph_of(checked),
                  remaps=remaps(checked), hold_fds=(lock_fd,),
                  liveness=Liveness.of(checked, out))
    graph_done = False
    try:
        doc = _run_graph(the_run)
        graph_done = True
        if augment is not None:
            augment(doc)
        write_results(the_run.out, doc, the_run.scenario)
    except KeyboardInterrupt:
        what = ("after every node had finished: the bag is complete, the report may not be"
                if graph_done else "every node stopped, the bag closed"
                if (out / "bag").exists() else "every node stopped before the bag was begun")
        write_status(out, "interrupted", f"Ctrl-C: {what}")
        raise RunInterrupted(f"interrupted (Ctrl-C): {what}") from None
    except (RunError, results.ResultsError) as exc:
        write_status(out, "failed", str(exc))
        raise
    except OSError as exc:  # results.yaml or the report could not be written
        reason = diskspace.disk_error(exc) or exc.strerror or str(exc)
        message = f"cannot write {exc.filename or out}: {reason}"
        write_status(out, "failed", message)
        raise RunError(message) from None
    note = the_run.stuck_note()  # the bag and results are complete: not a failed run
    if note:
        print(f"labtwin run: warning: {note}", file=sys.stderr)
    write_status(out, "completed", note)
    return doc


def write_results(out: Path, doc: dict, scenario: Path) -> None:
    """A run's results.yaml and report (report.md and its figures)."""
    (out / "results.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    report.write(out, doc, scenario)


# Bag bytes per sample of sample_rate_hz, all topics (measured: tiny.yaml's twin bag, 12.6 MB
# for 9529 samples; a real lab's bag has no truth topics, /imu/data and /joint_states only).
BAG_BYTES_PER_SAMPLE = {"twin": 1300, "real_lab": 600}


def check_disk_before(out: Path, checked: dict[str, dict], free: int | None = None) -> None:
    """Refuse a run that cannot fit in `free` bytes (default: what the disk of `out` has):
    the averaging windows alone (a lower bound of the bag: moves and settling come on top),
    plus the reserve the run stops at."""
    from calibration_node.plan import checked_steps

    calibration = checked["calibration_node"]
    window_s = sum(step.window_s for step in checked_steps(calibration))
    graph = checked[RUN_SECTION]["graph"]
    needed = (window_s * calibration["sample_rate_hz"] * BAG_BYTES_PER_SAMPLE[graph]
              + diskspace.RESERVE_BYTES)
    free = diskspace.free_bytes(out) if free is None else free
    if free < needed:
        raise RunError(f"disk full: {diskspace.mib(free)} free under {out}, the bag needs at "
                       f"least {diskspace.mib(needed)} ({window_s:g} s of averaging windows at "
                       f"{calibration['sample_rate_hz']:g} Hz, ~{BAG_BYTES_PER_SAMPLE[graph]} "
                       f"bytes per sample, and a {diskspace.mib(diskspace.RESERVE_BYTES)} "
                       "reserve)")


MOUNT = ("uut.mount_rpy_deg", "uut.lever_arm_m")


def recorder_mount(scenario: Path, checked: dict[str, dict],
                   node_overrides: dict[str, dict[str, str]]) -> None:
    """The UUT mount of the bag's TF (recorder_node.uut.*): the twin's true mount
    (turntable_node), on a real lab the calibration's assumed one; a recorder_node block
    that sets its own keeps it."""
    source = "turntable_node" if "turntable_node" in checked else "calibration_node"
    own = load_scenario(scenario).get("recorder_node", {})
    recorder = node_overrides.setdefault("recorder_node", {})
    for key in MOUNT:
        if key not in own and key not in recorder and source in checked:
            given = node_overrides.get(source, {}).get(key)
            values = checked[source][key] if given is None else yaml.safe_load(given)
            recorder[key] = str([float(v) for v in values])  # a ROS double array


def remaps(checked: dict[str, dict]) -> dict[str, list[str]]:
    """A real lab's IMU topic: calibration and recorder read it as /imu/data (the bag keeps
    the calibration's names, so `labtwin calibrate` reads it as any other)."""
    topic = checked[RUN_SECTION]["imu_topic"]
    if topic == IMU_DATA:
        return {}
    return {node: [f"{IMU_DATA}:={topic}"] for node in ("calibration_node", "recorder_node")}


def keep_schedule_file(scenario: Path, checked: dict[str, dict], out: Path) -> dict[str, str]:
    """The calibration node's schedule file for this run: its absolute path (the nodes find
    the file wherever it was found), and a relative one copied into the run directory at
    the same relative path next to the scenario copy, so `labtwin calibrate` of the bag finds
    it later from anywhere."""
    doc = load_scenario(scenario)
    given = doc.get("calibration_node", doc["/**"]).get("schedule_file") or ""
    found = checked["calibration_node"]["schedule_file"]
    if not given:
        return {}
    copy = out / given
    inside = not Path(given).is_absolute() and ".." not in Path(given).parts
    if inside and copy.resolve() != Path(found).resolve():
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(found, copy)
    return {"schedule_file": found}


def _run_graph(the_run: Run) -> dict:
    """Start, watch and stop the processes; the results document of a clean run."""
    # a real lab runs on the user's ROS domain, where the IMU driver publishes
    lease = None if the_run.graph == REAL_LAB_GRAPH else DomainLease()
    try:
        the_run.start(graph_env(lease and lease.domain, the_run.out / "logs"))
        the_run.watch()
    except BaseException as exc:  # a dead node, a timeout or Ctrl-C: stop every process first
        write_status(the_run.out, "stopping", str(exc) or type(exc).__name__)
        the_run.stop(graceful=False)
        raise
    else:
        the_run.stop(graceful=True)
    finally:
        # a killed node leaves its shared-memory segments behind: removed while the domain is
        # still this run's (a run that leases it next would open its ports and lock them),
        # those of a run shorter than the age guard too
        shm.clean(wait_young=True)
        if lease is not None:
            lease.release()
    out = the_run.out
    failed = [p for p in the_run.procs
              if p.popen.returncode != 0 and p.node not in the_run.stuck]
    if failed:
        raise RunError("; ".join(
            the_run._death(p) if p.popen.returncode == diskspace.EXIT_DISK_FULL  # the tail
            else f"{p.node} exited {p.popen.returncode} while stopping: "
                 f"{Run._last_error(p.log_path)}" for p in failed) + f"; see {out / 'logs'}")
    return results.assemble(out / "calibration.yaml", out / "bag", the_run.scenario,
                            the_run.seed)


def main_run(scenario: str, out: str | None, seed: int | None) -> int:
    """CLI entry of `labtwin run`: progress on the terminal, one line per error."""
    from labtwin_cli.progress import ProgressView

    scenario_path = Path(scenario)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out_path = Path(out) if out else Path("runs") / f"{scenario_path.stem}-{stamp}"
    view = ProgressView()
    try:
        with view:
            doc = run(scenario_path, out_path, seed, view.update)
    except RunInterrupted as exc:
        partial = f"; partial bag in {out_path / 'bag'}" if (out_path / "bag").exists() else ""
        print(f"labtwin run: INTERRUPTED: {exc}{partial}", file=sys.stderr)
        return 130
    except (RunError, ParameterError, results.ResultsError) as exc:
        print(f"labtwin run: FAILED: {exc}", file=sys.stderr)
        return 1
    print(results.summary(doc, out_path))
    return 0
