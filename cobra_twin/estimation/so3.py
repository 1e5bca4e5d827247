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


def row_norms(v: F64) -> F64:
    """(N, k) -> (N,) Euclidean norm of each row, bit for bit ``np.linalg.norm`` of the row
    (``sqrt`` of the row's BLAS dot with itself, one call per row: a sum of squares over whole
    columns rounds differently in the last bit)."""
    a = np.ascontiguousarray(v, dtype=np.float64)
    out: F64 = np.sqrt(np.fromiter((np.dot(r, r) for r in a), np.float64, a.shape[0]))
    return out


def quat_to_matrix_many(q_xyzw: F64) -> F64:
    """(N, 4) quaternions ``xyzw`` -> (N, 3, 3): :func:`quat_to_matrix` of each row, same bits."""
    q = np.asarray(q_xyzw, dtype=np.float64) / row_norms(q_xyzw)[:, None]
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((len(q), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat_many(R: F64) -> F64:
    """(N, 3, 3) rotation matrices -> (N, 4) ``xyzw``, ``w >= 0``: :func:`matrix_to_quat` of each,
    same bits (each matrix takes the branch the scalar one takes; the four formulas are
    evaluated on the matrices of their branch only)."""
    R = np.asarray(R, dtype=np.float64)
    r00, r11, r22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    tr = r00 + r11 + r22
    b0 = tr > 0
    b1 = ~b0 & (r00 > r11) & (r00 > r22)
    b2 = ~b0 & ~b1 & (r11 > r22)
    b3 = ~(b0 | b1 | b2)
    q = np.empty((len(R), 4))
    # per branch: the diagonal entries of s (None: the trace), and which of the terms below make
    # x, y, z, w (tr > 0; R00 largest; R11 largest; R22 largest), as in matrix_to_quat
    for mask, diag, which in ((b0, None, (0, 4, 5, 6)), (b1, (0, 1, 2), (6, 1, 2, 0)),
                              (b2, (1, 0, 2), (1, 6, 3, 4)), (b3, (2, 0, 1), (2, 3, 6, 5))):
        m = R[mask]
        if diag is None:
            s = 2.0 * np.sqrt(tr[mask] + 1.0)
        else:
            i, j, k = diag
            s = 2.0 * np.sqrt(1.0 + m[:, i, i] - m[:, j, j] - m[:, k, k])
        terms = ((m[:, 2, 1] - m[:, 1, 2]) / s, (m[:, 0, 1] + m[:, 1, 0]) / s, (m[:, 0, 2] + m[:, 2, 0]) / s,
                 (m[:, 1, 2] + m[:, 2, 1]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s, (m[:, 1, 0] - m[:, 0, 1]) / s,
                 0.25 * s)
        q[mask] = np.stack([terms[t] for t in which], axis=1)
    q = q / row_norms(q)[:, None]
    out: F64 = np.where(q[:, 3:4] < 0, -q, q)
    return out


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
