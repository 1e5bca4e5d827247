"""write_mcap: readable by mcap + mcap_ros2 and by rosbags; values, order, stamps, determinism."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.interfaces import QosDurability
from rosbags.rosbag2.metadata import parse_qos

from cobra_twin.datasets.mcap_writer import PNG_FORMAT, write_mcap
from cobra_twin.datasets.recording import StereoFrame, StereoSequence, TrialRecording
from cobra_twin.errors import DatasetError

Decoded = dict[str, list[tuple[int, int, object]]]


def _stamp_ns(msg: object) -> int:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def test_reads_back_with_mcap_ros2(rigid_mcap: Path, rigid_recording: TrialRecording, decode_mcap: Callable[[Path], Decoded]) -> None:
    msgs = decode_mcap(rigid_mcap)
    rec = rigid_recording
    expected_counts = {
        "/camera/imu": rec.imu.t_ns.size,
        "/camera/infra1/image_rect_raw": len(rec.stereo),
        "/camera/infra2/image_rect_raw": len(rec.stereo),
        "/camera/infra1/camera_info": len(rec.stereo),
        "/camera/infra2/camera_info": len(rec.stereo),
        "/tf_static": 1,
        "/joint_states": rec.joint_states.t_ns.size,
        "/joint_commands": rec.joint_commands.t_ns.size,
        "/battery_state": rec.battery.t_ns.size,
        "/mocap/pose": rec.mocap.t_ns.size,  # type: ignore[union-attr]
        "/groundtruth/head_pose": rec.groundtruth.head_pose.t_ns.size,
        "/groundtruth/contacts": rec.groundtruth.contacts.t_ns.size,
        "/groundtruth/com": rec.groundtruth.com.t_ns.size,  # type: ignore[union-attr]
        "/groundtruth/joint_states": rec.groundtruth.joint_states.t_ns.size,  # type: ignore[union-attr]
    }
    assert {t: len(v) for t, v in msgs.items()} == expected_counts


def test_values_equal_the_recording(rigid_mcap: Path, rigid_recording: TrialRecording, decode_mcap: Callable[[Path], Decoded]) -> None:
    msgs, rec = decode_mcap(rigid_mcap), rigid_recording
    imu = [m for _, _, m in msgs["/camera/imu"]]
    accel = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in imu])
    gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in imu])
    np.testing.assert_array_equal(accel, rec.imu.accel_mps2)
    np.testing.assert_array_equal(gyro, rec.imu.gyro_radps)
    assert imu[0].linear_acceleration_covariance[0] == pytest.approx(rec.imu.accel_var_m2ps4)
    js = [m for _, _, m in msgs["/joint_states"]]
    np.testing.assert_array_equal(np.array([m.position for m in js]), rec.joint_states.position_rad)
    np.testing.assert_array_equal(np.array([m.velocity for m in js]), rec.joint_states.velocity_radps)
    np.testing.assert_array_equal(np.array([m.effort for m in js]), rec.joint_states.effort_a)
    jc = [m for _, _, m in msgs["/joint_commands"]]
    np.testing.assert_array_equal(np.array([m.position for m in jc]), rec.joint_commands.position_rad)
    assert all(len(m.velocity) == 0 and len(m.effort) == 0 for m in jc)
    gc = [m for _, _, m in msgs["/groundtruth/contacts"]]
    np.testing.assert_array_equal(np.array([m.in_contact for m in gc]), rec.groundtruth.contacts.in_contact)
    np.testing.assert_array_equal(np.array([m.normal_force for m in gc]), rec.groundtruth.contacts.normal_force_n)
    com, truth = rec.groundtruth.com, rec.groundtruth.joint_states
    assert com is not None and truth is not None
    gcom = [m for _, _, m in msgs["/groundtruth/com"]]
    assert all(m.header.frame_id == "world" for m in gcom)
    np.testing.assert_array_equal(np.array([_stamp_ns(m) for m in gcom]), com.t_ns)
    np.testing.assert_array_equal(np.array([[m.point.x, m.point.y, m.point.z] for m in gcom]), com.position_m)
    gj = [m for _, _, m in msgs["/groundtruth/joint_states"]]
    assert all(list(m.name) == [f"joint_{k:02d}" for k in range(1, 12)] for m in gj)
    np.testing.assert_array_equal(np.array([m.position for m in gj]), truth.position_rad)
    np.testing.assert_array_equal(np.array([m.velocity for m in gj]), truth.velocity_radps)
    np.testing.assert_array_equal(np.array([m.effort for m in gj]), truth.effort_nm)
    mocap = [m for _, _, m in msgs["/mocap/pose"]]
    pos = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in mocap])
    np.testing.assert_array_equal(pos, rec.mocap.position_m)  # type: ignore[union-attr]
    volts = np.array([m.voltage for _, _, m in msgs["/battery_state"]])
    np.testing.assert_allclose(volts, rec.battery.voltage_v, rtol=1e-7)  # float32 field


def test_raw_images_exact(rigid_mcap: Path, rigid_recording: TrialRecording, decode_mcap: Callable[[Path], Decoded]) -> None:
    msgs = decode_mcap(rigid_mcap)
    frames = list(rigid_recording.stereo)
    for side, topic in (("left", "/camera/infra1/image_rect_raw"), ("right", "/camera/infra2/image_rect_raw")):
        for (_, _, msg), frame in zip(msgs[topic], frames, strict=True):
            assert (msg.encoding, msg.height, msg.width, msg.step) == ("mono8", 48, 64, 64)
            img = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width)
            np.testing.assert_array_equal(img, getattr(frame, side))
            assert _stamp_ns(msg) == frame.t_ns


def test_png_images_lossless(sand_png_mcap: Path, sand_recording: TrialRecording, decode_mcap: Callable[[Path], Decoded]) -> None:
    msgs = decode_mcap(sand_png_mcap)
    assert "/camera/infra1/image_rect_raw" not in msgs
    assert "/mocap/pose" not in msgs  # sand trials have no motion capture
    for (_, _, msg), frame in zip(msgs["/camera/infra2/image_rect_raw/compressed"], sand_recording.stereo, strict=True):
        assert msg.format == PNG_FORMAT == "mono8; png compressed "
        assert bytes(msg.data[:8]) == b"\x89PNG\r\n\x1a\n"
        img = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(img, frame.right)


def test_stamps_order_and_container(tmp_path: Path, rigid_recording: TrialRecording, decode_mcap: Callable[[Path], Decoded]) -> None:
    # small chunks so the file has many of them; time order must hold across chunk borders
    path = write_mcap(rigid_recording, tmp_path / "lz4.mcap", compression="lz4", chunk_size=32 * 1024)
    with path.open("rb") as stream:
        reader = make_reader(stream)
        header, summary = reader.get_header(), reader.get_summary()
        assert summary is not None
        assert header.profile == "ros2"
        assert len(summary.chunk_indexes) > 5
        assert {c.compression for c in summary.chunk_indexes} == {"lz4"}
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        log_times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
    assert log_times == sorted(log_times)
    for topic, items in decode_mcap(path).items():
        for log_time, publish_time, msg in items:
            stamp = log_time if topic == "/tf_static" else _stamp_ns(msg)
            assert log_time == publish_time == stamp, topic


def test_metadata_and_latched_tf_static(rigid_mcap: Path, rigid_recording: TrialRecording) -> None:
    with rigid_mcap.open("rb") as stream:
        reader = make_reader(stream)
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        channels = {c.topic: c for c in reader.get_summary().channels.values()}  # type: ignore[union-attr]
    assert records["cobra_trial"] == dict(rigid_recording.metadata)
    assert records["cobra_generation"] == dict(rigid_recording.extra)
    for topic, channel in channels.items():
        (qos,) = parse_qos(channel.metadata["offered_qos_profiles"])
        latched = topic == "/tf_static"
        assert qos.durability == (QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE), topic
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")


@pytest.mark.parametrize("fixture", ["rigid_mcap", "sand_png_mcap"])
def test_anyreader_opens_bare_mcap(fixture: str, request: pytest.FixtureRequest, decode_any: Callable[[Path], dict]) -> None:
    path = request.getfixturevalue(fixture)
    via_rosbags = decode_any(path)
    via_mcap = request.getfixturevalue("decode_mcap")(path)
    assert {t: len(v) for t, v in via_rosbags.items()} == {t: len(v) for t, v in via_mcap.items()}
    # both decoders agree on the contents
    ros_imu = via_rosbags["/camera/imu"][5][1]
    mcap_imu = via_mcap["/camera/imu"][5][2]
    assert ros_imu["linear_acceleration"]["y"] == mcap_imu.linear_acceleration.y
    assert ros_imu["header"]["frame_id"] == mcap_imu.header.frame_id == "camera_imu_optical_frame"
    contacts = via_rosbags["/groundtruth/contacts"][0][1]
    assert contacts["link_names"] == [f"link_{i:02d}" for i in range(12)]


def test_same_recording_same_messages(tmp_path: Path, make_recording: Callable[..., TrialRecording], decode_any: Callable[[Path], dict]) -> None:
    a = write_mcap(make_recording(1.0, seed=7), tmp_path / "a.mcap", image_format="png")
    b = write_mcap(make_recording(1.0, seed=7), tmp_path / "b.mcap", image_format="png")
    c = write_mcap(make_recording(1.0, seed=8), tmp_path / "c.mcap", image_format="png")
    assert decode_any(a) == decode_any(b)
    assert decode_any(a)["/camera/imu"] != decode_any(c)["/camera/imu"]  # the seed matters


def test_bad_arguments(tmp_path: Path, rigid_recording: TrialRecording) -> None:
    with pytest.raises(DatasetError, match="image_format"):
        write_mcap(rigid_recording, tmp_path / "x.mcap", image_format="jpeg")  # type: ignore[arg-type]
    with pytest.raises(DatasetError, match="compression"):
        write_mcap(rigid_recording, tmp_path / "x.mcap", compression="bz2")  # type: ignore[arg-type]


def test_failed_write_leaves_no_file(tmp_path: Path, rigid_recording: TrialRecording) -> None:
    good = list(rigid_recording.stereo)

    def broken() -> Iterator[StereoFrame]:
        yield good[0]
        yield StereoFrame(good[1].t_ns, good[1].left[:10], good[1].right[:10])  # wrong size

    rec = dataclasses.replace(rigid_recording, stereo=StereoSequence(rigid_recording.stereo.t_ns, broken))
    with pytest.raises(DatasetError, match="camera_info says"):
        write_mcap(rec, tmp_path / "broken.mcap")
    assert list(tmp_path.iterdir()) == []


def test_camera_less_recording(tmp_path: Path, rigid_recording: TrialRecording, decode_mcap: Callable[[Path], Decoded]) -> None:
    rec = dataclasses.replace(rigid_recording, stereo=None)
    msgs = decode_mcap(write_mcap(rec, tmp_path / "nocam.mcap"))
    assert not any(t.startswith("/camera/infra") for t in msgs)
    assert len(msgs["/camera/imu"]) == rec.imu.t_ns.size
    assert len(msgs["/mocap/pose"]) == rec.mocap.t_ns.size  # type: ignore[union-attr]


def test_png_level_checked(tmp_path: Path, rigid_recording: TrialRecording) -> None:
    with pytest.raises(DatasetError, match="png_level"):
        write_mcap(rigid_recording, tmp_path / "x.mcap", image_format="png", png_level=12)


def test_recording_without_com_or_joint_truth(tmp_path: Path, rigid_recording: TrialRecording,
                                             decode_mcap: Callable[[Path], Decoded]) -> None:
    """Hand-made recordings may lack the newer ground truth: its topics are then left out."""
    gt = rigid_recording.groundtruth._replace(com=None, joint_states=None)
    msgs = decode_mcap(write_mcap(dataclasses.replace(rigid_recording, groundtruth=gt), tmp_path / "old.mcap"))
    assert "/groundtruth/com" not in msgs and "/groundtruth/joint_states" not in msgs
    assert len(msgs["/groundtruth/contacts"]) == gt.contacts.t_ns.size
