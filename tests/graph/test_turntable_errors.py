"""turntable_node with its error models on (issue 4), in-process on real rclpy: resolver view
of /joint_states, foundation motion into the disturbance channels, refusals that change
nothing, parameters refused at construction. Expected values are hand calculations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import JointState

import slowness
from harness import collect, feed, foundation_batch, overrides, table_client
from lab_interfaces.msg import SampleBatch
from lab_interfaces.srv import MoveAxes, SpinAxis, StopAxes
from labtwin import ros_common as rc
from labtwin.params import ParameterError
from labtwin.topics import (
    FOUNDATION_STATE,
    JOINT_STATES,
    SRV_MOVE,
    SRV_SPIN,
    SRV_STATUS,
    SRV_STOP,
    TRUE_JOINT_STATES,
    TRUE_UUT_MOTION,
)
from turntable_node.node import TurntableNode

ARCSEC = math.pi / 648000.0  # rad per arc second, by hand


def true_positions(batches) -> np.ndarray:
    return np.concatenate([rc.unpack_batch(b)["position"] for b in batches])


def test_joint_states_carry_the_resolver_view_of_the_true_angle(ros):
    # inner resolver: e(theta) = a sin(theta), a = 2"; at theta = 30 deg, e = a / 2 = 1"
    ros.add(TurntableNode(context=ros.context, **overrides({
        "use_sim_time": True, "imperfections.inner.resolver.orders": [1.0],
        "imperfections.inner.resolver.amplitude_arcsec": [2.0],
        "imperfections.inner.resolver.phase_deg": [0.0]})))
    probe = ros.node("probe")
    joints = collect(probe, JOINT_STATES, JointState)
    truth = collect(probe, TRUE_JOINT_STATES, SampleBatch, 200)
    pub = probe.create_publisher(SampleBatch, FOUNDATION_STATE, rc.stream_qos(200))
    table = table_client(probe)
    assert table.move([math.pi / 6], ["inner"]).success
    # the 30 deg move takes 2 sqrt(30 / 500) = 0.49 s of the 1 s fed
    feed(ros, pub, 0, 400, lambda: len(joints) == 400)
    assert ros.spin_until(lambda: sum(b.count for b in truth) == 400)
    true_pos = true_positions(truth)
    last = joints[-1]
    assert true_pos[-1, 2] == pytest.approx(math.pi / 6, abs=1e-15)
    assert last.position[2] - true_pos[-1, 2] == pytest.approx(1.0 * ARCSEC, abs=1e-13)
    assert last.velocity[2] == 0.0
    assert list(last.position[:2]) == list(true_pos[-1, :2]) == [0.0, 0.0]  # no error there
    state = table.status()
    assert state.position[2] == last.position[2]  # the status reports the resolver too


def test_foundation_rate_appears_in_the_disturbance_channels(ros):
    ros.add(TurntableNode(context=ros.context, **overrides({"use_sim_time": True})))
    probe = ros.node("probe")
    motion = collect(probe, TRUE_UUT_MOTION, SampleBatch, 200)
    pub = probe.create_publisher(SampleBatch, FOUNDATION_STATE, rc.stream_qos(200))
    table = table_client(probe)
    w = (1e-4, -2e-4, 3e-4)  # rad/s, constant: no angular acceleration
    # table at zero angles: R_b_l = I, so the disturbance rate is w itself; the centre of
    # rotation 1 m above the mount (table.center_height_m default) feels w x (w x rho) =
    # w (w . rho) - rho |w|^2 = [3, -6, 9 - 14] 1e-8 m/s^2 with rho = [0, 0, 1] m
    feed(ros, pub, 0, 40, lambda: len(motion) == 1, rate=w)
    got = rc.unpack_batch(motion[0])
    np.testing.assert_allclose(got["disturbance_angular_rate"], np.tile(w, (40, 1)),
                               rtol=0, atol=1e-18)
    np.testing.assert_allclose(got["disturbance_specific_force"],
                               np.tile([3e-8, -6e-8, -5e-8], (40, 1)), rtol=0, atol=1e-15)
    # outer at 90 deg (passive Rz: components [v_y, -v_x, v_z]); while the base is still the
    # disturbance is exactly zero and left out of the batches (labtwin.batch_channels)
    assert table.move([math.pi / 2], ["outer"]).success
    feed(ros, pub, 40, 400, lambda: len(motion) == 11)  # the move takes 2 sqrt(90 / 500) = 0.85 s
    still = [rc.unpack_batch(b) for b in motion[1:]]
    assert all(set(b) == {"angular_rate", "specific_force"} and len(b["angular_rate"]) == 40
               for b in still)
    assert np.abs(still[5]["angular_rate"]).max() > 1e-3  # the move's rate is in the motion
    feed(ros, pub, 440, 40, lambda: len(motion) == 12, rate=w)
    rotated = rc.unpack_batch(motion[-1])["disturbance_angular_rate"]
    np.testing.assert_allclose(rotated, np.tile([w[1], -w[0], w[2]], (40, 1)), rtol=0,
                               atol=1e-18)
    assert set(rc.unpack_batch(motion[0])) == {"angular_rate", "specific_force",
                                               "disturbance_angular_rate",
                                               "disturbance_specific_force"}


ERRORS = {"imperfections.inner.resolver.orders": [1.0, 2.0],
          "imperfections.inner.resolver.amplitude_arcsec": [1.0, 0.5],
          "imperfections.inner.resolver.phase_deg": [0.0, 60.0],
          "imperfections.inner.resolver.noise_arcsec": 0.2,
          "imperfections.inner.tracking.rms_arcsec": 0.3,
          "imperfections.inner.rate.orders": [1.0], "imperfections.inner.rate.ripple_ppm": [10.0],
          "imperfections.inner.rate.phase_deg": [0.0]}
REF = "/ref"  # a twin table on remapped names that never sees the refused requests
REMAPS = (JOINT_STATES, TRUE_JOINT_STATES, TRUE_UUT_MOTION, SRV_MOVE, SRV_SPIN,
          SRV_STOP, SRV_STATUS)


def reference_table(ros):
    args = ["--ros-args", "-r", "__node:=turntable_ref"]
    for name in REMAPS:
        args += ["-r", f"{name}:={REF}{name}"]
    return TurntableNode(context=ros.context, cli_args=args, **overrides(
        {"use_sim_time": True, **ERRORS}))


def test_refused_requests_leave_the_motion_unchanged(ros):
    ros.add(TurntableNode(context=ros.context, **overrides({"use_sim_time": True, **ERRORS})))
    ros.add(reference_table(ros))
    probe = ros.node("probe")
    joints = collect(probe, JOINT_STATES, JointState)
    ref = collect(probe, REF + JOINT_STATES, JointState)
    pub = probe.create_publisher(SampleBatch, FOUNDATION_STATE, rc.stream_qos(200))
    table = table_client(probe)
    for prefix in ("", REF):
        assert table_client(probe, prefix).spin("inner", math.radians(40.0)).success
    feed(ros, pub, 0, 200, lambda: len(joints) == 200)
    refusals = [("spin", SpinAxis.Request(axis="inner", rate=math.radians(2000.0)), "rate limit"),
                ("spin", SpinAxis.Request(axis="outer", rate=math.nan), "rate limit"),
                ("spin", SpinAxis.Request(axis="roll", rate=0.1), "unknown axis 'roll'"),
                ("move", MoveAxes.Request(axes=["middle"], positions=[math.nan]), "finite angle"),
                ("stop", StopAxes.Request(axes=["inner", "yaw"]), "unknown axis 'yaw'")]
    for name, request, reason in refusals:
        response = table.call(name, request, check=False)
        assert not response.success and reason in response.reason
    feed(ros, pub, 200, 400, lambda: len(joints) == 600)
    assert ros.spin_until(lambda: len(ref) == 600)
    mine = np.array([j.position for j in joints] + [j.velocity for j in joints])
    theirs = np.array([j.position for j in ref] + [j.velocity for j in ref])
    assert np.array_equal(mine, theirs)  # bit for bit the table that never saw the requests
    assert abs(joints[-1].velocity[2] - math.radians(40.0)) < math.radians(40.0) * 1e-4


@pytest.mark.parametrize(("params", "message"), [
    ({"imperfections.inner.resolver.orders": [1.0, 2.0],
      "imperfections.inner.resolver.amplitude_arcsec": [1.0],
      "imperfections.inner.resolver.phase_deg": [0.0, 0.0]},
     r"turntable_node\.imperfections\.inner\.resolver\.amplitude_arcsec has 1 values"),
    ({"imperfections.outer.resolver.orders": [1.5],
      "imperfections.outer.resolver.amplitude_arcsec": [1.0],
      "imperfections.outer.resolver.phase_deg": [0.0]},
     r"turntable_node\.imperfections\.outer\.resolver\.orders = \[1\.5\]: expected integers"),
    ({"imperfections.middle.resolver.noise_arcsec": -1.0},
     r"imperfections\.middle\.resolver\.noise_arcsec = -1\.0 is out of range: expected float "
     r"in \[0, 200\]"),
    ({"imperfections.middle.rate.orders": [0.0], "imperfections.middle.rate.ripple_ppm": [1.0],
      "imperfections.middle.rate.phase_deg": [0.0]},
     r"imperfections\.middle\.rate\.orders\[0\] = 0\.0 is out of range"),
    ({"imperfections.inner.tracking.rms_arcsec": math.nan},
     r"imperfections\.inner\.tracking\.rms_arcsec = nan: not a finite number"),
    ({"gimbals.outer.wobble.orders": [1.0], "gimbals.outer.wobble.amplitude_arcsec": [0.27],
      "gimbals.outer.wobble.phase_deg": [0.0, 0.0]},
     r"gimbals\.outer\.wobble\.amplitude_arcsec has 1 values: expected 2 per order"),
    ({"gimbals.non_orthogonality_arcsec": [5.0, 5.0]},
     r"gimbals\.non_orthogonality_arcsec has 2 values"),
])
def test_bad_imperfection_parameters_are_refused_at_construction(ros, params, message):
    with pytest.raises(ParameterError, match=message):
        TurntableNode(context=ros.context, **overrides({"use_sim_time": True, **params}))


def test_a_corrupt_foundation_batch_stops_the_table_with_a_clear_error(ros):
    table = ros.add(TurntableNode(context=ros.context, **overrides({"use_sim_time": True})))
    probe = ros.node("probe")
    motion = collect(probe, TRUE_UUT_MOTION, SampleBatch, 200)
    pub = probe.create_publisher(SampleBatch, FOUNDATION_STATE, rc.stream_qos(200))
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    wait = slowness.scaled(0.2)
    # positive control: within the wait below, a good batch is computed and arrives
    feed(ros, pub, 0, 40, lambda: len(motion) == 1, timeout=wait)
    pub.publish(foundation_batch(40, 40, rate=(math.nan, 0.0, 0.0)))
    assert ros.spin_until(table.done.done)
    assert table.done.result() == 1  # the process exits non-zero: the runner names it
    ros.spin_for(wait)
    assert len(motion) == 1  # nothing computed from the corrupt batch
