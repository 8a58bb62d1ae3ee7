"""Starting the node processes of a run: each the executable `ros2 run` would start, with the
scenario and the runner's overrides as its --params-file, on a ROS domain of its own leased
here (DomainLease) with discovery kept on this machine, and with SIGINT / SIGTERM held through
its start-up. No rclpy here: the spawner only starts processes."""

from __future__ import annotations

import ctypes
import fcntl
import os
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

from labtwin import early_signals, heartbeat
from labtwin_cli.run_errors import RunError
from labtwin_cli.scenario_check import VIEWER, Scenario, remaps

ENCLAVE_ROOT = "/labtwin"  # each node's SROS2 enclave: /labtwin/<node name>
DOMAIN_LOCK_DIR = Path(os.environ.get("LABTWIN_LOCK_DIR", "/tmp"))
# In the pip venv the venv itself is the ROS prefix; a sourced apt install sets its own.
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
PR_SET_PDEATHSIG = 1
STOP_SIGNALS = set(early_signals.STOP_SIGNALS)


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


VIEWER_NICE = 10  # the live view yields the CPU to the graph: ~1/10 of a node's share


def _child_setup(batch: bool, nice: int = 0) -> Callable[[], None]:
    def setup() -> None:
        # SIGINT / SIGTERM stay blocked (Launch.start holds them) through the node's python
        # start-up, which could lose one (labtwin.early_signals): its package's import
        # unblocks them, and one sent meanwhile ends it then. Default dispositions, not an
        # ignore inherited from the runner's parent (`&` in sh ignores SIGINT), which exec
        # keeps and which would discard a stop instead of holding it.
        for signum in STOP_SIGNALS:
            signal.signal(signum, signal.SIG_DFL)
        _die_with_parent()
        if batch:
            batch_scheduling()
        if nice:  # a watcher, not a part of the run (the viewer): it must not slow it
            os.nice(nice)
    return setup


@contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT / SIGTERM wait (blocked, then delivered) while the processes start: a Ctrl-C
    between a fork and its Proc record would leave a node no stop reaches."""
    before = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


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


@dataclass(frozen=True)
class Launch:
    """What a run starts and how: the scenario's graph, each node with its parameters files,
    remaps and enclave, its logs under `out`/logs."""

    scenario: Scenario
    out: Path
    seed: int | None = None
    overrides: dict[str, dict[str, str]] = field(default_factory=dict)
    batch: bool = False  # flat out: every node under SCHED_BATCH (batch_scheduling)
    hold_fds: tuple[int, ...] = ()  # the --out lock: every node holds it too (rundir)
    view: bool = False  # also the live view (labtwin run --view)

    @property
    def processes(self) -> tuple[tuple[str, str, str], ...]:
        """(package, executable, node name) of each process, in the order they start."""
        return ((VIEWER,) if self.view else ()) + self.scenario.graph

    def overrides_file(self) -> Path:
        """A second parameters file with the runner's values (seed, paths, overrides) in
        node blocks: it comes after the scenario, so it wins even over the scenario's own node
        block (a `-p name:=value` would not: rcl applies it as `/**`, below a node block)."""
        doc = {}
        for _, _, node in self.processes:
            values = {name: yaml.safe_load(value)  # typed as `-p name:=value` would be
                      for name, value in self.overrides.get(node, {}).items()}
            if self.seed is not None:
                values["seed"] = self.seed
            if values:
                doc[node] = {"ros__parameters": nest(values)}
        path = self.out / "logs" / "runner_overrides.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        return path

    def start(self, env: dict[str, str], procs: list[Proc]) -> None:
        """Every process of the graph, each appended to `procs` as soon as it is forked (a
        start that fails half-way leaves the started ones there to be stopped)."""
        (self.out / "logs").mkdir(parents=True, exist_ok=True)
        extra = self.overrides_file()
        with signals_held():
            self._start_all(env, extra, procs)

    def _start_all(self, env: dict[str, str], extra: Path, procs: list[Proc]) -> None:
        for package, exe, node in self.processes:
            args = [str(executable(package, exe)), *self.ros_args(node, extra)]
            log_path = self.out / "logs" / f"{node}.log"
            log = open(log_path, "w")  # noqa: SIM115
            popen = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True,  # Ctrl-C reaches the runner only
                                     pass_fds=self.hold_fds,
                                     preexec_fn=_child_setup(
                                         self.batch, VIEWER_NICE if node == VIEWER[2] else 0))
            procs.append(Proc(node, popen, log, log_path))

    def ros_args(self, node: str, extra: Path) -> list[str]:
        """A node's --ros-args: the scenario, then the runner's overrides, its remaps and its
        SROS2 enclave (used where security is enabled: ROS_SECURITY_ENABLE=true with a
        keystore, on an apt install; the pip Fast DDS has no security plugins)."""
        args = ["--ros-args", "--params-file", str(self.scenario.path.resolve()),
                "--params-file", str(extra.resolve())]
        rules = remaps(self.scenario)  # the viewer shows what the recorder records
        for rule in rules.get("recorder_node" if node == VIEWER[2] else node, []):
            args += ["--remap", rule]
        return [*args, "--enclave", f"{ENCLAVE_ROOT}/{node}"]
