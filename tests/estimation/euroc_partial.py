"""A EuRoC ASL folder whose cameras cover a fraction of the IMU span, from the real EuRoC data.

``../shared/data/euroc_imu_gt`` is a V1_02 excerpt: 40 s of the MAV's 200 Hz IMU and its
ground truth, with no images; the drone stands still for its first ~4 s (its gyro reads a
real bias of 0.08 rad/s meanwhile). :func:`write_partial_euroc` adds a stereo camera that
runs only over ``[cam_from_s, cam_to_s]`` (s since the first IMU sample): rectified 20 Hz
pinhole pairs with the intrinsics and the cam0 mount of EuRoC's own ``sensor.yaml``, rendered
as closed-form homographies of a textured plane 3 m in front of the first camera pose (the
texture is EuRoC's real ``left_img_0.png``), the camera moving as the ground truth says.
The IMU and the ground truth are the real ones, copied as they are.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .simulate import plane_stereo_pair

BASELINE_M = 0.110  # EuRoC cam0-cam1


def _sensor_yaml(T_BS: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> str:
    data = ", ".join(f"{v:.12g}" for v in T_BS.reshape(-1))
    return ("%YAML:1.0\ncamera_id: camera\nT_BS:\n  cols: 4\n  rows: 4\n"
            f"  data: [{data}]\nrate_hz: 20\nresolution: [{size[0]}, {size[1]}]\ncamera_model: pinhole\n"
            f"intrinsics: [{K[0, 0]}, {K[1, 1]}, {K[0, 2]}, {K[1, 2]}]\n"
            "distortion_model: radial-tangential\ndistortion_coefficients: [0.0, 0.0, 0.0, 0.0]\n")


def write_partial_euroc(shared_data: Path, dst: Path, cam_from_s: float = 1.1, cam_to_s: float = 5.8,
                        rate_hz: float = 20.0) -> tuple[Path, np.ndarray]:
    """The folder at ``dst`` (``mav0/{imu0,gt0,cam0,cam1}``) and the camera stamps (ns)."""
    from cobra_twin.ingest.readers.euroc import T_BS, read_sensor_yaml

    src = shared_data / "euroc_imu_gt" / "mav0"
    mav = dst / "mav0"
    for sub in ("imu0", "gt0"):
        shutil.copytree(src / sub, mav / sub)
    if not (mav / "imu0" / "sensor.yaml").exists():
        (mav / "imu0" / "sensor.yaml").write_text("T_BS:\n  data: [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]\n")
    left = read_sensor_yaml(shared_data / "euroc_stereo_pair" / "sensorLeft.yaml")
    fu, fv, cu, cv = left["intrinsics"]
    K = np.array([[fu, 0.0, cu], [0.0, fv, cv], [0.0, 0.0, 1.0]])
    size = tuple(int(v) for v in left["resolution"])
    T_bc0 = T_BS(left)
    T_c0c1 = np.eye(4)
    T_c0c1[0, 3] = BASELINE_M  # rectified: cam1 along cam0's x
    texture = cv2.imread(str(shared_data / "euroc_stereo_pair" / "left_img_0.png"), cv2.IMREAD_GRAYSCALE)
    imu = np.loadtxt(src / "imu0" / "data.csv", delimiter=",", skiprows=1)
    gt = np.loadtxt(src / "gt0" / "data.csv", delimiter=",", skiprows=1)
    t_imu0 = int(imu[0, 0])
    t_gt = (gt[:, 0] - t_imu0) * 1e-9
    stamps = t_imu0 + np.round(np.arange(cam_from_s, cam_to_s, 1.0 / rate_hz) * 1e9).astype(np.int64)
    t_cam = (stamps - t_imu0) * 1e-9
    R_wb = Slerp(t_gt, Rotation.from_quat(gt[:, [5, 6, 7, 4]]))(t_cam).as_matrix()  # EuRoC: w first
    p_wb = np.column_stack([np.interp(t_cam, t_gt, gt[:, k]) for k in (1, 2, 3)])
    T_wc = np.repeat(np.eye(4)[None], len(t_cam), axis=0)
    T_wc[:, :3, :3], T_wc[:, :3, 3] = R_wb, p_wb
    T_wc = T_wc @ T_bc0
    for cam, T_extra in (("cam0", np.eye(4)), ("cam1", T_c0c1)):
        (mav / cam / "data").mkdir(parents=True)
        (mav / cam / "sensor.yaml").write_text(_sensor_yaml(T_bc0 @ T_extra, K, size))
        (mav / cam / "data.csv").write_text("#timestamp [ns],filename\n" +
                                            "".join(f"{s},{s}.png\n" for s in stamps))
    for s, T in zip(stamps, T_wc, strict=True):
        T_c_c0 = np.linalg.inv(T) @ T_wc[0]
        l_img, r_img = plane_stereo_pair(texture, K, BASELINE_M, T_c_c0, n0=(0.0, 0.0, 1.0), d0_m=3.0)
        cv2.imwrite(str(mav / "cam0" / "data" / f"{s}.png"), l_img)
        cv2.imwrite(str(mav / "cam1" / "data" / f"{s}.png"), r_img)
    return dst, stamps
