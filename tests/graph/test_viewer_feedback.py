"""The live view forwards the /calibration/run action's feedback (step, phase, time left) as
ROS 2 publishes it: a viewer in-process, a publisher of RunCalibration feedback messages on
the action's feedback topic, and a WebSocket client that decodes what it receives."""

from __future__ import annotations

import pytest

from harness import overrides
from lab_interfaces.action import RunCalibration
from lab_viewer.client import ViewClient
from lab_viewer.node import ViewerNode
from labtwin import ros_common as rc
from labtwin.bag_types import typestore
from labtwin.topics import CALIBRATION_FEEDBACK, CALIBRATION_FEEDBACK_TYPE

pytestmark = pytest.mark.graph


def test_the_view_forwards_the_actions_feedback(ros, host_slowness):
    viewer = ros.add(ViewerNode(context=ros.context, **overrides({"port": 0})))
    client = ViewClient(f"ws://127.0.0.1:{viewer.server.port}", topics=[CALIBRATION_FEEDBACK])
    try:
        probe = ros.node("probe")
        pub = probe.create_publisher(RunCalibration.Impl.FeedbackMessage, CALIBRATION_FEEDBACK,
                                     rc.control_qos())

        def received() -> list:
            return client.messages.get(CALIBRATION_FEEDBACK, [])

        # both ends matched and the client subscribed: a first message gets through (DDS
        # discovery and the client's subscribe each take a moment: sent again until then)
        primer = RunCalibration.Impl.FeedbackMessage()
        primer.feedback.phase = "primer"
        assert ros.spin_until(lambda: pub.publish(primer) or received(), 10 * host_slowness)
        primed = len(received())
        sent = []
        for step, phase in ((1, "command"), (1, "settle"), (2, "window")):
            msg = RunCalibration.Impl.FeedbackMessage()
            msg.feedback.step, msg.feedback.steps, msg.feedback.label = step, 4, f"pose {step}"
            msg.feedback.phase, msg.feedback.elapsed_s = phase, 1.5 * step
            msg.feedback.remaining_s = 10.0 - step
            pub.publish(msg)
            sent.append((step, phase, 1.5 * step, 10.0 - step))
        store = typestore()

        def decoded() -> list:
            feedback = [store.deserialize_cdr(raw, CALIBRATION_FEEDBACK_TYPE).feedback
                        for _, _, raw in received()[primed:]]
            return [f for f in feedback if f.phase != "primer"]  # a primer still on its way

        assert ros.spin_until(lambda: len(decoded()) == len(sent), 10 * host_slowness)
        assert client.schema_name(CALIBRATION_FEEDBACK) == CALIBRATION_FEEDBACK_TYPE
        got = decoded()
        assert [(f.step, f.phase, f.elapsed_s, f.remaining_s) for f in got] == sent
        assert all(f.steps == 4 for f in got)
    finally:
        client.close()
