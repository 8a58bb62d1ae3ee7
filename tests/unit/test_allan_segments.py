"""`labtwin allan BAG` on recordings with table moves, a run's scenario and results beside the
bag, and the kalibr export. Real rosbag2 MCAP bags written with labtwin.mcap_writer.BagWriter from
rosbags-serialized templates; the IMU data are numpy white noise and random walks of known
density, the expected deviations come from allantools applied directly to the known static
samples (no segment finding) or from the injected densities (IEEE Std 952-1997 Annex C:
sigma(tau) = N / sqrt(tau) for white rate noise, K sqrt(tau / 3) for a rate random walk)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import allantools
import numpy as np
import pytest
import yaml

from labtwin_cli.cli import main

NS = 1_000_000_000
EPOCH_NS = 1_700_000_000 * NS  # host-clock stamps, as a real recording has


def _imu_serializer():
    from labtwin.bag_types import typestore
    from labtwin.cdr import BatchSerializer, locate_double

    store = typestore()
    t = store.types
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t["sensor_msgs/msg/Imu"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                        frame_id="uut"),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=vec(x=1e300, y=1.1e300, z=1.2e300),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=2e300, y=2.1e300, z=2.2e300),
        linear_acceleration_covariance=np.zeros(9))
    buf = bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    return BatchSerializer(buf, {"w": (locate_double(buf, 1e300), 3),
                                 "f": (locate_double(buf, 2e300), 3)})


def _joint_serializer():
    from labtwin.bag_types import typestore
    from labtwin.cdr import BatchSerializer, locate_double

    store = typestore()
    t = store.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                        frame_id="turntable_base"),
        name=["outer", "middle", "inner"], position=np.array([1e300, 1.1e300, 1.2e300]),
        velocity=np.array([2e300, 2.1e300, 2.2e300]), effort=np.zeros(0))
    buf = bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    return BatchSerializer(buf, {"p": (locate_double(buf, 1e300), 3),
                                 "v": (locate_double(buf, 2e300), 3)})


def _write_bag(path: Path, imu_t: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
               js_t: np.ndarray | None = None, js_v: np.ndarray | None = None) -> None:
    """/imu/data (and /joint_states) at times t (s from the first IMU sample)."""
    from labtwin.mcap_writer import BagWriter

    topics = [("/imu/data", "sensor_msgs/msg/Imu")]
    if js_t is not None:
        topics.append(("/joint_states", "sensor_msgs/msg/JointState"))
    writer = BagWriter(path, topics)
    stamps = EPOCH_NS + np.round(imu_t * NS).astype(np.int64)
    writer.write_stamped("/imu/data", _imu_serializer().build(stamps, {"w": gyro, "f": accel}))
    if js_t is not None:
        position = np.cumsum(js_v, axis=0) * np.median(np.diff(js_t))
        js_stamps = EPOCH_NS + np.round(js_t * NS).astype(np.int64)
        writer.write_stamped("/joint_states",
                             _joint_serializer().build(js_stamps, {"p": position, "v": js_v}))
    writer.close()


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["allan", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _adev_at(doc: dict, sensor: str, tau: float) -> np.ndarray:
    taus = np.asarray(doc[sensor]["taus_s"])
    i = int(np.argmin(np.abs(taus - tau)))
    assert taus[i] == pytest.approx(tau)
    return np.array([doc[sensor]["adev"][a][i] for a in "xyz"])


def _oadev(data: np.ndarray, rate: float, tau: float) -> tuple[float, float]:
    """(adev, number of terms) straight from allantools, data_type freq."""
    _, dev, _, n = allantools.oadev(data, rate=rate, data_type="freq", taus=[tau])
    return float(dev[0]), float(n[0])


# --- a table move in a static recording ------------------------------------------------------

RATE, JS_RATE = 100.0, 50.0
N_GYRO = 1e-3  # rad/s/sqrt(Hz): per-sample std N sqrt(rate) = 0.01 rad/s
N_ACCEL = 2e-3  # m/s^2/sqrt(Hz)
MOVE = (40.0, 45.0)  # s: the outer axis turns 90 deg (sin^2 rate profile)
END = 120.0
JS_PHASE = 0.005  # s: joint samples at 0.005 + j / 50, the IMU's at k / 100


@pytest.fixture(scope="module")
def moving_bag(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """run/bag: 120 s static IMU noise with a 5 s table move at 40-45 s; Earth rate and
    gravity as constant offsets, the move seen by the gyro (z) and the accelerometer (x)."""
    rng = np.random.default_rng(11)
    t = np.arange(int(END * RATE)) / RATE
    js_t = JS_PHASE + np.arange(int(END * JS_RATE)) / JS_RATE

    def table_rate(times: np.ndarray) -> np.ndarray:
        inside = (times > MOVE[0]) & (times < MOVE[1])
        phase = (times - MOVE[0]) / (MOVE[1] - MOVE[0])
        return np.where(inside, 2.0 * math.radians(90.0) / 5.0 * np.sin(np.pi * phase) ** 2, 0.0)

    gyro = N_GYRO * math.sqrt(RATE) * rng.standard_normal((t.size, 3)) + [0.0, 4.9e-5, 5.5e-5]
    gyro[:, 2] += table_rate(t)
    accel = N_ACCEL * math.sqrt(RATE) * rng.standard_normal((t.size, 3)) + [0.0, 0.0, 9.807]
    accel[:, 0] += 0.3 * table_rate(t)
    js_v = np.zeros((js_t.size, 3))
    js_v[:, 0] = table_rate(js_t)
    run = tmp_path_factory.mktemp("run")
    _write_bag(run / "bag", t, gyro, accel, js_t, js_v)
    return {"bag": run / "bag", "run": run, "t": t, "gyro": gyro, "accel": accel}


def _static_part(bag: dict, start: float, end: float) -> tuple[np.ndarray, np.ndarray]:
    keep = (bag["t"] >= start - 1e-9) & (bag["t"] <= end + 1e-9)
    return bag["gyro"][keep], bag["accel"][keep]


def test_longest_static_segment_not_the_move(capsys: pytest.CaptureFixture[str],
                                             moving_bag: dict, tmp_path: Path) -> None:
    code, out, err = _run(capsys, str(moving_bag["bag"]), "--out", str(tmp_path / "o"))
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "allan.json").read_text())
    # rest from the first joint sample after the move (45.005 s) + the 2 s settle margin, to
    # the last joint sample (119.985 s); the longer of the two segments
    first, last = MOVE[1] + JS_PHASE + 2.0, END - 1.0 / JS_RATE + JS_PHASE
    (segment,) = doc["source"]["segments"]
    assert segment["start_s"] == pytest.approx(first + 0.005, abs=1e-6)  # next IMU sample
    assert segment["end_s"] == pytest.approx(last - 0.005, abs=1e-6)
    assert len(doc["source"]["selection"]["static_segments"]) == 2
    gyro, accel = _static_part(moving_bag, first, last)
    assert doc["source"]["samples"] == len(gyro)
    for sensor, data, scale in (("gyro", gyro, 180.0 / math.pi * 3600.0),
                                ("accel", accel, 1e6 / 9.80665)):
        expected = [_oadev(data[:, i], RATE, 1.0)[0] * scale for i in range(3)]
        np.testing.assert_allclose(_adev_at(doc, sensor, 1.0), expected, rtol=1e-9)
    # and that is the injected white noise: sigma(1 s) = N within 3 x 1/sqrt(2 (72 - 1))
    gyro_si = _adev_at(doc, "gyro", 1.0) / (180.0 / math.pi * 3600.0)
    np.testing.assert_allclose(gyro_si, N_GYRO, rtol=0.26)
    assert "noise coefficients" in out


def test_whole_record_is_inflated_by_the_move(capsys: pytest.CaptureFixture[str],
                                              moving_bag: dict, tmp_path: Path) -> None:
    """The control: the whole 120 s (a range) includes the move and is far off."""
    code, _, err = _run(capsys, str(moving_bag["bag"]), "--out", str(tmp_path / "o"),
                        "--range", f"0:{END}")
    assert code == 0, err
    assert "the table moves inside --range" in err
    doc = json.loads((tmp_path / "o" / "allan.json").read_text())
    gyro_si = _adev_at(doc, "gyro", 1.0) / (180.0 / math.pi * 3600.0)
    assert gyro_si[2] > 20.0 * N_GYRO  # the 18 deg/s peak rate, not the 0.001 rad/s noise


def test_all_static_segments_pooled(capsys: pytest.CaptureFixture[str], moving_bag: dict,
                                    tmp_path: Path) -> None:
    code, _, err = _run(capsys, str(moving_bag["bag"]), "--out", str(tmp_path / "o"),
                        "--segment", "all")
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "allan.json").read_text())
    # the joint sample at 40.005 s still rests: 0.63 sin^2(pi 0.001) = 6e-6 rad/s < 1e-3 deg/s
    parts = [_static_part(moving_bag, JS_PHASE + 2.0, MOVE[0] + JS_PHASE)[0],
             _static_part(moving_bag, MOVE[1] + JS_PHASE + 2.0,
                          END - 1.0 / JS_RATE + JS_PHASE)[0]]
    assert [s["samples"] for s in doc["source"]["segments"]] == [len(p) for p in parts]
    for axis in range(3):  # AVAR pooled over both segments' N - 2m second differences
        pairs = [_oadev(p[:, axis], RATE, 1.0) for p in parts]
        pooled = math.sqrt(sum(n * d**2 for d, n in pairs) / sum(n for _, n in pairs))
        assert _adev_at(doc, "gyro", 1.0)[axis] == pytest.approx(
            pooled * 180.0 / math.pi * 3600.0, rel=1e-9)


def test_named_pose_and_range(capsys: pytest.CaptureFixture[str], moving_bag: dict,
                              tmp_path: Path) -> None:
    results = {"poses": [{"label": "z_up", "kind": "static", "samples": 4000,
                          "start_time_s": 60.0, "duration_s": 40.0}]}
    (moving_bag["run"] / "results.yaml").write_text(yaml.safe_dump(results))
    gyro, _ = _static_part(moving_bag, 60.0, 100.0)
    expected = [_oadev(gyro[:, i], RATE, 1.0)[0] * 180.0 / math.pi * 3600.0 for i in range(3)]
    for argv in (["--pose", "z_up"], ["--range", "60:100"]):
        out = tmp_path / argv[0].strip("-")
        code, _, err = _run(capsys, str(moving_bag["bag"]), "--out", str(out), *argv)
        assert code == 0, err
        doc = json.loads((out / "allan.json").read_text())
        assert doc["source"]["samples"] == len(gyro) == 4001
        np.testing.assert_allclose(_adev_at(doc, "gyro", 1.0), expected, rtol=1e-9)


@pytest.mark.parametrize("argv, words", [
    (["--pose", "nowhere"], ["'nowhere' is not a pose", "z_up"]),
    (["--range", "60-100"], ["expected START:END"]),
    (["--range", "100:60"], ["START < END"]),
    (["--range", "500:600"], ["fewer than 16"]),
    (["--range", "0:10", "--pose", "z_up"], ["exclude each other"]),
    (["--rest-rate", "-1"], ["--rest-rate"]),
])
def test_bad_selection_is_one_line(capsys: pytest.CaptureFixture[str], moving_bag: dict,
                                   tmp_path: Path, argv: list[str], words: list[str]) -> None:
    (moving_bag["run"] / "results.yaml").write_text(yaml.safe_dump(
        {"poses": [{"label": "z_up", "kind": "static", "start_time_s": 60.0,
                    "duration_s": 40.0}]}))
    code, out, err = _run(capsys, str(moving_bag["bag"]), "--out", str(tmp_path / "o"), *argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("labtwin allan: "), lines
    assert all(w in lines[0] for w in words), lines[0]
    assert not (tmp_path / "o").exists()


def test_a_table_that_never_rests(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    t = np.arange(2000) / RATE
    rng = np.random.default_rng(0)
    _write_bag(tmp_path / "bag", t, rng.standard_normal((t.size, 3)),
               rng.standard_normal((t.size, 3)), t, np.full((t.size, 3), 0.1))  # 5.7 deg/s
    code, out, err = _run(capsys, str(tmp_path / "bag"), "--out", str(tmp_path / "o"))
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "no static segment" in err and "--range" in err


# --- the model from the run's scenario.yaml --------------------------------------------------


def _scenario(path: Path, grade: str, overrides: dict[str, float]) -> None:
    block = {"grade": grade, **{f"model.{k}": v for k, v in overrides.items()}}
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"sample_rate_hz": 100.0}},
                                    "imu_node": {"ros__parameters": block}}))


def test_grade_from_the_runs_scenario(capsys: pytest.CaptureFixture[str], moving_bag: dict,
                                      tmp_path: Path) -> None:
    scenario = moving_bag["run"] / "scenario.yaml"
    _scenario(scenario, "consumer_mems", {"gyro.noise.random_walk": 7.5e-4,
                                          "gyro.resolution": 1e-9})
    try:
        code, out, err = _run(capsys, str(moving_bag["bag"]), "--out", str(tmp_path / "o"))
        assert code == 0, err
        doc = json.loads((tmp_path / "o" / "allan.json").read_text())
        assert doc["source"]["grade"] == "consumer_mems"
        assert doc["source"]["model_from"] == f"scenario {scenario}"
        # the model's white density: the override (the 1e-9 rad/s LSB adds 1e-9 / sqrt(1200))
        model = doc["gyro"]["noise"]["noise_density"]["model"]
        assert model == pytest.approx(7.5e-4, rel=1e-9)
        assert "assumed" not in err
        # --grade wins, and says what it overrides
        code, _, err = _run(capsys, str(moving_bag["bag"]), "--out", str(tmp_path / "p"),
                            "--grade", "tactical")
        assert code == 0 and "--grade tactical overrides" in err and "consumer_mems" in err
    finally:
        scenario.unlink()
    code, _, err = _run(capsys, str(moving_bag["bag"]), "--out", str(tmp_path / "q"))
    assert code == 0 and "tactical preset (assumed)" in err


# --- kalibr: white noise and random walk of known density ------------------------------------

K_RATE, K_SECONDS = 25.0, 4000.0
INJECTED = {"gyro": (2e-4, 1e-4), "accel": (2e-3, 5e-4)}  # N, K in SI (kalibr's units)


@pytest.fixture(scope="module")
def noise_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """run/bag: 4000 s at 25 Hz of white rate noise N / sqrt(dt) per sample plus a Wiener
    process of increments K sqrt(dt) (kalibr wiki's discrete model), the table at rest."""
    rng = np.random.default_rng(5)
    n, dt = int(K_SECONDS * K_RATE), 1.0 / K_RATE
    data = {}
    for sensor, (white, walk) in INJECTED.items():
        data[sensor] = (white / math.sqrt(dt) * rng.standard_normal((n, 3))
                        + np.cumsum(walk * math.sqrt(dt) * rng.standard_normal((n, 3)), axis=0))
    t = np.arange(n) * dt
    js_t = np.arange(int(K_SECONDS * 10.0)) / 10.0
    run = tmp_path_factory.mktemp("noise_run")
    _write_bag(run / "bag", t, data["gyro"], data["accel"] + [0.0, 0.0, 9.8], js_t,
               np.zeros((js_t.size, 3)))
    return run / "bag"


def _matching_scenario(path: Path, factor: float = 1.0) -> None:
    _scenario(path, "tactical", {
        "gyro.noise.random_walk": factor * INJECTED["gyro"][0],
        "gyro.noise.rate_random_walk": INJECTED["gyro"][1],
        "accel.noise.random_walk": INJECTED["accel"][0],
        "accel.noise.rate_random_walk": INJECTED["accel"][1],
        "gyro.noise.bias_instability": 0.0, "accel.noise.bias_instability": 0.0,
        "gyro.resolution": 1e-9, "accel.resolution": 1e-9})


def test_kalibr_recovers_the_injected_noise(capsys: pytest.CaptureFixture[str],
                                            noise_bag: Path, tmp_path: Path) -> None:
    """Tolerances from the ADEV's relative error 1/sqrt(2 (n/m - 1)) (IEEE 952 C.2), n =
    100000 samples: N is fitted from 0.4 s (10 samples; 0.7 %) to ~1 s (1.1 %): 3 sigma plus
    the random walk's share there (<= 5 %) gives 6 %; K from ~10 s (3.5 %) to 1000 s (41 %),
    its central point ~100 s (11 %): 3 sigma = 35 %."""
    _matching_scenario(noise_bag.parent / "scenario.yaml")
    kalibr = tmp_path / "imu.yaml"
    code, out, err = _run(capsys, str(noise_bag), "--out", str(tmp_path / "o"),
                          "--kalibr", str(kalibr))
    assert code == 0, err
    assert "warning" not in err, err  # the model (= what was injected) agrees
    doc = yaml.safe_load(kalibr.read_text())
    assert set(doc) == {"accelerometer_noise_density", "accelerometer_random_walk",
                        "gyroscope_noise_density", "gyroscope_random_walk", "rostopic",
                        "update_rate"}
    assert doc["rostopic"] == "/imu/data" and doc["update_rate"] == pytest.approx(K_RATE)
    assert doc["gyroscope_noise_density"] == pytest.approx(INJECTED["gyro"][0], rel=0.06)
    assert doc["accelerometer_noise_density"] == pytest.approx(INJECTED["accel"][0], rel=0.06)
    assert doc["gyroscope_random_walk"] == pytest.approx(INJECTED["gyro"][1], rel=0.35)
    assert doc["accelerometer_random_walk"] == pytest.approx(INJECTED["accel"][1], rel=0.35)
    assert str(kalibr) in out and "gyro noise density N" in out
    report = json.loads((tmp_path / "o" / "allan.json").read_text())
    for sensor, (white, walk) in INJECTED.items():
        for quantity, injected, rtol in (("noise_density", white, 0.06),
                                         ("random_walk", walk, 0.35)):
            for axis in "xyz":
                entry = report[sensor]["noise"][quantity][axis]
                assert entry["consistent"], (sensor, quantity, axis)
                assert entry["value"] == pytest.approx(injected, rel=rtol)
                # white noise dominates below 1 s whatever the realisation; the random
                # walk's region may be cut short by the fluctuations of its few long taus
                assert entry["resolved"] or quantity == "random_walk"


def test_model_off_the_data_is_flagged(capsys: pytest.CaptureFixture[str], noise_bag: Path,
                                       tmp_path: Path) -> None:
    """A model with twice the gyro's white noise: outside the estimate's few-% band."""
    _matching_scenario(noise_bag.parent / "scenario.yaml", factor=2.0)
    code, out, err = _run(capsys, str(noise_bag), "--out", str(tmp_path / "o"))
    assert code == 0, err
    flagged = [line for line in err.splitlines() if "warning" in line]
    assert len(flagged) == 3, err  # x, y, z of the gyro noise density only
    assert all("gyro noise density N" in line and "3-sigma" in line for line in flagged)
    ratios = [float(line.split(" is ")[1].split(" x ")[0]) for line in flagged]
    np.testing.assert_allclose(ratios, 0.5, rtol=0.06)


# --- a real lab's recording: own clocks, jitter, duplicates (tests/hardware_bags.py) ---------


def test_static_segments_of_a_hardware_like_bag(capsys: pytest.CaptureFixture[str],
                                                tmp_path: Path) -> None:
    """six_position on the emulated lab (rosbags' own Writer, not labtwin's): the IMU at
    100 Hz on a clock 40 ppm fast, joints at 50 Hz with 0.2 ms stamp jitter, a repeated and
    a reordered IMU message. Every segment found lies inside one of the emulator's holds
    (from arrival + the 2 s margin), and the longest gives the white noise injected:
    sigma(1 s) = std / sqrt(100 Hz) per sample."""
    from hardware_bags import HardwareConfig, SensorErrors, TableProfile, write_hardware_bag

    from labtwin.schedule import builtin

    std_g, std_a = 2e-3, 5e-3
    config = HardwareConfig(imu_rate_hz=100.0, joint_rate_hz=50.0, imu_drift_ppm=40.0,
                            joint_jitter_s=2e-4, gyro=SensorErrors(noise_std=std_g),
                            accel=SensorErrors(noise_std=std_a),
                            duplicates=(("/imu/data", 30.0),), reorders=(("/imu/data", 50.0),))
    record = write_hardware_bag(tmp_path / "bag", builtin("six_position", 0.0, 0, 12.0), config,
                                TableProfile(accel_deg_s2=100.0, move_rate_deg_s=90.0))
    code, _, err = _run(capsys, str(tmp_path / "bag"), "--out", str(tmp_path / "o"))
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "allan.json").read_text())
    found = doc["source"]["selection"]["static_segments"]
    # the lead-in at rest joins the first hold when its pose is the start (0, 0, 0)
    holds = [(h.arrive_s if i else 0.0, h.end_s) for i, h in enumerate(record.holds)]
    assert 5 <= len(found) <= len(holds)
    slack = 1.0 / 50.0 + 1e-3  # a joint period and the jitter
    for seg in found:
        assert any(a + 2.0 - slack <= seg["start_s"] and seg["end_s"] <= b + slack
                   for a, b in holds), (seg, holds)
    longest = max(b - a for a, b in holds) - 2.0
    assert doc["source"]["duration_s"] == pytest.approx(longest, abs=3 * slack)
    samples = doc["source"]["samples"]  # n/m = samples / 100 clusters at 1 s
    rtol = 3.0 / math.sqrt(2.0 * (samples / 100.0 - 1.0))
    gyro_si = _adev_at(doc, "gyro", 1.0) / (180.0 / math.pi * 3600.0)
    np.testing.assert_allclose(gyro_si, std_g / 10.0, rtol=rtol)
    accel_si = _adev_at(doc, "accel", 1.0) * 9.80665e-6
    np.testing.assert_allclose(accel_si, std_a / 10.0, rtol=rtol)
