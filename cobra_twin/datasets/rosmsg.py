"""Message types of the field-log contract: typestores, schema texts, topic table.

The ROS 2 side uses rosbags' Humble store plus the custom ``cobra_msgs/msg/LinkContacts``
(shipped as ``cobra_twin/datasets/msg/LinkContacts.msg``); the ROS 1 side uses the Noetic
store (``Header.seq``, ``CameraInfo.K``...) plus the same custom type, so ROS 1 bags carry
the definitions and md5 sums a ROS 1 tool expects.
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING, NamedTuple

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from cobra_twin.errors import DatasetError

if TYPE_CHECKING:  # rosbags defines its message protocol for type checkers only
    from rosbags.typesys.store import MsgType

LINK_CONTACTS = "cobra_msgs/msg/LinkContacts"
IMU = "sensor_msgs/msg/Imu"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
JOINT_STATE = "sensor_msgs/msg/JointState"
BATTERY_STATE = "sensor_msgs/msg/BatteryState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"

#: mcap schema encoding of ROS 2 ``.msg`` definitions.
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"


class ContractTopic(NamedTuple):
    """One default topic of the field-log contract and the message type it carries."""

    topic: str
    msgtype: str


#: Default topics (field-log contract v1, "Topics"), in the order the writer registers them.
TOPIC_TF_STATIC = ContractTopic("/tf_static", TF_MESSAGE)
TOPIC_IMU = ContractTopic("/camera/imu", IMU)
TOPIC_LEFT_IMAGE = ContractTopic("/camera/infra1/image_rect_raw", IMAGE)
TOPIC_RIGHT_IMAGE = ContractTopic("/camera/infra2/image_rect_raw", IMAGE)
TOPIC_LEFT_INFO = ContractTopic("/camera/infra1/camera_info", CAMERA_INFO)
TOPIC_RIGHT_INFO = ContractTopic("/camera/infra2/camera_info", CAMERA_INFO)
TOPIC_JOINT_STATES = ContractTopic("/joint_states", JOINT_STATE)
TOPIC_JOINT_COMMANDS = ContractTopic("/joint_commands", JOINT_STATE)
TOPIC_BATTERY = ContractTopic("/battery_state", BATTERY_STATE)
TOPIC_MOCAP = ContractTopic("/mocap/pose", POSE_STAMPED)
TOPIC_GT_HEAD_POSE = ContractTopic("/groundtruth/head_pose", POSE_STAMPED)
TOPIC_GT_CONTACTS = ContractTopic("/groundtruth/contacts", LINK_CONTACTS)

#: Suffix image_transport appends for the compressed variant of an image topic.
COMPRESSED_SUFFIX = "/compressed"


def link_contacts_definition() -> str:
    """Text of the shipped ``cobra_msgs/msg/LinkContacts`` ``.msg`` file."""
    try:
        return (resources.files("cobra_twin.datasets") / "msg" / "LinkContacts.msg").read_text(encoding="utf-8")
    except OSError as err:
        raise DatasetError(
            "cobra_twin/datasets/msg/LinkContacts.msg is missing from the installed package; "
            "reinstall cobra-twin (pip install -e .)"
        ) from err


def _with_custom_types(store: Typestore) -> Typestore:
    types = get_types_from_msg(link_contacts_definition(), LINK_CONTACTS)
    types.pop("std_msgs/msg/Header", None)  # keep the store's own Header (ROS 1 has seq)
    store.register(types)
    return store


def ros2_typestore() -> Typestore:
    """A fresh ROS 2 Humble typestore with ``cobra_msgs/msg/LinkContacts`` registered."""
    return _with_custom_types(get_typestore(Stores.ROS2_HUMBLE))


def ros1_typestore() -> Typestore:
    """A fresh ROS 1 Noetic typestore with ``cobra_msgs/msg/LinkContacts`` registered."""
    return _with_custom_types(get_typestore(Stores.ROS1_NOETIC))


def ros2_schema(store: Typestore, msgtype: str) -> str:
    """Concatenated ``ros2msg`` definition of ``msgtype`` and its dependencies (as rosbag2 stores it).

    Raises
    ------
    DatasetError
        If ``msgtype`` is not in ``store``.
    """
    if msgtype not in store.fielddefs:
        raise DatasetError(f"message type {msgtype!r} is not in the ROS 2 typestore")
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text


def ros1_definition(store: Typestore, msgtype: str) -> tuple[str, str]:
    """ROS 1 ``message_definition`` text and md5sum of ``msgtype``.

    Raises
    ------
    DatasetError
        If ``msgtype`` is not in ``store``.
    """
    if msgtype not in store.fielddefs:
        raise DatasetError(f"message type {msgtype!r} is not in the ROS 1 typestore")
    return store.generate_msgdef(msgtype, ros_version=1)


def stamp(store: Typestore, t_ns: int) -> MsgType:
    """``builtin_interfaces/msg/Time`` for an int64 nanosecond stamp (sec, nanosec split)."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def header(store: Typestore, t_ns: int, frame_id: str) -> MsgType:
    """ROS 2 ``std_msgs/msg/Header`` (no ``seq``)."""
    return store.types["std_msgs/msg/Header"](stamp=stamp(store, t_ns), frame_id=frame_id)


#: rmw's "infinite" duration as rosbag2 (Iron and later) writes it into offered_qos_profiles.
_QOS_INFINITE = QosTime(9223372036, 854775807)


def qos_profiles(latched: bool) -> list[Qos]:
    """The offered QoS a recorder stores for a topic: reliable, and transient_local when latched.

    History is UNKNOWN and depth 0 because a recorder only sees the publisher's offered profile.
    """
    durability = QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE
    return [
        Qos(
            QosHistory.UNKNOWN,
            0,
            QosReliability.RELIABLE,
            durability,
            _QOS_INFINITE,
            _QOS_INFINITE,
            QosLiveliness.AUTOMATIC,
            _QOS_INFINITE,
            avoid_ros_namespace_conventions=False,
        )
    ]


def qos_yaml(latched: bool) -> str:
    """``offered_qos_profiles`` text exactly as rosbag2's MCAP storage writes channel metadata.

    Block-style YAML with rmw enum integers in rosbag2's key order (durability 1 =
    transient_local, 2 = volatile); rosbags ``parse_qos`` and ros2 bag both read it.
    """
    lines = []
    for q in qos_profiles(latched):
        lines += [
            f"- history: {q.history.value}",
            f"  depth: {q.depth}",
            f"  reliability: {q.reliability.value}",
            f"  durability: {q.durability.value}",
        ]
        for name, value in (("deadline", q.deadline), ("lifespan", q.lifespan)):
            lines += [f"  {name}:", f"    sec: {value.sec}", f"    nsec: {value.nsec}"]
        lines += [f"  liveliness: {q.liveliness.value}", "  liveliness_lease_duration:"]
        lines += [f"    sec: {q.liveliness_lease_duration.sec}", f"    nsec: {q.liveliness_lease_duration.nsec}"]
        lines.append(f"  avoid_ros_namespace_conventions: {'true' if q.avoid_ros_namespace_conventions else 'false'}")
    return "\n".join(lines)
