"""TopicMap: contract defaults, YAML overrides, type-based fallback and ambiguity."""

from __future__ import annotations

from pathlib import Path

import pytest

from cobra_twin.errors import AmbiguousTopicError, ConfigError
from cobra_twin.ingest import DEFAULT_TOPICS, ROLES, TopicMap

IMU = "sensor_msgs/msg/Imu"


def test_defaults_are_the_contract_topics() -> None:
    tm = TopicMap.default()
    assert set(tm.topics) == set(ROLES)
    assert tm.topics["imu"] == "/camera/imu" and tm.topics["joint_states"] == "/joint_states"
    assert tm.topics["left_image"] == "/camera/infra1/image_rect_raw"
    assert DEFAULT_TOPICS["groundtruth_contacts"] == "/groundtruth/contacts"


def test_yaml_overrides(tmp_path: Path) -> None:
    f = tmp_path / "map.yaml"
    f.write_text("topics:\n  imu: /imu/data\n  joint_states: /dxl/joints\n")
    tm = TopicMap.from_yaml(f)
    assert tm.topics["imu"] == "/imu/data" and tm.topics["battery"] == "/battery_state"
    assert tm.explicit == frozenset({"imu", "joint_states"})
    f.write_text("elbow: /x\n")
    with pytest.raises(ConfigError, match="elbow"):
        TopicMap.from_yaml(f)
    f.write_text("[1, 2")
    with pytest.raises(ConfigError, match="cannot read"):
        TopicMap.from_yaml(f)


def test_single_topic_of_the_type_is_used_and_noted() -> None:
    roles, notes = TopicMap.default().resolve({"/imu/data": IMU, "/odom": "nav_msgs/msg/Odometry"})
    assert roles == {"imu": "/imu/data", "odometry": "/odom"}
    assert len(notes) == 1 and "/imu/data" in notes[0] and "/camera/imu" in notes[0]


def test_several_topics_of_the_type_stop_with_the_list_when_required() -> None:
    with pytest.raises(AmbiguousTopicError) as err:
        TopicMap.default().resolve({"/imu/a": IMU, "/imu/b": IMU}, required=("imu",))
    assert "/imu/a" in str(err.value) and "/imu/b" in str(err.value)
    # not required (e.g. `inspect`): the role stays unassigned and a note lists the candidates
    roles, notes = TopicMap.default().resolve({"/imu/a": IMU, "/imu/b": IMU})
    assert "imu" not in roles
    assert len(notes) == 1 and "/imu/a" in notes[0] and "/imu/b" in notes[0]
    roles, _ = TopicMap.from_dict({"imu": "/imu/b"}).resolve({"/imu/a": IMU, "/imu/b": IMU})
    assert roles["imu"] == "/imu/b"


def test_explicit_role_is_never_substituted_and_shared_types_not_guessed() -> None:
    roles, notes = TopicMap.from_dict({"imu": "/gone"}).resolve({"/imu/data": IMU})
    assert "imu" not in roles and notes == []
    pose = "geometry_msgs/msg/PoseStamped"
    roles, _ = TopicMap.default().resolve({"/vicon/pose": pose})
    assert "mocap" not in roles and "groundtruth_head_pose" not in roles


def test_defaults_and_types_come_from_the_contract() -> None:
    from cobra_twin.contract import TOPICS
    from cobra_twin.ingest.topic_map import ROLE_TYPES

    assert DEFAULT_TOPICS["groundtruth_com"] == "/groundtruth/com"
    assert DEFAULT_TOPICS["groundtruth_joint_states"] == "/groundtruth/joint_states"
    assert DEFAULT_TOPICS["robot_description"] == "/robot_description"
    assert ROLE_TYPES["groundtruth_com"] == frozenset({"geometry_msgs/msg/PointStamped"})
    assert ROLE_TYPES["robot_description"] == frozenset({"std_msgs/msg/String"})
    assert ROLE_TYPES["left_image"] == frozenset(
        {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"})
    for role in ROLES:
        assert DEFAULT_TOPICS[role] == TOPICS[role].topic
        assert TOPICS[role].msgtype in ROLE_TYPES[role]


def test_new_roles_resolve_at_their_defaults_and_are_never_guessed() -> None:
    js, point, text = ("sensor_msgs/msg/JointState", "geometry_msgs/msg/PointStamped",
                       "std_msgs/msg/String")
    roles, notes = TopicMap.default().resolve({
        "/joint_states": js, "/groundtruth/joint_states": js, "/groundtruth/com": point,
        "/robot_description": text})
    assert roles == {"joint_states": "/joint_states",
                     "groundtruth_joint_states": "/groundtruth/joint_states",
                     "groundtruth_com": "/groundtruth/com",
                     "robot_description": "/robot_description"}
    assert notes == []
    # generic types elsewhere are not taken for the robot description or the COM truth
    roles, notes = TopicMap.default().resolve({"/chatter": text, "/clicked_point": point})
    assert roles == {} and notes == []


def test_a_sensor_role_never_falls_back_on_a_ground_truth_topic() -> None:
    js = "sensor_msgs/msg/JointState"
    roles, notes = TopicMap.from_dict({"groundtruth_joint_states": "/gt/js"}).resolve(
        {"/groundtruth/joint_states": js})
    assert "joint_states" not in roles and "groundtruth_joint_states" not in roles
    assert notes == []
    roles, _ = TopicMap.default().resolve({"/dxl/joints": js})
    assert roles == {"joint_states": "/dxl/joints"}
