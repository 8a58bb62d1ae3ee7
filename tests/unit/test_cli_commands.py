"""Offline `labtwin` subcommands (survey, foundation, allan) against independent numbers."""

from __future__ import annotations

import json
import math
import os
import signal
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from labtwin.bag_types import BagWarning
from labtwin_cli.cli import _one_line_warnings, main

DEG_H = 180.0 / math.pi * 3600.0  # (deg/h) per (rad/s)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def _png(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


# --- survey ---------------------------------------------------------------------------------


def test_survey_json_default_site(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, "survey", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    # Table 1: 48 deg 16'00.3" N; Earth rate 15.041067 deg/h (WGS84 7.292115e-5 rad/s)
    assert doc["site"]["latitude_deg"] == pytest.approx(48.26675, abs=1e-9)
    east, north, up = doc["earth_rate"]["enu_degph"]
    assert east == pytest.approx(0.0, abs=1e-12)
    assert north == pytest.approx(10.012, abs=1e-3)
    assert up == pytest.approx(11.224, abs=1e-3)
    assert doc["earth_rate"]["enu_radps"][2] * DEG_H == pytest.approx(up, rel=1e-12)
    assert doc["gravity"]["gradient_mg_per_m"] == pytest.approx(-3.14e-4, abs=0.01e-4)  # eq (2)
    assert doc["gravity"]["measured_mps2"] == 9.80745  # Table 1
    assert doc["gravity"]["normal_mps2"] == pytest.approx(9.8077, abs=1e-4)
    assert doc["deflection"]["xi_arcsec"] == pytest.approx(-2.70)  # EGM2008, section 4
    assert doc["deflection"]["eta_arcsec"] == pytest.approx(-0.97)


def test_survey_table_and_custom_site(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "survey")
    assert code == 0 and "10.012" in out and "11.224" in out and "9.80745" in out
    code, out, _ = _run(capsys, "survey", "--lat", "0", "--lon", "0", "--height", "0", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["gravity"]["measured_mps2"] is None
    assert doc["gravity"]["normal_mps2"] == pytest.approx(9.7803253359, abs=1e-9)  # gamma_e
    assert doc["earth_rate"]["enu_degph"][1] == pytest.approx(15.041067, abs=1e-6)
    code, out, _ = _run(capsys, "survey", "--lat", "48:16:00.3N", "--json")
    assert code == 0 and json.loads(out)["site"]["latitude_deg"] == pytest.approx(48.26675)


@pytest.mark.parametrize("value", ["95", "nan"])
def test_survey_bad_latitude(capsys: pytest.CaptureFixture[str], value: str) -> None:
    code, out, err = _run(capsys, "survey", "--lat", value, "--json")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "latitude" in err and value in err and "[-90, 90]" in err


# --- foundation -----------------------------------------------------------------------------


def _foundation(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    code, out, err = _run(capsys, "foundation", *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def test_foundation_default_table(capsys: pytest.CaptureFixture[str]) -> None:
    dofs = _foundation(capsys)["dofs"]
    assert set(dofs) == {"x", "y", "z", "rx", "ry", "rz"}
    for row in dofs.values():
        assert row["stiffness"] > 0 and row["natural_frequency_hz"] > 0
        assert 0 < row["damping_ratio"] < 1
        assert row["damping"] > 0


def test_foundation_scenario_shear_modulus(capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    scenario = tmp_path / "stiff.yaml"  # nested and dotted keys, node-level keys ignored
    scenario.write_text("/**:\n  ros__parameters:\n    sample_rate_hz: 400.0\n    seed: 3\n"
                        "lab_env_node:\n  ros__parameters:\n    batch_size: 40\n"
                        "    pace_rtf: 0.0\n    environment:\n      soil:\n"
                        "        shear_modulus: 2.0e+7\n")
    base = _foundation(capsys)["dofs"]["z"]["natural_frequency_hz"]
    stiff = _foundation(capsys, str(scenario))["dofs"]["z"]["natural_frequency_hz"]
    assert stiff / base == pytest.approx(math.sqrt(2.0), rel=1e-9)  # f ~ sqrt(K), K ~ G


def test_foundation_bad_scenario(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    scenario = tmp_path / "typo.yaml"
    scenario.write_text("lab_env_node:\n  ros__parameters:\n"
                        "    environment.soil.shear_modulos: 2.0e7\n")
    code, out, err = _run(capsys, "foundation", str(scenario), "--json")
    assert code == 2 and out == "" and "environment.soil.shear_modulos" in err
    assert len(err.strip().splitlines()) == 1
    code, out, err = _run(capsys, "foundation", str(tmp_path / "missing.yaml"))
    assert code == 2 and out == "" and "missing.yaml" in err


def test_foundation_sweep(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                          monkeypatch: pytest.MonkeyPatch) -> None:
    out_png = tmp_path / "sweep.png"
    code, out, _ = _run(capsys, "foundation", "--sweep", "--out", str(out_png))
    assert code == 0 and _png(out_png) and out.strip().splitlines()[-1] == str(out_png)
    monkeypatch.chdir(tmp_path)
    code, out, _ = _run(capsys, "foundation", "--sweep", "--json")
    assert code == 0 and _png(tmp_path / "foundation_sweep.png")
    assert json.loads(out)["sweep_png"] == "foundation_sweep.png"


# --- allan ----------------------------------------------------------------------------------


def _arw_deg_sqrt_h(grade: str) -> float:
    """Angle random walk of a preset: N (rad/sqrt(s)) -> deg/sqrt(h), by hand."""
    from imu_node.grades import preset

    return preset(grade).gyro.noise.random_walk * 180.0 / math.pi * 60.0


def _adev_at(doc: dict, sensor: str, tau: float) -> np.ndarray:
    taus = np.asarray(doc[sensor]["taus_s"])
    i = int(np.argmin(np.abs(taus - tau)))
    assert taus[i] == pytest.approx(tau)
    return np.array([doc[sensor]["adev"][a][i] for a in "xyz"])


def test_allan_synthetic(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = _run(capsys, "allan", "--out", str(tmp_path), "--duration", "600",
                          "--rate", "100")
    assert code == 0, err
    assert _png(tmp_path / "allan_gyro.png") and _png(tmp_path / "allan_accel.png")
    doc = json.loads((tmp_path / "allan.json").read_text())
    assert doc["gyro"]["unit"] == "deg/h" and doc["source"]["grade"] == "tactical"
    # ADEV(1 s) = N for white rate noise: deg/h at 1 s / 60 = deg/sqrt(h)
    arw = _adev_at(doc, "gyro", 1.0) / 60.0
    np.testing.assert_allclose(arw, _arw_deg_sqrt_h("tactical"), rtol=0.15)
    # accelerometer VRW 50 ug/sqrt(Hz) (tactical preset): ADEV(1 s) = 50 ug
    assert doc["accel"]["unit"] == "ug"
    np.testing.assert_allclose(_adev_at(doc, "accel", 1.0), 50.0, rtol=0.15)
    assert len(doc["gyro"]["expected"]["total"]) == len(doc["gyro"]["taus_s"])


def test_allan_scenario_reads_imu_node(capsys: pytest.CaptureFixture[str],
                                       tmp_path: Path) -> None:
    scenario = tmp_path / "mems.yaml"
    scenario.write_text("/**:\n  ros__parameters:\n    sample_rate_hz: 50.0\n"
                        "imu_node:\n  ros__parameters:\n    grade: consumer_mems\n")
    code, _, err = _run(capsys, "allan", str(scenario), "--out", str(tmp_path / "o"),
                        "--duration", "200")
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "allan.json").read_text())
    assert doc["source"]["grade"] == "consumer_mems" and doc["source"]["rate_hz"] == 50.0
    arw = _adev_at(doc, "gyro", 1.0) / 60.0
    np.testing.assert_allclose(arw, _arw_deg_sqrt_h("consumer_mems"), rtol=0.15)


def _write_imu_bag(path: Path, gyro: np.ndarray, accel: np.ndarray, rate_hz: float) -> None:
    """rosbag2 with /imu/data built from a rosbags-serialized template (labtwin.cdr)."""
    from labtwin.bag_types import typestore
    from labtwin.cdr import BatchSerializer, locate_double
    from labtwin.mcap_writer import BagWriter

    store = typestore()
    types = store.types
    vec = types["geometry_msgs/msg/Vector3"]
    msg = types["sensor_msgs/msg/Imu"](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="uut"),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=vec(x=1e300, y=1.1e300, z=1.2e300),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=2e300, y=2.1e300, z=2.2e300),
        linear_acceleration_covariance=np.zeros(9))
    buf = bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    serializer = BatchSerializer(buf, {"w": (locate_double(buf, 1e300), 3),
                                       "f": (locate_double(buf, 2e300), 3)})
    stamps = (np.arange(len(gyro)) * (1e9 / rate_hz)).astype(np.int64) + 10**9
    writer = BagWriter(path, [("/imu/data", "sensor_msgs/msg/Imu")])
    for stamp, raw in zip(stamps, serializer.build(stamps, {"w": gyro, "f": accel}),
                          strict=True):
        writer.write("/imu/data", int(stamp), raw)
    writer.close()


def test_allan_bag(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from imu_node.grades import preset
    from imu_node.ieee647 import ImuModel

    rate, n = 100.0, 30000
    gyro, accel = ImuModel(preset("tactical"), rate, seed=7).apply(
        np.zeros((n, 3)), np.tile([0.0, 0.0, 9.80745], (n, 1)))
    _write_imu_bag(tmp_path / "bag", gyro, accel, rate)
    code, _, err = _run(capsys, "allan", str(tmp_path / "bag"), "--out", str(tmp_path / "o"))
    assert code == 0, err
    doc = json.loads((tmp_path / "o" / "allan.json").read_text())
    assert doc["source"]["kind"] == "bag" and doc["source"]["samples"] == n
    assert doc["source"]["rate_hz"] == pytest.approx(rate)
    np.testing.assert_allclose(_adev_at(doc, "gyro", 1.0) / 60.0,
                               _arw_deg_sqrt_h("tactical"), rtol=0.15)
    assert _png(tmp_path / "o" / "allan_gyro.png") and _png(tmp_path / "o" / "allan_accel.png")


@pytest.mark.parametrize("kind", ["plain_dir", "text_file", "missing"])
def test_allan_neither_bag_nor_scenario(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                        kind: str) -> None:
    target = tmp_path / kind
    if kind == "plain_dir":
        target.mkdir()
    elif kind == "text_file":
        target.write_text("not a scenario")
    code, out, err = _run(capsys, "allan", str(target), "--out", str(tmp_path / "o"))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and str(target) in err
    assert not (tmp_path / "o").exists()


def test_allan_bad_settings(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for argv in (["--grade", "strategic"], ["--rate", "nan"], ["--duration", "0.01"]):
        code, out, err = _run(capsys, "allan", "--out", str(tmp_path), *argv)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, argv


def test_a_warning_for_the_user_is_one_line_naming_the_command(capsys):
    """A BagWarning (a damaged chunk skipped, from any BagSource user: results, report,
    study) reaches the terminal as `labtwin <command>: warning: ...`, one line."""
    with warnings.catch_warnings():  # restores Python's own display afterwards
        warnings.simplefilter("always")
        _one_line_warnings(" study")
        warnings.warn("bag.mcap: chunk at byte 42 is damaged: skipped", BagWarning, stacklevel=1)
    assert capsys.readouterr().err == ("labtwin study: warning: bag.mcap: chunk at byte 42 is "
                                       "damaged: skipped\n")


def _interrupted_inside_an_extension(signum: int):
    """A command whose import is interrupted where numpy's C import catches the
    KeyboardInterrupt and raises its own ImportError (seen in CI: "PyCapsule_Import could not
    import module datetime")."""
    def command(_args: object) -> int:
        try:
            os.kill(os.getpid(), signum)
            time.sleep(5.0)  # the handler raises within the sleep; never slept out
        except KeyboardInterrupt as exc:
            raise ImportError('PyCapsule_Import could not import module "datetime"') from exc
        return 0

    return command


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupt_that_comes_out_as_another_error_is_still_an_interrupt(
        capsys, monkeypatch, own_signal_handlers, signum) -> None:
    from labtwin_cli.commands import survey

    monkeypatch.setattr(survey, "main", _interrupted_inside_an_extension(signum))
    code, out, err = _run(capsys, "survey")
    assert (code, out, err) == (130, "", "labtwin survey: interrupted (Ctrl-C)\n")


def test_an_error_with_no_interrupt_is_not_taken_for_one(monkeypatch, own_signal_handlers):
    from labtwin_cli.commands import survey

    def broken(_args: object) -> int:
        raise ImportError("no module named nothing")

    monkeypatch.setattr(survey, "main", broken)
    with pytest.raises(ImportError, match="nothing"):
        main(["survey"])
