"""Real logs re-written as if their IMU were mounted otherwise (a known rotation and lever arm).

The IMU of robot_localization's ``test2.bag`` sits at ``base_link``. :func:`remount_imu` writes
the same run as a ROS 1 bag whose IMU is in another frame, ``T_body_imu`` from the body:

- rate ``w_i = R_ib w_b``; specific force at the IMU point
  ``f_i = R_ib (f_b + dw_b x r + w_b x (w_b x r))`` (``r`` the IMU's position in the body,
  ``dw_b`` by central differences of the rate);
- orientation of the IMU frame ``q_w_i = q_w_b q_b_i`` (REP 145: the orientation is the IMU
  frame's; its covariance is about the world axes, so it stays as logged);
- rate and acceleration covariances rotated;
- optionally ``/tf_static`` with ``body_frame -> imu_frame``.

Everything else (the odometry) is copied as it is.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

IMU_TOPIC = "/imu/data"


def _cov(R, c):
    return (R @ np.asarray(c, float).reshape(3, 3) @ R.T).reshape(9)


def remount_imu(src: Path, dst: Path, T_body_imu: np.ndarray, *, imu_frame: str, body_frame: str = "base_link",
                tf_static: bool = True) -> Path:
    """``src`` with its IMU moved to ``T_body_imu`` (4, 4), written to ``dst`` (a ROS 1 bag)."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    # ROS 1's store has no tf2_msgs: its one-field definition, as tf2_msgs/msg/TFMessage.msg has it
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = ts.types
    R_bi, r = np.asarray(T_body_imu)[:3, :3], np.asarray(T_body_imu)[:3, 3]
    R_ib = R_bi.T
    q_bi = Rotation.from_matrix(R_bi)
    with AnyReader([src]) as reader:
        msgs = [(c.topic, c.msgtype, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    imu = [m for topic, _, _, m in msgs if topic == IMU_TOPIC]
    t_s = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in imu])
    w_b = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in imu])
    dw_b = np.gradient(w_b, t_s, axis=0)
    with Writer(dst) as w:
        conns = {}
        for topic, msgtype, _, _ in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
        if tf_static:
            conn = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts, latching=1)
            q = q_bi.as_quat()
            tf = T["geometry_msgs/msg/TransformStamped"](
                header=T["std_msgs/msg/Header"](seq=0, stamp=imu[0].header.stamp, frame_id=body_frame),
                child_frame_id=imu_frame,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](*r.tolist()),
                    rotation=T["geometry_msgs/msg/Quaternion"](*q.tolist())))
            first_t = min(t for _, _, t, _ in msgs)
            w.write(conn, first_t, ts.serialize_ros1(T["tf2_msgs/msg/TFMessage"](transforms=[tf]),
                                                      "tf2_msgs/msg/TFMessage"))
        k = 0
        for topic, msgtype, t, m in msgs:
            if topic == IMU_TOPIC:
                a_b = np.array([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
                wb = w_b[k]
                f_i = R_ib @ (a_b + np.cross(dw_b[k], r) + np.cross(wb, np.cross(wb, r)))
                w_i = R_ib @ wb
                o = m.orientation
                q_wi = (Rotation.from_quat([o.x, o.y, o.z, o.w]) * q_bi).as_quat()
                V, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
                m = T["sensor_msgs/msg/Imu"](
                    header=T["std_msgs/msg/Header"](seq=m.header.seq, stamp=m.header.stamp, frame_id=imu_frame),
                    orientation=Q(*q_wi.tolist()), orientation_covariance=np.asarray(m.orientation_covariance),
                    angular_velocity=V(*w_i.tolist()),
                    angular_velocity_covariance=_cov(R_ib, m.angular_velocity_covariance),
                    linear_acceleration=V(*f_i.tolist()),
                    linear_acceleration_covariance=_cov(R_ib, m.linear_acceleration_covariance))
                k += 1
            w.write(conns[topic], t, ts.serialize_ros1(m, msgtype))
    return dst


def transform_yaml(T: np.ndarray) -> dict[str, list[float]]:
    """A 4x4 as the calibration file's ``{translation_m, quat_xyzw}``."""
    return {"translation_m": np.asarray(T)[:3, 3].tolist(),
            "quat_xyzw": Rotation.from_matrix(np.asarray(T)[:3, :3]).as_quat().tolist()}


def write_calibration(path: Path, T_body_imu: np.ndarray, *, imu_frame: str, body_frame: str = "base_link") -> Path:
    """A calibration file giving only the mount (written by hand, as a user would)."""
    doc = {"body_frame": body_frame, "imu": {"frame": imu_frame, "T_body_imu": transform_yaml(T_body_imu)}}
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return path
