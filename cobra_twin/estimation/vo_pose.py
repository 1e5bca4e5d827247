"""Pose algebra of a VO step: the inverse of a PnP pose and the covariance of the relative pose
from the PnP Hessian.

A PnP pose is ``T_cur_prev`` as OpenCV's ``(rvec, tvec)``: ``x_cur = R(rvec) x_prev + tvec``.
The VO step reports its inverse ``T_prev_cur`` (4, 4) and a covariance (6, 6) over the local
``[dp, dtheta]`` of it: ``dp`` the change of its translation (m, previous-camera axes),
``dtheta`` a right perturbation of its rotation (rad).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def inv_pose(rvec: F64, tvec: F64) -> F64:
    """``T_prev_cur`` (4, 4) of the PnP pose ``(rvec, tvec)`` (each (3,) or (3, 1))."""
    R, _ = cv2.Rodrigues(rvec)
    T = np.eye(4)
    T[:3, :3] = R.T
    T[:3, 3] = -R.T @ np.ravel(tvec)
    return T


def reprojection_px(X: F64, uv: F64, rvec: F64, tvec: F64, K: F64) -> F64:
    """Reprojection error (N,) in px of the points ``X`` (N, 3) (previous camera frame, m)
    against their pixels ``uv`` (N, 2) under the PnP pose ``(rvec, tvec)``, distortion-free.

    The pinhole written out in numpy: ``cv2.projectPoints`` without distortion gives the same
    errors within 1e-12 px (its zero-distortion terms round differently) at a third of the
    cost for a few hundred points.
    """
    R, _ = cv2.Rodrigues(np.ravel(rvec).astype(np.float64))
    Y = X @ R.T + np.ravel(tvec)
    iz = 1.0 / Y[:, 2]
    du = K[0, 0] * (Y[:, 0] * iz) + K[0, 2] - uv[:, 0]
    dv = K[1, 1] * (Y[:, 1] * iz) + K[1, 2] - uv[:, 1]
    err: F64 = np.sqrt(du * du + dv * dv)
    return err


def pose_cov(X: F64, rvec: F64, tvec: F64, K: F64, sigma_px: float, inflation: float) -> F64:
    """Covariance (6, 6) of ``T_prev_cur`` over ``[dp, dtheta]``: the inverse of the PnP
    reprojection Hessian of the points ``X`` (N, 3) (previous camera frame, m) at ``(rvec, tvec)``
    for a pixel noise of ``sigma_px`` per coordinate, times ``inflation``.

    Perturbing ``T_prev_cur = (R^T, p)`` to ``(R^T exp(dtheta), p + dp)`` moves a point's
    current-camera position ``y = R X + tvec`` by ``-R dp + [y]x dtheta``; the pinhole's
    derivative ``d(u, v)/dy`` (K's fx, fy) chains onto it: the Jacobian (2N, 6) in closed form,
    the same as differencing ``cv2.projectPoints`` through the pose inverse.
    """
    R, _ = cv2.Rodrigues(np.ravel(rvec).astype(np.float64))
    Y = X @ R.T + np.ravel(tvec)
    x, y, z = Y[:, 0], Y[:, 1], Y[:, 2]
    iz = 1.0 / z
    a, b = K[0, 0] * iz, K[1, 1] * iz  # du/dx, dv/dy
    c, e = -a * x * iz, -b * y * iz  # du/dz, dv/dz
    n = len(Y)
    J = np.empty((2 * n, 6))  # rows: u of every point, then v; columns: dp, dtheta
    J[:n, :3] = -(a[:, None] * R[0] + c[:, None] * R[2])  # (du/dy) @ -R
    J[n:, :3] = -(b[:, None] * R[1] + e[:, None] * R[2])
    J[:n, 3], J[:n, 4], J[:n, 5] = -c * y, c * x - a * z, a * y  # (du/dy) @ [y]x = (du/dy) x y
    J[n:, 3], J[n:, 4], J[n:, 5] = b * z - e * y, e * x, -b * x
    info = J.T @ J / sigma_px**2
    try:
        cov = np.linalg.inv(info + 1e-9 * np.eye(6)) * inflation
    except np.linalg.LinAlgError:
        return np.eye(6)
    out: F64 = 0.5 * (cov + cov.T)
    return out
