"""acutrol_driver's lifecycle transitions (the ROS 2 managed-node design): configure =
connect, identify, check the axes, read the limits; activate = reset the interlocks and servo
every axis; deactivate = controlled stop of every axis and wait for rest; cleanup / shutdown =
open the interlocks and close the link.

`Transitions` is mixed into AcutrolDriver (acutrol_driver.node), before LifecycleNode: rclpy
calls these callbacks as the node's own methods, and they use the driver's state (ctl, lost,
pub_js) and its fault handling.
"""

from __future__ import annotations

import math
import traceback
from collections.abc import Callable
from functools import wraps
from typing import TYPE_CHECKING, Any

from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState

from acutrol_driver.controller import CommandRefused, ControllerError
from acutrol_driver.transport import TransportError
from labtwin import ros_common as rc
from labtwin.topics import JOINT_STATES

if TYPE_CHECKING:
    from acutrol_driver.node import AcutrolDriver

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE

# The lifecycle state a transition callback leads to: (on SUCCESS, on FAILURE; None = stay),
# as the ROS 2 managed-node design defines them (design.ros2.org/articles/node_lifecycle).
RESULT_STATE = {"on_configure": ("inactive", None), "on_activate": ("active", None),
                "on_deactivate": ("inactive", None), "on_cleanup": ("unconfigured", None),
                "on_shutdown": ("finalized", None), "on_error": ("unconfigured", "finalized")}


def transition(method: Callable[..., TransitionCallbackReturn]) -> Callable[..., Any]:
    """A transition callback that logs an unexpected exception (rclpy would turn it into a
    silent ERROR transition) and fails the transition, and that keeps the node's own record
    of its lifecycle state (rclpy 7.1.6 has no public getter of it)."""
    @wraps(method)
    def wrapper(self: AcutrolDriver, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            result = method(self, state)
        except Exception:  # noqa: BLE001 (a bug, not a fault: show where)
            self.get_logger().error(f"{method.__name__} failed:\n{traceback.format_exc()}")
            result = FAILURE
        after = RESULT_STATE[method.__name__][0 if result == SUCCESS else 1]
        if after is not None:
            self.lifecycle_state = after
        return result
    return wrapper


class Transitions:
    """The transition callbacks of AcutrolDriver (see the module's docstring)."""

    @transition
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            identity = self.ctl.connect()
            interlocks = self.ctl.interlocks()
        except (TransportError, ControllerError) as exc:
            self.ctl.close()
            text = f"configure failed: {exc}"
            if self.autostart and isinstance(exc, TransportError) and self.failed_starts < 3:
                # a controller (or the twin's emulator) still starting: an error only if
                # it stays unreachable for a few back-off rounds
                self.get_logger().warning(f"{text}; retrying with back-off")
            else:
                self.fault(text)
            return FAILURE
        self.lost, self.logged_fault = None, None
        limits = ", ".join(f"{j} {math.degrees(lim.rate_rate):g} deg/s "
                           f"{math.degrees(lim.accel_rate):g} deg/s^2"
                           for j, lim in identity.limits.items())
        self.get_logger().info(f"configured: {identity.idn} at {self.resource}; axes "
                               f"{self.ctl.axis_map} of {identity.system}; rate-mode limits "
                               f"{limits}; interlocks {interlocks}")
        for error in identity.stale_errors:
            self.get_logger().warning(f"cleared at connect: {error}")
        return SUCCESS

    @transition
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.lost is not None:
            self.fault(f"cannot activate: the connection to {self.resource} is lost "
                       f"({self.lost})")
            return FAILURE
        try:
            for error in self.ctl.reset_interlocks():
                self.get_logger().warning(f"interlock reset cleared: {error}")
            self.ctl.servo()
        except TransportError as exc:
            self.link_lost(exc)
            return FAILURE
        except ControllerError as exc:
            self.fault(f"activate failed: {exc}")
            return FAILURE
        if self.pub_js is None:
            # Only now: a client that waits for /joint_states and the services (the
            # calibration) must not start commanding a driver that has never been active.
            self.pub_js = self.create_lifecycle_publisher(
                JointState, JOINT_STATES,
                rc.named_qos(self.p["joint_states_qos"], self.p["joint_states_depth"]))
        self.get_logger().info("active: interlocks reset, every axis servoing")
        return super().on_activate(state)  # enables the lifecycle publisher

    def stop_and_wait(self) -> None:
        """Controlled stop of every axis, publishing the joint states until all rest."""
        if self.lost is not None:
            self.fault(f"cannot stop the axes: the connection to {self.resource} is lost "
                       f"({self.lost})")
            return
        try:
            self.ctl.stop_all_and_wait_for_rest(self.p["stop_timeout_s"], self.poll_s,
                                                self.publish, abort=self.done.done)
            self.get_logger().info("every axis at rest")
        except TransportError as exc:
            self.link_lost(exc)
        except CommandRefused as exc:  # raised once every axis is at rest
            self.fault(f"stop: {exc}; every axis at rest nonetheless")
        except ControllerError as exc:
            self.fault(f"stop: {exc}")

    @transition
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_and_wait()
        return super().on_deactivate(state)

    def release(self) -> None:
        """Open the interlocks (if the link is up) and close the link."""
        if self.lost is None and self.ctl.transport.is_open:
            try:
                self.ctl.open_interlocks()
                self.get_logger().info("interlocks open")
            except (TransportError, ControllerError) as exc:
                self.get_logger().warning(f"opening the interlocks: {exc}")
        self.ctl.close()
        self.lost, self.interlocks_seen = None, {}

    @transition
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return SUCCESS

    @transition
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if state.label == "active":
            self.stop_and_wait()
            super().on_deactivate(state)
        self.release()
        return SUCCESS

    @transition
    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.ctl.close()
        self.lost = None
        return SUCCESS
