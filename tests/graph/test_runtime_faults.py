"""Runtime faults of issue 18: bursts of 1000 service requests all answered (twin and driver),
the recorder ending on an early SIGINT without a traceback, and run directories that a killed
runner leaves behind or that two runs share."""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from sensor_msgs.msg import Imu

import slowness
from acutrol_driver.node import AcutrolDriver
from harness import RATE_DEG, driver_params, overrides, table_client, wait_for
from labtwin import ros_common as rc
from labtwin.bag_source import BagSource, open_bag
from labtwin.table_client import TableClient
from labtwin.topics import IMU_DATA
from labtwin_cli import supervise
from labtwin_cli.scenario_check import validate_scenario
from labtwin_cli.spawn import Launch, Proc, executable
from turntable_node.node import TurntableNode

pytestmark = pytest.mark.graph

BURST = 1000
ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / ".venv"


def burst(ros, table: TableClient, limit_rad_s: float) -> list:
    """BURST SpinAxis requests sent at once, without spinning in between: even ones valid
    (inner axis, half the limit), odd ones an unknown axis. Returns the responses (None:
    unanswered after the deadline)."""
    table.wait_for_table(10.0)
    futures = [table.spin_async("inner", 0.5 * limit_rad_s) if i % 2 == 0
               else table.spin_async("roll", 0.1) for i in range(BURST)]
    ros.spin_until(lambda: all(f.done() for f in futures), 20.0)
    return [f.result() if f.done() else None for f in futures]


def check_answers(responses: list) -> None:
    """Every request answered; exactly the even half accepted, the odd half refused with a
    reason naming the unknown axis (expected counts from the construction: 500 / 500)."""
    assert sum(r is None for r in responses) == 0
    assert [r.success for r in responses] == [i % 2 == 0 for i in range(BURST)]
    assert all("roll" in r.reason for r in responses[1::2])


def test_a_burst_of_1000_requests_to_the_twin_is_answered_in_full(ros):
    ros.add(TurntableNode(context=ros.context, **overrides({
        "use_sim_time": False, "wall_batch_size": 20, "max_rate_deg_s": [100.0] * 3})))
    check_answers(burst(ros, table_client(ros.node("burst")), math.radians(100.0)))


def test_a_burst_of_1000_requests_to_the_acutrol_driver_is_answered_in_full(ros, emulator):
    driver = ros.add(AcutrolDriver(context=ros.context, **overrides(driver_params(emulator))))
    assert ros.spin_until(lambda: driver.state_label == "active", 5.0)
    check_answers(burst(ros, table_client(ros.node("burst")), math.radians(RATE_DEG)))


RECORDERS, WAVE = 10, 5  # recorder processes, started WAVE at a time


def test_recorders_interrupted_early_while_data_flows_all_exit_cleanly(ros, tmp_path):
    """10 recorder executables, 5 at a time, SIGTERM at seeded random moments: the first wave
    0.5-1.5 s after start (importing, discovering), the others 0-0.8 s after their
    subscriptions matched a /imu/data publisher in bursts (~20k msg/s) that go on after the signal
    (the close races real writes). Each ends within 5 s without a traceback: one still
    importing at once (exit 143 with one line, or SIGTERM's own end before labtwin's first
    line runs; no bag: nothing was started), any other with exit 0
    and its bag read back closed (indexed); every recorder of the later waves recorded data."""
    rng = random.Random(18)
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros.context.get_domain_id()),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOG_DIR": str(tmp_path / "log")}
    pub = ros.node("imu_source").create_publisher(Imu, IMU_DATA, rc.stream_qos(4000))
    exe = str(executable("lab_recorder", "recorder_node"))
    sent = 0
    recorded: dict[int, int] = {}

    def publish(seconds: float, until=lambda: False) -> None:
        nonlocal sent
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            for _ in range(400):  # bursts: ~20k msg/s, as a flat-out graph sends
                msg = Imu()
                msg.header.stamp.sec, ns = divmod(sent * 2_500_000, 1_000_000_000)
                msg.header.stamp.nanosec = ns
                pub.publish(msg)
                sent += 1
            time.sleep(0.01)

    def start(n: int) -> subprocess.Popen:
        params_file = tmp_path / f"p{n}.yaml"
        params_file.write_text(yaml.safe_dump({
            "/**": {"ros__parameters": {"use_sim_time": True, "sample_rate_hz": 400.0}},
            "recorder_node": {"ros__parameters": {"bag_path": str(tmp_path / f"bag{n}")}}}))
        return subprocess.Popen([exe, "--ros-args", "--params-file", str(params_file)],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)

    for wave in range(RECORDERS // WAVE):
        procs = {wave * WAVE + i: start(wave * WAVE + i) for i in range(WAVE)}
        if wave == 0:
            offsets, t0 = [rng.uniform(0.5, 1.5) for _ in procs], time.monotonic()
        else:  # all matched (bounded), then the signals while data flows
            publish(15.0, until=lambda: pub.get_subscription_count() >= WAVE)
            offsets, t0 = [rng.uniform(0.0, 0.8) for _ in procs], time.monotonic()
        for at, popen in sorted(zip(offsets, procs.values()), key=lambda p: p[0]):
            publish(max(0.0, t0 + at - time.monotonic()))
            popen.send_signal(signal.SIGTERM)  # what the runner sends (supervise._stop_signal)
        publish(0.3)  # data still arriving while the recorders close their bags
        for n, popen in procs.items():
            out, _ = popen.communicate(timeout=slowness.scaled(5.0))
            assert "Traceback" not in out and "Error" not in out, out
            if wave == 0 and popen.returncode in (128 + signal.SIGTERM, -signal.SIGTERM):
                # still importing: nothing started, so it ended at once (in the interpreter's
                # own start-up by SIGTERM's default action, silently)
                assert popen.returncode < 0 or "SIGTERM while starting: ended before " \
                    "anything was started" in out, out
                assert not (tmp_path / f"bag{n}").exists(), out
                recorded[n] = 0
                continue
            assert popen.returncode == 0, out
            assert BagSource(tmp_path / f"bag{n}").problem is None, out  # closed: indexed
            reader = open_bag(tmp_path / f"bag{n}")
            recorded[n] = sum(c.msgcount for c in reader.connections if c.topic == IMU_DATA)
            reader.close()
    late = [recorded[n] for n in range(WAVE, RECORDERS)]
    assert min(late) > 0 and max(recorded.values()) <= sent, recorded


LABTWIN = [sys.executable, "-m", "labtwin_cli.cli"]
TINY = ROOT / "tests" / "data" / "tiny.yaml"


def test_one_out_dir_takes_one_run_and_a_killed_runner_is_reported_interrupted(tmp_path):
    """Two `labtwin run` into one --out at once: exactly one starts nodes, the other refuses
    in one line naming the holder's pid. SIGKILL of the holder mid-run (its nodes follow:
    PDEATHSIG) leaves status.yaml `running` with its pid; the next `labtwin run` there and
    `labtwin calibrate` of its bag report that run as interrupted (status.yaml rewritten)."""
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    runs = [subprocess.Popen([*LABTWIN, "run", str(TINY), "--out", str(out)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(2)]
    assert wait_for(lambda: any(r.poll() is not None for r in runs), 10.0)
    loser = next(r for r in runs if r.poll() is not None)
    holder = next(r for r in runs if r is not loser)
    err = loser.communicate()[1].strip()
    assert loser.returncode == 1 and len(err.splitlines()) == 1, err
    assert f"in use by another labtwin run (pid {holder.pid})" in err
    assert wait_for(lambda: (out / "bag" / "metadata.yaml").exists() or
                    (out / "bag").is_dir(), 10.0)  # the recorder has begun its bag
    running = yaml.safe_load((out / "status.yaml").read_text())
    assert running["status"] == "running" and running["pid"] == holder.pid
    assert holder.poll() is None  # the holder's graph is the only one
    holder.kill()
    holder.communicate()
    stale = (out / "status.yaml").read_text()

    again = subprocess.run([*LABTWIN, "run", str(TINY), "--out", str(out)], env=env,
                           capture_output=True, text=True, timeout=30)
    assert f"was interrupted: runner pid {holder.pid} died while the run was running" \
        in again.stderr
    assert again.returncode == 1 and "bag exists" in again.stderr, again.stderr  # no overwrite
    assert yaml.safe_load((out / "status.yaml").read_text())["status"] == "interrupted", \
        (out / "status.yaml").read_text()

    (out / "status.yaml").write_text(stale)  # as the dead runner left it, for calibrate
    calibrate = subprocess.run([*LABTWIN, "calibrate", str(out / "bag"), "--out",
                                str(tmp_path / "cal")], env=env, capture_output=True,
                               text=True, timeout=60)
    assert f"labtwin calibrate: the previous run in {out} was interrupted: runner pid " \
        f"{holder.pid}" in calibrate.stderr
    assert yaml.safe_load((out / "status.yaml").read_text())["status"] == "interrupted", \
        (out / "status.yaml").read_text()


def test_a_node_stuck_after_its_final_line_is_killed_and_named_not_failed(tmp_path, monkeypatch):
    """A process that printed its final `RESOURCES ... exit=0` line (run_node: after its bag
    was closed) and then neither exits nor heeds SIGINT / SIGTERM: the runner's stop kills it after
    STUCK_EXIT_S and names it, where before it waited 20 s + 3 s and called the run failed."""
    monkeypatch.setattr(supervise, "STUCK_EXIT_S", 0.5)
    log_path = tmp_path / "recorder_node.log"
    log = open(log_path, "w")  # noqa: SIM115
    code = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "signal.signal(signal.SIGTERM, signal.SIG_IGN); "
            "print('RESOURCES cpu_user_s=0.1 exit=0', flush=True); time.sleep(60)")
    popen = subprocess.Popen([sys.executable, "-c", code], stdout=log, stderr=subprocess.STDOUT)
    the_run = supervise.Run(Launch(validate_scenario(TINY), tmp_path),
                            procs=[Proc("recorder_node", popen, log, log_path)])
    assert wait_for(lambda: "RESOURCES" in log_path.read_text(), 10.0)
    start = time.monotonic()
    the_run.stop(graceful=True)
    assert time.monotonic() - start < slowness.scaled(3.0)
    assert popen.returncode == -signal.SIGKILL
    assert the_run.stuck == ["recorder_node"]
    assert the_run.stuck_note() == ("recorder_node did not exit after its bag was closed: "
                                    "killed")
