"""A table command that takes effect exactly once (`TableCommand`, over a TableClient):
sent, its answer waited for however late; while it is late the table's status is read and
the request sent again only when the status shows it not acting (`command_in_effect`), so a
slow table never executes a command twice and a lost request is still made good. The
calibration node runs its every move and spin this way (calibration_node.table_call)."""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.task import Future

from lab_interfaces.srv import GetAxesStatus
from labtwin import ros_common as rc
from labtwin.angles import wrap_angle
from labtwin.gimbals import NAMES
from labtwin.table_client import TableClient, TableRefused, TableTimeout
from labtwin.table_interface import request_axes


def command_in_effect(name: str, request: Any, status: GetAxesStatus.Response,
                      position_tol: float, rate_tol: float) -> bool:
    """Whether the table's status shows a move / spin / stop request acting (read before
    any resend, so a command is never executed twice): a spinning axis in rate mode nearer
    the commanded rate than half of it, a moved axis in position mode at its target or
    heading for it, a stopped axis out of rate mode."""
    index = {axis: k for k, axis in enumerate(status.axes)}
    if name == "spin":
        k = index.get(request.axis)
        return (k is not None and status.modes[k] == "rate"
                and abs(status.velocity[k] - request.rate) <= 0.5 * abs(request.rate) + rate_tol)
    if name == "stop":
        return all(axis in index and status.modes[index[axis]] != "rate"
                   for axis in request_axes(request.axes, NAMES))
    for axis, target in zip(request_axes(request.axes, NAMES), request.positions):
        k = index.get(axis)
        if k is None or status.modes[k] != "position":
            return False
        offset = float(wrap_angle(target - status.position[k]))
        if abs(offset) > position_tol and status.velocity[k] * offset <= 0.0:
            return False
    return True


class TableCommand:
    """One move / spin / stop that takes effect once. `start()` sends it and returns a
    Future: the table's answer, or TableRefused (its reason), or TableTimeout. After each
    `timeout_s` without the answer the status is read, and the request is sent again only
    when the status answers and shows it not acting (position_tol rad, rate_tol rad/s:
    command_in_effect); after `retries()` status reads without an answer it fails.

    Hooks a subclass may override (calibration_node.table_call does): `retries()` (read at
    each timeout, so it may change meanwhile), `settings()` (the limits as the failure
    names them), `sent()` (each send, resends included), and `succeeded(response)` /
    `failed(error)`, called from the service callback that ends the command (by default
    they settle the Future; an exception in an override reaches the executor, where one in
    a Future's done callback would only be warned about). Blocking: `run()`."""

    def __init__(self, table: TableClient, name: str, request: Any, timeout_s: float,
                 retries: int, position_tol: float, rate_tol: float) -> None:
        self.table, self.name, self.request = table, name, request
        self.timeout_s, self.max_retries = timeout_s, retries
        self.position_tol, self.rate_tol = position_tol, rate_tol
        self.future = Future()
        self.status_reads = self.sends = 0
        self.status: Future | None = None
        self.started = time.monotonic()
        self.timer: Any = None
        self.finished = False
        self.log = table.node.get_logger()

    def retries(self) -> int:
        return self.max_retries

    def settings(self) -> str:
        return f"timeout_s = {self.timeout_s}, retries = {self.retries()}"

    def sent(self) -> None:
        """Called at every send of the request."""

    def start(self) -> Future:
        """Send; the Future's result is the table's answer, or None when the status showed
        the command acting before its answer came."""
        self.started = time.monotonic()
        self.send()
        self.timer = rc.steady_timer(self.table.node, self.timeout_s, self.on_timeout)
        return self.future

    def run(self, give_up_s: float = math.inf) -> Any:
        """Blocking: start() and spin the node until the command has ended (or, after
        `give_up_s`, TableTimeout); its answer, or the error it ended with, raised."""
        future = self.start()
        if not self.table.spin_until(future.done, give_up_s):
            self.finish(error=TableTimeout(self.table.service(self.name), give_up_s,
                                           f"{self.sends} request(s), gave up"))
        return future.result()

    def send(self) -> None:
        self.sends += 1
        self.sent()
        self.table.call_async(self.name, self.request).add_done_callback(self.on_response)

    def finish(self, response: Any = None, error: TableRefused | TableTimeout | None = None
               ) -> None:
        self.finished = True
        if self.timer is not None:
            self.timer.cancel()
            self.table.node.destroy_timer(self.timer)
        if error is not None:
            self.failed(error)
        else:
            self.succeeded(response)

    def succeeded(self, response: Any) -> None:
        """The answer (None: the status showed the command acting before it came)."""
        self.future.set_result(response)

    def failed(self, error: TableRefused | TableTimeout) -> None:
        self.future.set_exception(error)

    def on_response(self, future: Future) -> None:
        if self.finished or future.cancelled():
            return
        response = future.result()
        self.finish(response, None if response.success
                    else TableRefused(self.name, self.request, response.reason))

    def on_timeout(self) -> None:
        if self.finished:
            return
        service = self.table.service(self.name)
        waited = time.monotonic() - self.started
        if self.status_reads >= self.retries():
            self.finish(error=TableTimeout(service, waited, (
                f"{self.sends} request(s), {self.status_reads} status read(s); "
                f"{self.settings()}")))
            return
        if self.status is not None and not self.status.done():
            return  # the status read is late too: a slow table, keep waiting
        self.status_reads += 1
        self.log.warning(f"{service}: no answer after {waited:.1f} s, reading the table's status")
        self.status = self.table.status_async()
        self.status.add_done_callback(self.on_status)

    def on_status(self, future: Future) -> None:
        if self.finished or future.cancelled():
            return
        service = self.table.service(self.name)
        if command_in_effect(self.name, self.request, future.result(), self.position_tol,
                             self.rate_tol):
            self.log.warning(f"{service}: the status shows the command acting; going on "
                             "without its answer")
            self.finish()
        else:
            self.log.warning(f"{service}: the status shows the command not acting: sending "
                             "it again")
            self.send()

