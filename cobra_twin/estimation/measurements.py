"""Measurement models for the error-state EKF, as plug-ins.

Each model is a small immutable value with a stamp ``t_s`` and a ``linearize(x)`` method that
returns the residual ``y = z (-) h(x)``, its Jacobian ``H`` with respect to the error state,
and the noise ``R``. The error state is ``[dp(3), dv(3), dtheta(3), dba(3), dbg(3)]`` with the
attitude error local (body frame: ``R_true = R exp(dtheta)``), optionally followed by a
6-vector ``[dp, dtheta]`` of a cloned earlier pose (stochastic cloning for relative poses).

All quantities are in the FILTER BODY frame (the IMU frame) and the world frame (z up); the
pipeline converts head/camera-frame data with the extrinsics before building measurements.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation import so3

F64 = NDArray[np.float64]
N_ERR = 15  # error states of the core filter
P_, V_, TH_, BA_, BG_ = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)
CP_, CTH_ = slice(15, 18), slice(18, 21)  # clone blocks, when a clone exists


class StateView(Protocol):
    """What a measurement model may read of the nominal state (never write).

    Read-only properties, so that the filter's state satisfies it with plain attributes or
    properties alike.
    """

    @property
    def p(self) -> F64:
        """(3,) position of the body in the world, m."""
        ...

    @property
    def v(self) -> F64:
        """(3,) velocity in the world, m/s."""
        ...

    @property
    def R(self) -> F64:
        """(3, 3) body -> world."""
        ...

    @property
    def ba(self) -> F64:
        """(3,) accelerometer bias, m/s^2."""
        ...

    @property
    def bg(self) -> F64:
        """(3,) gyroscope bias, rad/s."""
        ...

    @property
    def clone_t_s(self) -> float | None:
        """Stamp of the cloned pose, s, if any."""
        ...

    @property
    def clone_p(self) -> F64: ...

    @property
    def clone_R(self) -> F64: ...

    @property
    def n(self) -> int:
        """Error-state dimension (15, or 21 with a clone)."""
        ...


class Linearized(NamedTuple):
    """Residual (m,), Jacobian (m, n) w.r.t. the error state, noise covariance (m, m)."""

    y: F64
    H: F64
    R: F64


class Measurement(Protocol):
    """A measurement plug-in: ``linearize`` returns a reason string when it cannot apply.

    ``t_s`` and ``kind`` are read-only properties so that frozen dataclasses satisfy it.
    """

    @property
    def t_s(self) -> float: ...

    @property
    def kind(self) -> str: ...

    def linearize(self, x: StateView) -> Linearized | str: ...


def _sym(c: F64) -> F64:
    c = np.asarray(c, dtype=np.float64)
    return 0.5 * (c + c.T)


@dataclass(frozen=True)
class AbsolutePose:
    """Pose of the body in the world (e.g. motion capture): position m, orientation.

    ``cov`` (6, 6): [position m^2, attitude rad^2 (body-frame rotation error)].
    """

    t_s: float
    p_world_m: F64
    quat_xyzw: F64
    cov: F64
    kind: str = "abs_pose"

    def linearize(self, x: StateView) -> Linearized:
        Rm = so3.quat_to_matrix(self.quat_xyzw)
        y = np.concatenate([self.p_world_m - x.p, so3.log(x.R.T @ Rm)])
        H = np.zeros((6, x.n))
        H[0:3, P_] = np.eye(3)
        H[3:6, TH_] = np.eye(3)
        return Linearized(y, H, _sym(self.cov))


@dataclass(frozen=True)
class Orientation:
    """Attitude of the body in the world (e.g. an AHRS quaternion); ``cov`` (3, 3) rad^2."""

    t_s: float
    quat_xyzw: F64
    cov: F64
    kind: str = "orientation"

    def linearize(self, x: StateView) -> Linearized:
        Rm = so3.quat_to_matrix(self.quat_xyzw)
        H = np.zeros((3, x.n))
        H[:, TH_] = np.eye(3)
        return Linearized(so3.log(x.R.T @ Rm), H, _sym(self.cov))


@dataclass(frozen=True)
class BodyVelocity:
    """Velocity of a point fixed to the body, in body axes (e.g. wheel odometry); ``cov`` (3, 3) m^2/s^2.

    The point is the body origin, or the point at ``lever_arm_m`` (3,) in the body frame (the
    odometry frame's origin seen from the IMU), whose velocity is ``R^T v + w x r`` with
    ``w = gyro_radps - bg`` (the raw gyro at ``t_s``, needed with a lever arm).
    """

    t_s: float
    v_body_mps: F64
    cov: F64
    lever_arm_m: F64 | None = None
    gyro_radps: F64 | None = None
    kind: str = "body_velocity"

    def linearize(self, x: StateView) -> Linearized:
        v_b = x.R.T @ x.v
        H = np.zeros((3, x.n))
        H[:, V_] = x.R.T
        H[:, TH_] = so3.skew(v_b)  # exp(-dth) R^T v ~ R^T v + [R^T v]x dth
        h = v_b
        if self.lever_arm_m is not None and self.gyro_radps is not None:
            r = np.asarray(self.lever_arm_m, dtype=np.float64)
            h = v_b + np.cross(np.asarray(self.gyro_radps) - x.bg, r)
            H[:, BG_] = so3.skew(r)  # d/dbg of -(bg x r) = r x bg
        return Linearized(self.v_body_mps - h, H, _sym(self.cov))


@dataclass(frozen=True)
class RelativePose:
    """Motion of the body from ``t_from_s`` to ``t_s`` in the earlier body frame (e.g. VO).

    ``dp_m`` (3,) and ``dR`` (3, 3) form ``T_b1_b2``; ``cov`` (6, 6) [m^2, rad^2] is the
    relative pose's own covariance. Needs the filter to hold a clone of the pose at
    ``t_from_s`` (the filter makes one wherever a relative measurement asks for it).
    """

    t_s: float
    t_from_s: float
    dp_m: F64
    dR: F64
    cov: F64
    kind: str = "relative_pose"

    def linearize(self, x: StateView) -> Linearized | str:
        if x.clone_t_s is None or abs(x.clone_t_s - self.t_from_s) > 1e-6:
            return f"no clone at t_from={self.t_from_s:.6f} s (tracking was reset)"
        R1, p1 = x.clone_R, x.clone_p
        dp_pred = R1.T @ (x.p - p1)
        dR_pred = R1.T @ x.R
        y = np.concatenate([self.dp_m - dp_pred, so3.log(dR_pred.T @ self.dR)])
        H = np.zeros((6, x.n))
        H[0:3, P_] = R1.T
        H[0:3, CP_] = -R1.T
        H[0:3, CTH_] = so3.skew(dp_pred)
        H[3:6, TH_] = np.eye(3)
        H[3:6, CTH_] = -dR_pred.T
        return Linearized(y, H, _sym(self.cov))


@dataclass(frozen=True)
class ContactKinematics:
    """Links in static contact do not move in the world: a body-velocity constraint from FK.

    For a link at ``r`` (body frame, from forward kinematics of the joint encoders) moving at
    ``r_dot`` relative to the body, zero world velocity means
    ``R^T v + (w_m - bg) x r + r_dot = 0`` (the leg-odometry constraint of legged
    estimators). The constraints of all stance links are averaged into one 3-vector.

    Parameters
    ----------
    r_body_m : (L, 3) link origins in the filter body frame, m.
    rdot_body_mps : (L, 3) their velocity relative to the body, m/s (finite differences of FK).
    gyro_radps : (3,) raw gyro reading at ``t_s`` (the filter removes its bias estimate).
    stance : (L,) bool or None
        Contact states (from contact inference). None: the heuristic below picks the links
        within ``stance_band_m`` of the lowest one in the gravity direction (flat ground).
    sigma_mps : float or (L,) array
        Noise of one link's constraint (slip, rolling, FK error from backlash), m/s; per link
        when FK error grows along the chain. Constraints are averaged with weights 1/sigma^2.
    """

    t_s: float
    r_body_m: F64
    rdot_body_mps: F64
    gyro_radps: F64
    stance: NDArray[np.bool_] | None = None
    sigma_mps: float | F64 = 0.05
    stance_band_m: float = 0.02
    min_stance: int = 2
    kind: str = "contact_kinematics"

    def stance_links(self, x: StateView) -> NDArray[np.bool_]:
        """The stance set used: given, or the lowest links in the world (heuristic)."""
        if self.stance is not None:
            return np.asarray(self.stance, dtype=bool)
        z = (x.R @ self.r_body_m.T)[2]
        result: NDArray[np.bool_] = z <= z.min() + self.stance_band_m
        return result

    def linearize(self, x: StateView) -> Linearized | str:
        stance = self.stance_links(x)
        n = int(stance.sum())
        if n < self.min_stance:
            return f"only {n} stance links (< {self.min_stance})"
        sig = np.broadcast_to(np.asarray(self.sigma_mps, dtype=np.float64), stance.shape)[stance]
        wts = 1.0 / sig**2
        wn = wts / wts.sum()  # information-weighted mean of the per-link constraints
        w = self.gyro_radps - x.bg
        r = self.r_body_m[stance]
        z = -(wn @ (np.cross(w, r) + self.rdot_body_mps[stance]))
        r_mean = wn @ r
        v_b = x.R.T @ x.v
        H = np.zeros((3, x.n))
        H[:, V_] = x.R.T
        H[:, TH_] = so3.skew(v_b)
        # h = R^T v + (w_m - bg) x r + r_dot = 0;  d h / d dbg = -(dbg x r) / dbg = [r]x
        H[:, BG_] = so3.skew(r_mean)
        return Linearized(z - v_b, H, np.eye(3) / wts.sum())
