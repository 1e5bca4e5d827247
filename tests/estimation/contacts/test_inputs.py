"""Motion builders: IMU to head motion against the datasets' own IMU simulator."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from cobra_twin.datasets.sensors import ImuConfig, TruthTrajectory, simulate_imu
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.inputs import (
    centred_mean,
    condition_motion,
    motion_from_imu,
    motion_from_tables,
)

T_HEAD_IMU = np.eye(4)
T_HEAD_IMU[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])  # optical frame: z forward
T_HEAD_IMU[:3, 3] = [0.03, 0.0, 0.02]


def _rocking_head(t: np.ndarray) -> TruthTrajectory:
    """Head rocking +-10 deg in roll at 0.5 Hz and swaying 5 cm in y: a sidewinding-like head."""
    roll = np.radians(10.0) * np.sin(np.pi * t)
    droll = np.radians(10.0) * np.pi * np.cos(np.pi * t)
    quat = Rotation.from_euler("x", roll[:, None]).as_quat()
    y = 0.05 * np.sin(np.pi * t)
    pos = np.column_stack([0.1 * t, y, np.full_like(t, 0.05)])
    vel = np.column_stack([np.full_like(t, 0.1), 0.05 * np.pi * np.cos(np.pi * t), np.zeros_like(t)])
    omega = np.column_stack([droll, np.zeros_like(t), np.zeros_like(t)])
    return TruthTrajectory(t, pos, quat, vel, omega)


def _joint_table(t_ns: np.ndarray) -> pd.DataFrame:
    n = len(t_ns)
    cols = {"t_ns": t_ns}
    for k in range(1, 12):
        cols[f"q_{k:02d}_rad"] = np.zeros(n)
        cols[f"dq_{k:02d}_radps"] = np.zeros(n)
        cols[f"tau_{k:02d}_nm"] = np.zeros(n)
    return pd.DataFrame(cols)


def test_imu_gives_the_head_attitude_rate_and_acceleration() -> None:
    t = np.arange(0.0, 10.0, 0.001)
    truth = _rocking_head(t)
    imu = simulate_imu(truth, T_HEAD_IMU, ImuConfig(), t0_ns=0, seed=1)
    imu_df = pd.DataFrame({"t_ns": imu.t_ns, "ax_mps2": imu.accel_mps2[:, 0], "ay_mps2": imu.accel_mps2[:, 1],
                           "az_mps2": imu.accel_mps2[:, 2], "wx_radps": imu.gyro_radps[:, 0],
                           "wy_radps": imu.gyro_radps[:, 1], "wz_radps": imu.gyro_radps[:, 2]})
    t_j = np.arange(0.05, 9.95, 0.01)
    m = motion_from_imu(_joint_table(np.rint(t_j * 1e9).astype(np.int64)), imu_df, T_HEAD_IMU)
    sel = m.t_s > 3.0  # after the complementary filter has settled
    R_true = truth.rotation(t_j[sel]).as_matrix()
    tilt = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", m.R_world_head[sel, 2], R_true[:, 2]), -1, 1)))
    assert np.median(tilt) < 1.5
    w_true = truth.interp(truth.omega_radps, t_j[sel])
    assert np.sqrt(np.mean((m.w_world_radps[sel] - w_true) ** 2)) < 0.05
    a_true = np.gradient(truth.interp(truth.velocity_mps, t_j), t_j, axis=0)[sel]
    assert np.sqrt(np.mean((m.a_world_mps2[sel] - a_true) ** 2)) < 0.3  # vs |a| ~ 0.5 m/s^2


def test_tables_decimate_with_interval_mean_torque() -> None:
    t = np.arange(0, 1.0, 0.001)
    joints = _joint_table(np.rint(t * 1e9).astype(np.int64)).assign(t_s=t)
    joints["tau_01_nm"] = np.where(np.arange(len(t)) % 2 == 0, 10.0, -10.0) + 1.0  # chatter on 1 N m
    head = pd.DataFrame({"qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0, "vx_mps": 0.0, "vy_mps": 0.0, "vz_mps": 0.0,
                         "wx_radps": 0.0, "wy_radps": 0.0, "wz_radps": 0.0}, index=range(len(t)))
    m = motion_from_tables(joints, head, rate_hz=100.0)
    assert len(m.t_s) == 100
    np.testing.assert_allclose(m.tau_nm[1:, 0], 1.0)
    with pytest.raises(ContactError, match="integer divisor"):
        motion_from_tables(joints, head, rate_hz=300.0)


def test_centred_mean_and_conditioning() -> None:
    x = np.arange(10.0)[:, None]
    np.testing.assert_allclose(centred_mean(x, 4)[:, 0], [0.5, 3.5, 7.5])
    t = np.arange(0, 10, 0.01)
    z = np.zeros((len(t), 3))
    q = np.sin(2 * np.pi * 0.5 * t)[:, None] + 0.01 * np.random.default_rng(0).normal(size=(len(t), 11))
    from cobra_twin.estimation.contacts.residual import MotionInput

    m = MotionInput(t, q, np.zeros_like(q), np.zeros_like(q), np.tile(np.eye(3), (len(t), 1, 1)), z, z)
    c = condition_motion(m, 3.0)
    dq_true = (np.pi * np.cos(np.pi * t))[:, None]
    assert np.sqrt(np.mean((c.dq_radps[50:-50] - dq_true[50:-50]) ** 2)) < 0.1
    assert condition_motion(m, None) is m


def test_attitude_slerp_in_blocks_is_one_slerp_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The head attitude is interpolated a block of joint stamps at a time, each from the states
    around it: the same matrices as one Slerp over all the states, with stamps that fall on a
    state, before the second state and at the last one, and blocks that start on a state."""
    from scipy.spatial.transform import Slerp

    import cobra_twin.estimation.contacts.inputs as inputs

    rng = np.random.default_rng(3)
    ts = np.cumsum(rng.uniform(0.004, 0.006, 200))
    R = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.05, (200, 3)), axis=0)).as_matrix()
    tq = np.sort(np.r_[rng.uniform(ts[0], ts[-1], 300), ts[[0, 1, 17, 50, 51, 199]], ts[0] + 1e-4])
    whole = Slerp(ts, Rotation.from_matrix(R))(tq).as_matrix()
    for block in (1, 2, 7, 10**6):
        monkeypatch.setattr(inputs, "SLERP_BLOCK", block)
        assert np.array_equal(inputs.slerp_matrices(ts, R, tq), whole), block
