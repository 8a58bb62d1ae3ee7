"""/calibration/run (lab_interfaces/action/RunCalibration) on calibration_node with
`autostart: false`: the rclpy ActionServer glue, one goal at a time (docs/calibration-action.md).

A goal becomes the node's run (goal.goal_parameters, CalibrationNode.begin_run: a new
sequencer per goal); each /calibration/progress of it is also the goal's feedback, with the
time left (time_left). However the run ends (every pose done, a cancel, a failure), it ends
the same controlled way (RunEnd): every axis stopped, the table seen at rest in the joint
states, then results.yaml (for the poses done; `cancelled` for a cancel) and the result. The
node then waits for the next goal."""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.qos import QoSProfile
from rclpy.task import Future

from calibration_node.goal import RESULT_STATUS, goal_options, goal_parameters, result_figures
from calibration_node.run_report import online_document
from calibration_node.table_call import TableCall
from calibration_node.time_left import Plan, planned_seconds, seconds_left
from lab_interfaces.action import RunCalibration
from lab_interfaces.msg import CalibrationResult
from labtwin.cdr import parse_joint_states
from labtwin.estimation import UnderdeterminedError
from labtwin.gimbals import NAMES as JOINT_NAMES
from labtwin.params import ParameterError
from labtwin.table_client import stop_request
from labtwin.topics import CALIBRATION_RUN

if TYPE_CHECKING:
    from calibration_node.node import CalibrationNode

FEEDBACK_DEPTH = 100


def feedback_qos() -> QoSProfile:
    """The feedback's QoS, server and clients alike: reliable, deep enough for every phase
    change of a fast run (a few per step) to reach a client that spins late."""
    return QoSProfile(depth=FEEDBACK_DEPTH)


class RunAction:
    """The action server of `node`: accepts a goal only while no other one runs (the
    reason of a refusal is logged and kept in `last_rejection`: a goal response carries
    none); a cancel is accepted and ends the run as RunEnd does."""

    def __init__(self, node: CalibrationNode) -> None:
        self.node = node
        self.handle: ServerGoalHandle | None = None  # the goal running
        self.busy = False  # a goal accepted and not yet answered
        self.ended: Future = Future()
        self.plan: Plan = []
        self.accepted_at = 0.0
        self.last_rejection = ""
        self._schedule_dir: Path | None = None
        self.server = ActionServer(node, RunCalibration, CALIBRATION_RUN, self.execute,
                                   goal_callback=self.on_goal, cancel_callback=self.on_cancel,
                                   feedback_pub_qos_profile=feedback_qos())

    @property
    def schedule_dir(self) -> Path:
        """Where a goal's schedule content is written: beside results.yaml (a temporary
        directory when the node writes none)."""
        if self._schedule_dir is None:
            results = self.node.p["results_path"]
            self._schedule_dir = (Path(results).resolve().parent if results else
                                  Path(tempfile.mkdtemp(prefix="calibration_goal_")))
        return self._schedule_dir

    def on_goal(self, _goal: RunCalibration.Goal) -> GoalResponse:
        if self.busy:
            self.last_rejection = (f"goal rejected: a calibration is running ({self.where()}): "
                                   "one goal at a time; cancel it or wait for its result")
            self.node.get_logger().warning(self.last_rejection)
            return GoalResponse.REJECT
        self.busy = True
        return GoalResponse.ACCEPT

    def on_cancel(self, handle: ServerGoalHandle) -> CancelResponse:
        if self.handle is not None and handle.goal_id == self.handle.goal_id:
            self.node.end_run("cancelled", f"cancelled by the client at {self.where()}")
        return CancelResponse.ACCEPT

    def where(self) -> str:
        seq = self.node.seq
        return (f"step {seq.step_index + 1}/{len(seq.steps)} '{seq.step.label}', "
                f"{self.node.phase}")

    async def execute(self, handle: ServerGoalHandle) -> RunCalibration.Result:
        """Run the goal on the node; its result once the run has ended (RunEnd)."""
        self.handle, self.accepted_at, self.ended = handle, time.monotonic(), Future()
        goal = handle.request
        try:
            params = goal_parameters(self.node.p, goal.schedule, goal_options(goal),
                                     self.schedule_dir)
            self.plan = planned_seconds(self.node.begin_run(params), params["settle_hold_s"])
        except ParameterError as exc:  # nothing has moved
            self.node.get_logger().error(f"calibration goal refused: {exc}")
            self.ended.set_result(failed_result(str(exc)))
        result = await self.ended
        {"cancelled": handle.canceled, "failed": handle.abort}.get(result.status,
                                                                   handle.succeed)()
        self.handle, self.busy = None, False
        return result

    def feedback(self, step: int, steps: int, label: str, phase: str) -> None:
        """The goal's feedback at a phase change of step `step` (1-based)."""
        if self.handle is None:
            return
        elapsed = time.monotonic() - self.accepted_at
        self.handle.publish_feedback(RunCalibration.Feedback(
            step=step, steps=steps, label=label, phase=phase, elapsed_s=elapsed,
            remaining_s=seconds_left(self.plan, step - 1, phase, elapsed)))

    def finish(self, status: str, reason: str) -> None:
        """The run is over, the table at rest: results.yaml unless it failed (its status
        then says complete or partial), /calibration/result, the goal's result."""
        node, seq = self.node, self.node.seq
        result = failed_result(reason)
        result.steps, result.poses_done = len(seq.steps), len(seq.poses)
        if status != "failed":
            try:
                doc, estimates, table, warnings = online_document(
                    node.run_p, seq, node.table_requests, reason if status == "cancelled" else "")
            except UnderdeterminedError as exc:
                status, reason = "failed", f"no calibration from the poses averaged: {exc}"
            else:
                status, reason = RESULT_STATUS[doc["run"]["status"]], "; ".join(warnings)
                result.results_path = node.deliver(doc, estimates if status != "cancelled"
                                                   else {}, table)
                for name, value in result_figures(doc).items():
                    setattr(result, name, value)
        if status in ("failed", "cancelled"):
            node.pub_result.publish(CalibrationResult(success=False, reason=reason))
        result.status, result.reason = status, reason
        node.get_logger().info(f"calibration goal {status}" + (f": {reason}" if reason else ""))
        self.ended.set_result(result)


def failed_result(reason: str) -> RunCalibration.Result:
    """A result with status `failed` and no figures (NaN)."""
    return RunCalibration.Result(status="failed", reason=reason, gyro_bias_max_abs=math.nan,
                                 gyro_bias_sigma_max=math.nan, accel_bias_max_abs=math.nan,
                                 accel_bias_sigma_max=math.nan)


class RunEnd:
    """The controlled end of a goal's run: once no table command is in flight (a spin
    answered after the stop would set the table turning again), every axis is stopped; then
    the joint states are watched until every axis is at rest (|velocity| <=
    settle_rate_tol_deg_s; in lockstep the node grants the clock on meanwhile) or
    settle_timeout_s of their time has passed; then RunAction.finish."""

    def __init__(self, node: CalibrationNode, status: str, reason: str) -> None:
        self.node, self.status, self.reason = node, status, reason
        self.stop_sent = self.stopped = self.over = False
        self.first_ns: int | None = None  # the first joint stamp after the stop's answer
        self.stop_when_idle()

    def stop_when_idle(self) -> None:
        """Send the stop unless sent, or a command is still in flight (table_call calls
        again after each answer)."""
        if self.stop_sent or self.node.commands_in_flight:
            return
        self.stop_sent = True
        TableCall(self.node, "stop", stop_request(), self.on_stopped)

    def on_stopped(self) -> None:
        self.stopped = True

    def on_joints(self, stamp_ns: int, raw: bytes) -> None:
        """One /joint_states sample: at rest (or out of time) after the stop's answer."""
        if not self.stopped or self.over:
            return
        _, _, velocity = parse_joint_states([raw], JOINT_NAMES)
        if self.first_ns is None:
            self.first_ns = stamp_ns
        limit_s = self.node.run_p["settle_timeout_s"]
        if np.all(np.abs(velocity) <= math.radians(self.node.p["settle_rate_tol_deg_s"])):
            self.finish()
        elif (stamp_ns - self.first_ns) * 1e-9 > limit_s:
            self.give_up(f"the table did not come to rest within {limit_s} s of the stop")

    def give_up(self, reason: str) -> None:
        """The stop failed, or the data stopped: the run failed, no waiting for rest."""
        self.status = "failed"
        self.reason = "; ".join(r for r in (self.reason, reason) if r)
        self.finish()

    def finish(self) -> None:
        if not self.over:
            self.over = True
            self.node.serving.finish(self.status, self.reason)
            self.node.run_over()
