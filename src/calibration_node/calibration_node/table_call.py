"""One table command of the calibration node that takes effect exactly once (`TableCall`):
sent, its answer waited for however late; while it is late the table's status is read and
the request sent again only when the status shows it not acting (`command_in_effect`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from rclpy.task import Future

from lab_interfaces.srv import GetAxesStatus
from labtwin import ros_common as rc
from labtwin.angles import wrap_angle
from labtwin.schedule import AXES

if TYPE_CHECKING:
    from calibration_node.node import CalibrationNode


def command_in_effect(name: str, request: object, status: GetAxesStatus.Response,
                      position_tol: float, rate_tol: float) -> bool:
    """Whether the table's status shows a move / spin request acting (read before any
    resend, so a command is never executed twice): a spinning axis in rate mode nearer the
    commanded rate than half of it, a moved axis in position mode at its target or heading
    for it."""
    index = {axis: k for k, axis in enumerate(status.axes)}
    if name == "spin":
        k = index.get(request.axis)
        return (k is not None and status.modes[k] == "rate"
                and abs(status.velocity[k] - request.rate) <= 0.5 * abs(request.rate) + rate_tol)
    axes = list(request.axes) or list(AXES)
    for axis, target in zip(axes, request.positions):
        k = index.get(axis)
        if k is None or status.modes[k] != "position":
            return False
        offset = float(wrap_angle(target - status.position[k]))
        if abs(offset) > position_tol and status.velocity[k] * offset <= 0.0:
            return False
    return True


class TableCall:
    """One table command that takes effect once: sent, its answer waited for however late;
    after each `service_timeout_s` without it the table's status is read, and the request
    is sent again only when the status answers and shows it not acting. After
    `service_retries` status reads without an answer the calibration fails."""

    def __init__(self, node: CalibrationNode, name: str, request: object,
                 on_success: Callable[[], None]) -> None:
        self.node, self.name, self.request, self.on_success = node, name, request, on_success
        self.client = node.table[name]
        self.finished = False
        self.status_reads = self.sends = 0
        self.status: Future | None = None
        self.started = time.monotonic()
        self.send()
        self.timer = rc.steady_timer(node, node.p["service_timeout_s"], self.on_timeout)

    def send(self) -> None:
        self.sends += 1
        requests = self.node.table_requests
        requests[self.name] = requests.get(self.name, 0) + 1
        self.client.call_async(self.request).add_done_callback(self.on_response)

    def finish(self) -> None:
        self.finished = True
        self.timer.cancel()
        self.node.destroy_timer(self.timer)

    def on_response(self, future: Future) -> None:
        if self.finished or future.cancelled():
            return
        self.finish()
        response = future.result()
        if not response.success:
            self.node.fail(f"turntable refused {self.name} {self.request}: {response.reason}")
            return
        self.on_success()

    def on_timeout(self) -> None:
        if self.finished:
            return
        waited = time.monotonic() - self.started
        if self.status_reads >= self.node.p["service_retries"]:
            self.finish()
            self.node.fail(f"no answer from {self.client.srv_name} after {waited:.1f} s "
                           f"({self.sends} request(s), {self.status_reads} status read(s); "
                           f"service_timeout_s = {self.node.p['service_timeout_s']}, "
                           f"service_retries = {self.node.p['service_retries']})")
            return
        if self.status is not None and not self.status.done():
            return  # the status read is late too: a slow table, keep waiting
        self.status_reads += 1
        self.node.get_logger().warning(f"{self.client.srv_name}: no answer after {waited:.1f} s, "
                                       "reading the table's status")
        self.status = self.node.table["status"].call_async(GetAxesStatus.Request())
        self.status.add_done_callback(self.on_status)

    def on_status(self, future: Future) -> None:
        if self.finished or future.cancelled():
            return
        p = self.node.p
        if command_in_effect(self.name, self.request, future.result(),
                             math.radians(p["settle_position_tol_deg"]),
                             math.radians(p["settle_rate_tol_deg_s"])):
            self.node.get_logger().warning(f"{self.client.srv_name}: the status shows the "
                                           "command acting; going on without its answer")
            self.finish()
            self.on_success()
        else:
            self.node.get_logger().warning(f"{self.client.srv_name}: the status shows the "
                                           "command not acting: sending it again")
            self.send()
