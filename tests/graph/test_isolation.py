"""Isolation of concurrent runs: two `labtwin run` at once each get a ROS domain of their own
(spawn.DomainLease, one flock per domain) and keep discovery on this machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); each recording holds exactly its own samples."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from harness import DATA
from labtwin.bag_source import open_bag
from labtwin_cli import scenario_check, spawn
from labtwin_cli.run_errors import RunError
from labtwin_cli.spawn import DomainLease, graph_env

LABTWIN = [sys.executable, "-m", "labtwin_cli.cli"]
NODES = {node for _, _, node in scenario_check.GRAPH}
STREAMS = ("/imu/data", "/joint_states", "/lab/foundation_state", "/lab/ground_motion",
           "/turntable/true_joint_states", "/uut/true_motion")
# A process that holds a lease of [argv[1], argv[2]] until its stdin closes.
HOLDER = r"""
import sys
from labtwin_cli.run_errors import RunError
from labtwin_cli.spawn import DomainLease
try:
    lease = DomainLease(int(sys.argv[1]), int(sys.argv[2]))
except RunError as exc:
    print(exc, flush=True)
    sys.exit(3)
print(lease.domain, flush=True)
sys.stdin.read()
"""


def udp_ports(pid: int) -> set[int]:
    """Local ports of the process's UDP sockets (its fds against /proc/<pid>/net/udp[6])."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("udp", "udp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def node_processes(runner_pid: int) -> dict[str, tuple[dict[str, str], set[int]]]:
    """node name -> (environment, UDP ports) of each live child process of `runner_pid`."""
    found = {}
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) != runner_pid:
                continue
            argv = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
            environ = Path(f"/proc/{entry}/environ").read_bytes().split(b"\0")
            ports = udp_ports(int(entry))
        except OSError:
            continue
        name = next((Path(a.decode()).name for a in argv[:2]
                     if Path(a.decode()).name in NODES), None)
        if name:
            found[name] = (dict(e.decode().split("=", 1) for e in environ if b"=" in e), ports)
    return found


def scenario_with_bias(tmp_path: Path, bias: list[float]) -> Path:
    """tests/data/tiny.yaml with another injected gyro bias: the two runs' truths differ."""
    doc = yaml.safe_load((DATA / "tiny.yaml").read_text())
    doc["imu_node"]["ros__parameters"]["gyro"]["bias"] = bias
    path = tmp_path / "tiny_b.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.mark.graph
def test_two_runs_at_once_keep_to_their_own_domain_and_samples(tmp_path):
    bias_a = yaml.safe_load((DATA / "tiny.yaml").read_text())["imu_node"]["ros__parameters"][
        "gyro"]["bias"]
    bias_b = [4.0e-5, 5.0e-5, -6.0e-5]
    scenarios = {"A": DATA / "tiny.yaml", "B": scenario_with_bias(tmp_path, bias_b)}
    procs = {}
    for name, scenario in scenarios.items():
        log = open(tmp_path / f"{name}.out", "w")  # noqa: SIM115 (closed below)
        procs[name] = (subprocess.Popen([*LABTWIN, "run", str(scenario), "--out",
                                         str(tmp_path / name)], stdout=log,
                                        stderr=subprocess.STDOUT), log)
    seen: dict[str, dict[str, dict[str, str]]] = {"A": {}, "B": {}}
    ports: dict[str, set[int]] = {"A": set(), "B": set()}
    overlapped = False
    deadline = time.monotonic() + 300
    try:
        while any(p.poll() is None for p, _ in procs.values()) and time.monotonic() < deadline:
            live = {name: node_processes(p.pid) for name, (p, _) in procs.items()}
            for name, nodes in live.items():
                seen[name].update({node: env for node, (env, _) in nodes.items()})
                ports[name].update(*(p for _, p in nodes.values()))
            overlapped |= all(len(envs) == len(NODES) for envs in live.values())
            time.sleep(0.05)
    finally:
        for p, log in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)  # the runner stops its nodes
                p.wait(timeout=30)
            log.close()
    for name, (p, _) in procs.items():
        assert p.returncode == 0, (tmp_path / f"{name}.out").read_text()
    assert overlapped, "the two runs never had all their nodes up at the same time"

    domains = {}
    for name, envs in seen.items():
        assert set(envs) == NODES, envs.keys()
        assert {e["ROS_AUTOMATIC_DISCOVERY_RANGE"] for e in envs.values()} == {"LOCALHOST"}
        assert not any("ROS_LOCALHOST_ONLY" in e for e in envs.values())
        ids = {e["ROS_DOMAIN_ID"] for e in envs.values()}
        assert len(ids) == 1, ids  # every node of a run on the run's domain
        domains[name] = ids.pop()
    assert domains["A"] != domains["B"]
    for name, domain in domains.items():
        # The participants' unicast discovery port of the domain (RTPS: 7400 + 250 * domain
        # + 10 + 2 * participant): DDS itself runs on the leased domain, not only the env.
        assert 7400 + 250 * int(domain) + 10 in ports[name], sorted(ports[name])

    for name, bias in (("A", bias_a), ("B", bias_b)):
        doc = yaml.safe_load((tmp_path / name / "results.yaml").read_text())
        samples = doc["run"]["samples"]
        assert all(doc["run"]["lost_samples"][s] == 0 for s in STREAMS), doc["run"]
        closed = round(doc["run"]["sim_time_s"] * 400)  # the last window's close + the
        assert closed < samples["/imu/data"] <= closed + 6  # lockstep slack (sequencer)
        reader = open_bag(tmp_path / name / "bag")
        counts = {topic: info.msgcount for topic, info in reader.topics.items()}
        reader.close()
        for stream in STREAMS[:2]:  # per-sample streams: one message per sample, no stranger
            assert counts[stream] == samples[stream], (name, stream, counts)
        assert counts["/imu/injected_errors"] == 1 and counts["/calibration/result"] == 1
        assert doc["truth"]["gyro"]["bias"] == pytest.approx(bias, rel=1e-12)
        separation = np.abs(np.subtract(bias_a, bias_b)).min()
        assert np.abs(np.subtract(doc["gyro"]["bias"], bias)).max() < 0.01 * separation


def test_graph_env_keeps_discovery_on_this_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "0")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.delenv("FASTRTPS_DEFAULT_PROFILES_FILE", raising=False)
    env = graph_env(42, tmp_path)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "42"
    assert "ROS_LOCALHOST_ONLY" not in env  # deprecated; it would override the range
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).is_file()


def holder(lock_dir: Path, first: int, last: int) -> subprocess.Popen:
    """A child process that takes a lease of [first, last] and holds it until end()."""
    env = {**os.environ, "LABTWIN_LOCK_DIR": str(lock_dir)}
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(first), str(last)], env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    return proc


def first_line(proc: subprocess.Popen) -> str:
    """The holder's domain, or its refusal."""
    return proc.stdout.readline().strip()


def end(proc: subprocess.Popen) -> None:
    """Let the holder go (its stdin closes) and reap it."""
    proc.stdin.close()
    proc.wait(timeout=30)
    proc.stdout.close()


@pytest.fixture
def lock_dir(tmp_path, monkeypatch) -> Path:
    """A private lock directory: these tests never touch the leases of real runs."""
    monkeypatch.setattr(spawn, "DOMAIN_LOCK_DIR", tmp_path)
    return tmp_path


def test_a_lease_held_by_another_process_is_never_handed_out(lock_dir):
    child = holder(lock_dir, 1, 3)
    try:
        held = int(first_line(child))
        mine = [DomainLease(1, 3), DomainLease(1, 3)]
        assert held not in {m.domain for m in mine}
        assert len({m.domain for m in mine}) == 2
        with pytest.raises(RunError, match=r"no free ROS domain in \[1, 3\]"):
            DomainLease(1, 3)
        freed = mine.pop()
        freed.release()
        again = DomainLease(1, 3)  # a released lease is free again, the held one still not
        assert again.domain == freed.domain
        mine.append(again)
    finally:
        end(child)
    after = DomainLease(1, 3)  # the child ended: its domain is free
    assert after.domain == held
    for lease in (*mine, after):
        lease.release()


def test_a_killed_holder_frees_its_domain(lock_dir):
    child = holder(lock_dir, 5, 5)
    try:
        assert first_line(child) == "5"
        with pytest.raises(RunError):
            DomainLease(5, 5)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
        DomainLease(5, 5).release()  # the kernel dropped the flock with the process
    finally:
        end(child)


def test_concurrent_processes_get_distinct_domains(lock_dir):
    children = [holder(lock_dir, 1, 6) for _ in range(7)]
    try:
        lines = [first_line(c) for c in children]
    finally:
        for c in children:
            end(c)
    granted = [int(line) for line in lines if line.isdigit()]
    refused = [line for line in lines if not line.isdigit()]
    assert sorted(granted) == [1, 2, 3, 4, 5, 6]  # each domain exactly once
    assert len(refused) == 1 and "no free ROS domain in [1, 6]" in refused[0]
    assert sorted(c.returncode for c in children) == [0] * 6 + [3]
