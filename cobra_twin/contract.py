"""What the field-log contract (``shared/field-log-contract.md``, v1.1) fixes, in one place.

Topic names and message types by role, the units the tables carry, and the physical
constants every stage must agree on. A bottom-layer module: it imports nothing of the
package, so the twin, the synthetic-log writers, ingest and the analysis all read the
same values (before, gravity was 9.81 in the twin against 9.80665 in the synthetic IMU).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import NamedTuple

#: Standard gravity (m/s^2, ISO 80000-3). The twin, the IMU model and the filter all use it.
GRAVITY_MPS2 = 9.80665

#: Nominal pack voltage (V): one 4S LiPo per module, ~14.8 V (contract, "Topics").
NOMINAL_PACK_VOLTAGE_V = 14.8


class ContractTopic(NamedTuple):
    """One default topic of the field-log contract and the message type it carries."""

    topic: str
    msgtype: str


IMU = "sensor_msgs/msg/Imu"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
BATTERY_STATE = "sensor_msgs/msg/BatteryState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"
LINK_CONTACTS = "cobra_msgs/msg/LinkContacts"

#: Role -> the contract's default topic and type. Ingest maps a log's own names onto these
#: roles (``ingest.topic_map``); the synthetic-log writers write exactly these.
TOPICS: Mapping[str, ContractTopic] = MappingProxyType({
    "tf_static": ContractTopic("/tf_static", TF_MESSAGE),
    "tf": ContractTopic("/tf", TF_MESSAGE),
    "robot_description": ContractTopic("/robot_description", STRING),
    "imu": ContractTopic("/camera/imu", IMU),
    "left_image": ContractTopic("/camera/infra1/image_rect_raw", IMAGE),
    "right_image": ContractTopic("/camera/infra2/image_rect_raw", IMAGE),
    "left_camera_info": ContractTopic("/camera/infra1/camera_info", CAMERA_INFO),
    "right_camera_info": ContractTopic("/camera/infra2/camera_info", CAMERA_INFO),
    "joint_states": ContractTopic("/joint_states", JOINT_STATE),
    "joint_commands": ContractTopic("/joint_commands", JOINT_STATE),
    "battery": ContractTopic("/battery_state", BATTERY_STATE),
    "mocap": ContractTopic("/mocap/pose", POSE_STAMPED),
    "odometry": ContractTopic("/odom", ODOMETRY),
    # simulated logs only, for scoring: nothing but evaluation code may read these
    "groundtruth_head_pose": ContractTopic("/groundtruth/head_pose", POSE_STAMPED),
    "groundtruth_contacts": ContractTopic("/groundtruth/contacts", LINK_CONTACTS),
    "groundtruth_com": ContractTopic("/groundtruth/com", POINT_STAMPED),
    "groundtruth_joint_states": ContractTopic("/groundtruth/joint_states", JOINT_STATE),
})

#: Prefix of every ground-truth topic.
GROUNDTRUTH_PREFIX = "/groundtruth/"

#: Suffix image_transport appends for the compressed variant of an image topic.
COMPRESSED_SUFFIX = "/compressed"

#: Name of the MCAP metadata record with the trial's description (contract, "Trial metadata").
TRIAL_METADATA_NAME = "cobra_trial"
