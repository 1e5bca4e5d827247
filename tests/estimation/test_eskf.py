"""Error-state EKF: robot_localization's own bag test, NEES consistency, gaps, initialisation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from cobra_twin.errors import EstimationError
from cobra_twin.estimation import so3
from cobra_twin.estimation.eskf import EskfConfig, ImuArrays, ImuNoise, run_eskf
from cobra_twin.estimation.measurements import AbsolutePose, BodyVelocity, Orientation, RelativePose

from .simulate import simulate


def _read_rl_test2(path):
    from rosbags.highlevel import AnyReader

    imu, odom = [], []
    with AnyReader([path]) as reader:
        for conn, _t, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            ts = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            if conn.topic == "/imu/data":
                o, a, w = m.orientation, m.linear_acceleration, m.angular_velocity
                imu.append([ts, a.x, a.y, a.z, w.x, w.y, w.z, o.x, o.y, o.z, o.w,
                            *m.orientation_covariance[[0, 4, 8]]])
            else:
                v = m.twist.twist.linear
                odom.append([ts, v.x, v.y, v.z, *m.twist.covariance[[0, 7, 14]]])
    return np.asarray(imu), np.asarray(odom)


def test_reproduces_robot_localization_bag2(data_dir) -> None:
    """robot_localization test_ekf_localization_node_bag2: final position within 0.1383 m.

    Fused as there: IMU orientation (roll, pitch, yaw), rates and acceleration (here as the
    process input; gravity is removed by the model), odometry vx, vy, vz (body). vyaw is not
    fused separately: the angular rate is not a state of this filter, the gyro drives it.
    """
    imu, odom = _read_rl_test2(data_dir / "robot_localization" / "test2.bag")
    ms = [Orientation(r[0], r[7:11], np.diag(r[11:14])) for r in imu]
    ms += [BodyVelocity(r[0], r[1:4], np.diag(r[4:7])) for r in odom]
    cfg = EskfConfig(noise=ImuNoise(accel_noise=0.5, gyro_noise=0.02, accel_bias_walk=0.01,
                                    gyro_bias_walk=1e-3), static_init_s=0.5)
    res = run_eskf(ImuArrays(imu[:, 0], imu[:, 1:4], imu[:, 4:7]), ms, cfg,
                   R0=so3.quat_to_matrix(imu[0, 7:11]))
    err = np.linalg.norm(res.p_m[-1] - [1.0206, 3.4292, 0.7419])
    assert err < 0.1383, res.p_m[-1]
    # discriminates: raw odometry alone ends near (-9.1, 21.7) per the data README
    assert np.linalg.norm(res.p_m[-1, :2] - [-9.1, 21.7]) > 15
    s = res.summary()["measurements"]
    assert s["orientation"]["accepted"] >= 3000 and s["body_velocity"]["accepted"] >= 3000


def _nees_run(seed: int, cfg: EskfConfig):
    tr = simulate(seed)
    rng = np.random.default_rng(1000 + seed)
    sp, sth = 0.02, 0.01
    ms = []
    idx = np.arange(20, len(tr.t_s), 20)  # 10 Hz
    for i in idx:
        q = so3.matrix_to_quat(tr.R[i] @ so3.exp(rng.normal(0, sth, 3)))
        ms.append(AbsolutePose(tr.t_s[i], tr.p[i] + rng.normal(0, sp, 3), q,
                               np.diag([sp**2] * 3 + [sth**2] * 3)))
    P0 = np.diag(np.concatenate([[cfg.init_sigma_p_m] * 3, [cfg.init_sigma_v_mps] * 3,
                                 cfg.init_sigma_att_rad]) ** 2)
    e0 = rng.multivariate_normal(np.zeros(9), P0)
    res = run_eskf(ImuArrays(tr.t_s, tr.accel, tr.gyro), ms, cfg, R0=tr.R[0] @ so3.exp(e0[6:9]),
                   p0=tr.p[0] + e0[0:3], v0=tr.v[0] + e0[3:6])
    nees = []
    for i in idx:
        R = so3.quat_to_matrix(res.quat_xyzw[i])
        e = np.concatenate([tr.p[i] - res.p_m[i], tr.v[i] - res.v_mps[i], so3.log(R.T @ tr.R[i]),
                            tr.ba[i] - res.ba_mps2[i], tr.bg[i] - res.bg_radps[i]])
        nees.append(e @ np.linalg.solve(res.P[i], e))
    return np.asarray(nees)


def test_nees_within_chi2_bounds() -> None:
    # the forward filter's states against its own covariance (smoothed states are more accurate)
    cfg = EskfConfig(record_covariance=True, gate_probability=1.0, static_init_s=0.0,
                     init_sigma_att_rad=(0.02, 0.02, 0.02), smooth=False)
    runs = 6
    nees = np.vstack([_nees_run(s, cfg) for s in range(runs)])  # (runs, steps)
    anees = nees.mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], runs * 15) / runs
    inside = np.mean((anees >= lo) & (anees <= hi))
    total_lo, total_hi = chi2.ppf([0.025, 0.975], nees.size * 15) / nees.size
    print(f"mean NEES {nees.mean():.2f} (15 dof), per-step inside {inside:.2%}, "
          f"overall bounds [{total_lo:.2f}, {total_hi:.2f}]")
    assert lo <= anees.mean() <= hi
    assert inside >= 0.85


def test_imu_gap_survived_and_reported() -> None:
    tr = simulate(3, duration_s=8.0)
    keep = ~((tr.t_s > 4.0) & (tr.t_s < 4.5))  # 0.5 s IMU outage
    ms = [AbsolutePose(tr.t_s[i], tr.p[i], so3.matrix_to_quat(tr.R[i]), np.diag([1e-4] * 3 + [1e-4] * 3))
          for i in range(20, len(tr.t_s), 20)]
    res = run_eskf(ImuArrays(tr.t_s[keep], tr.accel[keep], tr.gyro[keep]), ms,
                   EskfConfig(static_init_s=0.0), R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    assert len(res.imu_gaps) == 1
    g0, g1 = res.imu_gaps[0]
    assert g0 == pytest.approx(4.0, abs=0.01) and g1 == pytest.approx(4.5, abs=0.01)
    # updates inside the gap were still applied, and the track recovered after it
    inside = res.updates[(res.updates.t_s > 4.0) & (res.updates.t_s < 4.5)]
    assert len(inside) >= 4 and inside["accepted"].any()
    j = np.searchsorted(res.t_s, 6.0)
    assert np.linalg.norm(res.p_m[j] - tr.p[np.searchsorted(tr.t_s, 6.0)]) < 0.05
    assert np.all(np.isfinite(res.p_m))


def test_relative_pose_cloning_tracks() -> None:
    """IMU + noisy frame-to-frame relative poses (what VO gives) at 15 Hz: drift stays small."""
    tr = simulate(5, duration_s=10.0)
    rng = np.random.default_rng(7)
    idx = np.arange(0, len(tr.t_s), 13)
    sp, sth = 0.005, 0.003
    ms = []
    for i0, i1 in zip(idx[:-1], idx[1:]):
        dR = tr.R[i0].T @ tr.R[i1] @ so3.exp(rng.normal(0, sth, 3))
        dp = tr.R[i0].T @ (tr.p[i1] - tr.p[i0]) + rng.normal(0, sp, 3)
        ms.append(RelativePose(tr.t_s[i1], tr.t_s[i0], dp, dR, np.diag([sp**2] * 3 + [sth**2] * 3)))
    res = run_eskf(ImuArrays(tr.t_s, tr.accel, tr.gyro), ms, EskfConfig(static_init_s=0.0),
                   R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    err = np.linalg.norm(res.p_m - tr.p[: len(res.p_m)], axis=1)
    assert res.updates["accepted"].mean() > 0.95
    # relative poses leave position and yaw unobservable: a random walk of about
    # sqrt(76) * 3 mrad of heading times ~10 m travelled, i.e. a few decimetres; the filter's own
    # sigma must cover the error it makes
    sig_p = np.linalg.norm(res.sigma[:, 0:3], axis=1)
    assert err.max() < 0.5
    assert np.mean(err < 3 * sig_p) > 0.95
    free = run_eskf(ImuArrays(tr.t_s, tr.accel, tr.gyro), [], EskfConfig(static_init_s=0.0),
                    R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    assert np.linalg.norm(free.p_m - tr.p, axis=1).max() > 5 * err.max()


def test_static_gravity_alignment() -> None:
    R_true = so3.exp(np.array([0.2, -0.1, 0.0]))
    n = 400
    f = np.tile(R_true.T @ [0, 0, 9.80665], (n, 1))
    bg = np.array([0.003, -0.002, 0.001])
    res = run_eskf(ImuArrays(np.arange(n) / 200.0, f, np.tile(bg, (n, 1))))
    R0 = so3.quat_to_matrix(res.quat_xyzw[0])
    assert np.allclose(R0[2], R_true[2], atol=1e-9)  # world z row: roll and pitch exact
    assert res.init["static"] is True
    assert np.allclose(res.bg_radps[-1], bg, atol=1e-4)
    assert np.abs(res.p_m[-1]).max() < 1e-3


def test_bad_imu_is_a_clear_error() -> None:
    with pytest.raises(EstimationError, match="increase strictly"):
        run_eskf(ImuArrays(np.array([0.0, 0.0, 1.0]), np.zeros((3, 3)), np.zeros((3, 3))))


def test_many_rotation_conversions_are_the_scalar_ones_bit_for_bit() -> None:
    """so3's whole-array quaternion <-> matrix conversions give the per-row functions' bits, on
    every branch of matrix_to_quat (trace > 0, and each diagonal entry the largest)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.random(6000, random_state=4).as_matrix()
    R[:20], R[20:40], R[40:60] = np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])
    tr = np.trace(R, axis1=1, axis2=2)
    d = np.diagonal(R, axis1=1, axis2=2)
    assert (tr > 0).any() and all(((tr <= 0) & (d.argmax(axis=1) == i)).any() for i in range(3))
    want = np.array([so3.matrix_to_quat(r) for r in R])
    assert np.array_equal(so3.matrix_to_quat_many(R).view(np.uint64), want.view(np.uint64))
    q = np.random.default_rng(3).standard_normal((6000, 4)) * 3
    want_R = np.array([so3.quat_to_matrix(x) for x in q])
    assert np.array_equal(so3.quat_to_matrix_many(q).view(np.uint64), want_R.view(np.uint64))
    assert so3.matrix_to_quat_many(np.zeros((0, 3, 3))).shape == (0, 4)
