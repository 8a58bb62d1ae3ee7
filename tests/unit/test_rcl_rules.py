"""`labtwin run` refuses, before any process starts and in one line, every scenario a node
would refuse or read differently (issue 18, item 2): rcl's parameter-file typing (not YAML
1.1's), the nodes' cross-parameter rules (now in their schemas), `--seed`, the clock."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from labtwin.params import ParameterError
from labtwin.rcl_yaml import parse_file
from labtwin_cli.runner import run
from labtwin_cli.scenario_check import check_seed, validate_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
BASE = (SCENARIOS / "ideal_short.yaml").read_text()
TABLE_BLOCK = "turntable_node:\n  ros__parameters:\n"


def scenario(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return path


def refused(tmp_path: Path, text: str, *words: str) -> str:
    """run() refuses with one line naming the file and `words`; nothing started (no --out)."""
    path, out = scenario(tmp_path, text), tmp_path / "out"
    with pytest.raises(ParameterError) as exc:
        run(path, out)
    message = str(exc.value)
    assert "\n" not in message and str(path) in message, message
    for word in words:
        assert word in message, message
    assert not out.exists()  # refused before the run directory, let alone a process
    return message


def replaced(old: str, new: str) -> str:
    assert BASE.count(old) == 1, old
    return BASE.replace(old, new)


# --- rcl's typing, not YAML 1.1's --------------------------------------------------------

@pytest.mark.parametrize(("old", "new", "words"), [
    ("batch_size: 100", "batch_size: 1_00", ("lab_env_node.batch_size", "string '1_00'")),
    ("rate_turns: 1", "rate_turns: 1:40", ("calibration_node.rate_turns", "string '1:40'")),
    ("use_sim_time: true", "use_sim_time: y", ("use_sim_time", "bool True")),
    ("static_window_s: 1.0", "static_window_s: inf", ("static_window_s", "double inf")),
])
def test_a_value_rcl_types_differently_is_refused(tmp_path, old, new, words):
    refused(tmp_path, replaced(old, new), *words)


@pytest.mark.parametrize(("old", "new", "words"), [
    ("bias: [1.0e-5, -2.0e-5, 3.0e-5]", "bias: [1.0e-5, -2.0e-5, 3]",
     ("imu_node.gyro.bias", "Sequence should be of same type", "line_num 13")),
    ("bias: [1.0e-5, -2.0e-5, 3.0e-5]", "bias: []", ("imu_node.gyro.bias", "no value")),
    ("/**:\n  ros__parameters:\n    use_sim_time: true\n    sample_rate_hz: 400.0\n"
     "    seed: 0\n", "/**:\n  ros__parameters:\n", ("/**", "Cannot have a value")),
])
def test_what_rcl_refuses_is_refused(tmp_path, old, new, words):
    refused(tmp_path, replaced(old, new), *words)


def test_rcl_reading_of_the_scalars(tmp_path):
    """The C parser itself (the nodes' reading), against YAML 1.2-style expectations."""
    path = scenario(tmp_path, "n:\n  ros__parameters:\n    a: 1_00\n    b: 0x10\n    c: y\n"
                              "    d: nan\n    e: '5'\n    f: 1e3\n    g: ~\n")
    got = parse_file(path)["n"]
    assert got["a"] == "1_00" and got["b"] == 16 and got["c"] is True
    assert got["d"] != got["d"] and got["e"] == "5" and got["f"] == 1000.0 and got["g"] == "~"


# --- cross-parameter rules of the nodes, now in their schemas -----------------------------

def test_payload_and_free_space_of_the_table(tmp_path):
    refused(tmp_path, BASE + TABLE_BLOCK + "    uut:\n      mass_kg: 16.5\n",
            "uut.mass_kg = 16.5", "max_payload_kg = 16")
    # free space 0.4 m square: +/-0.2 m; 0.2 itself fits, 0.25 does not
    validate_scenario(scenario(tmp_path, BASE + TABLE_BLOCK
                               + "    uut:\n      lever_arm_m: [0.2, -0.2, 0.0]\n"))
    refused(tmp_path, BASE + TABLE_BLOCK + "    uut:\n      lever_arm_m: [0.25, 0.0, 0.0]\n",
            "uut.lever_arm_m", "+/-0.2 m")


def test_recorder_credit_window_must_fit_its_queue(tmp_path):
    """2 x window + 10 <= an explicit depth of 4000: 1995 samples (4.9875 s at 400 Hz) fit,
    1996 do not; the default depth (0, auto) follows the window."""
    block = ("recorder_node:\n  ros__parameters:\n    credit_window_s: {}\n"
             "    sample_topic_depth: 4000\n")
    validate_scenario(scenario(tmp_path, BASE + block.format(4.9875)))
    refused(tmp_path, BASE + block.format(4.99), "recorder_node", "1996 samples",
            "sample_topic_depth = 4000")
    auto = "recorder_node:\n  ros__parameters:\n    credit_window_s: 30.0\n"
    validate_scenario(scenario(tmp_path, BASE + auto))


def test_calibration_queue_depth_against_its_window(tmp_path):
    """ideal_short's shortest averaging window is 1 s = 400 samples (< the 4 s credit
    window): depth 2 x 400 + 10 = 810 fits, 809 and 10 do not."""
    text = replaced("settle_hold_s: 0.25", "settle_hold_s: 0.25\n    sample_topic_depth: {}")
    validate_scenario(scenario(tmp_path, text.format(810)))
    refused(tmp_path, text.format(809), "calibration_node", "400 samples")
    refused(tmp_path, text.format(10), "calibration_node", "sample_topic_depth = 10")


def test_batch_history_must_hold_a_credit_window(tmp_path):
    """The recorder's 1600-sample window (4 s) in batches of 100 spans up to 16 + 1 = 17
    batches: batch_topic_depth 17 fits, 16 does not; with batch_size 1 and depth 10 even the
    calibration node's 400-sample window (1 s, the shortest averaging window) spans 401."""
    text = replaced("batch_size: 100", "batch_size: {}\n    batch_topic_depth: {}")
    validate_scenario(scenario(tmp_path, text.format(100, 17)))
    refused(tmp_path, text.format(100, 16), "recorder_node", "17 batches",
            "batch_topic_depth = 16")
    refused(tmp_path, text.format(1, 10), "400 samples", "401 batches",
            "batch_topic_depth = 10")


# --- seed and clock ------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [-1, 2**31, 2**40])
def test_seed_out_of_range_is_refused_before_anything_starts(tmp_path, seed):
    out = tmp_path / "out"
    with pytest.raises(ParameterError, match=rf"--seed {seed} is out of range.*2147483647"):
        run(SCENARIOS / "ideal_short.yaml", out, seed=seed)
    assert not out.exists()
    check_seed(0)
    check_seed(2**31 - 1)


def test_a_twin_scenario_without_the_common_block_is_refused(tmp_path):
    text = BASE.replace("/**:\n  ros__parameters:\n    use_sim_time: true\n"
                        "    sample_rate_hz: 400.0\n    seed: 0\n", "")
    assert "/**" not in text
    refused(tmp_path, text, "use_sim_time = false", "lab_env_node's /clock", "`/**`")
    # a graph without the clock master stays at wall time
    validate_scenario(SCENARIOS / "hardware" / "twin_acl.yaml")


# --- the runner's reading is the node's: a real node process with the same file ------------

def start_node(package: str, params: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    from labtwin_cli.spawn import executable

    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / "ros"), ROS_AUTOMATIC_DISCOVERY_RANGE="OFF")
    return subprocess.run([str(executable(package, package)), "--ros-args", "--params-file",
                           str(params)], env=env, capture_output=True, text=True, timeout=30)


@pytest.mark.graph
def test_the_node_reads_the_file_as_the_runner_now_does(tmp_path):
    """YAML 1.1 reads 1_00 as 100 (valid); lab_env_node gets the string '1_00' from rcl and
    refuses it; a mixed list never reaches imu_node. The runner now says the same."""
    one_hundred = scenario(tmp_path, replaced("batch_size: 100", "batch_size: 1_00"))
    node = start_node("lab_env_node", one_hundred, tmp_path)
    assert node.returncode == 2, node.stdout + node.stderr
    assert "lab_env_node.batch_size = '1_00'" in node.stdout + node.stderr
    with pytest.raises(ParameterError, match="batch_size reads as integer 100 in YAML 1.1 but "
                                             "as string '1_00'"):
        validate_scenario(one_hundred)

    mixed = tmp_path / "mixed.yaml"
    mixed.write_text(replaced("bias: [1.0e-5, -2.0e-5, 3.0e-5]", "bias: [1.0e-5, -2.0e-5, 3]"))
    node = start_node("imu_node", mixed, tmp_path)
    assert node.returncode != 0
    said = "Sequence should be of same type. Value type 'integer' do not belong at line_num 13"
    assert said in node.stdout + node.stderr
    with pytest.raises(ParameterError, match=said.replace(".", r"\.")):
        validate_scenario(mixed)


def test_a_scenario_that_only_raises_the_sample_rate_runs_its_queues_follow(tmp_path):
    """ideal_short at 2000 Hz, nothing else changed: the auto credit windows stay 1600
    samples (0.8 s; the calibration's shortest averaging window, 1 s = 2000, is longer),
    and the auto queues hold them (2 x 1600 + 10 = 3210, at least 4000). A credit window of
    4 s set by hand covers 8000 samples: the publishers' auto depth follows it to
    2 x 8000 + 10, and an explicit depth that cannot hold it is refused with the rule."""
    from labtwin_cli.scenario_check import consumer_windows, publisher_depths

    text = replaced("sample_rate_hz: 400.0", "sample_rate_hz: 2000.0")
    checked = validate_scenario(scenario(tmp_path, text))
    assert consumer_windows(checked) == {"recorder_node": 1600, "calibration_node": 1600}
    assert publisher_depths(checked) == {"imu_node": {"sample_topic_depth": "4000"},
                                         "turntable_node": {"sample_topic_depth": "4000"}}
    four_s = text + "recorder_node:\n  ros__parameters:\n    credit_window_s: 4.0\n"
    checked = validate_scenario(scenario(tmp_path, four_s))
    assert consumer_windows(checked) == {"recorder_node": 8000, "calibration_node": 1600}
    assert publisher_depths(checked) == {"imu_node": {"sample_topic_depth": "16010"},
                                         "turntable_node": {"sample_topic_depth": "16010"}}
    refused(tmp_path, four_s.replace("credit_window_s: 4.0", "credit_window_s: 4.0\n"
                                     "    sample_topic_depth: 16009"),
            "recorder_node", "8000 samples", "sample_topic_depth = 16009")


def test_an_offline_replay_has_no_credit_window_rule(tmp_path):
    """`labtwin calibrate` of a 1000 Hz bag with a scenario whose `/**` says so and whose
    queues are shallow: the lockstep's queue rule does not apply to a replay (it has no
    credit window), while `labtwin run` of the same scenario refuses it."""
    from calibration_node import offline

    text = replaced("sample_rate_hz: 400.0", "sample_rate_hz: 1000.0") + (
        "calibration_node:\n  ros__parameters:\n    sample_topic_depth: 100\n")
    path = scenario(tmp_path, text)
    assert offline.calibration_params(path)["sample_rate_hz"] == 1000.0
    refused(tmp_path, text, "calibration_node", "sample_topic_depth = 100")
