"""A calibration started, followed and cancelled from a script: a client of the
/calibration/run action (lab_interfaces/action/RunCalibration) of a calibration_node started
with `autostart: false` (docs/calibration-action.md).

    .venv/bin/python examples/run_calibration_client.py [SCHEDULE] [--rate-deg-s 40] \\
        [--rate-turns 10] [--static-window-s 10] [--settle-hold-s 0.5] \\
        [--settle-timeout-s 120] [--timeout-s 30] [--ros-args ...]

SCHEDULE: a built-in schedule name (six_position, six_rate_six_position, ...), or a schedule
file (its content is sent), or nothing for the node's own schedule. It prints one line per
feedback (step, phase, time elapsed and left) and the result; Ctrl-C cancels the goal (the
node stops every axis and writes results.yaml for the poses done) and waits for its result.
Exit 0 for `complete`, 1 for `partial` or `failed` or a rejected goal, 130 when cancelled.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import rclpy
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from calibration_node.run_action import feedback_qos
from lab_interfaces.action import RunCalibration
from labtwin.topics import CALIBRATION_RUN

DISCOVERY_SETTLE_S = 1.0
EXIT = {"complete": 0, "partial": 1, "failed": 1, "cancelled": 130}


def arguments(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="run_calibration_client",
                                     description="Run one calibration through /calibration/run.")
    parser.add_argument("schedule", nargs="?", default="",
                        help="built-in schedule name or schedule file (default: the node's)")
    for option, unit in (("rate-deg-s", "deg/s"), ("rate-turns", "turns"),
                         ("static-window-s", "s"), ("settle-hold-s", "s"),
                         ("settle-timeout-s", "s")):
        kind, name = (int if option == "rate-turns" else float), option.replace("-", "_")
        parser.add_argument(f"--{option}", type=kind, default=kind(0),
                            help=f"the goal's {name} ({unit}; default: the node's parameter)")
    parser.add_argument("--timeout-s", type=float, default=30.0,
                        help="wait this long for the action server (default 30 s)")
    return parser.parse_args(argv)


def goal_of(args: argparse.Namespace) -> RunCalibration.Goal:
    """The goal: a schedule file's content, or the name as given."""
    schedule = args.schedule
    if schedule and Path(schedule).is_file():
        schedule = Path(schedule).read_text()
    return RunCalibration.Goal(schedule=schedule, rate_deg_s=args.rate_deg_s,
                               rate_turns=args.rate_turns, static_window_s=args.static_window_s,
                               settle_hold_s=args.settle_hold_s,
                               settle_timeout_s=args.settle_timeout_s)


def feedback_line(feedback: RunCalibration.Feedback) -> str:
    return (f"step {feedback.step:3d}/{feedback.steps}  {feedback.phase:<8s} "
            f"{feedback.elapsed_s:7.1f} s elapsed, about {feedback.remaining_s:7.1f} s left  "
            f"{feedback.label}")


def result_lines(result: RunCalibration.Result) -> list[str]:
    lines = [f"result: {result.status} ({result.poses_done} of {result.steps} poses)"]
    if result.reason:
        lines.append(f"  reason: {result.reason}")
    if result.results_path:
        lines.append(f"  results: {result.results_path}")
    lines.append(f"  gyro  max |bias| {result.gyro_bias_max_abs:.3e} rad/s "
                 f"(sigma up to {result.gyro_bias_sigma_max:.1e})")
    lines.append(f"  accel max |bias| {result.accel_bias_max_abs:.3e} m/s^2 "
                 f"(sigma up to {result.accel_bias_sigma_max:.1e})")
    return lines


def spin_until(executor: SingleThreadedExecutor, future) -> None:
    while not future.done():
        executor.spin_once(timeout_sec=0.1)


def run(node: Node, executor: SingleThreadedExecutor, args: argparse.Namespace) -> int:
    client = ActionClient(node, RunCalibration, CALIBRATION_RUN,
                          feedback_sub_qos_profile=feedback_qos())
    if not client.wait_for_server(timeout_sec=args.timeout_s):
        print(f"no action server {CALIBRATION_RUN} within {args.timeout_s:g} s: is "
              "calibration_node running with autostart: false?", file=sys.stderr)
        return 1
    # the server may discover this client a little after the client saw it; a goal's answer
    # sent before that is lost (rmw waits 100 ms for it): let discovery settle first
    deadline = time.monotonic() + DISCOVERY_SETTLE_S
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    sent = client.send_goal_async(goal_of(args),
                                  feedback_callback=lambda m: print(feedback_line(m.feedback),
                                                                    flush=True))
    spin_until(executor, sent)
    handle = sent.result()
    if not handle.accepted:
        print("goal rejected: the node runs one goal at a time (its log says why)",
              file=sys.stderr)
        return 1
    answer = handle.get_result_async()
    try:
        spin_until(executor, answer)
    except KeyboardInterrupt:
        print("Ctrl-C: cancelling the goal (every axis stops) ...", flush=True)
        spin_until(executor, handle.cancel_goal_async())
        spin_until(executor, answer)
    response = answer.result()
    print("\n".join(result_lines(response.result)))
    if response.status == GoalStatus.STATUS_CANCELED:
        return EXIT["cancelled"]
    return EXIT.get(response.result.status, 1)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    args = arguments(remove_ros_args(argv)[1:])
    # Ctrl-C must leave the context up (a KeyboardInterrupt here): the cancel is sent on it
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("run_calibration_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        return run(node, executor, args)
    except ExternalShutdownException:
        return 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
