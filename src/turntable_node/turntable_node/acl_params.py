"""Building the ACUTROL3000 emulator from a validated turntable_node parameter set
(schema.SCHEMA): the table's servos, the resolver view its controller reads, the server.

The emulator is pure (no rclpy), so turntable_node's ACL mode and `labtwin acutrol-emulator`
both use it: turntable_node.acl_grammar (the dialect), acl_axis and acl_controller (the
state machine), acl_tcp (ACL over TCP on 127.0.0.1).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from typing import Any

import numpy as np

from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.lab_motion import JointMotion
from turntable_node.acl_controller import AclController, Measure
from turntable_node.acl_tcp import AclServer
from turntable_node.imperfections import Imperfections, apply
from turntable_node.servo import AxisServo


def resolver_view(servos: Mapping[str, AxisServo], imperfections: Imperfections,
                  rate_hz: float) -> Measure:
    """The measured view the node publishes (turntable_node.imperfections.apply: the true
    motion, then the resolvers; noise indexed by the sample nearest t), as a Measure."""
    names = list(servos)

    def measure(t: float) -> tuple[np.ndarray, np.ndarray]:
        times = np.array([t])
        pva = [servos[name].evaluate(times) for name in names]
        ideal = JointMotion(*(np.stack([axis[i] for axis in pva], -1) for i in range(3)))
        _, measured = apply(times, ideal, imperfections, round(t * rate_hz))
        return measured.position[0], measured.velocity[0]

    return measure


def server_from_params(p: Mapping[str, Any], servos: Mapping[str, AxisServo],
                       imperfections: Imperfections, lock: threading.Lock | None = None,
                       port: int | None = None) -> AclServer:
    """The emulator of a validated turntable_node parameter set (schema.SCHEMA): absolute
    limits from max_rate_deg_s / max_accel_deg_s2, the resolver view of the imperfections,
    acl_server.axis_map / mode_reply / reply_delay_s / port (`port` overrides it)."""
    controller = AclController(
        servos, rate_limits_deg=p["max_rate_deg_s"], accel_limits_deg=p["max_accel_deg_s2"],
        measure=resolver_view(servos, imperfections, p["sample_rate_hz"]),
        axis_map=dict(zip(JOINT_NAMES, (int(n) for n in p["acl_server.axis_map"]))),
        mode_reply=p["acl_server.mode_reply"], lock=lock)
    return AclServer(controller, port=int(p["acl_server.port"] if port is None else port),
                     reply_delay_s=p["acl_server.reply_delay_s"])
