"""open_trial on the same synthetic trial in every format: same tables, right values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.errors import IngestError, MissingRoleError
from cobra_twin.ingest import TopicMap, open_trial
from cobra_twin.model.servo import ServoModel

from .synthetic import BASELINE_M, FX, METADATA, recording, synthetic_logs  # noqa: F401

FORMATS = ["mcap_raw", "mcap_png", "ros2_sqlite3", "ros2_mcap", "ros1"]
ROLES = ["imu", "joint_states", "joint_commands", "battery", "mocap", "tf_static",
         "groundtruth_head_pose", "groundtruth_contacts", "left_camera_info"]


@pytest.fixture(scope="module")
def trials(synthetic_logs: dict[str, Path]) -> dict[str, object]:  # noqa: F811
    return {k: open_trial(p) for k, p in synthetic_logs.items()}


@pytest.mark.parametrize("fmt", FORMATS[1:])
def test_every_format_gives_the_same_tables(trials: dict, fmt: str) -> None:
    ref, other = trials["mcap_raw"], trials[fmt]
    for role in ROLES:
        a = ref.table(role).reset_index(drop=True)
        b = other.table(role).reset_index(drop=True)
        # ROS 1 CameraInfo has no ROS 2 'binning'/'roi' differences in K/P: compare the columns ingest makes
        pd.testing.assert_frame_equal(a, b[a.columns], check_exact=True, obj=f"{fmt}:{role}")
    assert other.report.losses == ()
    assert other.metadata == METADATA


def test_tables_hold_the_recorded_values(trials: dict) -> None:
    rec = recording(1.0)
    imu = trials["mcap_raw"].table("imu")
    assert imu["t_ns"].dtype == np.int64
    np.testing.assert_array_equal(imu["t_ns"].to_numpy(), rec.imu.t_ns)
    np.testing.assert_allclose(imu[["ax_mps2", "ay_mps2", "az_mps2"]].to_numpy(), rec.imu.accel_mps2)
    np.testing.assert_allclose(imu[["wx_radps", "wy_radps", "wz_radps"]].to_numpy(), rec.imu.gyro_radps)
    js = trials["ros1"].table("joint_states")
    np.testing.assert_allclose(js[[f"q_{k:02d}_rad" for k in range(1, 12)]].to_numpy(), rec.joint_states.position_rad)
    np.testing.assert_allclose(js[[f"i_{k:02d}_a" for k in range(1, 12)]].to_numpy(), rec.joint_states.effort_a)
    cmd = trials["ros2_sqlite3"].table("joint_commands")
    np.testing.assert_allclose(cmd["qcmd_03_rad"].to_numpy(), rec.joint_commands.position_rad[:, 2])
    assert not any(c.startswith("dq_") for c in cmd.columns)
    bat = trials["mcap_png"].table("battery")
    np.testing.assert_allclose(bat["voltage_v"].to_numpy(), rec.battery.voltage_v)
    contacts = trials["ros2_mcap"].table("groundtruth_contacts")
    np.testing.assert_array_equal(contacts[[f"contact_{k:02d}" for k in range(12)]].to_numpy(),
                                  rec.groundtruth.contacts.in_contact)


def test_torque_comes_from_current_through_the_servo_model(trials: dict) -> None:
    tr = trials["mcap_raw"]
    js, bat = tr.table("joint_states"), tr.table("battery")
    keys = [f"{k:02d}" for k in range(1, 12)]
    v = np.interp(js["t_ns"].to_numpy(float), bat["t_ns"].to_numpy(float), bat["voltage_v"].to_numpy())
    expected = ServoModel().torque_from_current(js[[f"i_{k}_a" for k in keys]].to_numpy(),
                                                js[[f"dq_{k}_radps" for k in keys]].to_numpy(), v[:, None])
    np.testing.assert_allclose(js[[f"tau_{k}_nm" for k in keys]].to_numpy(), expected)
    assert "tau_01_nm" not in tr.topic_table("/joint_states")  # raw topic table: no model applied


def test_calibration_from_camera_info_and_tf_static(trials: dict) -> None:
    for fmt in FORMATS:
        cal = trials[fmt].calibration
        assert cal is not None, fmt
        assert cal.baseline_m == pytest.approx(BASELINE_M, abs=1e-12)
        assert cal.K_left[0, 0] == FX and cal.K_right[1, 1] == FX
        np.testing.assert_allclose(cal.T_head_cam[:3, 3], [0.06, 0.025, 0.02])
        # optical z (forward) is head x
        np.testing.assert_allclose(cal.T_head_cam[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(cal.T_head_imu[:3, 3], [0.06, 0.0, 0.02])


def test_topic_infos_and_roles(trials: dict) -> None:
    tr = trials["mcap_png"]
    assert tr.roles["left_image"] == "/camera/infra1/image_rect_raw/compressed"
    assert any("compressed form" in n for n in tr.report.notes)
    info = tr.topics["/camera/imu"]
    assert (info.msgtype, info.count) == ("sensor_msgs/msg/Imu", 201)
    assert info.t_last_ns - info.t_first_ns == 1_000_000_000
    assert tr.report.missing_roles == ()
    assert tr.report.streams["/joint_states"].rate_hz == pytest.approx(100.0)


def test_required_role_missing_is_one_line(synthetic_logs: dict[str, Path]) -> None:  # noqa: F811
    tmap = TopicMap.from_dict({"imu": "/not/there"})
    with pytest.raises(MissingRoleError) as err:
        open_trial(synthetic_logs["mcap_raw"], tmap, require=("imu",))
    assert "/not/there" in str(err.value) and "\n" not in str(err.value)
    tr = open_trial(synthetic_logs["mcap_raw"], tmap)  # not required: reported only
    assert "imu" in tr.report.missing_roles
    with pytest.raises(MissingRoleError):
        tr.table("imu")


def test_bad_arguments_and_paths(tmp_path: Path, synthetic_logs: dict[str, Path]) -> None:  # noqa: F811
    with pytest.raises(IngestError, match="unknown required role"):
        open_trial(synthetic_logs["mcap_raw"], require=("elbow",))
    with pytest.raises(IngestError, match="no such file"):
        open_trial(tmp_path / "nope.mcap")
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"hello world, not a log")
    with pytest.raises(IngestError, match="unknown log format"):
        open_trial(junk)


def test_topic_table_errors(trials: dict) -> None:
    tr = trials["mcap_raw"]
    with pytest.raises(IngestError, match="not in"):
        tr.topic_table("/nope")
    df = tr.topic_table("/camera/imu")
    df["az_mps2"] = 0.0  # the caller's copy: the trial's table stays untouched
    assert tr.topic_table("/camera/imu")["az_mps2"].abs().sum() > 0


def test_trial_pickles_and_the_copy_still_decodes(trials: dict) -> None:
    import pickle

    tr = trials["ros2_mcap"]
    tr.images.left(2)  # an open fetcher must not block pickling
    copy = pickle.loads(pickle.dumps(tr))
    np.testing.assert_array_equal(copy.images.left(4), tr.images.left(4))
    pd.testing.assert_frame_equal(copy.table("joint_states"), tr.table("joint_states"))


def test_a_trial_without_roles_lets_their_tables_go_and_keeps_the_rest(trials: dict) -> None:
    tr = trials["mcap_raw"]
    slim = tr.without(("groundtruth_contacts", "mocap", "no_such_role"))
    for role in ("groundtruth_contacts", "mocap"):
        with pytest.raises(MissingRoleError, match=role):
            slim.table(role)
        assert tr.table(role) is not None, "the original trial lost its table"
    pd.testing.assert_frame_equal(slim.table("joint_states"), tr.table("joint_states"), check_exact=True)
    assert (slim.roles, slim.topics, slim.report) == (tr.roles, tr.topics, tr.report)
    assert tr.without(("no_such_role",)) is tr
