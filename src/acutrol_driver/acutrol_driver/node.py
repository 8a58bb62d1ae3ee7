"""acutrol_driver: the ROS 2 driver of the real AC3350's ACUTROL3000 controller (managed node).

It offers what turntable_node offers the calibration (the four /turntable/* services, same
types and semantics, and /joint_states in rad, rad/s), so a calibration runs unchanged on
the real table. The node is thin: every ACL detail lives in acutrol_driver.controller/acl.

This module: the node, its tick (autostart, reconnection, polling, shutdown) and the
/joint_states it publishes. The lifecycle transitions (configure = connect, activate = servo,
deactivate = controlled stop, cleanup / shutdown = open the interlocks) are in
acutrol_driver.lifecycle, the /turntable/* services in acutrol_driver.services. With
`autostart` it walks to active by itself. A lost link is logged once; services refuse naming
it while it lasts and the driver reconnects with back-off, re-servoing if it was active.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.lifecycle import LifecycleNode
from rclpy.task import Future
from sensor_msgs.msg import JointState

from acutrol_driver.controller import Acutrol3000, ControllerError, TableState
from acutrol_driver.lifecycle import Transitions
from acutrol_driver.schema import SCHEMA, validate_extra
from acutrol_driver.services import TableServices
from acutrol_driver.transport import Transport, TransportError
from labtwin import ros_common as rc
from labtwin.diagnostics import ERROR, OK, WARN, Diagnostics, Report
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.params import ParameterError
from labtwin.ros_params import read_parameters
from labtwin.topics import JOINT_STATES

INACTIVE_WATCH_S = 1.0  # while inactive the link is still checked, this often


class AcutrolDriver(Transitions, TableServices, LifecycleNode):
    def __init__(self, **node_options: object) -> None:
        """node_options: rclpy Node options (context, parameter_overrides) for in-process use."""
        super().__init__("acutrol_driver", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        self.lifecycle_state = "unconfigured"  # kept by the transition callbacks
        try:
            self.p = read_parameters(self, SCHEMA, on_change=self.on_parameter)
            validate_extra(self.p)
        except ParameterError:
            LifecycleNode.destroy_node(self)  # frees the name for a corrected retry in-process
            raise
        self.done: Future = Future()
        self.resource = self.p["resource"]
        self.ctl = Acutrol3000(
            Transport(self.resource, self.p["reply_timeout_s"]),
            dict(zip(JOINT_NAMES, (int(a) for a in self.p["axis_map"]))),
            math.radians(self.p["settle_position_tol_deg"]),
            math.radians(self.p["settle_rate_tol_deg_s"]),
            dict(zip(JOINT_NAMES, (math.radians(r) for r in self.p["max_rate_deg_s"]))))
        self.pub_js: Any = None  # created on the first activation (see on_activate)
        self.create_table_services()
        self.lost: str | None = None  # the cause, while the link is down (configured only)
        self.autostart = self.p["autostart"]
        self.backoff_first, self.backoff_max = self.p["reconnect_backoff_s"]
        self.backoff = self.backoff_first
        self.next_attempt = 0.0  # monotonic time of the next (re)connection attempt
        self.next_watch = 0.0
        self.logged_fault: str | None = None  # a repeated fault is logged once
        self.failed_starts = 0  # autostart attempts that failed in a row
        self.interlocks_seen: dict[str, str] = {}  # as last polled: a trip is logged at once
        self.signal: int | None = None
        self.poll_s = 1.0 / self.p["poll_rate_hz"]
        self.tick_timer = rc.steady_timer(self, self.poll_s, self.on_tick)
        self.published = 0  # /joint_states messages (diagnostics)
        Diagnostics(self, self.diagnostics, task="ACUTROL3000 link", hardware_id=self.resource)

    @property
    def state_label(self) -> str:
        """The lifecycle state ('unconfigured', 'inactive', 'active', 'finalized'), as the
        transition callbacks recorded it (`transition`): rclpy 7.1.6 has no public getter
        (rclcpp has get_current_state()), and the node's own ~/get_state service answers
        only through the executor, too late for the tick that has just triggered a
        transition."""
        return self.lifecycle_state

    def on_parameter(self, name: str, value: object) -> None:
        """A runtime set of poll_rate_hz restarts the tick timer at the new period."""
        if name == "poll_rate_hz":
            self.poll_s = 1.0 / float(value)
            self.destroy_timer(self.tick_timer)
            self.tick_timer = rc.steady_timer(self, self.poll_s, self.on_tick)

    def diagnostics(self) -> Report:
        """Lifecycle state, the link (connected, or lost and why), interlocks, polls."""
        state = self.state_label
        connected = self.lost is None and self.ctl.transport.is_open
        values = {"lifecycle_state": state, "resource": self.resource,
                  "connection": "connected" if connected else
                  f"lost: {self.lost}" if self.lost is not None else "closed",
                  "interlocks": dict(self.interlocks_seen) or None,
                  "poll_rate_hz": self.p["poll_rate_hz"], "last_fault": self.logged_fault}
        counts = {JOINT_STATES: self.published}
        if self.lost is not None:
            return Report(ERROR, f"lost the connection to {self.resource}: {self.lost}",
                          values, counts)
        if "fault" in self.interlocks_seen.values():
            return Report(ERROR, "an interlock tripped", values, counts)
        if state != "active":
            return Report(WARN, f"{state} (not active): no table commands", values, counts)
        return Report(OK, f"active, connected to {self.resource}", values, counts)

    # --- faults ---------------------------------------------------------------------------
    def fault(self, text: str) -> None:
        """Log a fault as an error once (until something succeeds), then at debug level."""
        if text != self.logged_fault:
            self.get_logger().error(text)
            self.logged_fault = text
        else:
            self.get_logger().debug(text)

    def link_lost(self, exc: TransportError) -> None:
        if self.lost is None:
            self.fault(f"lost the connection to the controller at {exc.resource}: {exc.cause}; "
                       "services refuse until it is back, reconnecting with back-off")
        self.lost = exc.cause
        self.ctl.close()
        self.backoff = self.backoff_first
        self.schedule_retry()

    def schedule_retry(self) -> None:
        """The next attempt after the current back-off, which then doubles up to its max."""
        self.next_attempt = time.monotonic() + self.backoff
        self.backoff = min(2.0 * self.backoff, self.backoff_max)

    # --- the tick: autostart, reconnection, polling, shutdown -----------------------------
    def on_tick(self) -> None:
        if self.signal is not None:
            self.finish()
            return
        now = time.monotonic()
        state = self.state_label
        if self.lost is not None:
            if state in ("inactive", "active") and now >= self.next_attempt:
                self.reconnect()
        elif self.autostart:
            if now >= self.next_attempt:
                self.autostart_step()
        elif state == "active":
            self.poll()
        elif state == "inactive" and now >= self.next_watch:
            self.next_watch = now + INACTIVE_WATCH_S
            self.poll()

    def autostart_step(self) -> None:
        if self.state_label == "unconfigured":
            self.trigger_configure()
        if self.state_label == "inactive" and self.lost is None:
            self.trigger_activate()
        if self.state_label == "active":
            self.autostart, self.failed_starts = False, 0
            self.backoff = self.backoff_first
        elif self.lost is None:
            self.failed_starts += 1
            self.schedule_retry()

    def reconnect(self) -> None:
        """Connect again and re-read the state (identify, limits, interlocks); if active,
        reset and re-servo."""
        try:
            identity = self.ctl.connect()
            interlocks = self.ctl.interlocks()
        except (TransportError, ControllerError) as exc:
            self.ctl.close()
            self.get_logger().debug(f"reconnection to {self.resource} failed: {exc}")
            self.schedule_retry()
            return
        self.lost, self.logged_fault, self.backoff = None, None, self.backoff_first
        self.get_logger().info(f"reconnected to {identity.idn} at {self.resource}; "
                               f"interlocks {interlocks}")
        if self.state_label == "active":
            try:
                for error in self.ctl.reset_interlocks():
                    self.get_logger().warning(f"interlock reset cleared: {error}")
                self.ctl.servo()
                self.get_logger().info("interlocks reset, every axis servoing again")
            except TransportError as exc:
                self.link_lost(exc)
            except ControllerError as exc:
                self.fault(f"after reconnecting: {exc}")

    def poll(self) -> None:
        try:
            state = self.ctl.read_state(modes=False, interlocks=True)
        except TransportError as exc:
            self.link_lost(exc)
            return
        self.publish(state)
        self.watch_interlocks(state.interlocks or {})

    def watch_interlocks(self, interlocks: dict[str, str]) -> None:
        """Log an interlock change when the poll sees it (the error queue is left for the
        next command's refusal to report)."""
        for joint, now in interlocks.items():
            before = self.interlocks_seen.get(joint)
            if before is None or now == before:
                continue
            if now == "fault":
                self.get_logger().error(
                    f"the {joint} axis' interlock tripped (Fault): commands to it are refused "
                    "with the controller's report; deactivate and activate to reset it")
            else:
                self.get_logger().info(f"the {joint} axis' interlock is {now} (was {before})")
        self.interlocks_seen = dict(interlocks)

    def publish(self, state: TableState) -> None:
        """One JointState, stamped with the host clock at the reply (publishes when active)."""
        if self.pub_js is None:
            return
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(state.stamp_ns, 1_000_000_000)
        msg.header.frame_id = self.p["frame_id"]
        msg.name = list(JOINT_NAMES)
        msg.position = [state.position[j] for j in JOINT_NAMES]
        msg.velocity = [state.velocity[j] for j in JOINT_NAMES]
        # NaN = not measured: the ACL subset reads no drive torque. Filled, not empty, so the
        # message ends without CDR padding whichever serializer writes it.
        msg.effort = [math.nan] * len(JOINT_NAMES)
        self.pub_js.publish(msg)
        self.published += 1

    # --- process end ----------------------------------------------------------------------
    def on_signal(self, signum: int) -> None:
        """SIGINT/SIGTERM: the next tick deactivates (controlled stop), cleans up and ends
        (exit 0); a second signal ends at once."""
        if self.signal is not None and not self.done.done():
            self.done.set_result(128 + signum)
        self.signal = signum

    def finish(self) -> None:
        if self.done.done():
            return
        if self.state_label == "active":
            self.trigger_deactivate()
        if self.state_label == "inactive":
            self.trigger_cleanup()
        if self.state_label not in ("unconfigured", "finalized"):
            self.trigger_shutdown()
        self.ctl.close()
        if not self.done.done():
            self.done.set_result(0)

    def destroy_node(self) -> None:
        self.ctl.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    raise SystemExit(rc.run_node(AcutrolDriver, args))
