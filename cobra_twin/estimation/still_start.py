"""The still start of an IMU stream: the span the body rests, the gravity and gyro bias it gives,
the attitude it levels, and the zero-velocity updates the filter applies over it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation import so3
from cobra_twin.estimation.measurements import BodyVelocity, Measurement

if TYPE_CHECKING:
    from cobra_twin.estimation.eskf_config import EskfConfig, ImuArrays

F64 = NDArray[np.float64]

__all__ = ["StillStart", "level_attitude", "still_start", "still_updates"]


class StillStart(NamedTuple):
    """The still span at the start of an IMU stream (see :func:`still_start`).

    ``t_end_s``: end of the span averaged; ``f_mean_mps2`` (3,) mean specific force and
    ``gyro_mean_radps`` (3,) mean rate over it (IMU frame); the spreads that decided ``static``.
    """

    static: bool
    t_end_s: float
    n_samples: int
    f_mean_mps2: F64
    gyro_mean_radps: F64
    gyro_std_radps: float
    accel_norm_std_mps2: float

    def info(self) -> dict[str, object]:
        """JSON-ready summary for the filter's ``init`` diagnostics."""
        return {"static": self.static, "still_until_s": self.t_end_s, "n_samples": self.n_samples,
                "gravity_norm_mps2": float(np.linalg.norm(self.f_mean_mps2)),
                "gyro_spread_radps": self.gyro_std_radps, "accel_spread_mps2": self.accel_norm_std_mps2,
                "gyro_bias_radps": (self.gyro_mean_radps if self.static else np.zeros(3)).tolist()}


def still_start(imu: ImuArrays, cfg: EskfConfig, until_s: float | None = None) -> StillStart:
    """The longest still span among the first ``static_init_s``, its half, its quarter, ...

    Still means a small *spread* (per-axis rate std below ``static_gyro_radps``, std of the
    specific-force norm below ``static_accel_std_mps2``) over at least ``min_static_s``;
    ``until_s`` (e.g. the first commanded joint motion) ends every candidate span.
    """
    t = np.asarray(imu.t_s)
    a, w = np.asarray(imu.accel_mps2), np.asarray(imu.gyro_radps)
    longest = cfg.static_init_s if until_s is None else min(cfg.static_init_s, until_s - t[0])
    before = np.ones(len(t), dtype=bool) if until_s is None else t < until_s  # the motion's sample is not still
    span = longest
    while span >= cfg.min_static_s and span > 0:
        sel = (t <= t[0] + span) & before
        g_std = float(w[sel].std(axis=0).max())
        a_std = float(np.linalg.norm(a[sel], axis=1).std())
        if (g_std < cfg.static_gyro_radps and a_std < cfg.static_accel_std_mps2
                and not _tilting(t[sel], a[sel], w[sel].mean(axis=0))):
            return StillStart(True, float(t[sel][-1]), int(sel.sum()), a[sel].mean(axis=0), w[sel].mean(axis=0),
                              g_std, a_std)
        span /= 2.0
    # not still (or no span long enough to tell): gravity from the longest span, no gyro bias
    sel = (t <= t[0] + max(longest, 0.0)) & before
    if sel.sum() < 2:
        sel = np.arange(len(t)) < min(2, len(t))
    return StillStart(False, float(t[sel][-1]), int(sel.sum()), a[sel].mean(axis=0), np.zeros(3),
                      float(w[sel].std(axis=0).max()), float(np.linalg.norm(a[sel], axis=1).std()))


def _tilting(t: F64, a: F64, w_mean: F64) -> bool:
    """True when gravity turns in the IMU frame as the mean rate says it would: a slow, smooth
    rotation (small spread, non-zero mean), not a bias. A bias leaves gravity where it is.

    Rotation about gravity itself turns nothing and cannot be told from a bias here.
    """
    n = max(5, len(t) // 10)
    if len(t) < 3 * n:
        return False
    g0, g1 = a[:n].mean(axis=0), a[-n:].mean(axis=0)
    u = g0 / np.linalg.norm(g0)
    dt = float(t[-n:].mean() - t[:n].mean())
    predicted = float(np.linalg.norm(np.cross(w_mean, u))) * dt  # rad of tilt if the rate were motion
    observed = math.atan2(float(np.linalg.norm(np.cross(g0, g1))), float(g0 @ g1))
    return predicted > math.radians(0.2) and observed > 0.5 * predicted


def still_updates(still: StillStart, t: F64, cfg: EskfConfig) -> list[Measurement]:
    """Zero-velocity updates (kind ``zero_velocity``) over a still start."""
    if not still.static or cfg.still_zupt_rate_hz <= 0:
        return []
    cov = np.eye(3) * cfg.still_zupt_sigma_mps**2
    stamps = np.arange(t[0] + 1.0 / cfg.still_zupt_rate_hz, still.t_end_s + 1e-9, 1.0 / cfg.still_zupt_rate_hz)
    return [BodyVelocity(float(ts), np.zeros(3), cov, kind="zero_velocity") for ts in stamps]


def level_attitude(f_body_mps2: F64, R_body_imu: F64 | None = None) -> F64:
    """IMU attitude (IMU -> world) of a body at rest with gravity along world -z, yaw 0 for the body.

    ``f_body_mps2`` (3,) is the mean specific force in the IMU frame; with ``R_body_imu`` the
    heading is that of the body's x axis (world x along it), else of the IMU's.
    """
    R_bi = np.eye(3) if R_body_imu is None else np.asarray(R_body_imu, dtype=np.float64)
    R_wb = so3.gravity_aligned(R_bi @ f_body_mps2)
    x_w = R_wb[:, 0]
    if math.hypot(x_w[0], x_w[1]) > 0.1:  # a body x nearly vertical has no heading: keep the smallest rotation
        R_wb = so3.exp(np.array([0.0, 0.0, -math.atan2(x_w[1], x_w[0])])) @ R_wb
    result: F64 = R_wb @ R_bi
    return result
