"""Write a :class:`TrialRecording` as an MCAP file exactly per the field-log contract v1.

ROS 2 profile, ``cdr`` messages serialized with rosbags (generated code: fast for the image
payloads that dominate the file), ``ros2msg`` schemas embedded, zstd/lz4 chunks, one
``cobra_trial`` metadata record. Ground truth (``/groundtruth/*``, scoring only: head pose,
link contacts, whole-body centre of mass, servo shaft angle / rate / output torque; see
:mod:`cobra_twin.datasets.groundtruth`) is written as far as the recording has it. Every message has log_time = publish_time = header stamp and
the streams are merged lazily in time order, so at most one stereo pair is in memory.
"""

from __future__ import annotations

import heapq
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Literal, Protocol, cast

import cv2
import numpy as np
from mcap.writer import CompressionType, Writer
from rosbags.typesys.store import Typestore

from cobra_twin import contract
from cobra_twin.datasets import rosmsg
from cobra_twin.datasets.recording import (
    CameraCalibration,
    ContactStream,
    JointTruthStream,
    PointStream,
    PoseStream,
    StereoFrame,
    StereoSequence,
    TrialRecording,
)
from cobra_twin.datasets.rosmsg import ContractTopic
from cobra_twin.errors import DatasetError

ImageFormat = Literal["raw", "png"]

#: ``CompressedImage.format`` exactly as ROS image_transport's PNG publisher writes it for mono8
#: (``encoding + "; png compressed "``, with the trailing space; nothing appended for mono).
PNG_FORMAT = "mono8; png compressed "
#: PNG level used by image_transport's default ``png_level`` parameter.
PNG_LEVEL = 3
#: Metadata record names.
TRIAL_METADATA_NAME = contract.TRIAL_METADATA_NAME
GENERATION_METADATA_NAME = "cobra_generation"

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

# (t_ns, channel rank, cdr payload): the merge key is (t_ns, rank), so ties break the same way
# on every run and the output is deterministic.
_Item = tuple[int, int, bytes]


def write_mcap(
    recording: TrialRecording,
    path: str | os.PathLike[str],
    image_format: ImageFormat = "raw",
    *,
    compression: Literal["zstd", "lz4", "none"] = "zstd",
    chunk_size: int = 4 * 1024 * 1024,
    png_level: int = PNG_LEVEL,
) -> Path:
    """Write ``recording`` to ``path`` as a contract MCAP file.

    Parameters
    ----------
    recording : the trial to write.
    path : destination file (conventionally ``*.mcap``); written via a ``.part`` file and
        renamed, so a failed write leaves no truncated log behind.
    image_format : ``"raw"`` for ``sensor_msgs/msg/Image`` (mono8) on ``.../image_rect_raw``,
        ``"png"`` for ``sensor_msgs/msg/CompressedImage`` on ``.../image_rect_raw/compressed``.
    compression : chunk compression.
    chunk_size : target uncompressed chunk size, bytes.
    png_level : PNG compression level 0-9 for ``image_format="png"`` (image_transport's default
        3; 1 is about twice as fast at ~3 % larger files).

    Returns
    -------
    Path of the written file.

    Raises
    ------
    DatasetError
        On a bad argument, inconsistent stereo frames, or an I/O failure.
    """
    if image_format not in ("raw", "png"):
        raise DatasetError(f"image_format {image_format!r}: use 'raw' (Image) or 'png' (CompressedImage)")
    if not 0 <= int(png_level) <= 9:
        raise DatasetError(f"png_level {png_level}: must be 0..9")
    if compression not in _COMPRESSION:
        raise DatasetError(f"compression {compression!r}: use one of {sorted(_COMPRESSION)}")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")
    store = rosmsg.ros2_typestore()
    try:
        with part.open("wb") as stream:
            writer = Writer(stream, chunk_size=chunk_size, compression=_COMPRESSION[compression])
            writer.start(profile="ros2", library="cobra_twin.datasets.mcap_writer")
            topics = contract_topics(recording, image_format)
            ids = _register(writer, store, topics)
            channel_ids = [ids.get(topic, 0) for topic in _rank_topics(image_format)]  # by rank
            writer.add_metadata(TRIAL_METADATA_NAME, dict(recording.metadata))
            if recording.extra:
                writer.add_metadata(GENERATION_METADATA_NAME, dict(recording.extra))
            sources = _sources(recording, store, image_format, int(png_level))
            for t_ns, rank, data in heapq.merge(*sources, key=lambda item: (item[0], item[1])):
                writer.add_message(channel_ids[rank], log_time=t_ns, data=data, publish_time=t_ns)
            writer.finish()
        part.replace(out)
    except OSError as err:
        part.unlink(missing_ok=True)
        raise DatasetError(f"could not write MCAP {out}: {err}") from err
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    return out


def _rank_topics(image_format: ImageFormat) -> list[ContractTopic]:
    """Every topic the writer can emit, in merge-rank order (index = rank used by the sources)."""
    if image_format == "png":
        left = ContractTopic(rosmsg.TOPIC_LEFT_IMAGE.topic + rosmsg.COMPRESSED_SUFFIX, rosmsg.COMPRESSED_IMAGE)
        right = ContractTopic(rosmsg.TOPIC_RIGHT_IMAGE.topic + rosmsg.COMPRESSED_SUFFIX, rosmsg.COMPRESSED_IMAGE)
    else:
        left, right = rosmsg.TOPIC_LEFT_IMAGE, rosmsg.TOPIC_RIGHT_IMAGE
    return [
        rosmsg.TOPIC_TF_STATIC,  # 0
        rosmsg.TOPIC_IMU,  # 1
        left,  # 2
        right,  # 3
        rosmsg.TOPIC_LEFT_INFO,  # 4
        rosmsg.TOPIC_RIGHT_INFO,  # 5
        rosmsg.TOPIC_JOINT_STATES,  # 6
        rosmsg.TOPIC_JOINT_COMMANDS,  # 7
        rosmsg.TOPIC_BATTERY,  # 8
        rosmsg.TOPIC_GT_HEAD_POSE,  # 9
        rosmsg.TOPIC_GT_CONTACTS,  # 10
        rosmsg.TOPIC_MOCAP,  # 11
        rosmsg.TOPIC_GT_COM,  # 12
        rosmsg.TOPIC_GT_JOINT_STATES,  # 13
    ]


def contract_topics(recording: TrialRecording, image_format: ImageFormat = "raw") -> list[ContractTopic]:
    """Topics (with types) the MCAP of ``recording`` holds, in channel order.

    No ``/mocap/pose`` when ``recording.mocap`` is None; no image or camera_info topics when
    ``recording.stereo`` is None; no ``/groundtruth/com`` or ``/groundtruth/joint_states``
    when the recording's ground truth lacks them.
    """
    topics = _rank_topics(image_format)
    drop = set()
    if recording.mocap is None:
        drop.add(11)
    if recording.groundtruth.com is None:
        drop.add(12)
    if recording.groundtruth.joint_states is None:
        drop.add(13)
    if recording.stereo is None:
        drop |= {2, 3, 4, 5}
    return [t for i, t in enumerate(topics) if i not in drop]


def _register(writer: Writer, store: Typestore, topics: list[ContractTopic]) -> dict[ContractTopic, int]:
    """Schemas and channels; returns topic -> channel id."""
    schema_ids: dict[str, int] = {}
    channel_ids = {}
    for topic in topics:
        if topic.msgtype not in schema_ids:
            text = rosmsg.ros2_schema(store, topic.msgtype)
            schema_ids[topic.msgtype] = writer.register_schema(
                topic.msgtype, rosmsg.SCHEMA_ENCODING, text.encode("utf-8")
            )
        latched = topic.topic == rosmsg.TOPIC_TF_STATIC.topic
        metadata = {
            "offered_qos_profiles": rosmsg.qos_yaml(latched),
            "topic_type_hash": store.hash_rihs01(topic.msgtype),
        }
        channel_ids[topic] = writer.register_channel(
            topic.topic, rosmsg.MESSAGE_ENCODING, schema_ids[topic.msgtype], metadata
        )
    return channel_ids


def _sources(
    recording: TrialRecording, store: Typestore, image_format: ImageFormat, png_level: int
) -> list[Iterator[_Item]]:
    """One time-ordered generator per stream; ranks index :func:`_rank_topics`."""
    gt = recording.groundtruth
    js, jc = recording.joint_states, recording.joint_commands
    sources = [
        _tf_static(recording, store),
        _imu(recording, store),
        _joints(store, 6, js.t_ns, js.names, js.position_rad, js.velocity_radps, js.effort_a),
        _joints(store, 7, jc.t_ns, jc.names, jc.position_rad, None, None),
        _battery(recording, store),
        _poses(gt.head_pose, store, 9),
        _contacts(gt.contacts, store, 10),
    ]
    if recording.stereo is not None:
        sources.append(_stereo(recording.stereo, recording.camera, store, image_format, png_level))
    if recording.mocap is not None:
        sources.append(_poses(recording.mocap, store, 11))
    if gt.com is not None:
        sources.append(_points(gt.com, store, 12))
    if gt.joint_states is not None:
        sources.append(_joint_truth(gt.joint_states, store, 13))
    return sources


def _cdr(store: Typestore, msgtype: str) -> Callable[[object], bytes]:
    def serialize(msg: object) -> bytes:
        return bytes(store.serialize_cdr(msg, msgtype))

    return serialize


def _first_stamp(recording: TrialRecording) -> int:
    streams = [recording.imu.t_ns, recording.joint_states.t_ns, recording.joint_commands.t_ns,
               recording.battery.t_ns, recording.groundtruth.head_pose.t_ns, recording.groundtruth.contacts.t_ns]
    if recording.stereo is not None:
        streams.append(recording.stereo.t_ns)
    if recording.mocap is not None:
        streams.append(recording.mocap.t_ns)
    gt = recording.groundtruth
    streams += [s.t_ns for s in (gt.com, gt.joint_states) if s is not None]
    return int(min(int(s[0]) for s in streams))


def _tf_static(recording: TrialRecording, store: Typestore) -> Iterator[_Item]:
    t_ns = _first_stamp(recording)
    T = store.types
    transforms = [
        T["geometry_msgs/msg/TransformStamped"](
            header=rosmsg.header(store, t_ns, tf.parent),
            child_frame_id=tf.child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](*tf.translation_m),
                rotation=T["geometry_msgs/msg/Quaternion"](*tf.quat_xyzw),
            ),
        )
        for tf in recording.tf_static
    ]
    yield t_ns, 0, _cdr(store, rosmsg.TF_MESSAGE)(T[rosmsg.TF_MESSAGE](transforms=transforms))


def _imu(recording: TrialRecording, store: Typestore) -> Iterator[_Item]:
    imu = recording.imu
    T = store.types
    Imu, Vec, Quat = T[rosmsg.IMU], T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    serialize = _cdr(store, rosmsg.IMU)
    # The D435i gives no orientation: zero quaternion with covariance[0] = -1 (REP 145, as the
    # RealSense wrapper publishes it).
    orientation_cov = np.zeros(9)
    orientation_cov[0] = -1.0
    accel_cov = np.eye(3).reshape(-1) * imu.accel_var_m2ps4
    gyro_cov = np.eye(3).reshape(-1) * imu.gyro_var_rad2ps2
    for i, t_ns in enumerate(imu.t_ns.tolist()):
        msg = Imu(
            header=rosmsg.header(store, t_ns, imu.frame_id),
            orientation=Quat(0.0, 0.0, 0.0, 0.0),
            orientation_covariance=orientation_cov,
            angular_velocity=Vec(*imu.gyro_radps[i].tolist()),
            angular_velocity_covariance=gyro_cov,
            linear_acceleration=Vec(*imu.accel_mps2[i].tolist()),
            linear_acceleration_covariance=accel_cov,
        )
        yield t_ns, 1, serialize(msg)


def camera_info(store: Typestore, camera: CameraCalibration, t_ns: int, right: bool) -> object:
    """``sensor_msgs/msg/CameraInfo`` of a rectified pair: D zeros, R identity, right P[3] = -fx*b."""
    K = camera.K
    P = np.zeros((3, 4))
    P[:, :3] = K
    if right:
        P[0, 3] = -K[0, 0] * camera.baseline_m
    T = store.types
    return T[rosmsg.CAMERA_INFO](
        header=rosmsg.header(store, t_ns, camera.right_frame_id if right else camera.left_frame_id),
        height=camera.height,
        width=camera.width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=K.reshape(-1).copy(),
        r=np.eye(3).reshape(-1),
        p=P.reshape(-1),
        binning_x=0,
        binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](0, 0, 0, 0, False),
    )


def _stereo(
    stereo: StereoSequence, cam: CameraCalibration, store: Typestore, image_format: ImageFormat, png_level: int
) -> Iterator[_Item]:
    info = _cdr(store, rosmsg.CAMERA_INFO)
    image = _image_serializer(store, image_format, png_level)
    for frame in stereo:
        _check_size(frame, cam)
        t_ns = frame.t_ns
        yield t_ns, 2, image(frame.left, t_ns, cam.left_frame_id)
        yield t_ns, 3, image(frame.right, t_ns, cam.right_frame_id)
        yield t_ns, 4, info(camera_info(store, cam, t_ns, right=False))
        yield t_ns, 5, info(camera_info(store, cam, t_ns, right=True))


def _check_size(frame: StereoFrame, cam: CameraCalibration) -> None:
    if frame.left.shape != (cam.height, cam.width):
        raise DatasetError(
            f"stereo frame at {frame.t_ns} ns: image {frame.left.shape}, camera_info says "
            f"({cam.height}, {cam.width})"
        )


def _image_serializer(
    store: Typestore, image_format: ImageFormat, png_level: int
) -> Callable[[np.ndarray, int, str], bytes]:
    T = store.types
    if image_format == "png":
        serialize = _cdr(store, rosmsg.COMPRESSED_IMAGE)

        def png(img: np.ndarray, t_ns: int, frame_id: str) -> bytes:
            ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, png_level])
            if not ok:
                raise DatasetError(f"PNG encoding failed for the image at {t_ns} ns ({frame_id})")
            msg = T[rosmsg.COMPRESSED_IMAGE](
                header=rosmsg.header(store, t_ns, frame_id), format=PNG_FORMAT, data=buf.reshape(-1)
            )
            return serialize(msg)

        return png
    serialize = _cdr(store, rosmsg.IMAGE)

    def raw(img: np.ndarray, t_ns: int, frame_id: str) -> bytes:
        h, w = img.shape
        msg = T[rosmsg.IMAGE](
            header=rosmsg.header(store, t_ns, frame_id),
            height=h,
            width=w,
            encoding="mono8",
            is_bigendian=0,
            step=w,
            data=np.ascontiguousarray(img).reshape(-1),
        )
        return serialize(msg)

    return raw


def _joints(
    store: Typestore,
    rank: int,
    t_ns_all: np.ndarray,
    names: tuple[str, ...],
    position_rad: np.ndarray,
    velocity_radps: np.ndarray | None,
    effort_a: np.ndarray | None,
) -> Iterator[_Item]:
    """JointState messages; commands leave velocity and effort empty (goal positions only)."""
    JointState = store.types[rosmsg.JOINT_STATE]
    serialize = _cdr(store, rosmsg.JOINT_STATE)
    name_list = list(names)
    empty = np.zeros(0)
    for i, t_ns in enumerate(t_ns_all.tolist()):
        msg = JointState(
            header=rosmsg.header(store, t_ns, ""),
            name=name_list,
            position=position_rad[i].copy(),
            velocity=empty if velocity_radps is None else velocity_radps[i].copy(),
            effort=empty if effort_a is None else effort_a[i].copy(),
        )
        yield t_ns, rank, serialize(msg)


class _BatteryConstants(Protocol):
    """The ``sensor_msgs/msg/BatteryState`` constants this writer uses."""

    POWER_SUPPLY_STATUS_DISCHARGING: int
    POWER_SUPPLY_HEALTH_UNKNOWN: int
    POWER_SUPPLY_TECHNOLOGY_LIPO: int


def _battery(recording: TrialRecording, store: Typestore) -> Iterator[_Item]:
    Battery = store.types[rosmsg.BATTERY_STATE]
    # rosbags generates the message class with the .msg constants as class attributes; its
    # MsgType protocol does not declare them
    consts = cast(_BatteryConstants, Battery)
    serialize = _cdr(store, rosmsg.BATTERY_STATE)
    bat = recording.battery
    nan = float("nan")  # REP / message doc: unmeasured quantities are NaN
    for t_ns, volts in zip(bat.t_ns.tolist(), bat.voltage_v.tolist(), strict=True):
        msg = Battery(
            header=rosmsg.header(store, t_ns, bat.frame_id),
            voltage=volts,
            temperature=nan,
            current=nan,
            charge=nan,
            capacity=nan,
            design_capacity=nan,
            percentage=nan,
            power_supply_status=consts.POWER_SUPPLY_STATUS_DISCHARGING,
            power_supply_health=consts.POWER_SUPPLY_HEALTH_UNKNOWN,
            power_supply_technology=consts.POWER_SUPPLY_TECHNOLOGY_LIPO,
            present=True,
            cell_voltage=np.zeros(0, dtype=np.float32),
            cell_temperature=np.zeros(0, dtype=np.float32),
            location="",
            serial_number="",
        )
        yield t_ns, 8, serialize(msg)


def _poses(poses: PoseStream, store: Typestore, rank: int) -> Iterator[_Item]:
    T = store.types
    PoseStamped, Pose = T[rosmsg.POSE_STAMPED], T["geometry_msgs/msg/Pose"]
    Point, Quat = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    serialize = _cdr(store, rosmsg.POSE_STAMPED)
    pos, quat = poses.position_m.tolist(), poses.quat_xyzw.tolist()
    for i, t_ns in enumerate(poses.t_ns.tolist()):
        msg = PoseStamped(
            header=rosmsg.header(store, t_ns, poses.frame_id),
            pose=Pose(position=Point(*pos[i]), orientation=Quat(*quat[i])),
        )
        yield t_ns, rank, serialize(msg)


def _contacts(contacts: ContactStream, store: Typestore, rank: int) -> Iterator[_Item]:
    LinkContacts = store.types[rosmsg.LINK_CONTACTS]
    serialize = _cdr(store, rosmsg.LINK_CONTACTS)
    names = list(contacts.link_names)
    for i, t_ns in enumerate(contacts.t_ns.tolist()):
        msg = LinkContacts(
            header=rosmsg.header(store, t_ns, contacts.frame_id),
            link_names=names,
            in_contact=contacts.in_contact[i].copy(),
            normal_force=contacts.normal_force_n[i].copy(),
        )
        yield t_ns, rank, serialize(msg)


def _points(points: PointStream, store: Typestore, rank: int) -> Iterator[_Item]:
    T = store.types
    PointStamped, Point = T[rosmsg.POINT_STAMPED], T["geometry_msgs/msg/Point"]
    serialize = _cdr(store, rosmsg.POINT_STAMPED)
    for t_ns, xyz in zip(points.t_ns.tolist(), points.position_m.tolist(), strict=True):
        msg = PointStamped(header=rosmsg.header(store, t_ns, points.frame_id), point=Point(*xyz))
        yield t_ns, rank, serialize(msg)


def _joint_truth(joints: JointTruthStream, store: Typestore, rank: int) -> Iterator[_Item]:
    """Servo truth as JointState: shaft angle (rad), shaft rate (rad/s), output torque (N m)."""
    return _joints(store, rank, joints.t_ns, joints.names, joints.position_rad, joints.velocity_radps,
                   joints.effort_nm)
