"""``cobra-twin estimate``: files written, numbers evo agrees with, one-line errors; other robots' logs
(robot_localization's own test, an IMU mounted otherwise)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobra_twin import cli

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the estimation fixture
from estimation.euroc_partial import write_partial_euroc  # noqa: E402
from estimation.mounts import remount_imu, write_calibration  # noqa: E402
from estimation.trial_fixture import write_trial  # noqa: E402


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    return write_trial(tmp_path_factory.mktemp("cli") / "trial.mcap", duration_s=6.0, cam_offset_s=0.03)


def test_estimate_writes_everything_and_evo_agrees(log, tmp_path, capsys) -> None:
    out = tmp_path / "est"
    code = cli.main(["estimate", str(log), "--out", str(out), "--reference", "groundtruth",
                     "--clock-offset", "0", "--json"])
    assert code == 0
    m = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for f in ("trajectory_tum.txt", "diagnostics.json", "metrics.json", "ref.txt", "est.txt", "top_view.png"):
        assert (out / f).stat().st_size > 0, f
    assert m["reference"] == "groundtruth" and m["align"] == "se3"
    assert 0 < m["n_associated"] <= m["n_est"]
    assert m["ape_rmse_m"] < 0.02
    diag = json.loads((out / "diagnostics.json").read_text())
    assert diag["cam_imu_offset_s"] == pytest.approx(-0.03, abs=0.008)
    assert diag["filter"]["measurements"]["relative_pose"]["accepted"] > 50
    evo_ape = Path(sys.executable).with_name("evo_ape")
    txt = subprocess.run([str(evo_ape), "tum", str(out / "ref.txt"), str(out / "est.txt"), "-a"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    rmse = float(next(s for s in txt.splitlines() if s.strip().startswith("rmse")).split()[-1])
    assert rmse == pytest.approx(m["ape_rmse_m"], abs=1e-5)


def test_estimate_vo_only_with_auto_reference(log, tmp_path, capsys) -> None:
    out = tmp_path / "vo"
    assert cli.main(["estimate", str(log), "--out", str(out), "--sensors", "vo"]) == 0
    text = capsys.readouterr().out
    assert "reference mocap" in text and "APE RMSE" in text
    assert json.loads((out / "metrics.json").read_text())["estimate"]["sensors"] == ["vo"]


@pytest.mark.parametrize(("argv", "message"), [
    (["--sensors", "imu,sonar"], "unknown sensor"),
    (["--reference", "/nonexistent.txt"], "--reference"),
    (["--clock-offset", "soon"], "--clock-offset"),
])
def test_user_errors_are_one_line(log, tmp_path, capsys, argv, message) -> None:
    code = cli.main(["estimate", str(log), "--out", str(tmp_path / "x"), *argv])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("cobra-twin estimate: error:") and message in err[-1]


# ---------------------------------------------------------------- other robots' logs (issue 11)

RL_GOAL = np.array([1.0206, 3.4292, 0.7419])  # robot_localization test_ekf_localization_node_bag2
RL_TOLERANCE_M = 0.1383


def _final(out: Path) -> np.ndarray:
    """The last row of a TUM file: t, x, y, z, qx, qy, qz, qw."""
    return np.loadtxt(out / "trajectory_tum.txt")[-1]


def _estimate(tmp_path: Path, name: str, log: Path, *extra: str) -> tuple[np.ndarray, dict]:
    out = tmp_path / name
    assert cli.main(["estimate", str(log), "--sensors", "imu,odom", "--out", str(out), *extra]) == 0
    return _final(out), json.loads((out / "metrics.json").read_text())["estimate"]


def test_robot_localization_test2_ends_where_its_own_test_asserts(shared_data, tmp_path, capsys) -> None:
    """Must show 1: ``estimate test2.bag --sensors imu,odom`` within 0.1383 m of robot_localization's pose."""
    row, m = _estimate(tmp_path, "rl", shared_data / "robot_localization" / "test2.bag")
    err = float(np.linalg.norm(row[1:4] - RL_GOAL))
    assert err < RL_TOLERANCE_M, row[1:4]
    assert np.linalg.norm(row[1:3] - [-9.1, 21.7]) > 15  # not where raw wheel odometry ends (data README)
    notes = " | ".join(m["notes"])
    assert m["body_frame"] == "base_link"
    assert "odometry noise: the messages' covariance" in notes
    assert "IMU orientation noise: the messages' covariance" in notes
    assert "generic accel_random_walk" in notes  # what the log does not say is named, with its value


@pytest.fixture(scope="module")
def mount() -> np.ndarray:
    """A mount no one would guess: upside down, yawed 90 deg, 12 cm forward, 5 cm right, 20 cm up."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zyx", [90.0, 0.0, 180.0], degrees=True).as_matrix()
    T[:3, 3] = (0.12, -0.05, 0.20)
    return T


def test_rotated_imu_mount_gives_the_same_pose_from_tf_static_or_a_calibration_file(
        shared_data, tmp_path, mount, capsys) -> None:
    """Must show 2: the IMU of a real log re-mounted; the mount as /tf_static under non-COBRA frame
    names, or as a calibration file, gives the unrotated log's final pose within 5 cm."""
    src = shared_data / "robot_localization" / "test2.bag"
    with_tf = remount_imu(src, tmp_path / "tf.bag", mount, imu_frame="xsens_imu", body_frame="base_link")
    bare = remount_imu(src, tmp_path / "bare.bag", mount, imu_frame="xsens_imu", tf_static=False)
    cal = write_calibration(tmp_path / "mount.yaml", mount, imu_frame="xsens_imu", body_frame="base_link")
    ref, _ = _estimate(tmp_path, "ref", src)
    R_ref = Rotation.from_quat(ref[4:])
    for name, log, extra in (("tf", with_tf, ()), ("file", bare, ("--calibration", str(cal)))):
        row, m = _estimate(tmp_path, name, log, *extra)
        assert m["body_frame"] == "base_link", name
        assert np.linalg.norm(row[1:4] - ref[1:4]) < 0.05, (name, row[1:4], ref[1:4])
        assert np.degrees((Rotation.from_quat(row[4:]).inv() * R_ref).magnitude()) < 1.0, name
    # without the mount the same log is far off, and says why
    row, m = _estimate(tmp_path, "none", bare)
    assert np.linalg.norm(row[1:4] - ref[1:4]) > 1.0
    assert any("identity used" in n for n in m["notes"])


# ---------------------------------------------------------------- a camera over part of the log

#: EuRoC's IMU noise as VINS-Mono's published EuRoC configuration gives it (config/euroc/
#: euroc_config.yaml: acc_n 0.08, gyr_n 0.004, acc_w 4e-5, gyr_w 2e-6): a calibration file's values
VINS_EUROC_IMU = {"accel_noise_density": 0.08, "gyro_noise_density": 0.004, "accel_random_walk": 4.0e-5,
                  "gyro_random_walk": 2.0e-6}


@pytest.fixture(scope="module")
def partial_euroc(shared_data, tmp_path_factory):
    """EuRoC V1_02's real 40 s of IMU and ground truth, a stereo camera over 1.1 .. 5.8 s only."""
    return write_partial_euroc(shared_data, tmp_path_factory.mktemp("euroc") / "V102_cam")


def _tum(out: Path) -> np.ndarray:
    return np.loadtxt(out / "trajectory_tum.txt").reshape(-1, 8)


def _ape_at(tum: np.ndarray, gt, t: np.ndarray) -> float:
    """APE RMSE (m, evo, SE(3)-aligned) of a TUM track against the ground truth, both interpolated at
    the same stamps ``t`` (so a 200 Hz and a 20 Hz track are held to the same instants)."""
    from evo.core import metrics
    from evo.core.trajectory import PoseTrajectory3D
    from scipy.spatial.transform import Slerp

    def at(ts, p, q_xyzw):
        pos = np.column_stack([np.interp(t, ts, p[:, k]) for k in range(3)])
        q = Slerp(ts, Rotation.from_quat(q_xyzw))(t).as_quat()
        return PoseTrajectory3D(positions_xyz=pos, orientations_quat_wxyz=q[:, [3, 0, 1, 2]], timestamps=t)

    est = at(tum[:, 0], tum[:, 1:4], tum[:, 4:8])
    ref = at(gt[:, 0] * 1e-9, gt[:, 1:4], gt[:, [5, 6, 7, 4]])  # EuRoC: w first
    est.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def test_camera_over_part_of_the_log_no_pose_past_it_is_aided_and_imu_helps(
        partial_euroc, shared_data, tmp_path, capsys) -> None:
    """Must show 3: cameras over 4.7 s of 40 s of IMU. No pose after the last VO step is reported as
    aided (cut by default; with --dead-reckoning keep, inside a dead-reckoning span that runs to the
    end); over the camera window IMU+VO (the IMU noise from a calibration file) is no worse than VO
    alone (evo, same instants): the poses at the frames' instants are the smoothed ones, which the
    frame after them corrects too (the forward filter's were the IMU's prediction, 0.25 mm)."""
    import yaml

    log, stamps = partial_euroc
    gt = np.loadtxt(log / "mav0" / "gt0" / "data.csv", delimiter=",", skiprows=1)
    t_imu0 = int(np.loadtxt(log / "mav0" / "imu0" / "data.csv", delimiter=",", skiprows=1, max_rows=1)[0])
    cal = tmp_path / "euroc_imu.yaml"
    cal.write_text(yaml.safe_dump({"imu": VINS_EUROC_IMU}))
    runs = {}
    for name, argv in (("vo", ["--sensors", "vo"]), ("cut", ["--sensors", "imu,vo", "--calibration", str(cal)]),
                       ("keep", ["--sensors", "imu,vo", "--calibration", str(cal), "--dead-reckoning", "keep"])):
        out = tmp_path / name
        assert cli.main(["estimate", str(log), "--out", str(out), *argv]) == 0
        runs[name] = (out, _tum(out), json.loads((out / "diagnostics.json").read_text()))
    last_frame_s = (int(stamps[-1]) - t_imu0) * 1e-9
    # cut: the output stops at the last aiding measurement, and the notes say from when
    _, cut, diag = runs["cut"]
    aid = diag["aiding"]
    assert aid["last_aiding_kind"] == "relative_pose"
    assert aid["last_aiding_s"] == pytest.approx(last_frame_s + diag["cam_imu_offset_s"], abs=1e-6)
    assert cut[-1, 0] - aid["t0_s"] <= aid["last_aiding_s"] + 1e-6
    assert cut[:, 0].min() - aid["t0_s"] >= 1.1 - 0.01  # the 1.1 s before the first image: dead reckoning too
    assert any(f"dead reckoning from t={aid['last_aiding_s']:.2f} s to the end" in n for n in diag["notes"])
    # keep: every pose past the last aiding measurement lies in a dead-reckoning span to the end
    _, keep, kdiag = runs["keep"]
    t_rel = keep[:, 0] - kdiag["aiding"]["t0_s"]
    assert t_rel[-1] > 39.0  # the IMU's whole 40 s is there ...
    last = kdiag["aiding"]["dead_reckoning_s"][-1]
    assert last[0] == pytest.approx(kdiag["aiding"]["last_aiding_s"]) and last[1] == pytest.approx(t_rel[-1])
    assert kdiag["aiding"]["n_aided"] == len(cut)  # the poses cut are exactly those marked unaided
    # over the camera window: IMU+VO no worse than VO alone, at the camera's instants
    vo = runs["vo"][1]
    t = vo[(vo[:, 0] >= cut[0, 0]) & (vo[:, 0] <= cut[-1, 0]), 0]
    assert len(t) > 80
    ape_vo = _ape_at(vo, gt, t)
    assert ape_vo < 0.005  # the camera window is well measured: the comparison is not between two failures
    ape_fused = _ape_at(cut, gt, t)
    assert ape_fused <= ape_vo, (f"IMU+VO APE {ape_fused * 1e3:.4f} mm over the camera window, VO alone "
                                 f"{ape_vo * 1e3:.4f} mm ({len(t)} instants)")
