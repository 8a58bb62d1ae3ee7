"""1000 random service requests against a running turntable node (issue 6): none may crash
it, every refusal says why, and the table never leaves its rate and acceleration limits."""

from __future__ import annotations

import math

import numpy as np

from harness import overrides, table_client
from lab_interfaces.msg import SampleBatch
from lab_interfaces.srv import GetAxesStatus, MoveAxes, SpinAxis, StopAxes
from labtwin import ros_common as rc
from labtwin.topics import TRUE_JOINT_STATES
from turntable_node.node import TurntableNode

MAX_RATE_DEG_S, MAX_ACCEL_DEG_S2 = 300.0, 200.0
AXES = ["outer", "middle", "inner", "", "Outer", "roll", "outer "]
ODD = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, -0.0, 5e-324]


def number(rng: np.random.Generator, scale: float) -> float:
    """Mostly plausible values, sometimes at or beyond a limit, sometimes pathological."""
    pick = rng.random()
    if pick < 0.15:
        return float(rng.choice(ODD))
    if pick < 0.3:
        return float(rng.choice([-1.0, 1.0]) * scale * rng.uniform(0.99, 1.01))
    return float(rng.normal(0.0, scale))


def request(rng: np.random.Generator, max_rate: float):
    kind = rng.integers(4)
    if kind == 0:
        n = int(rng.integers(0, 5))
        req = MoveAxes.Request(axes=[str(rng.choice(AXES[:4] if rng.random() < 0.8 else AXES))
                                     for _ in range(n)])
        m = n if rng.random() < 0.85 else int(rng.integers(0, 5))
        req.positions = [number(rng, 4.0) for _ in range(m)]
        return "move", req
    if kind == 1:
        return "spin", SpinAxis.Request(axis=str(rng.choice(AXES)),
                                        rate=number(rng, max_rate))
    if kind == 2:
        return "stop", StopAxes.Request(axes=[str(rng.choice(AXES))
                                              for _ in range(int(rng.integers(0, 3)))])
    return "status", GetAxesStatus.Request()


def test_a_thousand_random_requests_neither_crash_nor_overdrive_the_table(ros):
    table = ros.add(TurntableNode(context=ros.context, **overrides({
        "use_sim_time": False, "wall_batch_size": 20,
        "max_rate_deg_s": [MAX_RATE_DEG_S] * 3, "max_accel_deg_s2": [MAX_ACCEL_DEG_S2] * 3})))
    client_node = ros.node("fuzzer")
    client = table_client(client_node)
    true_joints: list[SampleBatch] = []
    client_node.create_subscription(SampleBatch, TRUE_JOINT_STATES, true_joints.append,
                                    rc.stream_qos(200))
    assert ros.spin_until(lambda: not client.missing(), 10.0)
    rng = np.random.default_rng(647)
    max_rate = math.radians(MAX_RATE_DEG_S)
    refused = 0
    for i in range(1000):
        kind, req = request(rng, max_rate)
        future = client.call_async(kind, req)
        assert ros.spin_until(future.done, 5.0), f"request {i} ({kind} {req}) got no answer"
        response = future.result()
        if kind != "status" and not response.success:
            refused += 1
            assert response.reason, f"request {i} ({kind} {req}) refused without a reason"
        if kind == "status":
            assert np.all(np.abs(response.velocity) <= max_rate * (1 + 1e-12))
    ros.spin_for(0.5)
    assert table.context.ok() and 100 < refused < 900  # both kinds were exercised
    velocity = np.concatenate([rc.unpack_batch(b)["velocity"] for b in true_joints if b.count])
    accel = np.concatenate([rc.unpack_batch(b)["acceleration"] for b in true_joints if b.count])
    assert len(velocity) > 100 and np.all(np.isfinite(velocity))
    assert np.abs(velocity).max() <= max_rate * (1 + 1e-12)
    assert np.abs(accel).max() <= math.radians(MAX_ACCEL_DEG_S2) * (1 + 1e-12)
    status = client.status_async()
    assert ros.spin_until(status.done, 5.0) and len(status.result().axes) == 3
