"""A log's tables as filter inputs: frames under any names, noise from where it is said (issue 11)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from cobra_twin.errors import MissingRoleError
from cobra_twin.estimation.eskf import ImuArrays, ImuNoise
from cobra_twin.estimation.from_log import imu_noise, odom_measurements, orientation_measurements, rig_for
from cobra_twin.ingest.calibration import ImuCalibration, OdomCalibration, RigCalibration

N = 50
T0 = 1_000_000_000_000


class _Log:
    """Tables by role, as a Trial gives them."""

    def __init__(self, tables, calibration=None):
        self.tables, self.calibration, self.source = tables, calibration, "fake.bag"

    def table(self, role):
        if role not in self.tables:
            raise MissingRoleError(f"role {role}: no topic serves it in fake.bag")
        return self.tables[role].copy()


def _tf(*edges):
    rows = []
    for parent, child, T in edges:
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        rows.append({"t_ns": 0, "parent": parent, "child": child, "x_m": T[0, 3], "y_m": T[1, 3], "z_m": T[2, 3],
                     "qx": q[0], "qy": q[1], "qz": q[2], "qw": q[3]})
    return pd.DataFrame(rows)


def _imu(frame="imu_link", var=0.0, q=None):
    t = T0 + np.arange(N) * 10_000_000
    cols = {"t_ns": t, "frame_id": frame, "ax_mps2": 0.0, "ay_mps2": 0.0, "az_mps2": 9.8, "wx_radps": 0.0,
            "wy_radps": 0.0, "wz_radps": 0.0}
    cols.update({f"var_a{a}_m2ps4": var for a in "xyz"} | {f"var_w{a}_rad2ps2": var for a in "xyz"})
    if q is not None:
        cols.update(qx=q[0], qy=q[1], qz=q[2], qw=q[3], var_rx_rad2=1e-4, var_ry_rad2=1e-4, var_rz_rad2=4e-4)
    return pd.DataFrame(cols)


def _odom(child="base_link", var=None):
    t = T0 + np.arange(N) * 20_000_000
    var = np.full(N, 1e-3) if var is None else var
    return pd.DataFrame({"t_ns": t, "child_frame_id": child, "vx_mps": 1.0, "vy_mps": 0.0, "vz_mps": 0.0,
                         **{f"var_v{a}_m2ps2": var for a in "xyz"}})


def _T(rotvec=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


MOUNT = _T((0.0, 0.0, np.pi / 2), (0.3, 0.0, 0.1))


@pytest.mark.parametrize(("tables", "option", "file_body", "body"), [
    ({"tf_static": _tf(("base_footprint", "base_link", _T()), ("base_link", "imu_link", MOUNT))}, None, None,
     "base_footprint"),  # the top of the tree above the IMU
    ({"tf_static": _tf(("base_footprint", "base_link", _T()), ("base_link", "imu_link", MOUNT)), "odometry": _odom()},
     None, None, "base_link"),  # the odometry's child frame, linked to the IMU
    ({"tf_static": _tf(("head_link", "imu_link", MOUNT))}, None, None, "head_link"),  # COBRA's
    ({"tf_static": _tf(("base_link", "imu_link", MOUNT))}, "imu_link", None, "imu_link"),  # the option
    ({"tf_static": _tf(("base_link", "imu_link", MOUNT))}, None, "base_link", "base_link"),  # the file
    ({}, None, None, "imu_link"),  # nothing links the IMU to anything
])
def test_body_frame_choice(tables, option, file_body, body) -> None:
    log = _Log({"imu": _imu(), **tables})
    rig = rig_for(log, RigCalibration(body_frame=file_body), option)
    assert rig.body_frame == body
    if body == "base_link" and "tf_static" in tables:
        np.testing.assert_allclose(rig.T_body_imu, MOUNT, atol=1e-12)


def test_a_calibration_file_overrides_the_log_and_says_where_they_disagree() -> None:
    log = _Log({"imu": _imu(), "tf_static": _tf(("base_link", "imu_link", MOUNT))})
    other = _T((0.0, 0.0, np.pi / 2 + 0.01), (0.3, 0.0, 0.1))
    rig = rig_for(log, RigCalibration(body_frame="base_link", imu=ImuCalibration(T_body_imu=other),
                                      sources={"imu.T_body_imu": "from mount.yaml"}))
    np.testing.assert_allclose(rig.T_body_imu, other)
    assert any("differs from the log's (from /tf_static) by 0.0 mm and 0.57 deg; the file's is used" in n
               for n in rig.notes)
    assert rig.calibration.sources["imu.T_body_imu"] == "from mount.yaml"


def test_imu_noise_log_then_file_then_generic_and_the_log_is_a_floor() -> None:
    generic = ImuNoise(0.05, 0.005, 1e-3, 1e-4)
    # the log says 0.1 m/s^2 per sample at 100 Hz: 0.01 /sqrt(Hz), below the generic 0.05: the generic holds
    log = _Log({"imu": _imu(var=1e-2)})
    noise, notes = imu_noise(rig_for(log), generic)
    assert noise.accel_noise == 0.05 and noise.gyro_noise == 0.01  # 0.01 > 0.005: the log's
    assert any("is below the generic 0.05, which is used" in n for n in notes)
    assert any("generic accel_random_walk 0.001, gyro_random_walk 0.0001" in n for n in notes)
    # the file's value replaces the generic one where the log says nothing
    file = RigCalibration(imu=ImuCalibration(accel_noise_density=0.2, gyro_random_walk=3e-6),
                          sources={"imu.accel_noise_density": "from f.yaml", "imu.gyro_random_walk": "from f.yaml"})
    noise, _ = imu_noise(rig_for(_Log({"imu": _imu()}), file), generic)
    assert noise.accel_noise == 0.2 and noise.gyro_bias_walk == 3e-6 and noise.gyro_noise == 0.005


def test_odometry_rotated_into_the_imu_frame_with_its_noise_from_the_messages_then_the_file() -> None:
    var = np.full(N, 1e-3)
    var[:10] = 0.0  # REP 145: unknown
    log = _Log({"imu": _imu(), "odometry": _odom(var=var), "tf_static": _tf(("base_link", "imu_link", MOUNT))})
    file = RigCalibration(odom=OdomCalibration(twist_sigma_mps=(0.2, 0.2, 0.2)),
                          sources={"odom.twist_sigma_mps": "from f.yaml"})
    rig = rig_for(log, file)
    imu = ImuArrays(np.arange(N) * 0.01, np.zeros((N, 3)), np.tile([0.0, 0.0, 0.5], (N, 1)))
    ms, notes = odom_measurements(log, T0, rig, imu, 0.05)
    # 1 m/s forward in base_link is -1 m/s along the IMU's y (IMU yawed +90 deg)
    np.testing.assert_allclose(ms[20].v_body_mps, [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ms[20].lever_arm_m, -MOUNT[:3, :3].T @ MOUNT[:3, 3], atol=1e-12)
    np.testing.assert_allclose(np.diag(ms[20].cov), [1e-3] * 3)
    np.testing.assert_allclose(np.diag(ms[0].cov), [0.04] * 3)
    assert notes == ["odometry noise: the messages' covariance (40 of 50), [0.2, 0.2, 0.2] from f.yaml for the rest"]


def test_orientation_covariance_about_the_world_axes_whatever_the_mount() -> None:
    """REP 145: the yaw variance stays on world z when the IMU is mounted on its side."""
    q = Rotation.from_rotvec([np.pi / 2, 0.0, 0.0]).as_quat()  # IMU z horizontal
    log = _Log({"imu": _imu(q=q)})
    ms, _ = orientation_measurements(log.table("imu"), T0, rig_for(log), 0.02)
    R = Rotation.from_quat(q).as_matrix()
    world = R @ ms[5].cov @ R.T
    np.testing.assert_allclose(np.diag(world), [1e-4, 1e-4, 4e-4], atol=1e-15)
