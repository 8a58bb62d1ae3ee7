"""Hostile but fair input to the labtwin CLI (issue 18, items 1 and 3): every bad file, value
or bag gives one line naming the file or parameter and what was expected; never a traceback,
never a hang. The fuzzers use fixed seeds and are bounded in time."""

from __future__ import annotations

import math
import os
import random
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from hardware_bags import (
    IMU_TOPIC,
    JOINT_TOPIC,
    HardwareConfig,
    TableProfile,
    imu_message,
    joint_message,
    write_hardware_bag,
)

import slowness
from labtwin.cdr import CdrError, parse_imu, parse_joint_states
from labtwin.params import MAX_YAML_DEPTH, MAX_YAML_NODES, ParameterError, load_scenario
from labtwin.schedule import ScheduleError, builtin, load_schedule
from labtwin_cli.cli import main
from labtwin_cli.scenario_check import validate_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))
GOOD = ROOT / "scenarios" / "ideal_short.yaml"
JOINTS = ("outer", "middle", "inner")


def alias_bomb(levels: int = 12, fan: int = 9) -> str:
    """`fan`**levels leaves through nested mappings of aliases (a few hundred bytes)."""
    lines = ["a0: &a0 {k: 1}"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} {{" + ", ".join(f"k{j}: *a{i - 1}" for j in range(fan)) + "}")
    return "\n".join(lines) + "\n"


def node_block(body: str) -> bytes:
    return ("/**:\n  ros__parameters:\n    use_sim_time: true\n" + body).encode()


# name -> (file content, text the one line must contain). Lines and columns by hand: the
# first byte of a line is column 1.
BAD_SCENARIOS = {
    "utf16": ("imu_node:\n  ros__parameters: {}\n".encode("utf-16"), "is UTF-16"),
    "utf32": ("imu_node: {}\n".encode("utf-32"), "is UTF-32"),
    # line 4 is "    x: caf\xe9": 10 characters before the bad byte
    "latin1": ("/**:\n  ros__parameters:\n    seed: 1\n    x: caf\xe9\n".encode("latin-1"),
               ":4:11: byte 0xe9 is not UTF-8"),
    "deep list": (b"imu_node:\n  ros__parameters:\n    a: " + b"[" * 50_000 + b"]" * 50_000,
                  f"expected at most {MAX_YAML_DEPTH}"),
    "deep mapping": ("".join(" " * i + f"k{i}:\n" for i in range(200)).encode(),
                     f"expected at most {MAX_YAML_DEPTH}"),
    "alias bomb": (alias_bomb().encode(), f"expected at most {MAX_YAML_NODES}"),
    "alias bomb in a node": (b"imu_node:\n  ros__parameters:\n    " + alias_bomb().replace(
        "\n", "\n    ").encode(), "alias bomb"),
    "recursive alias": (b"imu_node:\n  ros__parameters:\n    a: &x [*x]\n", "recursive alias"),
    "ros__parameters list": (b"imu_node:\n  ros__parameters: [1, 2]\n",
                             "'imu_node.ros__parameters' is a list: expected a mapping"),
    "ros__parameters scalar": (b"imu_node:\n  ros__parameters: 3\n", "is a int: expected"),
    # the flow sequence opened on line 3 meets "b:" on line 4, column 6
    "syntax": (b"imu_node:\n  ros__parameters:\n    a: [1, 2\n    b: 3\n",
               ":4:6: expected ',' or ']'"),
    "tab indent": (b"imu_node:\n\tros__parameters: {}\n", ":2:1: found character '\\t'"),
    "NUL byte": (b"imu_node:\n  ros__parameters:\n    a: \x00\n",
                 ":3:8: character U+0000 is not allowed"),
    "not a mapping": (b"- 1\n- 2\n", "expected a mapping of node names"),
    "empty file": (b"", "expected a mapping of node names"),
    "environment.enable typo": (node_block(
        "lab_env_node:\n  ros__parameters:\n    environment:\n      enable: true\n"),
        "'environment.enable' (did you mean 'environment.enabled'?)"),
    "environment subkey typo while disabled": (node_block(
        "lab_env_node:\n  ros__parameters:\n    environment:\n      enabled: false\n"
        "      soil:\n        densty: 1800.0\n"),
        "(did you mean 'environment.soil.density'?)"),
    "environment typo while enabled": (node_block(
        "lab_env_node:\n  ros__parameters:\n    environment:\n      enabled: true\n"
        "      enable: true\n"), "(did you mean 'environment.enabled'?)"),
    "imu model.* typo, grade ideal": (node_block(
        "imu_node:\n  ros__parameters:\n    model:\n      gyro:\n        bais: [0.0, 0.0, 0.0]\n"),
        "'model.gyro.bais' (did you mean 'model.gyro.bias'?)"),
    "imu model.* typo, graded": (node_block(
        "imu_node:\n  ros__parameters:\n    grade: tactical\n    model:\n      gyro:\n"
        "        noise:\n          randomwalk: 1.0e-4\n"),
        "(did you mean 'model.gyro.noise.random_walk'?)"),
}
VALIDATION_CASES = [k for k in BAD_SCENARIOS if k.startswith(("environment", "imu model"))]


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("name", sorted(set(BAD_SCENARIOS) - set(VALIDATION_CASES)))
def test_bad_scenario_files_are_one_line_naming_file_and_place(tmp_path, name):
    data, expected = BAD_SCENARIOS[name]
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    start = time.monotonic()
    with pytest.raises(ParameterError) as info:
        load_scenario(path)
    assert time.monotonic() - start < slowness.scaled(2.0)  # refused fast, not expanded
    message = str(info.value)
    assert "\n" not in message and str(path) in message and expected in message, message


@pytest.mark.parametrize("name", sorted(BAD_SCENARIOS))
def test_labtwin_run_refuses_before_any_process_starts(tmp_path, capsys, name):
    """`labtwin run` (its main, in process): one FAILED line (exit 1, the documented code of
    a run that cannot be done) and no run directory, so no process was started."""
    data, expected = BAD_SCENARIOS[name]
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    out = tmp_path / "run"
    code = main(["run", str(path), "--out", str(out)])
    line = one_line(capsys.readouterr().err)
    assert code == 1 and line.startswith("labtwin run: FAILED: ") and expected in line, line
    assert not out.exists()


def test_open_prefix_typo_is_refused_by_the_runners_check(tmp_path):
    """Item 3: the runner's validation refuses `environment.enable: true` with a did-you-mean
    (before the fix it passed and ran a motionless lab); a correct disabled block passes."""
    data, _ = BAD_SCENARIOS["environment.enable typo"]
    path = tmp_path / "typo.yaml"
    path.write_bytes(data)
    with pytest.raises(ParameterError, match=r"did you mean 'environment\.enabled'"):
        validate_scenario(path)
    path.write_bytes(node_block("lab_env_node:\n  ros__parameters:\n    environment:\n"
                                "      enabled: false\n"))
    assert validate_scenario(path).sections["lab_env_node"]["environment.enabled"] is False


@pytest.mark.parametrize("kind", ["existing file", "parent is a file"])
def test_out_that_cannot_be_a_directory_is_one_line(tmp_path, capsys, kind):
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    out = blocker if kind == "existing file" else blocker / "sub" / "run"
    code = main(["run", str(GOOD), "--out", str(out)])
    line = one_line(capsys.readouterr().err)
    assert code == 1 and f"--out {out}" in line and "expected a" in line, line
    assert blocker.read_text() == "x"


def test_schedule_files_bounded_and_one_line(tmp_path, capsys):
    """The same loader for schedule files: depth, alias bomb, UTF-16; through load_schedule,
    `labtwin study sensitivity` (exit 2) and a scenario's schedule_file (`labtwin run`)."""
    cases = {"deep.yaml": (b"steps: " + b"[" * 50_000, "expected at most"),
             "bomb.yaml": (alias_bomb().encode() + b"steps: [*a11]\n", "alias bomb"),
             "utf16.yaml": ("steps: []\n".encode("utf-16"), "is UTF-16")}
    for name, (data, expected) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(ScheduleError, match=expected):
            load_schedule(path)
        assert main(["study", "sensitivity", "--schedule", str(path)]) == 2
        line = one_line(capsys.readouterr().err)
        assert str(path) in line and expected in line, line
        scenario = tmp_path / f"scenario-{name}"
        scenario.write_text(GOOD.read_text() + "\ncalibration_node:\n  ros__parameters:\n"
                            f"    schedule_file: {path}\n")
        assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 1
        line = one_line(capsys.readouterr().err)
        assert f"schedule file {path}" in line and expected in line, line


@pytest.mark.parametrize("command", ["foundation", "allan"])
def test_other_commands_give_one_line_for_bad_scenarios(tmp_path, capsys, command):
    names = ["utf16", "latin1", "deep list", "alias bomb", "ros__parameters list", "syntax"]
    for name in names + (["environment.enable typo"] if command == "foundation" else []):
        data, expected = BAD_SCENARIOS[name]
        path = tmp_path / "bad.yaml"
        path.write_bytes(data)
        argv = [command, str(path)] + (["--out", str(tmp_path / "a")] if command == "allan"
                                       else [])
        assert main(argv) == 2, name
        line = one_line(capsys.readouterr().err)
        assert expected in line, (name, line)


@pytest.mark.parametrize("value", ["nan", "1e999", "abc", "91", "-inf", "0x10", ""])
def test_survey_bad_values_one_line(capsys, value):
    assert main(["survey", f"--lat={value}"]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("labtwin survey: ") and "lat" in line, line


# --- fuzz: 200 mutated scenarios through the runner's validation ---------------------------

def mutations(rng: random.Random, text: str) -> bytes:
    """One random damage of a scenario's text: byte flips, truncation, a value swapped for
    another type, deep nesting, aliases, a foreign encoding."""
    data = text.encode()
    kind = rng.randrange(8)
    if kind == 0:  # byte flips
        buf = bytearray(data)
        for _ in range(rng.randint(1, 4)):
            buf[rng.randrange(len(buf))] = rng.randrange(256)
        return bytes(buf)
    if kind == 1:
        return data[:rng.randrange(len(data))]
    lines = text.splitlines()
    values = [i for i, ln in enumerate(lines) if ":" in ln and ln.split(":", 1)[1].strip()]
    if kind == 2 and values:  # type swap
        i = rng.choice(values)
        key = lines[i].split(":", 1)[0]
        lines[i] = f"{key}: " + rng.choice(["[1, 2]", "{a: 1}", "'text'", "true", "-1e400",
                                            ".nan", "null", "[[1], [2]]", "1_00", "1:40",
                                            "[1, 2.5]", "~", "!!binary aGk="])
        return "\n".join(lines).encode()
    if kind == 3:  # deep nesting
        depth = rng.choice([MAX_YAML_DEPTH - 5, MAX_YAML_DEPTH + 5, 5000])
        return (text + "x: " + "[" * depth + "]" * depth + "\n").encode()
    if kind == 4:  # aliases: a bomb or a harmless one
        return (text + ("\n" + alias_bomb(rng.randint(3, 10), rng.randint(2, 9)))).encode()
    if kind == 5:
        return text.encode(rng.choice(["utf-16", "utf-16-le", "utf-32", "latin-1"]),
                           errors="replace") + "é".encode("latin-1")
    if kind == 6:  # ros__parameters swapped for a list / scalar
        return text.replace("ros__parameters:", "ros__parameters: [1, 2]\n  x:", 1).encode()
    i = rng.randrange(len(lines) or 1)  # indentation broken
    lines.insert(i, "\t" + rng.choice(["a: 1", "- b", "? c", "&d e", "*f"]))
    return "\n".join(lines).encode()


def test_fuzzed_scenarios_never_traceback_nor_hang(tmp_path):
    rng = random.Random(18)
    texts = [p.read_text() for p in SCENARIOS]
    refused = 0
    start = time.monotonic()
    for k in range(200):
        path = tmp_path / f"fuzz{k}.yaml"
        path.write_bytes(mutations(rng, rng.choice(texts)))
        t0 = time.monotonic()
        try:
            validate_scenario(path)
        except ParameterError as exc:
            refused += 1
            assert "\n" not in str(exc), str(exc)
        assert time.monotonic() - t0 < slowness.scaled(2.0), path.read_bytes()[:200]
    assert refused > 150  # almost every mutation breaks the file (a flip in a comment need not)
    assert time.monotonic() - start < slowness.scaled(15.0)


# --- CDR and bags: labtwin calibrate on damaged recordings --------------------------------

def test_malformed_cdr_raises_cdr_error_naming_the_message():
    """Messages from rosbags' own serializer (hardware_bags), then damaged by hand."""
    good = joint_message(1_000_000_000, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0])
    name_at = good.index(b"outer")
    bad_name = good[:name_at] + b"\xff" + good[name_at + 1:]
    count_at = name_at - 8  # the uint32 sequence count before the first string's length
    assert struct.unpack_from("<I", good, count_at)[0] == 3
    huge = good[:count_at] + struct.pack("<I", 0xFFFFFFF0) + good[count_at + 4:]
    cases = [([good, bad_name], "message 1: name[0] b'\\xffuter' is not UTF-8"),
             ([huge], "message 0: name sequence of 4294967280 strings"),
             ([good[:30]], "message 0:"), ([b"\x00\x01"], "message 0:")]
    for messages, expected in cases:
        start = time.monotonic()
        with pytest.raises(CdrError) as info:
            parse_joint_states(messages, JOINTS)
        took = time.monotonic() - start
        assert expected in str(info.value) and took < slowness.scaled(0.5), str(info.value)
    imu = imu_message(5, [0.0] * 3, [0.0, 0.0, 9.8])
    for cut in (3, 20, len(imu) - 9 * 8 - 4):  # the last cuts into linear_acceleration.z
        with pytest.raises(CdrError, match="sensor_msgs/Imu message 0: .* expected"):
            parse_imu([imu[:cut]])
    with pytest.raises(CdrError, match="message 9"):
        parse_imu([imu] * 9 + [imu[:40]])


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> Path:
    """A 17 s recording of six_position (rosbags writer, hardware_bags) and its scenario."""
    run = tmp_path_factory.mktemp("run")
    steps = builtin("six_position", math.radians(90.0), 1, 0.5)
    write_hardware_bag(run / "bag", steps, HardwareConfig(imu_rate_hz=100.0, joint_rate_hz=50.0),
                       TableProfile(accel_deg_s2=200.0, move_rate_deg_s=180.0,
                                    settle_hold_s=0.2))
    given = {"schedule": "six_position", "rate_deg_s": 90.0, "rate_turns": 1,
             "static_window_s": 0.5, "settle_hold_s": 0.2, "settle_timeout_s": 30.0}
    (run / "scenario.yaml").write_text(yaml.safe_dump(
        {"/**": {"ros__parameters": {"use_sim_time": False}},
         "calibration_node": {"ros__parameters": given}}))
    return run


def damaged_copy(run: Path, dest: Path, damage) -> Path:
    """The run with its bag's messages passed through damage(topic, index, raw) -> raw."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    from labtwin.bag_types import typestore

    dest.mkdir()
    shutil.copyfile(run / "scenario.yaml", dest / "scenario.yaml")
    with Reader(run / "bag") as reader, Writer(dest / "bag", version=9,
                                               storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=typestore())
                 for c in reader.connections}
        counts: dict[str, int] = {}
        for conn, stamp, raw in reader.messages():
            k = counts[conn.topic] = counts.get(conn.topic, -1) + 1
            writer.write(conns[conn.id], stamp, damage(conn.topic, k, bytes(raw)))
    return dest / "bag"


def calibrate(bag: Path, out: Path, capsys) -> tuple[int, list[str]]:
    start = time.monotonic()
    code = main(["calibrate", str(bag), "--out", str(out)])
    err = capsys.readouterr().err
    assert time.monotonic() - start < slowness.scaled(5.0)
    assert "Traceback" not in err
    return code, [ln for ln in err.splitlines() if ln.strip()]


def test_calibrate_names_the_listed_cdr_faults(small_run, tmp_path, capsys):
    """A non-UTF-8 joint name and a huge sequence count (issue 18's tracebacks): FAILED,
    naming the bag and the message, exit 1."""
    def bad_name(topic, k, raw):
        return raw.replace(b"middle", b"mi\xffdle") if topic == JOINT_TOPIC and k == 7 else raw

    def huge_count(topic, k, raw):
        if topic != JOINT_TOPIC or k != 3:
            return raw
        at = raw.index(b"outer") - 8
        return raw[:at] + struct.pack("<I", 0x7FFFFFFF) + raw[at + 4:]

    code, lines = calibrate(small_run / "bag", tmp_path / "ok", capsys)
    assert code == 0, lines
    for name, damage, expected in (("name", bad_name, "message 7: name[1]"),
                                   ("count", huge_count, "message 3: name sequence of")):
        bag = damaged_copy(small_run, tmp_path / name, damage)
        code, lines = calibrate(bag, tmp_path / f"out-{name}", capsys)
        assert code == 1 and lines[-1].startswith("labtwin calibrate: FAILED: bag "), lines
        assert str(bag) in lines[-1] and expected in lines[-1], lines


def test_calibrate_on_fuzzed_bags_never_tracebacks(small_run, tmp_path, capsys):
    """40 damaged copies: CDR payloads flipped, truncated, emptied or grown (fixed seed), and
    the MCAP file itself flipped or cut. Every one ends in an exit code, never a traceback."""
    rng = random.Random(1818)
    codes, named = [], 0
    for n in range(40):
        dest = tmp_path / f"d{n}"
        if n < 30:
            topic, first = rng.choice([IMU_TOPIC, JOINT_TOPIC]), rng.randrange(1500)
            how = rng.randrange(5)

            def damage(t, k, raw, topic=topic, first=first, how=how, seed=n):
                if t != topic or not first <= k < first + 3:
                    return raw
                r = random.Random(seed * 7919 + k)
                buf = bytearray(raw)
                if how == 0:
                    for _ in range(3):
                        buf[r.randrange(len(buf))] = r.randrange(256)
                    return bytes(buf)
                if how == 1:
                    return raw[:r.randrange(len(raw))]
                if how == 2:
                    return b""
                if how == 3:
                    return raw + bytes(r.randrange(256) for _ in range(16))
                at = 4 * r.randrange(len(raw) // 4)
                return raw[:at] + b"\xff\xff\xff\x7f" + raw[at + 4:]
            bag = damaged_copy(small_run, dest, damage)
        else:
            shutil.copytree(small_run, dest)
            bag = dest / "bag"
            mcap = bag / "bag.mcap"
            data = bytearray(mcap.read_bytes())
            if n % 2:
                mcap.write_bytes(data[:rng.randrange(len(data))])
            else:
                for _ in range(20):
                    data[rng.randrange(len(data))] = rng.randrange(256)
                mcap.write_bytes(bytes(data))
        code, lines = calibrate(bag, tmp_path / f"out{n}", capsys)
        codes.append(code)
        assert code in (0, 1, 2), lines
        if code == 2:
            assert len(lines) == 1, lines
        if code:
            assert "labtwin calibrate: " in lines[-1] and "Error" not in lines[-1].split(":")[1]
        named += any("warning: " in ln and "chunk at byte" in ln for ln in lines)
    # the damage was seen: refused messages (1: FAILED naming the bag and message), unreadable
    # files (2) and damaged chunks or chunk indexes named (labtwin.bag_source reads around them); a
    # flip inside a value of a bag without chunk CRCs reads as a (wrong) number, exit 0
    assert codes.count(1) >= 10 and codes.count(2) + named >= 2, codes


# --- a node executable with a parameters file rcl cannot parse ----------------------------

@pytest.mark.graph
def test_node_with_a_params_file_rcl_refuses_exits_2_with_one_line(tmp_path):
    """rcl refuses a list mixing int and double (PyYAML accepts it): the installed imu_node
    exits 2 with one line, no RCLError traceback (run_node created the context outside its
    try). Needs `scripts/install.sh` after a change of labtwin.ros_common."""
    exe = Path(sys.prefix) / "lib" / "imu_node" / "imu_node"
    if not exe.is_file():
        pytest.skip(f"{exe} is not installed (run scripts/install.sh)")
    bad = tmp_path / "bad.yaml"
    bad.write_text("imu_node:\n  ros__parameters:\n    gyro:\n      bias: [1, 2.5, 0]\n")
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros"), ROS_AUTOMATIC_DISCOVERY_RANGE="OFF")
    result = subprocess.run([str(exe), "--ros-args", "--params-file", str(bad)], env=env,
                            capture_output=True, text=True, timeout=60)
    line = one_line(result.stdout + result.stderr)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert line.startswith(f"error: parameters file {bad}: Sequence should be of same type")
    assert "line_num 4" in line and "parse.c" not in line, line


def test_results_files_use_the_same_bounded_loader(tmp_path):
    """results.yaml as imu_corrector / `labtwin verify` read it: the same one line."""
    from labtwin.correction import CorrectionError, load_results

    for data, expected in ((alias_bomb().encode(), "alias bomb"),
                           ("poses: []\n".encode("utf-16"), "is UTF-16"),
                           (b"gyro: [1\n", ":2:1: expected ',' or ']'")):
        path = tmp_path / "results.yaml"
        path.write_bytes(data)
        with pytest.raises(CorrectionError) as info:
            load_results(path)
        message = str(info.value)
        assert "\n" not in message and f"results file {path}" in message, message
        assert expected in message, message
