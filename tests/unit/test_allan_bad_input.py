"""`labtwin allan BAG` on paths that are not a labtwin IMU recording: one clear line on
stderr naming what is wrong and what was expected, exit 2, nothing on stdout, no output
directory. Real bags written with labtwin.mcap_writer.BagWriter (rosbags MCAP), no mocks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labtwin.bag_types import typestore
from labtwin.mcap_writer import BagWriter
from labtwin_cli.cli import main


def _refused(capsys: pytest.CaptureFixture[str], target: Path, tmp_path: Path) -> str:
    """Run `labtwin allan TARGET --out DIR`; assert a clean refusal and return its line."""
    out_dir = tmp_path / "allan_out"
    code = main(["allan", str(target), "--out", str(out_dir)])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("labtwin allan: ") and str(target) in lines[0]
    assert not out_dir.exists()
    return lines[0]


def _string_bag(path: Path, topics: list[str], count: int = 20) -> None:
    """A bag of std_msgs/String messages on `topics` (another robot's recording)."""
    store = typestore()
    raw = bytes(store.serialize_cdr(store.types["std_msgs/msg/String"](data="hello"),
                                    "std_msgs/msg/String"))
    writer = BagWriter(path, [(t, "std_msgs/msg/String") for t in topics])
    for k in range(count):
        for topic in topics:
            writer.write(topic, 10**9 + k * 10**7, raw)
    writer.close()


def _imu_bag(path: Path, count: int) -> None:
    """A static /imu/data recording at 100 Hz (rosbags-serialized sensor_msgs/Imu)."""
    store = typestore()
    types = store.types
    vec = types["geometry_msgs/msg/Vector3"]
    writer = BagWriter(path, [("/imu/data", "sensor_msgs/msg/Imu")])
    rng = np.random.default_rng(0)
    for k in range(count):
        stamp = 10**9 + k * 10**7
        w, f = rng.normal(0.0, 1e-5, 3), rng.normal(0.0, 1e-3, 3) + [0.0, 0.0, 9.8]
        msg = types["sensor_msgs/msg/Imu"](
            header=types["std_msgs/msg/Header"](
                stamp=types["builtin_interfaces/msg/Time"](sec=stamp // 10**9,
                                                           nanosec=stamp % 10**9),
                frame_id="uut"),
            orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
            orientation_covariance=np.array([-1.0] + [0.0] * 8),
            angular_velocity=vec(x=w[0], y=w[1], z=w[2]), angular_velocity_covariance=np.zeros(9),
            linear_acceleration=vec(x=f[0], y=f[1], z=f[2]),
            linear_acceleration_covariance=np.zeros(9))
        writer.write("/imu/data", stamp, bytes(store.serialize_cdr(msg, "sensor_msgs/msg/Imu")))
    writer.close()


def test_missing_path(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    line = _refused(capsys, tmp_path / "no_such_bag", tmp_path)
    assert "does not exist" in line and "rosbag2 directory" in line


def test_empty_directory(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    line = _refused(capsys, tmp_path / "empty", tmp_path)
    assert "is empty" in line and "metadata.yaml" in line


def test_directory_of_other_files(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "a.jpg").write_bytes(b"\xff\xd8\xff")
    line = _refused(capsys, tmp_path / "photos", tmp_path)
    assert "no metadata.yaml and no .mcap file" in line


def test_plain_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "data.bin").write_bytes(b"\x00" * 64)
    line = _refused(capsys, tmp_path / "data.bin", tmp_path)
    assert "is a file" in line and "rosbag2 directory" in line


def test_garbage_metadata(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "metadata.yaml").write_text("this: [is not rosbag2 metadata\n")
    line = _refused(capsys, tmp_path / "bag", tmp_path)
    assert "cannot be read as a rosbag2 bag" in line


def test_mcap_that_is_not_mcap(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """No metadata.yaml (as after a kill) and an .mcap file of some other format."""
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "bag_0.mcap").write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    line = _refused(capsys, tmp_path / "bag", tmp_path)
    assert "not an MCAP file" in line


def test_bag_of_another_robot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _string_bag(tmp_path / "bag", ["/chatter", "/scan_text"])
    line = _refused(capsys, tmp_path / "bag", tmp_path)
    assert "has no /imu/data topic" in line and "sensor_msgs/msg/Imu" in line
    assert "/chatter" in line and "/scan_text" in line


def test_imu_topic_of_another_type(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _string_bag(tmp_path / "bag", ["/imu/data"])
    line = _refused(capsys, tmp_path / "bag", tmp_path)
    assert "/imu/data is std_msgs/msg/String: expected sensor_msgs/msg/Imu" in line


def test_unclosed_bag_of_another_robot(capsys: pytest.CaptureFixture[str],
                                       tmp_path: Path) -> None:
    """A recording killed before its index (no metadata.yaml): streamed, still refused."""
    _string_bag(tmp_path / "bag", ["/chatter"])
    (tmp_path / "bag" / "metadata.yaml").unlink()
    line = _refused(capsys, tmp_path / "bag", tmp_path)
    assert "has no /imu/data messages" in line


def test_too_short_imu_bag(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _imu_bag(tmp_path / "bag", 5)
    line = _refused(capsys, tmp_path / "bag", tmp_path)
    assert "only 5 /imu/data messages" in line and "at least 16" in line


def test_unclosed_imu_bag_is_read(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The control: the same reader accepts a real (truncated) IMU recording."""
    _imu_bag(tmp_path / "bag", 400)
    (tmp_path / "bag" / "metadata.yaml").unlink()
    code = main(["allan", str(tmp_path / "bag"), "--out", str(tmp_path / "o")])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "was not closed" in captured.err and "read 400 messages" in captured.err
    assert (tmp_path / "o" / "allan.json").is_file()
