"""Sensor models against closed forms: an analytic head trajectory, the servo equations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.datasets.render import d435i_rig
from cobra_twin.datasets.sensors import (
    BatteryConfig,
    ImuConfig,
    JointSensorConfig,
    MocapConfig,
    TruthTrajectory,
    current_from_joint_torque,
    lipo_ocv_v,
    pack_voltage_v,
    simulate_battery,
    simulate_imu,
    simulate_joint_states,
    simulate_mocap,
)
from cobra_twin.model.servo import ServoModel, ServoParams
from imu_check import imu_integration_errors

T0_NS = 1_767_225_600_000_000_000
SIM_HZ = 1000.0


def analytic_truth(duration_s: float = 6.0) -> TruthTrajectory:
    """Head on a wavy path with yaw, pitch and roll sways; exact velocity and body rate.

    R = Rz(psi) Ry(theta) Rx(phi); world rate w = psi' z + Rz theta' y + Rz Ry phi' x.
    """
    t = np.arange(0.0, duration_s + 1e-9, 1.0 / SIM_HZ)
    w1, w2 = 2 * np.pi * 0.3, 2 * np.pi * 0.6
    pos = np.c_[0.2 * t + 0.05 * np.sin(w1 * t), 0.1 * np.sin(w1 * t), 0.05 + 0.01 * np.sin(w2 * t)]
    vel = np.c_[0.2 + 0.05 * w1 * np.cos(w1 * t), 0.1 * w1 * np.cos(w1 * t), 0.01 * w2 * np.cos(w2 * t)]
    psi, dpsi = 0.4 * np.sin(w1 * t), 0.4 * w1 * np.cos(w1 * t)
    th, dth = 0.15 * np.sin(w2 * t + 1), 0.15 * w2 * np.cos(w2 * t + 1)
    ph, dph = 0.1 * np.sin(w1 * t + 2), 0.1 * w1 * np.cos(w1 * t + 2)
    Rz = Rotation.from_euler("z", psi[:, None])
    Rzy = Rotation.from_euler("ZY", np.c_[psi, th])
    R = Rotation.from_euler("ZYX", np.c_[psi, th, ph])
    omega = dpsi[:, None] * [0, 0, 1] + dth[:, None] * Rz.apply([0, 1, 0]) + dph[:, None] * Rzy.apply([1, 0, 0])
    return TruthTrajectory(t, pos, R.as_quat(), vel, omega)


def static_truth(duration_s: float = 4.0, yaw_rate: float = 0.0) -> TruthTrajectory:
    t = np.arange(0.0, duration_s + 1e-9, 1.0 / SIM_HZ)
    R = Rotation.from_euler("z", (yaw_rate * t)[:, None])
    return TruthTrajectory(t, np.zeros((t.size, 3)), R.as_quat(), np.zeros((t.size, 3)),
                           np.tile([0.0, 0.0, yaw_rate], (t.size, 1)))


def test_imu_at_rest_reads_gravity_up_as_minus_y_and_yaw_as_minus_y() -> None:
    rig = d435i_rig()
    cfg = ImuConfig().noiseless()
    imu = simulate_imu(static_truth(yaw_rate=0.5), rig.T_head_imu, cfg, T0_NS, seed=0)
    # optical frame: y down, so the reaction to gravity (up) is -y; head z (up) is -y too.
    # Yawing at 0.5 rad/s with the IMU 8 cm ahead of the axis adds centripetal 0.5^2 * r.
    r = np.linalg.norm(rig.T_head_imu[:2, 3])
    np.testing.assert_allclose(imu.gyro_radps[10:-10], [[0.0, -0.5, 0.0]] * (imu.t_ns.size - 20), atol=1e-9)
    np.testing.assert_allclose(imu.accel_mps2[10:-10, 1], -GRAVITY_MPS2, atol=1e-9)
    np.testing.assert_allclose(np.hypot(imu.accel_mps2[10:-10, 0], imu.accel_mps2[10:-10, 2]), 0.25 * r, rtol=1e-3)


def test_imu_stamps_carry_rate_and_time_offset() -> None:
    cfg = ImuConfig()
    imu = simulate_imu(static_truth(2.0), d435i_rig().T_head_imu, cfg, T0_NS, seed=0)
    np.testing.assert_array_equal(np.diff(imu.t_ns), 5_000_000)
    assert imu.t_ns[0] - T0_NS == 5_000_000 + 3_000_000  # first sample at 1 / rate
    assert imu.t_ns.size == 399


def test_imu_white_noise_matches_density() -> None:
    cfg = ImuConfig()
    imu = simulate_imu(static_truth(30.0), d435i_rig().T_head_imu, cfg, T0_NS, seed=3)
    # first differences: white part 2 sd^2, the bias walk adds rw^2 dt (negligible)
    sd_a = cfg.accel_noise_density * math.sqrt(cfg.rate_hz)
    sd_g = cfg.gyro_noise_density * math.sqrt(cfg.rate_hz)
    np.testing.assert_allclose(np.std(np.diff(imu.accel_mps2, axis=0), axis=0) / math.sqrt(2), sd_a, rtol=0.04)
    np.testing.assert_allclose(np.std(np.diff(imu.gyro_radps, axis=0), axis=0) / math.sqrt(2), sd_g, rtol=0.04)
    assert imu.accel_var_m2ps4 == pytest.approx(sd_a**2)


def test_imu_integration_without_noise_reproduces_the_trajectory() -> None:
    errs = imu_integration_errors(analytic_truth(), ImuConfig().noiseless(), seed=0)
    worst = max(float(np.max(e)) for _, e, _ in errs)
    assert worst < 2e-4, f"noise-free strapdown error {worst:.2e} m over 1 s"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_imu_integration_stays_within_noise_bound(seed: int) -> None:
    cfg = ImuConfig()
    errs = imu_integration_errors(analytic_truth(), cfg, seed=seed)
    for t0, err, bound in errs:
        assert np.all(err < bound), f"t0={t0:.1f}s error {err} m exceeds bound {bound:.4f} m"
    # and the bound is not vacuous: a wrong gravity (IMU frame mix-up) blows through it
    assert 0.5 * 0.2 * 1.0**2 > max(b for _, _, b in errs)


def test_joint_states_quantize_and_current_follows_servo_equation() -> None:
    rng = np.random.default_rng(0)
    n = 500
    t = np.arange(n) / 100.0
    q = rng.uniform(-1.2, 1.2, (n, 11))
    dq = rng.uniform(-2.0, 2.0, (n, 11))
    tau = rng.uniform(-6.0, 6.0, (n, 11))
    params = ServoParams(coulomb_nm=np.linspace(0.1, 0.3, 11), viscous_nm_s_per_rad=0.07)
    cfg = JointSensorConfig(current_noise_std_a=0.0)
    i_true = current_from_joint_torque(ServoModel(params), tau, dq, 16.0)
    js = simulate_joint_states(t, q, dq, i_true, cfg, T0_NS, seed=0)
    lsb = 2 * np.pi / 4096
    np.testing.assert_allclose(js.position_rad / lsb, np.rint(js.position_rad / lsb), atol=1e-9)
    assert np.max(np.abs(js.position_rad - q)) <= lsb / 2 + 1e-12
    # independent closed form: i = (tau + fc tanh(dq / eps) + fv dq) / kt, in 2.69 mA steps
    kt = 12.9 / 5.5
    i_ref = (tau + np.linspace(0.1, 0.3, 11) * np.tanh(dq / 0.02) + 0.07 * dq) / kt
    inside = np.abs(i_ref) < 2.0  # well inside the current limit at these speeds
    assert np.max(np.abs(js.effort_a - i_ref)[inside]) <= 2.69e-3 / 2 + 1e-9
    np.testing.assert_allclose(js.effort_a / 2.69e-3, np.rint(js.effort_a / 2.69e-3), atol=1e-6)
    np.testing.assert_array_equal(js.t_ns - T0_NS, np.arange(n) * 10_000_000)


def test_battery_sags_with_current_and_drains() -> None:
    cfg = BatteryConfig()
    t = np.linspace(0.0, 60.0, 6001)
    current = np.where((t > 20) & (t < 30), 3.0, 0.5)
    v = pack_voltage_v(t, current, cfg)
    ocv0 = float(lipo_ocv_v(np.array(cfg.soc_start)))
    assert v[0] == pytest.approx(ocv0 - cfg.r_internal_ohm * 0.5)
    sag = v[np.searchsorted(t, 25.0)] - v[np.searchsorted(t, 19.0)]
    # R * dI plus the OCV drop of the charge drawn: 19-20 s at 0.5 A, 20-25 s at 3 A
    soc19 = cfg.soc_start - 0.5 * 19.0 / 3600.0 / cfg.capacity_ah
    soc25 = soc19 - (0.5 * 1.0 + 3.0 * 5.0) / 3600.0 / cfg.capacity_ah
    drain = float(lipo_ocv_v(np.array(soc25)) - lipo_ocv_v(np.array(soc19)))
    assert -0.03 < drain < -0.01
    assert sag == pytest.approx(-cfg.r_internal_ohm * 2.5 + drain, abs=1e-3)
    assert v[-1] < v[0]  # 55 mAh drawn
    bat = simulate_battery(t, v, cfg, T0_NS, seed=0)
    assert bat.t_ns.size == 601
    assert abs(np.std(bat.voltage_v[:150] - v[:1500:10]) - cfg.noise_std_v) < 0.2 * cfg.noise_std_v


def test_mocap_noise_is_mm_level_and_unbiased() -> None:
    truth = analytic_truth(20.0)
    cfg = MocapConfig()
    mo = simulate_mocap(truth, cfg, T0_NS, seed=5)
    t = (mo.t_ns - T0_NS) * 1e-9
    np.testing.assert_allclose(np.diff(mo.t_ns), 1e9 / 120, atol=1)
    res = mo.position_m - truth.interp(truth.position_m, t)
    np.testing.assert_allclose(np.std(res, axis=0), cfg.position_noise_std_m, rtol=0.05)
    assert np.all(np.abs(np.mean(res, axis=0)) < 5 * cfg.position_noise_std_m / math.sqrt(t.size))
    ang = (truth.rotation(t).inv() * Rotation.from_quat(mo.quat_xyzw)).as_rotvec()
    np.testing.assert_allclose(np.std(ang, axis=0), cfg.angle_noise_std_rad, rtol=0.05)
