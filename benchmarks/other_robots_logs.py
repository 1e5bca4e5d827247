"""Issue 11's figures on other robots' real logs, each measured through the ``cobra-twin`` CLI.

1. robot_localization's ``test2.bag`` (``--sensors imu,odom``): distance of the final pose from
   the pose its own test asserts, (1.0206, 3.4292, 0.7419) within 0.1383 m.
2. The same log with its IMU re-mounted (upside down, yawed 90 deg, 12/-5/20 cm off): final-pose
   difference from the unrotated log with the mount as ``/tf_static`` (frames ``base_link`` ->
   ``xsens_imu``), as a calibration file, and without it.
3. EuRoC V1_02's 40 s of IMU with a camera over 1.1 .. 5.8 s (``tests/estimation/euroc_partial.py``):
   poses reported past the last aiding measurement, and APE RMSE (evo, SE(3), at the camera's
   instants) of VO alone and IMU+VO with the generic IMU noise and with VINS-Mono's EuRoC noise
   in a calibration file; then the same IMU+VO run with this issue's parts switched off, in the
   library (no still start, no zero-velocity start, no VO covariance matching, no smoothing: the
   forward filter's poses, VO's covariance from a fixed 1 px instead of its residuals).

Run: ``.venv/bin/python benchmarks/other_robots_logs.py`` (about a minute). The last line is one
JSON object.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data").resolve()
sys.path.insert(0, str(ROOT / "tests"))
RL_GOAL = np.array([1.0206, 3.4292, 0.7419])
VINS_EUROC_IMU = {"accel_noise_density": 0.08, "gyro_noise_density": 0.004, "accel_random_walk": 4.0e-5,
                  "gyro_random_walk": 2.0e-6}


def _estimate(log: Path, out: Path, *argv: str) -> np.ndarray:
    from cobra_twin import cli

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        code = cli.main(["estimate", str(log), "--out", str(out), *argv])
    if code != 0:
        raise SystemExit(f"estimate {log} {' '.join(argv)} exited {code}")
    return np.loadtxt(out / "trajectory_tum.txt").reshape(-1, 8)


def robot_localization(tmp: Path) -> dict[str, float]:
    from estimation.mounts import remount_imu, write_calibration

    src = DATA / "robot_localization" / "test2.bag"
    ref = _estimate(src, tmp / "rl", "--sensors", "imu,odom")[-1]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zyx", [90.0, 0.0, 180.0], degrees=True).as_matrix()
    T[:3, 3] = (0.12, -0.05, 0.20)
    with_tf = remount_imu(src, tmp / "tf.bag", T, imu_frame="xsens_imu")
    bare = remount_imu(src, tmp / "bare.bag", T, imu_frame="xsens_imu", tf_static=False)
    cal = write_calibration(tmp / "mount.yaml", T, imu_frame="xsens_imu")
    out = {"test2_final_error_m": float(np.linalg.norm(ref[1:4] - RL_GOAL))}
    for name, log, extra in (("tf_static", with_tf, ()), ("calibration_file", bare, ("--calibration", str(cal))),
                             ("no_mount", bare, ())):
        row = _estimate(log, tmp / name, "--sensors", "imu,odom", *extra)[-1]
        out[f"mount_{name}_diff_m"] = float(np.linalg.norm(row[1:4] - ref[1:4]))
        out[f"mount_{name}_diff_deg"] = float(np.degrees(
            (Rotation.from_quat(row[4:]).inv() * Rotation.from_quat(ref[4:])).magnitude()))
    return out


def _ape_at(tum: np.ndarray, gt: np.ndarray, t: np.ndarray) -> float:
    from evo.core import metrics
    from evo.core.trajectory import PoseTrajectory3D
    from scipy.spatial.transform import Slerp

    def at(ts: np.ndarray, p: np.ndarray, q: np.ndarray) -> PoseTrajectory3D:
        pos = np.column_stack([np.interp(t, ts, p[:, k]) for k in range(3)])
        qq = Slerp(ts, Rotation.from_quat(q))(t).as_quat()
        return PoseTrajectory3D(positions_xyz=pos, orientations_quat_wxyz=qq[:, [3, 0, 1, 2]], timestamps=t)

    est, ref = at(tum[:, 0], tum[:, 1:4], tum[:, 4:8]), at(gt[:, 0] * 1e-9, gt[:, 1:4], gt[:, [5, 6, 7, 4]])
    est.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def _euroc(tmp: Path) -> dict[str, float]:
    from estimation.euroc_partial import write_partial_euroc

    log, stamps = write_partial_euroc(DATA, tmp / "V102_cam")
    gt = np.loadtxt(log / "mav0" / "gt0" / "data.csv", delimiter=",", skiprows=1)
    cal = tmp / "euroc_imu.yaml"
    cal.write_text(yaml.safe_dump({"imu": VINS_EUROC_IMU}))
    vo = _estimate(log, tmp / "vo", "--sensors", "vo")
    generic = _estimate(log, tmp / "generic", "--sensors", "imu,vo")
    vins = _estimate(log, tmp / "vins", "--sensors", "imu,vo", "--calibration", str(cal))
    keep = tmp / "keep"
    _estimate(log, keep, "--sensors", "imu,vo", "--calibration", str(cal), "--dead-reckoning", "keep")
    aid = json.loads((keep / "diagnostics.json").read_text())["aiding"]
    t_rel = np.loadtxt(keep / "trajectory_tum.txt")[:, 0] - aid["t0_s"]
    t = vo[(vo[:, 0] >= vins[0, 0]) & (vo[:, 0] <= vins[-1, 0]), 0]
    out = {"euroc_camera_s": float((stamps[-1] - stamps[0]) * 1e-9), "euroc_imu_s": float(t_rel[-1]),
           "euroc_cut_poses_past_last_aiding": int((vins[:, 0] - aid["t0_s"] > aid["last_aiding_s"] + 1e-9).sum()),
           "euroc_keep_poses_past_last_aiding": int((t_rel > aid["last_aiding_s"] + 1e-9).sum()),
           "euroc_keep_aided_poses": int(aid["n_aided"]), "euroc_cut_poses": len(vins),
           "euroc_ape_vo_mm": 1e3 * _ape_at(vo, gt, t), "euroc_ape_imu_vo_generic_mm": 1e3 * _ape_at(generic, gt, t),
           "euroc_ape_imu_vo_vins_noise_mm": 1e3 * _ape_at(vins, gt, t)}
    out.update(_ablations(log, gt, t))
    return out


def _ablations(log: Path, gt: np.ndarray, t: np.ndarray) -> dict[str, float]:
    """IMU+VO (VINS noise) with this issue's parts switched off, through the library."""
    from dataclasses import replace

    from cobra_twin.estimation.eskf import EskfConfig, ImuNoise
    from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial
    from cobra_twin.ingest import open_trial

    trial = open_trial(log)
    noise = ImuNoise(0.08, 0.004, 4e-5, 2e-6)
    base = EstimateConfig(sensors=("imu", "vo"), eskf=EskfConfig(noise=noise))
    out = {}
    for name, cfg in (("all_on", base), ("no_vo_covariance_matching", replace(base, vo_nis_tighten_below=0.0)),
                      ("no_zero_velocity_start", replace(base, eskf=replace(base.eskf, still_zupt_rate_hz=0.0))),
                      ("no_still_start", replace(base, eskf=replace(base.eskf, static_init_s=0.0))),
                      ("no_smoothing", replace(base, eskf=replace(base.eskf, smooth=False))),
                      ("fixed_vo_pixel_sigma", replace(base, vo=replace(base.vo, pixel_sigma_from_residuals=False)))):
        h = estimate_trial(trial, cfg).aided_head()
        tum = np.column_stack([h.t_s, h.p_xyz_m, h.quat_xyzw])
        out[f"euroc_ape_imu_vo_{name}_mm"] = 1e3 * _ape_at(tum, gt, t)
    trial.images.close()
    return out


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        figures = {**robot_localization(tmp), **_euroc(tmp)}
    for k, v in figures.items():
        print(f"{k:45s} {v:.4g}" if isinstance(v, float) else f"{k:45s} {v}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
