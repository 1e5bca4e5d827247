"""The error-state filter's inputs and settings: the IMU stream, its noise, the filter's
configuration (re-exported by :mod:`cobra_twin.estimation.eskf`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2

F64 = NDArray[np.float64]

__all__ = ["EskfConfig", "ImuArrays", "ImuNoise"]


class ImuArrays(NamedTuple):
    """IMU samples in the filter body frame: t_s (N,), accel_mps2 (N,3) specific force, gyro_radps (N,3)."""

    t_s: F64
    accel_mps2: F64
    gyro_radps: F64


@dataclass(frozen=True)
class ImuNoise:
    """Continuous-time IMU noise densities (per sqrt(Hz)) and bias random walks."""

    accel_noise: float = 0.05  # m/s^2/sqrt(Hz)
    gyro_noise: float = 5e-3  # rad/s/sqrt(Hz)
    accel_bias_walk: float = 1e-3  # m/s^3/sqrt(Hz)
    gyro_bias_walk: float = 1e-4  # rad/s^2/sqrt(Hz)


@dataclass(frozen=True)
class EskfConfig:
    """Filter settings. Sigmas are 1-sigma; the initial attitude sigma is per axis (roll, pitch, yaw)."""

    noise: ImuNoise = field(default_factory=ImuNoise)
    gravity_mps2: float = GRAVITY_MPS2
    # still start: the longest of the first static_init_s, its half, quarter, ... (down to
    # min_static_s) over which the IMU's *spread* stays below these is averaged for gravity
    # alignment and the gyro bias. The spread, not the mean: a real gyro bias (0.08 rad/s on
    # EuRoC V1) has a non-zero mean while the body is still
    static_init_s: float = 1.0
    min_static_s: float = 0.25
    # over a still start the body is known to stand: zero-velocity updates at this rate and
    # sigma, so that the velocity error the start leaves is not carried to the first aiding
    # measurement (0 Hz: none)
    still_zupt_rate_hz: float = 20.0
    still_zupt_sigma_mps: float = 0.01
    static_accel_std_mps2: float = 0.3  # of the specific-force norm
    static_gyro_radps: float = 0.02  # per-axis standard deviation of the rate
    init_sigma_p_m: float = 1e-3
    init_sigma_v_mps: float = 0.05
    init_sigma_att_rad: tuple[float, float, float] = (0.02, 0.02, 1e-3)
    init_sigma_ba_mps2: float = 0.1
    init_sigma_bg_radps: float = 0.01
    max_imu_dt_s: float = 0.05  # a longer IMU interval is a gap: bridged with the last sample, reported
    # while bridging a gap the held sample is only a guess: its error is modelled as a
    # constant of this size over the gap (variance grows with the gap length squared)
    gap_accel_sigma_mps2: float = 2.0
    gap_gyro_sigma_radps: float = 0.5
    gate_max_rejections: int = 10  # after this many gated-out updates in a row, accept (re-lock)
    gate_probability: float = 0.9999  # chi-square gate on the NIS; 1.0 disables gating
    # not gated: wheel odometry (as robot_localization, whose gate is off unless asked for).
    # Its outliers are slip that lasts: rejecting it leaves the filter on dead reckoning,
    # which is worse than the slip
    ungated_kinds: tuple[str, ...] = ("body_velocity",)
    record_every: int = 1  # keep every k-th propagated state in the result
    # the output poses and velocities are RTS-smoothed (each uses the measurements after it
    # too: :mod:`cobra_twin.estimation.smoother`); False: the forward filter's, e.g. for NEES
    # against the recorded covariance
    smooth: bool = True
    record_covariance: bool = False  # keep the full 15x15 P at each record (NEES studies)
