"""Table services and flow credits in the states that refuse them (issue 18, item 10): real
rclpy in-process; a refused command is answered with its reason, a refused credit moves no
sample and is counted on /diagnostics."""

from __future__ import annotations

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

import slowness
from harness import collect, leased_harness, overrides, table_client, zero_batch
from lab_env_node.node import LabEnvNode
from lab_interfaces.msg import FlowCredit, SampleBatch
from lab_interfaces.srv import MoveAxes, SpinAxis, StopAxes
from labtwin import ros_common as rc
from labtwin.topics import (
    DIAGNOSTICS,
    FLOW_CREDIT,
    FOUNDATION_STATE,
    JOINT_STATES,
)
from turntable_node.node import TurntableNode

pytestmark = pytest.mark.graph
RATE = 400.0  # the default sample_rate_hz


def test_commands_after_the_end_of_stream_are_answered_with_the_reason(ros):
    table = ros.add(TurntableNode(context=ros.context, **overrides({"use_sim_time": True})))
    probe = ros.node("probe")
    joints = collect(ros.nodes[-1], JOINT_STATES, JointState)
    feed = probe.create_publisher(SampleBatch, FOUNDATION_STATE, rc.stream_qos(200))
    client = table_client(probe)
    rate = math.radians(40.0)
    # before the first batch (clock at sample 0) a command is taken: it acts from sample 0
    assert client.spin("inner", rate).success
    for first in range(0, 400, 40):
        feed.publish(zero_batch(first, 40))
    assert ros.spin_until(lambda: len(joints) == 400)
    feed.publish(rc.pack_batch(SampleBatch(), 400, RATE, {}))  # end of stream
    assert ros.spin_until(table.done.done)
    want = ("turntable_node is ended (end of stream after 400 samples) (not running): "
            "no table commands")
    for name, request in (("move", MoveAxes.Request(axes=["inner"], positions=[1.0])),
                          ("spin", SpinAxis.Request(axis="outer", rate=0.1)),
                          ("stop", StopAxes.Request())):
        response = client.call(name, request, check=False)
        assert not response.success and response.reason == want, name
    # status is still answered: the last sample (t = 399/400 s), the inner axis still
    # spinning at 40 deg/s (ramp of 0.08 s at 500 deg/s^2): the refused stop changed nothing
    status = client.status()
    assert list(status.axes) == ["outer", "middle", "inner"]
    assert status.modes[2] == "rate" and status.velocity[2] == pytest.approx(rate, abs=1e-12)
    assert status.position[2] == pytest.approx(math.radians(0.5 * 500 * 0.08**2
                                                            + 40 * (399 / RATE - 0.08)))


def test_a_wall_clock_table_stopping_on_a_signal_refuses_commands_but_answers_status(ros):
    wait = slowness.scaled(0.3)
    # positive control, on a running table of its own (another domain): the same move, taken,
    # turns the axis over 10 deg within the same wait
    with leased_harness() as other:
        running = other.add(TurntableNode(context=other.context,
                                          **overrides({"use_sim_time": False})))
        control = table_client(other.node("probe"))
        assert control.move([0.5], ["outer"]).success
        other.spin_for(wait)
        moved = control.status().position[0]
        assert moved > math.radians(10.0), math.degrees(moved)
        assert not running.done.done()

    table = ros.add(TurntableNode(context=ros.context, **overrides({"use_sim_time": False})))
    client = table_client(ros.node("probe"))
    assert client.stop(["outer"]).success  # running
    table.on_signal(15)
    response = client.move([0.5], ["outer"], check=False)
    assert not response.success
    assert response.reason == ("turntable_node is stopping (signal 15) (not running): "
                               "no table commands")
    ros.spin_for(wait)  # had the move been taken, 0.3 s at 500 deg/s^2 turn it over 10 deg
    status = client.status()
    assert list(status.modes) == ["position"] * 3 and list(status.position) == [0.0] * 3


def refused_counts(diagnostics: list[DiagnosticArray]) -> dict[str, int] | None:
    """lab_env_node's last 'credits_refused' value on /diagnostics, parsed."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name.startswith("lab_env_node"):
                values = {kv.key: kv.value for kv in status.values}
                pairs = (item.split(": ") for item in values["credits_refused"].split(", "))
                return {kind: int(n) for kind, n in pairs}
    return None


def test_bad_credits_move_no_sample_and_are_counted_on_diagnostics(ros):
    env = ros.add(LabEnvNode(context=ros.context, **overrides(
        {"batch_size": 40, "batch_topic_depth": 50, "consumers": ["calibration_node"]})))
    probe = ros.node("probe")
    batches = collect(ros.nodes[-1], FOUNDATION_STATE, SampleBatch)
    diagnostics: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, DIAGNOSTICS, diagnostics.append,
                              rc.control_qos())
    credit = probe.create_publisher(FlowCredit, FLOW_CREDIT, rc.credit_qos())
    assert ros.spin_until(lambda: probe.count_subscribers(FLOW_CREDIT) > 0)

    def produced() -> int:
        return sum(b.count for b in batches)

    wait = slowness.scaled(0.2)

    def refuse(msg: FlowCredit, kind: str, before: int) -> None:
        credit.publish(msg)
        assert ros.spin_until(lambda: env.credit_log.counts[kind] == 1)
        ros.spin_for(wait)
        assert produced() == before, kind  # production did not move

    refuse(FlowCredit(consumer="intruder", credit=4000), "unknown_consumer", 0)
    credit.publish(FlowCredit(consumer="calibration_node", credit=100))
    # positive control: a good credit moves production within the same wait
    assert ros.spin_until(lambda: produced() == 100, wait)
    refuse(FlowCredit(consumer="calibration_node", credit=60, processed=20), "backwards", 100)
    refuse(FlowCredit(consumer="calibration_node", credit=10**6 + 100, processed=10**6),
           "ahead_of_production", 100)  # a 100-sample window, but past the 100 produced
    assert not env.done.done()  # refused, not crashed
    env.on_signal(2)  # stopping: the end of stream follows, then no credit is taken
    assert ros.spin_until(lambda: batches[-1].count == 0 and env.done.done())
    refuse(FlowCredit(consumer="calibration_node", credit=4000), "not_producing", 100)
    want = {"unknown_consumer": 1, "not_producing": 1, "backwards": 1,
            "ahead_of_production": 1}
    assert ros.spin_until(lambda: refused_counts(diagnostics) == want, 5.0)
