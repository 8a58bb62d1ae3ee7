"""turntable_node's hardware mode: what a real AC3350 driver sends, so the calibration can be
tested against it (parameters `hardware.*`, wall time only).

- /joint_states come from a steady wall timer of their own at `hardware.joint_rate_hz` (a
  driver polling the controller), each stamped with the host clock when it is taken (real
  timer jitter, not k / rate), with the QoS `hardware.qos`, a seeded fraction dropped.
- The /turntable/* services answer `hardware.answer_delay_s` late (a slow controller); the
  command itself acts when the request arrives, and the executor keeps running meanwhile.

The twin's own batches (/uut/true_motion, /turntable/true_joint_states) keep their k / rate
grid: they are the truth, not what a driver sends.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.service import Service

from labtwin import ros_common as rc

DROP_STREAM = 0x7AB1E  # seed key of the table's drops: independent of the IMU's at one seed


def drop_generator(seed: int, scenario_seed: int) -> np.random.Generator:
    """The drops' generator: `hardware.seed`, or the scenario's seed for -1."""
    return np.random.default_rng([scenario_seed if seed < 0 else seed, DROP_STREAM])


def defer_responses(node: Node, services: Iterable[Service], delay_s: float) -> None:
    """Send every response of `services` `delay_s` s of wall time after its callback ran.

    Both executors send a reply through `service.send_response(response, header)` right
    after the (synchronous) callback returns: rclpy's Executor._execute_service and the C++
    EventsExecutor alike. Each service gets its own send_response that instead starts a
    one-shot steady timer sending the reply with the request's header: the callback (the
    command) runs at arrival, nothing blocks, requests in flight overlap freely.

    Not an `async def` callback awaiting a timer's Future: rclpy 7.1.6's EventsExecutor hands
    the coroutine itself to send_response (TypeError), and the SingleThreadedExecutor never
    runs the timer while the coroutine holds the node's default (mutually exclusive)
    callback group.
    """
    for service in services:
        def send_later(response: Any, header: Any, service: Service = service) -> None:
            def fire() -> None:
                timer.cancel()
                node.destroy_timer(timer)
                Service.send_response(service, response, header)
            timer = rc.steady_timer(node, delay_s, fire)

        service.send_response = send_later
