"""Forward kinematics of COBRA's chain: link frames from joint angles and the head pose (numpy).

Frames as in ``urdf``: ``link_00`` frame at the head centre, ``link_i`` frame at
``joint_i`` (its front face), centre at (-L/2, 0, 0) in its own frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobra_twin.errors import ModelError
from cobra_twin.model.spec import CobraSpec


def _rot(axis: str, angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 4, 4) homogeneous rotations about +y (pitch) or +z (yaw)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (4, 4))
    out[..., 3, 3] = 1.0
    if axis == "pitch":  # about +y
        out[..., 0, 0] = c
        out[..., 0, 2] = s
        out[..., 1, 1] = 1.0
        out[..., 2, 0] = -s
        out[..., 2, 2] = c
    else:  # yaw, about +z
        out[..., 0, 0] = c
        out[..., 0, 1] = -s
        out[..., 1, 0] = s
        out[..., 1, 1] = c
        out[..., 2, 2] = 1.0
    return out


def joint_offset_m(spec: CobraSpec, k: int) -> float:
    """x offset (m) of ``joint_(k+1)`` in its parent link's frame (k = 0-based joint index)."""
    return -spec.module_length_m / 2.0 if k == 0 else -spec.module_length_m


def link_poses(spec: CobraSpec, q_rad: ArrayLike,
               T_world_head: ArrayLike | None = None) -> NDArray[np.float64]:
    """World poses of all link frames.

    Parameters
    ----------
    spec : the robot.
    q_rad : (..., n_joints) joint angles, rad (joint_01 first).
    T_world_head : (4, 4) or (..., 4, 4) pose of ``link_00`` (head centre) in the world;
        identity when None.

    Returns
    -------
    (..., n_modules, 4, 4) homogeneous transforms T_world_link_i.

    Raises
    ------
    ModelError if the last axis of ``q_rad`` is not n_joints.
    """
    q = np.asarray(q_rad, dtype=np.float64)
    if q.shape[-1:] != (spec.n_joints,):
        raise ModelError(f"q_rad has shape {q.shape}; the last axis must be {spec.n_joints} joints")
    lead = q.shape[:-1]
    T0 = np.eye(4) if T_world_head is None else np.asarray(T_world_head, dtype=np.float64)
    if T0.shape[-2:] != (4, 4):
        raise ModelError(f"T_world_head has shape {T0.shape}; expected (..., 4, 4)")
    out = np.empty(lead + (spec.n_modules, 4, 4))
    out[..., 0, :, :] = np.broadcast_to(T0, lead + (4, 4))
    for k in range(spec.n_joints):
        trans = np.eye(4)
        trans[0, 3] = joint_offset_m(spec, k)
        step = trans @ _rot(spec.joint_axes[k], q[..., k])
        out[..., k + 1, :, :] = out[..., k, :, :] @ step
    return out


def centre_offset_m(spec: CobraSpec, index: int) -> float:
    """x offset (m) of link ``index``'s centre in its own frame (0 for the head)."""
    return 0.0 if index == 0 else -spec.module_length_m / 2.0


def link_centres(spec: CobraSpec, T_world_link: ArrayLike) -> NDArray[np.float64]:
    """(..., n_modules, 3) world positions of the link centres (= centres of mass)."""
    T = np.asarray(T_world_link, dtype=np.float64)
    off = np.array([centre_offset_m(spec, i) for i in range(spec.n_modules)])
    result: NDArray[np.float64] = T[..., :3, 3] + T[..., :3, 0] * off[:, None]
    return result


def face_points(spec: CobraSpec, T_world_link: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World positions of the head's front-face centre and the tail's rear-face centre (3,)."""
    T = np.asarray(T_world_link, dtype=np.float64)
    L = spec.module_length_m
    head = T[..., 0, :3, 3] + T[..., 0, :3, 0] * (L / 2.0)
    tail = T[..., -1, :3, 3] - T[..., -1, :3, 0] * L
    return head, tail


def quat_xyzw_from_matrix(R: ArrayLike) -> NDArray[np.float64]:
    """(..., 4) unit quaternions (x, y, z, w) from (..., 3, 3) rotation matrices."""
    m = np.asarray(R, dtype=np.float64)
    t = np.trace(m, axis1=-2, axis2=-1)
    q = np.empty(m.shape[:-2] + (4,))
    # Shepperd's method: pick the largest of w, x, y, z to divide by
    cands = np.stack([t, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    idx = np.argmax(cands, axis=-1)
    for case in range(4):
        sel = idx == case
        if not np.any(sel):
            continue
        a = m[sel]
        if case == 0:
            s = np.sqrt(1.0 + a[:, 0, 0] + a[:, 1, 1] + a[:, 2, 2]) * 2.0
            q[sel] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s,
                               (a[:, 1, 0] - a[:, 0, 1]) / s, 0.25 * s], axis=-1)
        elif case == 1:
            s = np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2]) * 2.0
            q[sel] = np.stack([0.25 * s, (a[:, 0, 1] + a[:, 1, 0]) / s,
                               (a[:, 0, 2] + a[:, 2, 0]) / s, (a[:, 2, 1] - a[:, 1, 2]) / s], axis=-1)
        elif case == 2:
            s = np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2]) * 2.0
            q[sel] = np.stack([(a[:, 0, 1] + a[:, 1, 0]) / s, 0.25 * s,
                               (a[:, 1, 2] + a[:, 2, 1]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s], axis=-1)
        else:
            s = np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1]) * 2.0
            q[sel] = np.stack([(a[:, 0, 2] + a[:, 2, 0]) / s, (a[:, 1, 2] + a[:, 2, 1]) / s,
                               0.25 * s, (a[:, 1, 0] - a[:, 0, 1]) / s], axis=-1)
    return q


def matrix_from_quat_xyzw(quat_xyzw: ArrayLike) -> NDArray[np.float64]:
    """(..., 3, 3) rotation matrices from (..., 4) quaternions (x, y, z, w)."""
    qq = np.asarray(quat_xyzw, dtype=np.float64)
    qq = qq / np.linalg.norm(qq, axis=-1, keepdims=True)
    x, y, z, w = qq[..., 0], qq[..., 1], qq[..., 2], qq[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def pose_matrix(position_m: ArrayLike, quat_xyzw: ArrayLike) -> NDArray[np.float64]:
    """(..., 4, 4) transform from (..., 3) positions and (..., 4) xyzw quaternions."""
    p = np.asarray(position_m, dtype=np.float64)
    R = matrix_from_quat_xyzw(quat_xyzw)
    T = np.zeros(p.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T
