"""Fixtures of the node-graph tests (the harness itself is in harness.py)."""

from __future__ import annotations

import fcntl
import math
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from harness import ACCEL_DEG, DATA, RATE_DEG, Harness, leased_harness
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin_cli.runner import run
from turntable_node.acl_controller import AclController
from turntable_node.acl_tcp import AclServer
from turntable_node.servo import AxisLimits, AxisServo


def shared_run(tmp_path_factory, name: str, scenario: Path) -> Path:
    """`labtwin run SCENARIO` once per pytest run, also across pytest-xdist workers: the
    first worker that asks runs it (under an flock in the run's common temp dir), the others
    wait for it and read the same directory."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # .../pytest-N/popen-gwK: pytest-N is the run's, shared
    out, done = base / f"shared-{name}" / "run", base / f"shared-{name}.done"
    with open(base / f"shared-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            if out.exists():
                pytest.fail(f"the shared run {name} failed in another worker: see {out}")
            out.parent.mkdir(exist_ok=True)
            run(scenario, out)
            done.touch()
    return out


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """One `labtwin run tests/data/tiny.yaml` for every test that only reads a finished
    run (its bag, results.yaml, logs): the run directory. Readers must not write into it."""
    return shared_run(tmp_path_factory, "tiny", DATA / "tiny.yaml")


@pytest.fixture(scope="session")
def tactical_run(tmp_path_factory) -> Path:
    """The same for tests/data/tiny_tactical.yaml (a graded, noisy IMU)."""
    return shared_run(tmp_path_factory, "tactical", DATA / "tiny_tactical.yaml")


@pytest.fixture
def ros() -> Iterator[Harness]:
    with leased_harness() as harness:
        yield harness


@pytest.fixture
def ros_events() -> Iterator[Harness]:
    """`ros` on an EventsExecutor, as a node process spins: for tests whose nodes must keep
    up with a real-time stream on a loaded host."""
    with leased_harness(events=True) as harness:
        yield harness


@pytest.fixture
def emulator() -> Iterator[AclServer]:
    """The ACL emulator on a free port of 127.0.0.1, over a fast table."""
    servos = {n: AxisServo(AxisLimits(math.radians(RATE_DEG), math.radians(ACCEL_DEG)))
              for n in JOINT_NAMES}
    server = AclServer(AclController(servos), port=0)
    server.start()
    yield server
    server.stop()
