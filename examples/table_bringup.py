"""Bring-up of a turntable: what to run when a table is first connected (the twin's
turntable_node at wall time, or acutrol_driver in front of the real ACUTROL3000 or the ACL
emulator). It waits for the four /turntable/* services, prints the status, moves each axis
by a small angle and back, spins one axis briefly at a low rate, stops, and prints the
status again, all through labtwin.table_client.TableClient.

    .venv/bin/python examples/table_bringup.py [--angle-deg 5] [--rate-deg-s 10] \\
        [--spin-axis inner] [--spin-s 1] [--timeout-s 10] [--ros-args ...]

Exit 0 once everything went as commanded; 1 with the reason on a refusal (the table's own
words) or a timeout (the service and the time waited); 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import math
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from lab_interfaces.srv import GetAxesStatus
from labtwin.gimbals import NAMES
from labtwin.table_client import SERVICES, TableClient, TableError, at_rate, at_rest, at_target


def arguments(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="table_bringup", description="First moves of a newly connected turntable.")
    parser.add_argument("--angle-deg", type=float, default=5.0,
                        help="each axis is moved by this angle and back (default 5)")
    parser.add_argument("--rate-deg-s", type=float, default=10.0,
                        help="the rate of the spin (default 10 deg/s)")
    parser.add_argument("--spin-axis", default=NAMES[-1],
                        help=f"the axis spun ({', '.join(NAMES)}; default {NAMES[-1]})")
    parser.add_argument("--spin-s", type=float, default=1.0,
                        help="how long the axis spins once at its rate (default 1 s)")
    parser.add_argument("--timeout-s", type=float, default=10.0,
                        help="wait for the services, each answer and each motion (default 10 s)")
    parser.add_argument("--position-tol-deg", type=float, default=0.05,
                        help="at the target within this (default 0.05 deg)")
    parser.add_argument("--rate-tol-deg-s", type=float, default=0.1,
                        help="at the rate, or at rest, within this (default 0.1 deg/s)")
    return parser.parse_args(argv)


def status_text(status: GetAxesStatus.Response) -> str:
    """The status as a small table, one line per axis (degrees)."""
    lines = [f"  {'axis':8}{'mode':10}{'settled':9}{'position_deg':>14}{'velocity_deg_s':>16}"]
    for axis, mode, settled, position, velocity in zip(status.axes, status.modes, status.settled,
                                                       status.position, status.velocity):
        lines.append(f"  {axis:8}{mode:10}{'yes' if settled else 'no':9}"
                     f"{math.degrees(position):14.4f}{math.degrees(velocity):16.4f}")
    if not status.axes:
        lines.append("  (no axes reported: the table refused the status, not active?)")
    return "\n".join(lines)


def move_and_back(table: TableClient, home: dict[str, float], args: argparse.Namespace) -> None:
    """Each axis to its position + angle and back, waiting until it is there each time."""
    tol = math.radians(args.position_tol_deg)
    for axis in NAMES:
        for target in (home.get(axis, 0.0) + math.radians(args.angle_deg), home.get(axis, 0.0)):
            table.move({axis: target})
            table.wait_for_status(lambda s, t={axis: target}: at_target(s, t, tol),
                                  f"{axis} at {math.degrees(target):.4f} deg", args.timeout_s)
            print(f"moved {axis} to {math.degrees(target):.4f} deg", flush=True)


def spin_and_stop(table: TableClient, args: argparse.Namespace) -> GetAxesStatus.Response:
    """Spin the axis, hold the rate for a while, stop: the status at rest."""
    rate, tol = math.radians(args.rate_deg_s), math.radians(args.rate_tol_deg_s)
    axis = args.spin_axis
    table.spin(axis, rate)
    status = table.wait_for_status(lambda s: at_rate(s, axis, rate, tol),
                                   f"{axis} at {args.rate_deg_s} deg/s", args.timeout_s)
    velocity = status.velocity[list(status.axes).index(axis)]
    print(f"spinning {axis} at {math.degrees(velocity):.4f} deg/s", flush=True)
    table.spin_until(lambda: False, args.spin_s)
    table.stop()
    status = table.wait_for_status(lambda s: at_rest(s, tol), "every axis at rest",
                                   args.timeout_s)
    print("stopped: every axis at rest", flush=True)
    return status


def bring_up(table: TableClient, args: argparse.Namespace) -> None:
    table.wait_for_table(args.timeout_s)
    print("table services: " + ", ".join(table.service(name) for name in SERVICES), flush=True)
    start = table.status()
    print("status at the start:\n" + status_text(start), flush=True)
    move_and_back(table, dict(zip(start.axes, start.position)), args)
    end = spin_and_stop(table, args)
    print("status at the end:\n" + status_text(end), flush=True)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    args = arguments(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = Node("table_bringup")
    try:
        bring_up(TableClient(node, timeout_s=args.timeout_s), args)
    except TableError as exc:
        print(f"table bring-up failed: {exc}", file=sys.stderr, flush=True)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print("table bring-up: OK", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
