"""Test-wide ROS 2 isolation: logs in a temp dir, and every in-process test on a ROS domain
leased for this test process only (spawn.DomainLease), so parallel runs never meet.
Also the run's host-speed factor (tests/slowness.py): measured once, before any test."""

from __future__ import annotations

import os
import signal
import tempfile

import pytest

import slowness
from labtwin import early_signals

os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="labtwin-roslog-"))
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.pop("ROS_LOCALHOST_ONLY", None)


def pytest_configure(config) -> None:
    # measured here, in the environment for xdist workers and subprocesses
    workers = len(config.option.tx) if getattr(config.option, "dist", "no") != "no" else 1
    slowness.factor(parallel=workers)


def pytest_xdist_auto_num_workers(config) -> int:
    """`-n auto`: one worker per core and one more, at most 4. More than one per core as
    much of the suite waits on the wall clock (wall-time calibrations, ACL round trips):
    with two workers on 2 cores the CPUs were idle 60% of the run."""
    return min(4, len(os.sched_getaffinity(0)) + 1)


# The files that take longest (mostly waiting on the wall clock) first: pytest-xdist's
# loadfile hands files out in collection order (--no-loadscope-reorder: else the files with
# the most tests go first), and one of these started last would leave a worker running alone
# at the end (the 15 slowest tests are printed by every run).
LONGEST_FIRST = ("test_wall_lab.py", "test_hardware_graph.py", "test_study.py",
                 "test_calibration_hardware.py", "test_runner.py", "test_montecarlo.py",
                 "test_history_runs.py")


def pytest_collection_modifyitems(session, config, items) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: else as found


def pytest_report_header(config) -> str:
    return (f"host slowness: {slowness.factor():.2f} (LABTWIN_HOST_SLOWNESS; 1.0 = the "
            f"reference machine, wall-clock bounds of the tests are multiplied by it; "
            f"measured with one loop per xdist worker at once)")


@pytest.fixture(scope="session")
def host_slowness() -> float:
    """The host-speed factor (>= 1): multiply a wall-clock bound that is a test's point."""
    return slowness.factor()


@pytest.fixture
def own_signal_handlers():
    """For a test that calls labtwin_cli.cli.main in-process: it installs its Ctrl-C
    handlers in this process, and pytest's are put back after; the interrupts it recorded
    are forgotten (a later in-process run in this worker would take them for its own)."""
    saved = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    yield
    for signum, handler in saved.items():
        signal.signal(signum, handler)
    early_signals.INTERRUPTS.clear()
