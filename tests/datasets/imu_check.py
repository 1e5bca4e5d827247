"""Strapdown check of the IMU against the head truth, with a bound derived from the noise model.

Shared by the sensor tests (analytic trajectory) and the trial tests (twin trajectory).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.datasets.render import d435i_rig
from cobra_twin.datasets.sensors import ImuConfig, TruthTrajectory, simulate_imu

T0_NS = 1_767_225_600_000_000_000


def imu_position_bound_m(cfg: ImuConfig, T: float, t0: float, f_max: float, k_sigma: float = 5.0) -> float:
    """Per-axis bound on the position error of integrating the IMU for T seconds.

    Derivation (each term an independent zero-mean error, variances add). With white-noise
    densities s_a (accel) and s_g (gyro), bias random walks r_a, r_g and turn-on biases
    b_a, b_g (1 sigma, per axis), integrating from the exact state at t0:

    - accel white noise n: p = int_0^T (T - s) n(s) ds  ->  var s_a^2 T^3 / 3
    - accel bias at t0 (turn-on plus walk so far, var b_a^2 + r_a^2 t0): p = b T^2 / 2
      ->  var (b_a^2 + r_a^2 t0) T^4 / 4
    - accel bias walk inside the window: p = int (T - s)^2 / 2 dW  ->  var r_a^2 T^5 / 20
    - attitude error d(theta) rotates the specific force f into a wrong direction, an
      acceleration error |f| d(theta) (|f| <= f_max, gravity included):
        gyro white noise: d(theta) = s_g W(t)  ->  p var f^2 s_g^2 T^5 / 20
        gyro bias at t0 (var b_g^2 + r_g^2 t0): d(theta) = b t  ->  p var f^2 (b_g^2 + r_g^2 t0) T^6 / 36
        gyro bias walk: d(theta) = r_g int W  ->  p var f^2 r_g^2 T^7 / 252
    The bound is ``k_sigma`` standard deviations of the sum (5 sigma: a false alarm
    about once in 10^6 axis-windows). Integration error of the scheme is checked
    separately with the noise switched off (it must be far below the bound).
    """
    b_a2 = cfg.accel_bias_init_std**2 + cfg.accel_bias_rw**2 * t0
    b_g2 = cfg.gyro_bias_init_std**2 + cfg.gyro_bias_rw**2 * t0
    var = (cfg.accel_noise_density**2 * T**3 / 3 + b_a2 * T**4 / 4 + cfg.accel_bias_rw**2 * T**5 / 20
           + f_max**2 * (cfg.gyro_noise_density**2 * T**5 / 20 + b_g2 * T**6 / 36 + cfg.gyro_bias_rw**2 * T**7 / 252))
    return k_sigma * math.sqrt(var)


def integrate_imu(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, p0: np.ndarray, v_half: np.ndarray,
                  R_half: np.ndarray) -> np.ndarray:
    """Strapdown integration with velocity and attitude on half steps (leapfrog).

    The samples are period means over [t_k - dt/2, t_k + dt/2] (see ``imu_kinematics``):
    ``R(t_k + dt/2) = R(t_k - dt/2) Exp(w_k dt)`` and ``v(t_k + dt/2) = v(t_k - dt/2) +
    (R(t_k) f_k + g) dt`` with ``R(t_k)`` half a gyro step on. Starts from the exact
    ``p(t_0)``, ``v(t_0 + dt/2)``, ``R(t_0 + dt/2)``; returns (M, 3) positions at ``t_s``.
    """
    dt = np.diff(t_s)
    p, v, R = p0.copy(), v_half.copy(), R_half.copy()
    out = [p.copy()]
    g = np.array([0.0, 0.0, -GRAVITY_MPS2])
    for k in range(1, t_s.size):
        p = p + v * dt[k - 1]
        out.append(p.copy())
        if k == t_s.size - 1:
            break
        R_k = R @ Rotation.from_rotvec(gyro[k] * 0.5 * dt[k]).as_matrix()
        v = v + (R_k @ accel[k] + g) * dt[k]
        R = R @ Rotation.from_rotvec(gyro[k] * dt[k]).as_matrix()
    return np.array(out)


def imu_integration_errors(truth: TruthTrajectory, imu_cfg: ImuConfig, seed: int, window_s: float = 1.0,
                           imu: object | None = None, t0_ns: int = T0_NS) -> list[tuple[float, np.ndarray, float]]:
    """(t0, max |error| per axis over the window, bound) for every 1 s window of the trial.

    ``imu``: an ImuStream to check (simulated from ``truth`` with ``seed`` when None).
    """
    rig = d435i_rig()
    if imu is None:
        imu = simulate_imu(truth, rig.T_head_imu, imu_cfg, t0_ns, seed=seed)
    t_true = (imu.t_ns - t0_ns) * 1e-9 - imu_cfg.time_offset_s  # undo the stamp offset
    r = rig.T_head_imu[:3, 3]
    R_wh = truth.rotation(t_true).as_matrix()
    p_imu = truth.interp(truth.position_m, t_true) + R_wh @ r  # independent of the model

    def v_imu(t: np.ndarray) -> np.ndarray:
        Rh = truth.rotation(t).as_matrix()
        return truth.interp(truth.velocity_mps, t) + np.cross(truth.interp(truth.omega_radps, t), Rh @ r)

    n_win = int(round(window_s * imu_cfg.rate_hz))
    out = []
    for start in range(0, t_true.size - n_win - 1, n_win):
        sl = slice(start, start + n_win + 1)
        t = t_true[sl]
        # state half a step after the window's first sample (the leapfrog's start)
        v_half = v_imu(np.array([t[0] + 0.5 / imu_cfg.rate_hz]))[0]
        R_half = truth.rotation(np.array([t[0] + 0.5 / imu_cfg.rate_hz])).as_matrix()[0] @ rig.T_head_imu[:3, :3]
        est = integrate_imu(t, imu.accel_mps2[sl], imu.gyro_radps[sl], p_imu[start], v_half, R_half)
        f_max = float(np.max(np.linalg.norm(imu.accel_mps2[sl], axis=1)))
        bound = imu_position_bound_m(imu_cfg, window_s, t[0], f_max)
        out.append((t[0], np.max(np.abs(est - p_imu[sl]), axis=0), bound))
    return out
