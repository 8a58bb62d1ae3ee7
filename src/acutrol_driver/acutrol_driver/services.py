"""acutrol_driver's /turntable/* services (labtwin.table_interface): each command is served
through the controller (acutrol_driver.controller) while the driver is active and its link
is up, and refused with the reason otherwise.

`TableServices` is mixed into AcutrolDriver (acutrol_driver.node) and uses its state (ctl,
lost, the lifecycle state) and its link handling (link_lost).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from acutrol_driver.controller import ControllerError, targets_from_request
from acutrol_driver.transport import TransportError
from lab_interfaces.srv import GetAxesStatus, MoveAxes, SpinAxis, StopAxes
from labtwin import ros_common as rc
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.table_interface import answer
from labtwin.topics import SRV_MOVE, SRV_SPIN, SRV_STATUS, SRV_STOP


class TableServices:
    """The four /turntable/* services of AcutrolDriver (see the module's docstring)."""

    def create_table_services(self) -> None:
        """The services exist from the start; they refuse while the driver is not active."""
        self.create_service(MoveAxes, SRV_MOVE, self.on_move,
                            qos_profile=rc.service_qos())
        self.create_service(SpinAxis, SRV_SPIN, self.on_spin,
                            qos_profile=rc.service_qos())
        self.create_service(StopAxes, SRV_STOP, self.on_stop,
                            qos_profile=rc.service_qos())
        self.create_service(GetAxesStatus, SRV_STATUS, self.on_status,
                            qos_profile=rc.service_qos())

    def refusal(self) -> str | None:
        """Why no command can be served now: not active, or the link is lost."""
        state = self.state_label
        if state != "active":
            return f"acutrol_driver is {state} (not active): no table commands"
        if self.lost is not None:
            return (f"the connection to the controller at {self.resource} is lost "
                    f"({self.lost}); reconnecting")
        return None

    def serve(self, response: Any, what: str, command: Callable[[], None]) -> Any:
        """Run `command` unless refused; a lost link or the controller's refusal becomes
        the response's reason."""
        reason = self.refusal()
        if reason is None:
            try:
                command()
            except TransportError as exc:
                self.link_lost(exc)
                reason = (f"the connection to the controller at {exc.resource} is lost "
                          f"({exc.cause}); reconnecting")
            except ControllerError as exc:
                reason = str(exc)
        return answer(response, reason, what, self.get_logger())

    def on_move(self, request: MoveAxes.Request, response: MoveAxes.Response
                ) -> MoveAxes.Response:
        axes, positions = list(request.axes), list(request.positions)
        return self.serve(response, f"move {axes or 'all'} to {positions} rad", lambda: (
            self.ctl.move(targets_from_request(JOINT_NAMES, axes, positions))))

    def on_spin(self, request: SpinAxis.Request, response: SpinAxis.Response
                ) -> SpinAxis.Response:
        return self.serve(response, f"spin {request.axis} at {request.rate} rad/s",
                          lambda: self.ctl.spin(request.axis, request.rate))

    def on_stop(self, request: StopAxes.Request, response: StopAxes.Response
                ) -> StopAxes.Response:
        axes = list(request.axes)
        return self.serve(response, f"stop {axes or 'all'}", lambda: self.ctl.stop(axes))

    def on_status(self, _request: GetAxesStatus.Request, response: GetAxesStatus.Response
                  ) -> GetAxesStatus.Response:
        """The controller's state now; empty (all_settled false) when refused."""
        reason = self.refusal()
        if reason is None:
            try:
                state = self.ctl.read_state(modes=True, interlocks=True)
            except TransportError as exc:
                self.link_lost(exc)
                reason = f"the connection to the controller at {self.resource} is lost"
        if reason is not None:
            self.get_logger().warning(f"status refused: {reason}")
            response.all_settled = False
            return response
        settled = self.ctl.settled(state)
        response.axes = list(JOINT_NAMES)
        response.modes = [state.modes[j] for j in JOINT_NAMES]
        response.settled = [settled[j] for j in JOINT_NAMES]
        response.position = [state.position[j] for j in JOINT_NAMES]
        response.velocity = [state.velocity[j] for j in JOINT_NAMES]
        response.all_settled = all(response.settled)
        return response
