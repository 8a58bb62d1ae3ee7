"""Fixtures of the node-graph tests (the harness itself is in harness.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy

from harness import DATA, Harness
from labtwin_cli.runner import DomainLease, run


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """One `labtwin run tests/data/tiny.yaml` for every test that only reads a finished
    run (its bag, results.yaml, logs): the run directory. Readers must not write into it."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    run(DATA / "tiny.yaml", out)
    return out


@pytest.fixture(scope="session")
def tactical_run(tmp_path_factory) -> Path:
    """The same for tests/data/tiny_tactical.yaml (a graded, noisy IMU)."""
    out = tmp_path_factory.mktemp("tactical") / "run"
    run(DATA / "tiny_tactical.yaml", out)
    return out


@pytest.fixture
def ros() -> Iterator[Harness]:
    lease = DomainLease(first=120, last=220)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain)
    harness = Harness(context)
    try:
        yield harness
    finally:
        for node in harness.nodes:
            harness.executor.remove_node(node)
            node.destroy_node()
        harness.executor.shutdown()
        rclpy.try_shutdown(context=context)
        lease.release()
