"""Measurement Jacobians against central differences of the residual on the manifold."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.estimation import so3
from cobra_twin.estimation.measurements import (
    AbsolutePose, BodyVelocity, ContactKinematics, Orientation, RelativePose,
)


class _X:
    def __init__(self, rng, clone=True):
        self.p, self.v = rng.normal(size=3), rng.normal(size=3)
        self.R = so3.exp(rng.normal(size=3))
        self.ba, self.bg = rng.normal(0, 0.1, 3), rng.normal(0, 0.05, 3)
        self.clone_t_s = 1.0 if clone else None
        self.clone_p, self.clone_R = rng.normal(size=3), so3.exp(rng.normal(size=3))
        self.n = 21 if clone else 15

    def perturbed(self, dx):
        y = _X.__new__(_X)
        y.p, y.v = self.p + dx[0:3], self.v + dx[3:6]
        y.R = self.R @ so3.exp(dx[6:9])
        y.ba, y.bg = self.ba + dx[9:12], self.bg + dx[12:15]
        y.clone_t_s, y.n = self.clone_t_s, self.n
        y.clone_p = self.clone_p + (dx[15:18] if self.n > 15 else 0)
        y.clone_R = self.clone_R @ so3.exp(dx[18:21]) if self.n > 15 else self.clone_R
        return y


def _numeric_H(m, x, eps=1e-6):
    H = np.zeros((len(m.linearize(x).y), x.n))
    for j in range(x.n):
        d = np.zeros(x.n)
        d[j] = eps
        # y = z - h(x)  =>  H = -dy/ddx
        H[:, j] = -(m.linearize(x.perturbed(d)).y - m.linearize(x.perturbed(-d)).y) / (2 * eps)
    return H


def _models(rng, x):
    """Measurements near the prediction (residuals ~1e-3: the regime the first-order H is for)."""
    small = lambda: rng.normal(0, 1e-3, 3)  # noqa: E731
    q = so3.matrix_to_quat(x.R @ so3.exp(small()))
    dR = x.clone_R.T @ x.R @ so3.exp(small())
    r = rng.normal(size=(5, 3))
    return [
        AbsolutePose(2.0, x.p + small(), q, np.eye(6)),
        Orientation(2.0, q, np.eye(3)),
        BodyVelocity(2.0, rng.normal(size=3), np.eye(3)),
        BodyVelocity(2.0, rng.normal(size=3), np.eye(3), lever_arm_m=rng.normal(size=3),
                     gyro_radps=rng.normal(size=3)),
        RelativePose(2.0, 1.0, x.clone_R.T @ (x.p - x.clone_p) + small(), dR, np.eye(6)),
        ContactKinematics(2.0, r, rng.normal(size=(5, 3)), rng.normal(size=3),
                          stance=np.array([1, 1, 0, 1, 0], bool)),
    ]


@pytest.mark.parametrize("k", range(6))
def test_jacobian_matches_finite_differences(k) -> None:
    rng = np.random.default_rng(k)
    x = _X(rng)
    m = _models(rng, x)[k]
    lin = m.linearize(x)
    assert np.allclose(lin.H, _numeric_H(m, x), atol=2e-3), m.kind
    # and it is not trivially zero
    assert np.abs(lin.H).max() > 0.5


def test_relative_pose_without_clone_is_reported() -> None:
    rng = np.random.default_rng(0)
    m = RelativePose(2.0, 1.5, np.zeros(3), np.eye(3), np.eye(6))
    assert "no clone" in m.linearize(_X(rng))
    assert "no clone" in m.linearize(_X(rng, clone=False))


def test_contact_stance_heuristic_picks_lowest_links() -> None:
    class X:
        R = np.eye(3)
        v = np.zeros(3)
        bg = np.zeros(3)
        n = 15

    r = np.array([[0, 0, 0.0], [0.15, 0, -0.01], [0.3, 0, 0.05], [0.45, 0, -0.005]])
    m = ContactKinematics(0.0, r, np.zeros((4, 3)), np.array([0, 0, 0.2]))
    assert m.stance_links(X()).tolist() == [True, True, False, True]
    # pure yaw rotation about the head with stance links on the x axis: v = -w x r_mean
    lin = m.linearize(X())
    r_mean = r[[0, 1, 3]].mean(axis=0)
    assert np.allclose(lin.y, -np.cross([0, 0, 0.2], r_mean))


def test_odometry_lever_arm_closed_form() -> None:
    """A body spinning in place at 1 rad/s about z: an odometry frame 1 m ahead of the IMU moves at
    1 m/s sideways, and that is what the model predicts for a body whose own origin stands still."""
    rng = np.random.default_rng(0)
    x = _X(rng)
    x.R, x.v, x.bg = np.eye(3), np.zeros(3), np.zeros(3)
    m = BodyVelocity(2.0, np.array([0.0, 1.0, 0.0]), np.eye(3) * 1e-4, lever_arm_m=np.array([1.0, 0.0, 0.0]),
                     gyro_radps=np.array([0.0, 0.0, 1.0]))
    lin = m.linearize(x)
    np.testing.assert_allclose(lin.y, 0.0, atol=1e-12)
    # without the lever arm the same reading would say the body itself moves
    np.testing.assert_allclose(BodyVelocity(2.0, m.v_body_mps, m.cov).linearize(x).y, [0.0, 1.0, 0.0])
