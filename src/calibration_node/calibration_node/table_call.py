"""The calibration node's table commands: each one a labtwin.table_command.TableCommand
(takes effect exactly once) whose limits are the node's parameters, whose every send is
counted into `table_requests` (results.yaml run.table_requests) and whose failure fails the
calibration. The node counts the commands in flight: the end of a goal's run stops the
table only once none is (run_action.RunEnd), and the node's own end sends its stop again
once none is (FinalStop)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from rclpy.task import Future

from labtwin import ros_common as rc
from labtwin.table_client import TableRefused, TableTimeout
from labtwin.table_command import TableCommand

if TYPE_CHECKING:
    from calibration_node.node import CalibrationNode


class TableCall(TableCommand):
    """One command of the calibration: `service_timeout_s` (read now) before each status
    read, `service_retries` (read at each timeout) status reads; sent at construction."""

    def __init__(self, node: CalibrationNode, name: str, request: Any,
                 on_success: Callable[[], None]) -> None:
        self.node, self.on_success = node, on_success
        p = node.p
        super().__init__(node.table, name, request, p["service_timeout_s"],
                         p["service_retries"], math.radians(p["settle_position_tol_deg"]),
                         math.radians(p["settle_rate_tol_deg_s"]))
        node.commands_in_flight += 1
        self.start()

    def retries(self) -> int:
        return self.node.p["service_retries"]

    def settings(self) -> str:
        p = self.node.p
        return (f"service_timeout_s = {p['service_timeout_s']}, "
                f"service_retries = {p['service_retries']}")

    def sent(self) -> None:
        requests = self.node.table_requests
        requests[self.name] = requests.get(self.name, 0) + 1

    def answered(self) -> None:
        """One command fewer in flight; an end of run waiting for it stops the table now."""
        self.node.commands_in_flight -= 1
        if self.node.ending is not None:
            self.node.ending.stop_when_idle()
        if self.node.final_stop is not None and not self.node.commands_in_flight:
            self.node.final_stop.on_idle()

    def succeeded(self, _response: Any) -> None:
        self.answered()
        self.on_success()

    def failed(self, error: TableRefused | TableTimeout) -> None:
        self.answered()
        self.node.fail(str(error))


def call_chain(node: CalibrationNode, calls: list[tuple[str, Any]],
               then: Callable[[], None]) -> None:
    """The commands `calls` ((service, request), ...) one after the other, then `then`;
    nothing more once the calibration has failed or its run is ending."""
    if node.failed or node.ending is not None:
        return
    if not calls:
        then()
        return
    name, request = calls[0]
    TableCall(node, name, request, lambda: call_chain(node, calls[1:], then))


class FinalStop:
    """The node's last command (the schedule done, or the node ending with a run under way):
    every axis stopped at once, and again once the commands still in flight are answered
    (the services are not ordered among each other: a spin answered after the stop would
    set the table turning again); then `then`, once every stop is answered, or after
    service_timeout_s (said in the log: the table may still be moving). No status reads or
    retries: this is the node's way out, bounded by one timeout."""

    def __init__(self, node: CalibrationNode, then: Callable[[], None]) -> None:
        self.node, self.then, self.over = node, then, False
        self.unanswered = 0
        self.resend = node.commands_in_flight > 0
        timeout_s = node.p["service_timeout_s"]
        self.timer = rc.steady_timer(node, timeout_s, lambda: self.finish(
            f"the table did not answer the stop within service_timeout_s = {timeout_s} s: "
            "it may still be moving"))
        node.final_stop = self
        self.send()

    def send(self) -> None:
        self.unanswered += 1
        self.node.table.stop_async().add_done_callback(self.on_answer)

    def on_idle(self) -> None:
        """No table command in flight any more (TableCall.answered)."""
        if self.resend:
            self.resend = False
            self.send()

    def on_answer(self, future: Future) -> None:
        self.unanswered -= 1
        response = future.result()
        if response is not None and not response.success:
            self.node.get_logger().error(f"the table refused the stop: {response.reason}")
        if not self.unanswered and not self.resend:
            self.finish()

    def finish(self, problem: str = "") -> None:
        if self.over:
            return
        self.over = True
        self.timer.cancel()
        if problem:
            self.node.get_logger().error(problem)
        self.then()
