"""``cobra-twin calibration LOG``: what a log implies, as a file ``--calibration`` reads back (issue 11)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from cobra_twin import cli
from cobra_twin.ingest.calibration_file import load_calibration

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the estimation helpers
from estimation.mounts import remount_imu  # noqa: E402


@pytest.fixture(scope="module")
def mounted(shared_data, tmp_path_factory) -> tuple[Path, np.ndarray]:
    """test2.bag with its IMU re-mounted (rotated and 10 cm off), the mount in /tf_static."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.0, 90.0, 30.0], degrees=True).as_matrix()
    T[:3, 3] = (0.1, 0.0, 0.05)
    bag = remount_imu(shared_data / "robot_localization" / "test2.bag", tmp_path_factory.mktemp("m") / "m.bag", T,
                      imu_frame="um7_link", body_frame="base_link")
    return bag, T


def test_prints_what_the_log_implies_and_it_reads_back(mounted, tmp_path, capsys) -> None:
    bag, T = mounted
    assert cli.main(["calibration", str(bag)]) == 0
    text = capsys.readouterr().out
    doc = yaml.safe_load(text)
    assert doc["body_frame"] == "base_link" and doc["imu"]["frame"] == "um7_link"
    assert "# from /tf_static" in text and "from the odometry messages' twist covariance" in text
    path = tmp_path / "c.yaml"
    path.write_text(text)
    cal = load_calibration(path)
    np.testing.assert_allclose(cal.imu.T_body_imu, T, atol=1e-8)  # the mount, from the log's own tf
    np.testing.assert_allclose(cal.odom.twist_sigma_mps, [1e-3**0.5] * 3, rtol=1e-6)  # test2's twist covariance
    # the rate and acceleration variances (2.5e-5 at 50 Hz) as Kalibr densities, sqrt(var / rate), are said
    # in a comment, not as values: a sensor's white noise read back as the process noise would replace the floor
    assert cal.imu.gyro_noise_density is None and cal.imu.accel_noise_density is None
    assert text.count(f"the messages' covariance says {(2.5e-5 / 50) ** 0.5:.9g}: a sensor's white noise") == 2
    np.testing.assert_allclose(cal.imu.orientation_sigma_rad, np.sqrt([2.59777776e-07, 2.59777776e-07, 2.5e-05]))
    assert cal.odom.T_body_odom is not None and np.allclose(cal.odom.T_body_odom, np.eye(4))


def test_the_printed_file_changes_nothing_and_another_body_frame_moves_the_output(mounted, tmp_path, capsys) -> None:
    bag, T = mounted
    out = tmp_path / "c.yaml"
    assert cli.main(["calibration", str(bag), "--out", str(out)]) == 0
    rows = {}
    for name, extra in (("log", ()), ("file", ("--calibration", str(out))),
                        ("imu", ("--body-frame", "um7_link"))):
        o = tmp_path / name
        assert cli.main(["estimate", str(bag), "--sensors", "imu,odom", "--out", str(o), *extra]) == 0
        rows[name] = np.loadtxt(o / "trajectory_tum.txt")[[0, -1]]
    np.testing.assert_allclose(rows["file"], rows["log"], atol=1e-9)
    # the IMU frame's own track: each frame starts at the origin, so the IMU ends where the body
    # does, moved by the lever arm now and less the lever arm at the start; turned by the mount
    (R0, R1), r = (Rotation.from_quat(rows["log"][k, 4:]).as_matrix() for k in (0, 1)), T[:3, 3]
    np.testing.assert_allclose(rows["imu"][1, 1:4], rows["log"][1, 1:4] + R1 @ r - R0 @ r, atol=0.01)
    R_imu = Rotation.from_quat(rows["imu"][1, 4:]).as_matrix()
    assert np.degrees(np.linalg.norm(Rotation.from_matrix(R_imu.T @ R1 @ T[:3, :3]).as_rotvec())) < 0.5


@pytest.mark.parametrize(("body", "message"), [
    ("body_frame: base_link\nimu: {frame: x, T_body_imu: [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}\n",
     "imu.T_body_imu is not a rigid transform"),
    ("imu: {fram: x}\n", "unknown key(s) imu.fram"),
    ("imu: {accel_noise_density: -1}\n", "imu.accel_noise_density"),
    ("cameras: {left: {K: [1, 2]}}\n", "cameras.left.K"),
    ("[1, 2]\n", "expected a mapping"),
])
def test_bad_calibration_files_are_one_line_errors_before_any_work(mounted, tmp_path, capsys, body, message) -> None:
    bag, _ = mounted
    bad = tmp_path / "bad.yaml"
    bad.write_text(body)
    for argv in (["calibration", str(bag), "--calibration", str(bad)],
                 ["estimate", str(bag), "--sensors", "imu,odom", "--out", str(tmp_path / "o"), "--calibration", str(bad)],
                 ["analyze", str(bag), "--out", str(tmp_path / "a"), "--calibration", str(bad)]):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and str(bad) in err[0], err
        assert "Traceback" not in err[0]
    assert not (tmp_path / "o").exists() and not (tmp_path / "a").exists()


def test_existing_out_file_is_refused(mounted, tmp_path, capsys) -> None:
    bag, _ = mounted
    out = tmp_path / "c.yaml"
    out.write_text("keep me")
    assert cli.main(["calibration", str(bag), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_text() == "keep me"
