"""acutrol_driver, the managed node, in-process (real rclpy, real DDS) against the ACL
emulator (turntable_node.acl_tcp) over real TCP through pyvisa-py: lifecycle, the four
/turntable/* services through real clients, /joint_states, refusals, faults, reconnection;
and the executable under labtwin.ros_common.run_node ending on SIGINT."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from sensor_msgs.msg import JointState

import slowness
from acutrol_driver.node import AcutrolDriver
from harness import (
    ACCEL_DEG,
    RATE_DEG,
    call,
    driver_params,
    leased_harness,
    overrides,
    stamp_ns,
    table_client,
)
from lab_interfaces.srv import GetAxesStatus
from labtwin import ros_common as rc
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.params import ParameterError
from labtwin.topics import JOINT_STATES
from labtwin_cli.spawn import DomainLease
from turntable_node.acl_controller import AclController
from turntable_node.acl_tcp import AclServer
from turntable_node.servo import AxisLimits, AxisServo

pytestmark = pytest.mark.graph

JOINTS = list(JOINT_NAMES)


class Clients:
    """Real clients of the driver's services, on a probe node."""

    def __init__(self, ros) -> None:
        self.ros = ros
        probe = ros.node("probe")
        self.table = table_client(probe)
        self.get_state = probe.create_client(GetState, "/acutrol_driver/get_state")
        self.change_state = probe.create_client(ChangeState, "/acutrol_driver/change_state")
        self.joints: list[JointState] = []
        probe.create_subscription(JointState, JOINT_STATES, self.joints.append,
                                  rc.named_qos("reliable_volatile", 1000))

    def call(self, client, request):
        return call(self.ros, client, request)

    def state(self) -> str:
        return self.call(self.get_state, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self.call(self.change_state, request).success

    def settled(self, timeout: float = 3.0) -> GetAxesStatus.Response:
        deadline = time.monotonic() + timeout
        while True:
            status = self.table.status()
            if status.all_settled:
                return status
            assert time.monotonic() < deadline, f"not settled: {status}"
            self.ros.spin_for(0.02)


def emulated(server: AclServer) -> dict[str, tuple[str, str, float]]:
    """The emulator's own view per joint: (interlock, mode, rate rad/s now)."""
    t = time.time()
    return {a.joint: (a.interlock, a.mode, a.servo.state(t)[1])
            for a in server.controller.axes.values()}


def test_use_sim_time_and_bad_values_are_refused(ros, emulator):
    with pytest.raises(ParameterError, match=r"acutrol_driver: use_sim_time = true is refused"):
        AcutrolDriver(context=ros.context,
                      **overrides({**driver_params(emulator), "use_sim_time": True}))
    with pytest.raises(ParameterError, match=r"axis_map = \[1, 1, 3\]: expected three "
                                             r"distinct"):
        AcutrolDriver(context=ros.context, **overrides({**driver_params(emulator),
                                                        "axis_map": [1, 1, 3]}))
    with pytest.raises(ParameterError, match=r"unknown parameter 'poll_rate'"):
        AcutrolDriver(context=ros.context, **overrides({"poll_rate": 10.0}))


def test_autostart_serves_the_services_and_joint_states_at_the_poll_rate(ros, emulator):
    driver = ros.add(AcutrolDriver(context=ros.context, **overrides(driver_params(emulator))))
    c = Clients(ros)
    assert ros.spin_until(lambda: driver.state_label == "active", 5.0)
    assert c.state() == "active"
    assert {j: s[0] for j, s in emulated(emulator).items()} == dict.fromkeys(JOINTS, "closed")

    assert c.table.move([1.0, -2.0, 3.0]).success
    status = c.settled()
    assert status.axes == JOINTS and status.modes == ["position"] * 3
    assert list(status.position) == pytest.approx([1.0, -2.0, 3.0], abs=1e-6)
    spin = c.table.spin("inner", -1.5, check=False)
    assert spin.success and spin.reason == ""
    status = c.settled()
    assert status.modes == ["position", "position", "rate"]
    assert status.velocity[2] == pytest.approx(-1.5)
    assert c.table.stop(["inner"]).success
    status = c.settled()
    assert status.modes == ["position", "position", "off"] and status.velocity[2] == 0.0

    # /joint_states: one message per poll, ~100 Hz, stamped with the host clock at the reply
    c.joints.clear()
    start = time.time_ns()
    # the event it means: 100 polls answered (1 s at 100 Hz, longer on a loaded host)
    assert ros.spin_until(lambda: sum(stamp_ns(m) >= start for m in c.joints) >= 100,
                          timeout=slowness.scaled(10.0))
    msgs = [m for m in c.joints if stamp_ns(m) >= start]
    stamps = np.array([stamp_ns(m) for m in msgs])
    assert (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9) <= 110  # never faster
    poll_hz = 1e9 / np.median(np.diff(stamps))  # ~100 Hz; a loaded host answers polls late
    assert 90.0 / slowness.factor() <= poll_hz <= 110.0, poll_hz  # (87 Hz at slowness 2.1)
    assert np.all(np.diff(stamps) > 0) and stamps[-1] <= time.time_ns()
    assert np.ptp(np.diff(stamps)) > 10_000  # real jitter, not a k / rate grid
    assert len(set(stamps % 10_000_000)) > len(stamps) // 2
    last = msgs[-1]
    assert list(last.name) == JOINTS
    assert len(last.effort) == 3 and all(math.isnan(e) for e in last.effort)  # not measured
    assert list(last.position) == pytest.approx([1.0, -2.0, 3.0 + last.position[2] - 3.0])
    assert list(last.position[:2]) == pytest.approx([1.0, -2.0], abs=1e-6)
    assert list(last.velocity) == [0.0, 0.0, 0.0] and last.header.frame_id == "turntable_base"


def test_refusals_name_the_value_and_limit_or_the_controllers_report(ros, emulator):
    driver = ros.add(AcutrolDriver(context=ros.context, **overrides(driver_params(emulator))))
    c = Clients(ros)
    assert ros.spin_until(lambda: driver.state_label == "active", 5.0)
    before = emulator.command_counts
    over = c.table.spin("middle", 4.0, check=False)
    assert not over.success
    assert over.reason == ("rate 4.0 rad/s (229.183 deg/s) of axis 'middle' exceeds the rate "
                           "limit 3.49066 rad/s (200 deg/s)")
    bad = c.table.move([0.1, 0.2], check=False)
    assert not bad.success and bad.reason == "3 axes but 2 positions"
    nan = c.table.move([math.nan], ["outer"], check=False)
    assert not nan.success and "position of axis 'outer' is nan" in nan.reason
    unknown = c.table.stop(["roll"], check=False)
    assert not unknown.success and "unknown axis 'roll'" in unknown.reason
    after = emulator.command_counts
    for header in ("DEMAND:RATE", "DEMAND:POSITION", "MODE:RATE", "MODE:POSITION", "MODE:OFF"):
        assert after.get(header) == before.get(header), header  # refused before sending

    emulator.trip(1, "outer drive overtemperature")
    assert ros.spin_until(lambda: driver.interlocks_seen.get("outer") == "fault", 1.0)  # polled
    status = c.table.status()
    assert list(status.settled) == [False, True, True] and not status.all_settled
    tripped = c.table.move([0.5], ["outer"], check=False)
    assert not tripped.success
    assert "error 202: axis 1 interlock fault: outer drive overtemperature" in tripped.reason
    assert "axis process fault" in tripped.reason
    # the other axes still serve
    assert c.table.move([0.5], ["inner"]).success


def test_lifecycle_transitions_through_the_lifecycle_services(ros, emulator):
    # positive control, on a domain and controller of its own: how long a driver that does
    # autostart takes here to talk to its controller and become active (the event, waited
    # for); the driver without autostart is then watched for twice that, and at least 0.5 s
    other_controller = AclServer(AclController(
        {n: AxisServo(AxisLimits(math.radians(RATE_DEG), math.radians(ACCEL_DEG)))
         for n in JOINTS}), port=0)
    other_controller.start()
    try:
        with leased_harness() as other:
            begun = time.monotonic()
            started = other.add(AcutrolDriver(context=other.context,
                                              **overrides(driver_params(other_controller))))
            assert other.spin_until(lambda: started.state_label == "active",
                                    timeout=slowness.scaled(30.0)), started.state_label
            wait = max(slowness.scaled(0.5), 2.0 * (time.monotonic() - begun))
            assert other_controller.command_counts["*IDN?"] == 1
    finally:
        other_controller.stop()

    driver = ros.add(AcutrolDriver(context=ros.context, **overrides(
        driver_params(emulator, autostart=False))))
    c = Clients(ros)
    assert c.state() == "unconfigured"
    ros.spin_for(wait)
    assert driver.state_label == "unconfigured" and emulator.command_counts == {"messages": 0}
    refused = c.table.move([0.0, 0.0, 0.0], check=False)
    assert not refused.success
    assert refused.reason == "acutrol_driver is unconfigured (not active): no table commands"

    assert c.transition(Transition.TRANSITION_CONFIGURE) and c.state() == "inactive"
    assert emulator.command_counts["*IDN?"] == 1
    spin = c.table.spin("outer", 1.0, check=False)
    assert not spin.success and spin.reason.startswith("acutrol_driver is inactive (not active)")
    assert c.table.status().axes == []  # refused: empty
    assert {j: s[0] for j, s in emulated(emulator).items()} == dict.fromkeys(JOINTS, "open")

    assert c.transition(Transition.TRANSITION_ACTIVATE) and c.state() == "active"
    assert {j: s[0] for j, s in emulated(emulator).items()} == dict.fromkeys(JOINTS, "closed")
    assert c.table.spin("outer", 3.0).success
    assert c.table.spin("middle", -3.0).success
    assert c.table.move([3.0], ["inner"]).success
    # all three turning (ramps of well under 0.1 s; asserted again below)
    ros.spin_until(lambda: all(abs(s[2]) > 0.1 for s in emulated(emulator).values()), 5.0)
    assert all(abs(s[2]) > 0.1 for s in emulated(emulator).values())

    # deactivate: a controlled stop of every axis, answered once all are at rest
    assert c.transition(Transition.TRANSITION_DEACTIVATE) and c.state() == "inactive"
    assert emulated(emulator) == dict.fromkeys(JOINTS, ("closed", "off", 0.0))
    assert not c.table.stop(check=False).success

    assert c.transition(Transition.TRANSITION_CLEANUP) and c.state() == "unconfigured"
    assert {j: s[0] for j, s in emulated(emulator).items()} == dict.fromkeys(JOINTS, "open")
    # and back: configure + activate again on a fresh link
    assert c.transition(Transition.TRANSITION_CONFIGURE)
    assert c.transition(Transition.TRANSITION_ACTIVATE) and c.state() == "active"
    assert emulator.command_counts["*IDN?"] == 2


def test_a_lost_controller_is_refused_then_reconnected(ros, emulator):
    driver = ros.add(AcutrolDriver(context=ros.context, **overrides(driver_params(emulator))))
    c = Clients(ros)
    assert ros.spin_until(lambda: driver.state_label == "active", 5.0)
    assert c.table.move([0.5, 0.5, 0.5]).success
    port, controller = emulator.port, emulator.controller
    resource = f"TCPIP0::127.0.0.1::{port}::SOCKET"
    emulator.stop()
    assert ros.spin_until(lambda: driver.lost is not None, 2.0)
    refused = c.table.spin("inner", 1.0, check=False)
    assert not refused.success
    assert refused.reason == (f"the connection to the controller at {resource} is lost "
                              "(connection closed by the controller); reconnecting")
    assert c.table.status().axes == []
    assert driver.state_label == "active"  # the state is kept; the link comes back
    ros.spin_for(0.5)  # a few back-off attempts against a closed port
    controller.trip(2, "tripped while the link was down")

    again = AclServer(controller, port=port)  # the controller restarted, same port
    again.start()
    try:
        assert ros.spin_until(lambda: driver.lost is None, 3.0)
        # reconnected: interlocks reset and every axis re-servoed
        assert {j: s[0] for j, s in emulated(again).items()} == dict.fromkeys(JOINTS, "closed")
        assert c.table.spin("inner", 1.0).success
        status = c.settled()
        assert status.velocity[2] == pytest.approx(1.0)
        assert list(status.position[:2]) == pytest.approx([0.5, 0.5], abs=1e-6)
        c.joints.clear()
        assert ros.spin_until(lambda: len(c.joints) > 10, 2.0)  # polling again
    finally:
        again.stop()


def test_the_executable_ends_on_sigint_with_a_controlled_stop(emulator, tmp_path):
    """Under run_node (EventsExecutor, `done`): SIGINT -> deactivate (every axis at rest),
    cleanup (interlocks open), exit 0 without a traceback."""
    lease = DomainLease(first=120, last=220)
    env = {**os.environ, "ROS_DOMAIN_ID": str(lease.domain), "ROS_LOG_DIR": str(tmp_path),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    resource = f"TCPIP0::127.0.0.1::{emulator.port}::SOCKET"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from acutrol_driver.node import main; main()", "--ros-args",
         "-p", f"resource:={resource}", "-p", "poll_rate_hz:=50.0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 10.0
        while {s[0] for s in emulated(emulator).values()} != {"closed"}:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        emulator.controller.handle(":DEMAND:RATE 1,150;:MODE:RATE 1")  # the table turning
        time.sleep(0.2)  # the ramp: 150 / 2000 = 0.075 s of the emulator's wall-time servo
        assert emulated(emulator)["outer"][2] == pytest.approx(math.radians(150.0))
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        lease.release()
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "RESOURCES" in out
    assert "every axis at rest" in err and "interlocks open" in err
    assert emulated(emulator) == dict.fromkeys(JOINTS, ("open", "off", 0.0))
