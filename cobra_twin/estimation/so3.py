"""Small SO(3) helpers for the filter's inner loop (scalar, allocation-light; scipy is too slow
per sample). Rotation vectors in rad; matrices rotate body -> world; quaternions ``xyzw``."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def skew(v: F64) -> F64:
    """(3,) -> (3, 3) cross-product matrix, ``skew(a) @ b == cross(a, b)``."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp(phi: F64) -> F64:
    """Rotation vector (3,) rad -> rotation matrix (3, 3) (Rodrigues, written out: hot path)."""
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    th2 = x * x + y * y + z * z
    if th2 < 1e-8:  # Taylor: error O(th^4) < 1e-16
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    xy, xz, yz = b * x * y, b * x * z, b * y * z
    return np.array([
        [1.0 - b * (y * y + z * z), xy - a * z, xz + a * y],
        [xy + a * z, 1.0 - b * (x * x + z * z), yz - a * x],
        [xz - a * y, yz + a * x, 1.0 - b * (x * x + y * y)],
    ])


def skew_many(v: F64) -> F64:
    """(N, 3) -> (N, 3, 3) cross-product matrices (:func:`skew` of each row)."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def exp_many(phi: F64) -> F64:
    """(N, 3) rotation vectors -> (N, 3, 3) matrices: :func:`exp` of each row, same formulas."""
    x, y, z = phi[:, 0], phi[:, 1], phi[:, 2]
    th2 = x * x + y * y + z * z
    small = th2 < 1e-8
    th = np.sqrt(np.where(small, 1.0, th2))
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
    xy, xz, yz = b * x * y, b * x * z, b * y * z
    out = np.empty((len(phi), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = 1.0 - b * (y * y + z * z), xy - a * z, xz + a * y
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = xy + a * z, 1.0 - b * (x * x + z * z), yz - a * x
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = xz - a * y, yz + a * x, 1.0 - b * (x * x + y * y)
    return out


def log(R: F64) -> F64:
    """Rotation matrix (3, 3) -> rotation vector (3,) rad, robust near 0 and pi."""
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    th = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-6:
        return 0.5 * w
    if math.pi - th < 1e-4:
        # near pi: axis from the largest diagonal element of (R + I) / 2
        B = 0.5 * (R + np.eye(3))
        k = int(np.argmax(np.diag(B)))
        axis = B[:, k] / math.sqrt(max(B[k, k], 1e-12))
        axis = axis / np.linalg.norm(axis)
        if w @ axis < 0:
            axis = -axis
        return th * axis
    return (th / (2.0 * math.sin(th))) * w


def quat_to_matrix(q_xyzw: F64) -> F64:
    """Unit quaternion ``xyzw`` (4,) -> rotation matrix (3, 3)."""
    x, y, z, w = q_xyzw / np.linalg.norm(q_xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R: F64) -> F64:
    """Rotation matrix (3, 3) -> unit quaternion ``xyzw`` (4,), ``w >= 0``."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s])
    q = q / np.linalg.norm(q)
    result: NDArray[np.float64] = -q if q[3] < 0 else q
    return result


def gravity_aligned(f_body_mps2: F64, yaw_rad: float = 0.0) -> F64:
    """Body -> world rotation (3, 3) whose z axis agrees with a static specific force.

    A static accelerometer reads ``f = R^T [0, 0, g]``; roll and pitch follow, yaw is free
    (``yaw_rad``, about world z).
    """
    f = np.asarray(f_body_mps2, dtype=np.float64)
    z_b = f / np.linalg.norm(f)  # world z expressed in body
    # smallest rotation taking body z_b to world z, then yaw about world z
    a = np.cross(z_b, [0.0, 0.0, 1.0])
    s = np.linalg.norm(a)
    c = float(z_b[2])
    if s < 1e-12:
        R0 = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        R0 = exp(a / s * math.atan2(s, c))
    return exp(np.array([0.0, 0.0, yaw_rad])) @ R0
