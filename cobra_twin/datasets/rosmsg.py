"""Message types of the field-log contract: typestores, schema texts, topic table.

Topic names and types come from :mod:`cobra_twin.contract` (one place for what the
contract fixes); the ``TOPIC_*`` names here are the writers' handles on them.

The ROS 2 side uses rosbags' Humble store plus the custom ``cobra_msgs/msg/LinkContacts``
(shipped as ``cobra_twin/datasets/msg/LinkContacts.msg``); the ROS 1 side uses the Noetic
store (``Header.seq``, ``CameraInfo.K``...) plus the same custom type, so ROS 1 bags carry
the definitions and md5 sums a ROS 1 tool expects.
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from cobra_twin import contract
from cobra_twin.errors import DatasetError

if TYPE_CHECKING:  # rosbags defines its message protocol for type checkers only
    from rosbags.typesys.store import MsgType

#: Message types (re-exported from :mod:`cobra_twin.contract`, where the contract fixes them).
LINK_CONTACTS = contract.LINK_CONTACTS
IMU = contract.IMU
IMAGE = contract.IMAGE
COMPRESSED_IMAGE = contract.COMPRESSED_IMAGE
CAMERA_INFO = contract.CAMERA_INFO
TF_MESSAGE = contract.TF_MESSAGE
JOINT_STATE = contract.JOINT_STATE
BATTERY_STATE = contract.BATTERY_STATE
POSE_STAMPED = contract.POSE_STAMPED
POINT_STAMPED = contract.POINT_STAMPED

#: mcap schema encoding of ROS 2 ``.msg`` definitions.
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"

#: One default topic and its type (the contract's own record type).
ContractTopic = contract.ContractTopic

#: Default topics (field-log contract, "Topics"), by the names the writers use.
TOPIC_TF_STATIC = contract.TOPICS["tf_static"]
TOPIC_IMU = contract.TOPICS["imu"]
TOPIC_LEFT_IMAGE = contract.TOPICS["left_image"]
TOPIC_RIGHT_IMAGE = contract.TOPICS["right_image"]
TOPIC_LEFT_INFO = contract.TOPICS["left_camera_info"]
TOPIC_RIGHT_INFO = contract.TOPICS["right_camera_info"]
TOPIC_JOINT_STATES = contract.TOPICS["joint_states"]
TOPIC_JOINT_COMMANDS = contract.TOPICS["joint_commands"]
TOPIC_BATTERY = contract.TOPICS["battery"]
TOPIC_MOCAP = contract.TOPICS["mocap"]
TOPIC_GT_HEAD_POSE = contract.TOPICS["groundtruth_head_pose"]
TOPIC_GT_CONTACTS = contract.TOPICS["groundtruth_contacts"]
TOPIC_GT_COM = contract.TOPICS["groundtruth_com"]
TOPIC_GT_JOINT_STATES = contract.TOPICS["groundtruth_joint_states"]

#: Suffix image_transport appends for the compressed variant of an image topic.
COMPRESSED_SUFFIX = contract.COMPRESSED_SUFFIX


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
