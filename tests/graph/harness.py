"""In-process harness for node tests: real rclpy, a Context of its own per test, a
SingleThreadedExecutor on it, discovery limited to this machine on a leased domain."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
import yaml  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from labtwin_cli.spawn import DomainLease, executable, nest  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
DATA = Path(__file__).resolve().parents[1] / "data"


class Harness:
    def __init__(self, context: rclpy.Context, executor=None) -> None:
        self.context = context
        self.executor = executor or SingleThreadedExecutor(context=context)
        self.nodes: list[Node] = []

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def node(self, name: str) -> Node:
        return self.add(Node(name, context=self.context))

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)


@contextmanager
def leased_harness() -> Iterator[Harness]:
    """A Harness on a Context of its own, on a ROS domain leased for it alone (the `ros`
    fixture; also for a second, isolated graph inside one test); torn down on exit."""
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


def call(harness: Harness, client, request):
    """A service call through `client`, spun until answered (asserts both within 10 s)."""
    assert harness.spin_until(client.service_is_ready, 10.0)
    future = client.call_async(request)
    assert harness.spin_until(future.done, 10.0)
    return future.result()


def overrides(values: dict) -> dict:
    """Node options carrying parameter overrides (as a params file would)."""
    return {"parameter_overrides": [Parameter(k, value=v) for k, v in values.items()]}


def process_env(harness: Harness) -> dict[str, str]:
    """The environment of a process that joins `harness`'s graph (its leased domain)."""
    return dict(os.environ, ROS_DOMAIN_ID=str(harness.context.get_domain_id()),
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")


@contextmanager
def node_processes(harness: Harness, log_dir: Path, nodes: dict[str, dict]
                   ) -> Iterator[dict[str, subprocess.Popen]]:
    """The product's own node executables (lib/<package>/<package>, as `labtwin run` starts
    them), one process each on `harness`'s domain: {package: parameters}. Their output goes
    to log_dir/<package>.log; on exit each gets SIGTERM (it ends as it does in a run) and is
    killed if still there after 30 s."""
    procs: dict[str, subprocess.Popen] = {}
    try:
        for package, params in nodes.items():
            params_file = log_dir / f"{package}.params.yaml"
            params_file.write_text(yaml.safe_dump(
                {package: {"ros__parameters": nest(params)}}))
            with open(log_dir / f"{package}.log", "w") as log:
                procs[package] = subprocess.Popen(
                    [str(executable(package, package)), "--ros-args", "--params-file",
                     str(params_file)], env=process_env(harness), stdout=log,
                    stderr=subprocess.STDOUT)
        yield procs
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in procs.values():
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
