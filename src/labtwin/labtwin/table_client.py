"""A client of the /turntable/* services (the ROS side of labtwin.table_interface), in the
manner of nav2_simple_commander's BasicNavigator: the calibration node, the tests and
examples/table_bringup.py use it. One client reads the twin's turntable_node and
acutrol_driver (the ACUTROL3000) alike (docs/topics-and-qos.md).

`TableClient` holds the four service clients of one rclpy Node (service_qos). Its `*_async`
methods send and return the rclpy Future of the answer; its blocking methods (`move`,
`spin`, `stop`, `status`, `call`, `wait_for_table`, `wait_for_status`) spin the node until
the answer (rclpy.spin_until_future_complete on the node's executor, or on one of the
client's own while no executor has the node), raise `TableTimeout` naming the service and
the time waited, and, unless `check=False`, raise `TableRefused` with the table's reason.

Never call a blocking method from inside a callback of an executor that spins this node
(it would spin that executor from within itself); with `spun_elsewhere=True` (another
thread spins the node) they only wait. A command that must take effect exactly once, even
when its answer is late: labtwin.table_command."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

from lab_interfaces.srv import GetAxesStatus, MoveAxes, SpinAxis, StopAxes
from labtwin import ros_common as rc
from labtwin.angles import wrap_angle
from labtwin.topics import SRV_MOVE, SRV_SPIN, SRV_STATUS, SRV_STOP

# the four services: short name -> (type, name)
SERVICES: dict[str, tuple[type, str]] = {"move": (MoveAxes, SRV_MOVE),
                                         "spin": (SpinAxis, SRV_SPIN),
                                         "stop": (StopAxes, SRV_STOP),
                                         "status": (GetAxesStatus, SRV_STATUS)}
DEFAULT_TIMEOUT_S = 10.0  # a blocking call's wait for the service and its answer
POLL_S = 0.02  # the longest one spin (or, spun elsewhere, one sleep) of a blocking wait
STATUS_POLL_S = 0.05  # wait_for_status: between two status reads


class TableError(RuntimeError):
    """A table call that did not succeed."""


class TableTimeout(TableError):
    """No answer (or no service, or not the status waited for) within the time waited;
    names the service. `message` replaces the "no answer from ..." text."""

    def __init__(self, service: str, waited_s: float, detail: str,
                 message: str | None = None) -> None:
        super().__init__(message or f"no answer from {service} after {waited_s:.1f} s ({detail})")
        self.service, self.waited_s, self.detail = service, waited_s, detail


class TableRefused(TableError):
    """The table answered success = false: `reason` is its reason, word for word."""

    def __init__(self, name: str, request: object, reason: str) -> None:
        super().__init__(f"turntable refused {name} {request}: {reason}")
        self.name, self.request, self.reason = name, request, reason


def move_request(positions: Mapping[str, float] | Sequence[float],
                 axes: Sequence[str] = ()) -> MoveAxes.Request:
    """Move `axes` to `positions` (rad); a mapping axis -> position names both; no axes
    with three positions: every axis (outer, middle, inner)."""
    if isinstance(positions, Mapping):
        axes, positions = list(positions), list(positions.values())
    return MoveAxes.Request(axes=list(axes), positions=[float(p) for p in positions])


def spin_request(axis: str, rate: float) -> SpinAxis.Request:
    """Spin `axis` at `rate` (rad/s)."""
    return SpinAxis.Request(axis=axis, rate=float(rate))


def stop_request(axes: Sequence[str] = ()) -> StopAxes.Request:
    """Bring `axes` (none: every axis) to rest."""
    return StopAxes.Request(axes=list(axes))


class TableClient:
    """The /turntable/* services seen from `node`. `prefix` goes before every service name
    (a table on remapped names, e.g. "/ref" for /ref/turntable/move_axes); `timeout_s`
    bounds each blocking call unless the call names its own."""

    def __init__(self, node: Node, prefix: str = "", timeout_s: float = DEFAULT_TIMEOUT_S,
                 spun_elsewhere: bool = False) -> None:
        self.node, self.timeout_s, self.spun_elsewhere = node, timeout_s, spun_elsewhere
        srv_qos = rc.service_qos()  # a deep queue: no answer of a burst lost (ros_common)
        self.clients = {name: node.create_client(srv_type, prefix + srv_name,
                                                 qos_profile=srv_qos)
                        for name, (srv_type, srv_name) in SERVICES.items()}
        self._own_executor: Executor | None = None

    def service(self, name: str) -> str:
        """The full name of service `name` (move, spin, stop, status)."""
        return self.clients[name].srv_name

    def missing(self) -> list[str]:
        """The services not available (yet)."""
        return [c.srv_name for c in self.clients.values() if not c.service_is_ready()]

    # --- async: send, return the Future of the answer ------------------------------------------
    def call_async(self, name: str, request: object) -> Future:
        return self.clients[name].call_async(request)

    def move_async(self, positions: Mapping[str, float] | Sequence[float],
                   axes: Sequence[str] = ()) -> Future:
        return self.call_async("move", move_request(positions, axes))

    def spin_async(self, axis: str, rate: float) -> Future:
        return self.call_async("spin", spin_request(axis, rate))

    def stop_async(self, axes: Sequence[str] = ()) -> Future:
        return self.call_async("stop", stop_request(axes))

    def status_async(self) -> Future:
        return self.call_async("status", GetAxesStatus.Request())

    # --- blocking -----------------------------------------------------------------------------
    def call(self, name: str, request: object, timeout_s: float | None = None,
             check: bool = True) -> Any:
        """Send `request` to service `name` once it is available and wait for the answer,
        both within `timeout_s`. check: raise TableRefused on success = false."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        client = self.clients[name]
        started = time.monotonic()
        if not self.spin_until(client.service_is_ready, timeout_s):
            raise TableTimeout(client.srv_name, timeout_s, "not available")
        future = client.call_async(request)
        if not self.wait(future, timeout_s - (time.monotonic() - started)):
            client.remove_pending_request(future)
            raise TableTimeout(client.srv_name, time.monotonic() - started,
                               f"the request sent, timeout {timeout_s:g} s")
        response = future.result()
        if check and name != "status" and not response.success:
            raise TableRefused(name, request, response.reason)
        return response

    def move(self, positions: Mapping[str, float] | Sequence[float], axes: Sequence[str] = (),
             timeout_s: float | None = None, check: bool = True) -> MoveAxes.Response:
        """Accepted: the move has begun (wait_for_status(at_target ...) for its end)."""
        return self.call("move", move_request(positions, axes), timeout_s, check)

    def spin(self, axis: str, rate: float, timeout_s: float | None = None,
             check: bool = True) -> SpinAxis.Response:
        return self.call("spin", spin_request(axis, rate), timeout_s, check)

    def stop(self, axes: Sequence[str] = (), timeout_s: float | None = None,
             check: bool = True) -> StopAxes.Response:
        return self.call("stop", stop_request(axes), timeout_s, check)

    def status(self, timeout_s: float | None = None) -> GetAxesStatus.Response:
        return self.call("status", GetAxesStatus.Request(), timeout_s)

    def wait_for_table(self, timeout_s: float | None = None) -> None:
        """Until all four services are available; TableTimeout names those that are not."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        if not self.spin_until(lambda: not self.missing(), timeout_s):
            raise TableTimeout(", ".join(self.missing()), timeout_s, "not available")

    def wait_for_status(self, condition: Callable[[GetAxesStatus.Response], bool], what: str,
                        timeout_s: float | None = None) -> GetAxesStatus.Response:
        """Read the status until `condition` holds for it (returned); TableTimeout says
        `what` was waited for."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        while not condition(status := self.status(max(deadline - time.monotonic(), POLL_S))):
            if time.monotonic() >= deadline:
                service = self.service("status")
                raise TableTimeout(service, timeout_s, what, f"{service} never showed {what} "
                                   f"within {timeout_s:g} s")
            self.spin_until(lambda: False, STATUS_POLL_S)
        return status

    # --- spinning -----------------------------------------------------------------------------
    def wait(self, future: Future, timeout_s: float) -> bool:
        """Whether `future` is done within `timeout_s` (the node spun meanwhile)."""
        executor = self._executor()
        if executor is None or timeout_s <= 0.0:
            return self.spin_until(future.done, timeout_s)
        rclpy.spin_until_future_complete(self.node, future, executor, timeout_sec=timeout_s)
        return future.done()

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Spin the node until done() (True) or `timeout_s` has passed (False)."""
        deadline = time.monotonic() + timeout_s
        executor = self._executor()
        while not done():
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            if executor is None:
                time.sleep(min(POLL_S, left))
            else:
                executor.spin_once(timeout_sec=min(POLL_S, left))
        return True

    def _executor(self) -> Executor | None:
        """The executor that has the node, else the client's own (the node added to it);
        None when another thread spins the node."""
        if self.spun_elsewhere:
            return None
        if self.node.executor is None:
            self._own_executor = SingleThreadedExecutor(context=self.node.context)
            self._own_executor.add_node(self.node)
        return self.node.executor


def at_target(status: GetAxesStatus.Response, targets: Mapping[str, float],
              position_tol: float) -> bool:
    """Every axis of `targets` (rad) settled in position mode within `position_tol` (rad)."""
    index = {axis: k for k, axis in enumerate(status.axes)}
    return all(axis in index and status.modes[index[axis]] == "position"
               and status.settled[index[axis]]
               and abs(float(wrap_angle(target - status.position[index[axis]]))) <= position_tol
               for axis, target in targets.items())


def at_rate(status: GetAxesStatus.Response, axis: str, rate: float, rate_tol: float) -> bool:
    """`axis` settled in rate mode within `rate_tol` of `rate` (rad/s)."""
    k = list(status.axes).index(axis) if axis in status.axes else None
    return (k is not None and status.modes[k] == "rate" and status.settled[k]
            and math.isclose(status.velocity[k], rate, rel_tol=0.0, abs_tol=rate_tol))


def at_rest(status: GetAxesStatus.Response, rate_tol: float) -> bool:
    """Every axis reported, settled out of rate mode, no faster than `rate_tol` (rad/s)."""
    return bool(status.axes) and all(
        mode != "rate" and settled and abs(v) <= rate_tol
        for mode, settled, v in zip(status.modes, status.settled, status.velocity))
