"""turntable_node in ACL mode (acl_server.enabled): the twin's table behind its ACUTROL3000
protocol, in-process with real rclpy and a real TCP socket, at wall time. It offers no
/turntable/* services and no /joint_states (an ACL driver does), keeps its truth streams
flowing, and an ACL position command moves the TRUE gimbal; the mode's parameter refusals."""

from __future__ import annotations

import json
import math
import re
import socket
import time

import numpy as np
import pytest

from harness import overrides
from lab_interfaces.msg import SampleBatch
from labtwin import ros_common as rc
from labtwin.params import ParameterError, validate
from labtwin.topics import JOINT_STATES, TRUE_JOINT_STATES, TRUE_UUT_MOTION
from turntable_node import schema as table_schema
from turntable_node.node import TurntableNode

pytestmark = pytest.mark.graph

ACL = {"use_sim_time": False, "acl_server.enabled": True, "acl_server.port": 0,
       "wall_batch_size": 4, "max_rate_deg_s": [200.0] * 3, "max_accel_deg_s2": [1000.0] * 3}


class Client:
    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.file = self.sock.makefile("r")

    def send(self, message: str) -> None:
        self.sock.sendall(message.encode() + b"\n")

    def query(self, message: str) -> str:
        self.send(message)
        return self.file.readline().rstrip("\n")

    def close(self) -> None:
        self.file.close()
        self.sock.close()


def test_acl_mode_serves_acl_instead_of_services_and_moves_the_true_gimbal(ros, capsys):
    table = ros.add(TurntableNode(context=ros.context, **overrides(ACL)))
    port = table.mode.port
    assert f"ACL_SERVER listening on 127.0.0.1:{port}\n" in capsys.readouterr().out
    probe = ros.node("probe")
    true_js: list[SampleBatch] = []
    motion: list[SampleBatch] = []
    probe.create_subscription(SampleBatch, TRUE_JOINT_STATES, true_js.append,
                              rc.stream_qos(200))
    probe.create_subscription(SampleBatch, TRUE_UUT_MOTION, motion.append,
                              rc.stream_qos(200))
    assert ros.spin_until(lambda: true_js and motion)
    # the graph: the truth streams are there (discovery works), the driver's interface not
    assert probe.count_publishers(TRUE_UUT_MOTION) == 1
    assert probe.count_publishers(TRUE_JOINT_STATES) == 1
    assert probe.count_publishers(JOINT_STATES) == 0
    services = [name for name, _ in probe.get_service_names_and_types()]
    assert any(name.startswith("/turntable_node/") for name in services)  # its parameters
    assert not [name for name in services if name.startswith("/turntable/")], services
    client = Client(port)
    try:
        client.send(":INTERLOCK:CLOSE ALL")
        client.send(":DEM:POS 2,30;:MODE:POS 2")
        sent = time.time()
        # 30 deg at 1000 deg/s^2 (a triangle: peak 173 deg/s < 200): 2 sqrt(30/1000) = 0.35 s
        target = math.radians(30.0)

        def middle_at_target() -> bool:
            last = rc.unpack_batch(true_js[-1])["position"][-1]
            return abs(last[1] - target) < 1e-9

        assert ros.spin_until(middle_at_target, 5.0)
        reached = time.time()
        assert reached - sent >= 2 * math.sqrt(30 / 1000)
        counted = len(motion)
        assert ros.spin_until(lambda: len(motion) > counted + 10, 5.0)  # still flowing
        positions = np.vstack([rc.unpack_batch(m)["position"] for m in true_js if m.count])
        assert np.all(positions[:, [0, 2]] == 0.0)  # only the middle gimbal moved
        assert positions[-1, 1] == pytest.approx(target, abs=1e-12)
        assert np.all(np.diff(positions[:, 1]) >= -1e-15)  # straight there, no overshoot
        firsts = [m.first_index for m in motion]
        counts = [m.count for m in motion]
        assert firsts[1:] == list(np.add(firsts, counts)[:-1])  # no sample lost
        assert float(client.query(":READ:POSITION? 2")) == pytest.approx(30.0, abs=1e-9)
    finally:
        client.close()
    ros.executor.remove_node(table)
    ros.nodes.remove(table)
    table.destroy_node()
    stats = re.search(r"ACL_STATS (\{.*\})\n", capsys.readouterr().out)
    assert stats and json.loads(stats.group(1)) == {
        "messages": 3, "INTERLOCK:CLOSE": 1, "DEMAND:POSITION": 1, "MODE:POSITION": 1,
        "READ:POSITION?": 1}
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=1.0)


def test_acl_mode_parameters_are_refused_in_bad_combinations(ros):
    with pytest.raises(ParameterError, match=r"^turntable_node.acl_server.enabled = true needs "
                                             r"use_sim_time = false"):
        TurntableNode(context=ros.context, **overrides({**ACL, "use_sim_time": True}))
    with pytest.raises(ParameterError, match=r"^turntable_node.acl_server.enabled = true and "
                                             r"hardware.enabled = true exclude each other"):
        TurntableNode(context=ros.context, **overrides({**ACL, "hardware.enabled": True}))
    with pytest.raises(ParameterError, match=r"^turntable_node.acl_server.port = 5000 has no "
                                             r"effect without acl_server.enabled = true"):
        TurntableNode(context=ros.context, **overrides({"acl_server.port": 5000}))
    # the runner refuses the same (schema.validate_extra)
    for given, message in (
            ({"acl_server.mode_reply": "word"}, r"acl_server.mode_reply = 'word' has no effect"),
            ({**ACL, "acl_server.axis_map": [1, 1, 3]},
             r"acl_server.axis_map = \[1, 1, 3\]: expected the axis numbers 1, 2, 3 once"),
            ({**ACL, "hardware.enabled": True}, r"exclude each other")):
        with pytest.raises(ParameterError, match=message):
            table_schema.validate_extra(validate("turntable_node", table_schema.SCHEMA, given))
    with pytest.raises(ParameterError, match=r"acl_server.axis_map\[0\] = 1.5: expected int"):
        validate("turntable_node", table_schema.SCHEMA, {"acl_server.axis_map": [1.5, 2, 3]})
    with pytest.raises(ParameterError, match=r"acl_server.mode_reply = 'verbose': expected str "
                                             r"one of letter, word"):
        validate("turntable_node", table_schema.SCHEMA, {"acl_server.mode_reply": "verbose"})
    with socket.socket() as holder:  # a busy port: one line naming it
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = holder.getsockname()[1]
        with pytest.raises(ParameterError, match=rf"^turntable_node.acl_server.port = {port}: "
                                                 rf"cannot listen on 127.0.0.1:{port}: Address "
                                                 r"already in use"):
            TurntableNode(context=ros.context, **overrides({**ACL, "acl_server.port": port}))
