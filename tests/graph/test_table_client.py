"""labtwin.table_client and labtwin.table_command against real servers (real rclpy, real DDS):
the twin's turntable_node in-process at wall time, a table of this test's own that answers
late or loses requests, no table at all; and examples/table_bringup.py as a process against
a turntable_node process."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.node import Node

import slowness
from harness import node_processes, overrides, process_env, table_client
from labtwin import ros_common as rc
from labtwin.table_client import (
    SERVICES,
    TableClient,
    TableRefused,
    TableTimeout,
    at_rate,
    at_rest,
    at_target,
    move_request,
    spin_request,
)
from labtwin.table_command import TableCommand
from turntable_node.node import TurntableNode

pytestmark = pytest.mark.graph
BRINGUP = Path(__file__).resolve().parents[2] / "examples" / "table_bringup.py"
TOL = math.radians(0.01)  # rad, rad/s: the twin without imperfections is exact


def wall_table(ros) -> TurntableNode:
    """The twin at wall time (it steps itself), rate limit 100 deg/s."""
    return ros.add(TurntableNode(context=ros.context, **overrides(
        {"use_sim_time": False, "max_rate_deg_s": [100.0] * 3})))


def test_blocking_move_spin_and_stop_act_as_the_status_shows(ros):
    wall_table(ros)
    table = table_client(ros.node("probe"))
    table.wait_for_table()
    assert table.move([0.3], ["inner"]).success
    status = table.wait_for_status(lambda s: at_target(s, {"inner": 0.3}, TOL), "inner at 0.3")
    assert status.modes[2] == "position" and status.position[2] == pytest.approx(0.3, abs=TOL)
    rate = math.radians(20.0)
    assert table.spin("outer", rate).success
    status = table.wait_for_status(lambda s: at_rate(s, "outer", rate, TOL), "outer spinning")
    assert status.modes[0] == "rate" and status.velocity[0] == pytest.approx(rate, abs=TOL)
    assert table.stop().success
    status = table.wait_for_status(lambda s: at_rest(s, 0.0), "at rest")
    assert list(status.velocity) == [0.0, 0.0, 0.0]
    assert status.position[2] == pytest.approx(0.3, abs=TOL)  # the stop left the move alone


def test_a_refused_request_raises_the_tables_reason_or_returns_it_unchecked(ros):
    wall_table(ros)
    table = table_client(ros.node("probe"))
    with pytest.raises(TableRefused) as unknown:
        table.spin("roll", 0.1)
    assert unknown.value.reason.startswith("unknown axis 'roll'")
    assert unknown.value.name == "spin" and "unknown axis 'roll'" in str(unknown.value)
    with pytest.raises(TableRefused, match=r"exceeds the rate limit 1\.74533 rad/s \(100 deg/s\)"):
        table.spin("inner", math.radians(200.0))
    answer = table.move([0.1, 0.2], check=False)
    assert not answer.success and answer.reason == "3 axes but 2 positions"
    assert table.status().all_settled  # nothing moved
    with pytest.raises(TableTimeout, match=r"/turntable/get_status never showed inner at 1 rad "
                                           r"within 0\.3 s"):
        table.wait_for_status(lambda s: at_target(s, {"inner": 1.0}, TOL), "inner at 1 rad", 0.3)


def test_a_call_without_a_table_times_out_naming_the_service(ros):
    timeout = 0.5
    table = TableClient(ros.node("probe"), timeout_s=timeout)
    started = time.monotonic()
    with pytest.raises(TableTimeout, match=r"/turntable/move_axes after 0\.5 s \(not available"):
        table.move([0.1], ["inner"])
    waited = time.monotonic() - started
    assert timeout <= waited < timeout + slowness.scaled(1.0), waited
    with pytest.raises(TableTimeout) as missing:
        table.wait_for_table(0.1)
    assert all(name in str(missing.value) for _, name in SERVICES.values())


class LateTable(Node):
    """A table of this test: it answers each command `answer_delay_s` late and loses (neither
    executes nor answers) its first `lose` commands; what it executed is in `executed`. Its
    status is exact at once: an executed move is at its target, a spin at its rate."""

    def __init__(self, context, answer_delay_s: float = 0.0, lose: int = 0) -> None:
        super().__init__("late_table", context=context)
        self.delay_s, self.lose = answer_delay_s, lose
        self.executed: list[tuple[str, object]] = []
        self.answered = 0
        self.position = {"outer": 0.0, "middle": 0.0, "inner": 0.0}
        self.velocity = dict.fromkeys(self.position, 0.0)
        self.dropping = False
        for name, (srv_type, srv_name) in SERVICES.items():
            service = self.create_service(srv_type, srv_name, getattr(self, f"on_{name}"),
                                          qos_profile=rc.service_qos())
            if name != "status":
                service.send_response = self.later(service)

    def later(self, service):
        def send(response, header) -> None:
            if self.dropping:
                self.dropping = False
                return

            def fire() -> None:
                timer.cancel()
                self.destroy_timer(timer)
                type(service).send_response(service, response, header)
                self.answered += 1
            timer = rc.steady_timer(self, max(self.delay_s, 1e-3), fire)
        return send

    def command(self, name: str, request, response, act) -> object:
        if self.lose > 0:
            self.lose -= 1
            self.dropping = True
            return response
        self.executed.append((name, request))
        act()
        response.success = True
        return response

    def on_move(self, request, response):
        return self.command("move", request, response, lambda: self.position.update(
            zip(request.axes, request.positions)))

    def on_spin(self, request, response):
        return self.command("spin", request, response, lambda: self.velocity.update(
            {request.axis: request.rate}))

    def on_stop(self, request, response):
        return self.command("stop", request, response, lambda: self.velocity.update(
            dict.fromkeys(request.axes or self.velocity, 0.0)))

    def on_status(self, _request, response):
        response.axes = list(self.position)
        response.modes = ["rate" if self.velocity[a] else "position" for a in self.position]
        response.settled = [True] * 3
        response.position = list(self.position.values())
        response.velocity = list(self.velocity.values())
        response.all_settled = True
        return response


def command(table: TableClient, name: str, request, retries: int = 5) -> TableCommand:
    return TableCommand(table, name, request, timeout_s=0.2, retries=retries,
                        position_tol=TOL, rate_tol=TOL)


def test_a_late_answer_is_not_resent_when_the_status_shows_the_command_acting(ros):
    delay = slowness.scaled(1.5)  # well after the first status read (0.2 s)
    late = ros.add(LateTable(ros.context, answer_delay_s=delay))
    table = table_client(ros.node("probe"))
    table.wait_for_table()
    move = command(table, "move", move_request({"inner": 0.5}))
    assert move.run() is None  # ended on the status (acting), before the answer
    assert (move.sends, move.status_reads) == (1, 1) and late.answered == 0
    spin = command(table, "spin", spin_request("outer", 0.2))
    assert spin.run() is None and spin.sends == 1
    assert ros.spin_until(lambda: late.answered == 2, delay + 5.0)  # late answers, ignored
    assert [name for name, _ in late.executed] == ["move", "spin"]  # each once


def test_a_lost_command_is_sent_again_once_the_status_shows_it_not_acting(ros):
    late = ros.add(LateTable(ros.context, lose=1))
    table = table_client(ros.node("probe"))
    table.wait_for_table()
    move = command(table, "move", move_request({"middle": -0.4}))
    assert move.run().success  # the second send's answer
    assert (move.sends, move.status_reads) == (2, 1)
    assert [(n, list(r.positions)) for n, r in late.executed] == [("move", [-0.4])]


def test_a_table_that_loses_every_command_fails_it_after_the_retries(ros):
    late = ros.add(LateTable(ros.context, lose=1000))
    table = table_client(ros.node("probe"))
    table.wait_for_table()
    with pytest.raises(TableTimeout, match=r"no answer from /turntable/spin_axis after .* "
                                           r"\(4 request\(s\), 3 status read\(s\); "
                                           r"timeout_s = 0\.2, retries = 3\)"):
        command(table, "spin", spin_request("inner", 0.1), retries=3).run()
    with pytest.raises(TableTimeout, match=r"no answer from /turntable/stop after [0-9.]+ s "
                                           r"\(the request sent, timeout 0\.5 s\)"):
        table.stop(timeout_s=0.5)  # a plain call: one request, no status read
    assert late.executed == [] and late.lose == 1000 - 5


def test_a_refused_command_ends_at_once_with_the_reason(ros):
    wall_table(ros)
    table = table_client(ros.node("probe"))
    table.wait_for_table()
    spin = command(table, "spin", spin_request("roll", 0.1))
    with pytest.raises(TableRefused, match="turntable refused spin .*: unknown axis 'roll'"):
        spin.run()
    assert (spin.sends, spin.status_reads) == (1, 0)


def bringup(ros, *args: str) -> subprocess.CompletedProcess:
    """examples/table_bringup.py run to its end on `ros`'s domain."""
    return subprocess.run([sys.executable, str(BRINGUP), *args], env=process_env(ros),
                          capture_output=True, text=True, timeout=120)


def test_the_bringup_script_moves_spins_and_stops_a_table_process(ros, tmp_path):
    alone = bringup(ros, "--timeout-s", "1")  # no table yet
    assert alone.returncode == 1
    assert "table bring-up failed: no answer from /turntable/move_axes" in alone.stderr
    assert "/turntable/get_status after 1.0 s (not available)" in alone.stderr
    with node_processes(ros, tmp_path, {"turntable_node": {"use_sim_time": False}}):
        done = bringup(ros, "--angle-deg", "3", "--rate-deg-s", "15", "--spin-s", "0.3",
                       "--timeout-s", "20")
        assert done.returncode == 0, done.stdout + done.stderr
        out = done.stdout
        assert "status at the start:" in out and "status at the end:" in out
        for axis in ("outer", "middle", "inner"):
            assert f"moved {axis} to 3.0000 deg" in out and f"moved {axis} to 0.0000 deg" in out
        assert "spinning inner at 15.0000 deg/s" in out
        end = out.split("status at the end:")[1].splitlines()
        rows = [line.split() for line in end if line.split()[:1] in (["outer"], ["middle"],
                                                                     ["inner"])]
        assert [r[0] for r in rows] == ["outer", "middle", "inner"]
        assert all(r[1] == "position" and float(r[4]) == 0.0 for r in rows), end
        assert out.rstrip().endswith("table bring-up: OK")
        refused = bringup(ros, "--spin-axis", "roll", "--angle-deg", "1", "--timeout-s", "20")
    assert refused.returncode == 1
    assert "table bring-up failed: turntable refused spin" in refused.stderr
    assert "unknown axis 'roll'" in refused.stderr
