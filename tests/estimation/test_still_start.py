"""Still-start detection on the spread of the IMU: a real gyro bias is estimated, slow motion is not
taken for one (issue 11)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from cobra_twin.estimation import so3
from cobra_twin.estimation.eskf import EskfConfig, ImuArrays, level_attitude, run_eskf, still_start

G = 9.80665


def _euroc(shared_data):
    root = shared_data / "euroc_imu_gt" / "mav0"
    imu = pd.read_csv(root / "imu0" / "data.csv").to_numpy(np.float64)
    gt = pd.read_csv(root / "gt0" / "data.csv").to_numpy(np.float64)
    t = (imu[:, 0] - imu[0, 0]) * 1e-9
    return ImuArrays(t, imu[:, 4:7], imu[:, 1:4]), gt


def test_euroc_still_start_gives_the_gyro_bias_of_the_ground_truth(shared_data) -> None:
    """EuRoC V1_02 stands still for its first seconds with a 0.08 rad/s gyro bias: a mean far
    above any 'still' threshold on the mean, a spread of 2 mrad/s. The bias found there is the one
    EuRoC's own ground truth estimates (gt0 columns b_w_RS_S)."""
    imu, gt = _euroc(shared_data)
    s = still_start(imu, EskfConfig())
    assert s.static
    assert np.linalg.norm(s.gyro_mean_radps) > 0.07  # the old test on the mean called this motion
    np.testing.assert_allclose(s.gyro_mean_radps, gt[0, 11:14], atol=2e-3)
    res = run_eskf(ImuArrays(imu.t_s[:800], imu.accel_mps2[:800], imu.gyro_radps[:800]))
    np.testing.assert_allclose(res.bg_radps[0], gt[0, 11:14], atol=2e-3)
    # standing still for 4 s: the attitude holds (gravity stays along the start's), no spin from the bias
    R = [so3.quat_to_matrix(q) for q in res.quat_xyzw]
    assert np.degrees(np.linalg.norm(so3.log(R[0].T @ R[-1]))) < 0.5


def test_slow_smooth_rotation_is_not_a_still_start() -> None:
    """0.1 rad/s about a horizontal axis, noise-free: spread zero, mean non-zero, as a bias; but
    gravity turns in the IMU frame as that rate says, so it is motion."""
    t = np.arange(0.0, 2.0, 0.005)
    w = np.array([0.1, 0.0, 0.0])
    f = np.array([so3.exp(-w * ti) @ [0.0, 0.0, G] for ti in t])  # f = R(t)^T g, R = exp(w t)
    s = still_start(ImuArrays(t, f, np.tile(w, (len(t), 1))), EskfConfig())
    assert not s.static
    # the same rate with gravity fixed in the IMU frame is a bias
    still = still_start(ImuArrays(t, np.tile([0.0, 0.0, G], (len(t), 1)), np.tile(w, (len(t), 1))), EskfConfig())
    assert still.static and np.allclose(still.gyro_mean_radps, w)


def test_commanded_motion_ends_the_still_start() -> None:
    t = np.arange(0.0, 2.0, 0.005)
    imu = ImuArrays(t, np.tile([0.0, 0.0, G], (len(t), 1)), np.tile([0.01, 0.0, 0.0], (len(t), 1)))
    assert still_start(imu, EskfConfig()).t_end_s > 0.9
    assert still_start(imu, EskfConfig(), until_s=0.4).t_end_s < 0.4
    assert not still_start(imu, EskfConfig(), until_s=0.1).static  # too short to tell


def test_level_attitude_heads_the_body_along_world_x() -> None:
    """Mounted upside down and yawed, the IMU's attitude puts the *body* level with yaw 0."""
    R_bi = so3.exp(np.array([np.pi, 0.0, 0.0])) @ so3.exp(np.array([0.0, 0.0, np.pi / 2]))
    f_imu = R_bi.T @ [0.0, 0.0, G]
    R_wb = level_attitude(f_imu, R_bi) @ R_bi.T
    np.testing.assert_allclose(R_wb, np.eye(3), atol=1e-12)
