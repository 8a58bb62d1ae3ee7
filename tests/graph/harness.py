"""In-process harness for node tests: real rclpy, a Context of its own per test, a
SingleThreadedExecutor on it, discovery limited to this machine on a leased domain."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from labtwin_cli.runner import DomainLease  # noqa: E402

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


