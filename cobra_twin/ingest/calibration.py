"""Stereo calibration from ``camera_info`` and ``/tf_static``.

Intrinsics ``K`` from each CameraInfo, the baseline from the right camera's projection
matrix (``P[3] = -fx * baseline``, field-log contract), and the extrinsics from the
static transform tree: ``T_head_cam`` maps points in the left optical frame to
``head_link``; ``T_head_imu`` likewise for the IMU frame.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import cast

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.spatial.transform import Rotation

HEAD_FRAME = "head_link"
CAM_FRAME = "camera_infra1_optical_frame"
IMU_FRAME = "camera_imu_optical_frame"

Mat = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Calibration:
    """Stereo rig calibration. K (3, 3) pixels; T (4, 4) homogeneous, metres.

    ``T_head_cam`` / ``T_head_imu`` are None when ``/tf_static`` does not link the frames.
    """

    width: int
    height: int
    K_left: Mat
    K_right: Mat
    baseline_m: float
    T_head_cam: Mat | None
    T_head_imu: Mat | None
    cam_frame: str = CAM_FRAME
    imu_frame: str = IMU_FRAME


def transform_matrix(x: float, y: float, z: float, qx: float, qy: float, qz: float,
                     qw: float) -> Mat:
    """4x4 from a translation (m) and a unit quaternion (x, y, z, w order, as ROS)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()  # scipy: scalar-last too
    T[:3, 3] = (x, y, z)
    return T


def lookup(tf: pd.DataFrame, target: str, source: str) -> Mat | None:
    """``T_target_source`` composed along the static tree (edges usable both ways)."""
    if target == source:
        return np.eye(4)
    edges: dict[str, list[tuple[str, Mat]]] = {}
    poses = tf[["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    for parent, child, (x, y, z, qx, qy, qz, qw) in zip(tf["parent"], tf["child"], poses, strict=True):
        T = transform_matrix(x, y, z, qx, qy, qz, qw)  # T_parent_child
        edges.setdefault(str(parent), []).append((str(child), T))
        # the inverse of a float64 matrix is float64; numpy's stubs only promise floating[Any]
        edges.setdefault(str(child), []).append((str(parent), cast(Mat, np.linalg.inv(T))))
    seen = {target: np.eye(4)}
    todo = deque([target])
    while todo:
        a = todo.popleft()
        for b, T_ab in edges.get(a, []):
            if b not in seen:
                seen[b] = seen[a] @ T_ab
                todo.append(b)
    return seen.get(source)


def _k(info: pd.DataFrame) -> Mat:
    r = info.iloc[-1]
    return np.array([float(r[f"k_{i}"]) for i in range(9)]).reshape(3, 3)


def calibration_from(
    left_info: pd.DataFrame | None,
    right_info: pd.DataFrame | None,
    tf_static: pd.DataFrame | None,
    imu_frame: str | None = None,
) -> Calibration | None:
    """Calibration, or None without a left camera_info."""
    if left_info is None or not len(left_info):
        return None
    K_l = _k(left_info)
    K_r = _k(right_info) if right_info is not None and len(right_info) else K_l
    baseline = 0.0
    if right_info is not None and len(right_info) and "p_3" in right_info:
        fx = float(right_info.iloc[-1]["p_0"]) or K_r[0, 0]
        baseline = -float(right_info.iloc[-1]["p_3"]) / fx if fx else 0.0
    cam = str(left_info.iloc[-1].get("frame_id", "") or CAM_FRAME)
    imu = imu_frame or IMU_FRAME
    T_hc = T_hi = None
    if tf_static is not None and len(tf_static):
        T_hc = lookup(tf_static, HEAD_FRAME, cam)
        T_hi = lookup(tf_static, HEAD_FRAME, imu)
        if baseline == 0.0 and right_info is not None and len(right_info):
            right_frame = str(right_info.iloc[-1].get("frame_id", ""))
            T_lr = lookup(tf_static, cam, right_frame) if right_frame else None
            if T_lr is not None:
                baseline = float(np.linalg.norm(T_lr[:3, 3]))
    r = left_info.iloc[-1]
    return Calibration(int(r["width"]), int(r["height"]), K_l, K_r, baseline, T_hc, T_hi, cam, imu)
