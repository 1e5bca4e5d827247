"""Message objects -> table rows, one function per supported message type.

Rows are dicts of unit-suffixed columns; every row gets ``t_ns`` (the header stamp,
or the log time for types without a header) and ``log_t_ns`` from the caller.
Column names follow COMMON.md ("ingest" section). Joint effort of COBRA joints is the
servo's present current in A (field-log contract), hence ``i_XX_a``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from functools import lru_cache
from typing import Any

Row = dict[str, Any]
RowFn = Callable[[Any], list[Row]]

_COBRA_JOINT = re.compile(r"^joint_(\d\d)$")
_LINK = re.compile(r"^link_(\d\d)$")

IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"})


def stamp_ns(header: Any) -> int:
    """Header stamp in int64 ns (ROS 2 ``nanosec``, ROS 1/JSON ``nsec`` both accepted)."""
    st = header.stamp
    nsec: Any = getattr(st, "nanosec", None)
    if nsec is None:
        nsec = getattr(st, "nsec", 0)
    return int(st.sec) * 1_000_000_000 + int(nsec)


def _pose(p: Any) -> Row:
    return {
        "x_m": float(p.position.x), "y_m": float(p.position.y), "z_m": float(p.position.z),
        "qx": float(p.orientation.x), "qy": float(p.orientation.y),
        "qz": float(p.orientation.z), "qw": float(p.orientation.w),
    }


def _imu(m: Any) -> list[Row]:
    a, w, q = m.linear_acceleration, m.angular_velocity, m.orientation
    row: Row = {
        "t_ns": stamp_ns(m.header),
        "ax_mps2": float(a.x), "ay_mps2": float(a.y), "az_mps2": float(a.z),
        "wx_radps": float(w.x), "wy_radps": float(w.y), "wz_radps": float(w.z),
    }
    row["frame_id"] = str(m.header.frame_id)
    # covariance diagonals as the message gives them: 0 (REP 145: unknown) and -1 (not
    # measured) are kept, the estimator reads them so
    row.update(_diag(getattr(m, "linear_acceleration_covariance", None), "var_a{}_m2ps4"))
    row.update(_diag(getattr(m, "angular_velocity_covariance", None), "var_w{}_rad2ps2"))
    cov = getattr(m, "orientation_covariance", None)
    # REP 145: orientation_covariance[0] == -1 means "no orientation estimate"
    filled = not (cov is not None and len(cov) and float(cov[0]) == -1.0)
    if filled and any(float(v) != 0.0 for v in (q.x, q.y, q.z, q.w)):
        row.update(qx=float(q.x), qy=float(q.y), qz=float(q.z), qw=float(q.w))
        row.update(_diag(cov, "var_r{}_rad2"))
    return [row]


def _diag(cov: Any, pattern: str, n: int = 3) -> Row:
    """The diagonal of a row-major ``n`` x ``n`` covariance as ``pattern.format(axis)`` columns
    (0.0 where the message has no such field)."""
    values = [] if cov is None else [float(v) for v in cov]
    if len(values) != n * n:
        values = [0.0] * (n * n)
    return {pattern.format(ax): values[k * (n + 1)] for k, ax in enumerate("xyz"[:n])}


@lru_cache(maxsize=4096)
def joint_key(name: str) -> str:
    """Column stem of a joint: '01' for COBRA's ``joint_01``, else the name itself."""
    m = _COBRA_JOINT.match(name)
    return m.group(1) if m else name


@lru_cache(maxsize=4096)
def _joint_columns(name: str) -> tuple[str, str, str]:
    key = joint_key(name)
    effort = f"i_{key}_a" if key != name else f"effort_{key}"
    return f"q_{key}_rad", f"dq_{key}_radps", effort


def _joint_states(m: Any) -> list[Row]:
    row: Row = {"t_ns": stamp_ns(m.header)}
    names = [_joint_columns(str(n)) for n in m.name]
    for values, col in ((m.position, 0), (m.velocity, 1), (m.effort, 2)):
        for cols, v in zip(names, values.tolist() if hasattr(values, "tolist") else values):
            row[cols[col]] = float(v)
    return [row]


def _joint_truth(m: Any) -> list[Row]:
    """Servo truth (``/groundtruth/joint_states``): effort is the output torque in N m, not a current."""
    row: Row = {"t_ns": stamp_ns(m.header)}
    for values, stem, unit in ((m.position, "q", "rad"), (m.velocity, "dq", "radps"), (m.effort, "tau", "nm")):
        for name, v in zip(m.name, values.tolist() if hasattr(values, "tolist") else values):
            row[f"{stem}_{joint_key(str(name))}_{unit}"] = float(v)
    return [row]


def _joint_commands(m: Any) -> list[Row]:
    row: Row = {"t_ns": stamp_ns(m.header)}
    for name, v in zip(m.name, list(m.position)):
        row[f"qcmd_{joint_key(str(name))}_rad"] = float(v)
    return [row]


def _pose_stamped(m: Any) -> list[Row]:
    return [{"t_ns": stamp_ns(m.header), **_pose(m.pose)}]


def _point_stamped(m: Any) -> list[Row]:
    p = m.point
    return [{"t_ns": stamp_ns(m.header), "x_m": float(p.x), "y_m": float(p.y), "z_m": float(p.z)}]


def _pose_cov(m: Any) -> list[Row]:
    return [{"t_ns": stamp_ns(m.header), **_pose(m.pose.pose)}]


def _odometry(m: Any) -> list[Row]:
    v, w = m.twist.twist.linear, m.twist.twist.angular
    return [{
        "t_ns": stamp_ns(m.header), "frame_id": str(m.header.frame_id),
        "child_frame_id": str(m.child_frame_id), **_pose(m.pose.pose),
        "vx_mps": float(v.x), "vy_mps": float(v.y), "vz_mps": float(v.z),
        "wx_radps": float(w.x), "wy_radps": float(w.y), "wz_radps": float(w.z),
        **_twist_variances(getattr(m.twist, "covariance", None)),
    }]


def _twist_variances(cov: Any) -> Row:
    """Linear-velocity variances of a 6 x 6 twist covariance (vx, vy, vz; m^2/s^2)."""
    values = [] if cov is None else [float(v) for v in cov]
    if len(values) != 36:
        values = [0.0] * 36
    return {f"var_v{ax}_m2ps2": values[7 * k] for k, ax in enumerate("xyz")}


def _tf(m: Any) -> list[Row]:
    rows = []
    for tr in m.transforms:
        t, r = tr.transform.translation, tr.transform.rotation
        rows.append({
            "t_ns": stamp_ns(tr.header), "parent": str(tr.header.frame_id),
            "child": str(tr.child_frame_id),
            "x_m": float(t.x), "y_m": float(t.y), "z_m": float(t.z),
            "qx": float(r.x), "qy": float(r.y), "qz": float(r.z), "qw": float(r.w),
        })
    return rows


#: Columns whose message definition says NaN means "not measured": not a defect.
NAN_MEANS_UNKNOWN: dict[str, frozenset[str]] = {
    "sensor_msgs/msg/BatteryState": frozenset({"current_a", "percentage"}),
}


def _battery(m: Any) -> list[Row]:
    return [{
        "t_ns": stamp_ns(m.header), "voltage_v": float(m.voltage),
        "current_a": float(m.current), "percentage": float(m.percentage),
    }]


def _camera_info(m: Any) -> list[Row]:
    k = [float(v) for v in (m.k if hasattr(m, "k") else m.K)]
    p = [float(v) for v in (m.p if hasattr(m, "p") else m.P)]
    row: Row = {"t_ns": stamp_ns(m.header), "frame_id": str(m.header.frame_id),
                "width": int(m.width), "height": int(m.height)}
    row.update({f"k_{i}": v for i, v in enumerate(k)})
    row.update({f"p_{i}": v for i, v in enumerate(p)})
    return [row]


@lru_cache(maxsize=4096)
def _link_columns(name: str) -> tuple[str, str]:
    mm = _LINK.match(name)
    key = mm.group(1) if mm else name
    return f"contact_{key}", f"fn_{key}_n"


def _contacts(m: Any) -> list[Row]:
    row: Row = {"t_ns": stamp_ns(m.header)}
    names = [_link_columns(str(n)) for n in m.link_names]
    contact = m.in_contact.tolist() if hasattr(m.in_contact, "tolist") else list(m.in_contact)
    forces = m.normal_force.tolist() if hasattr(m.normal_force, "tolist") else list(m.normal_force)
    for k, (c_col, f_col) in enumerate(names):
        row[c_col] = bool(contact[k]) if k < len(contact) else False
        if k < len(forces):
            row[f_col] = float(forces[k])
    return [row]


def _magnetic(m: Any) -> list[Row]:
    f = m.magnetic_field
    return [{"t_ns": stamp_ns(m.header), "mx_t": float(f.x), "my_t": float(f.y), "mz_t": float(f.z)}]


def _vector3(m: Any) -> list[Row]:
    v = m.vector
    return [{"t_ns": stamp_ns(m.header), "x": float(v.x), "y": float(v.y), "z": float(v.z)}]


ROW_FUNCTIONS: dict[str, RowFn] = {
    "sensor_msgs/msg/Imu": _imu,
    "sensor_msgs/msg/JointState": _joint_states,
    "geometry_msgs/msg/PoseStamped": _pose_stamped,
    "geometry_msgs/msg/PointStamped": _point_stamped,
    "geometry_msgs/msg/PoseWithCovarianceStamped": _pose_cov,
    "nav_msgs/msg/Odometry": _odometry,
    "tf2_msgs/msg/TFMessage": _tf,
    "sensor_msgs/msg/BatteryState": _battery,
    "sensor_msgs/msg/CameraInfo": _camera_info,
    "cobra_msgs/msg/LinkContacts": _contacts,
    "sensor_msgs/msg/MagneticField": _magnetic,
    "geometry_msgs/msg/Vector3Stamped": _vector3,
}


def normalize_type(name: str) -> str:
    """'sensor_msgs/Imu' (ROS 1) -> 'sensor_msgs/msg/Imu'."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def row_function(msgtype: str, role: str | None = None) -> RowFn | None:
    """The row builder for a type (joint commands get ``qcmd_*`` columns, the servo truth
    ``groundtruth_joint_states`` gets ``tau_XX_nm`` where a bus log has ``i_XX_a``)."""
    msgtype = normalize_type(msgtype)
    if role == "joint_commands" and msgtype == "sensor_msgs/msg/JointState":
        return _joint_commands
    if role == "groundtruth_joint_states" and msgtype == "sensor_msgs/msg/JointState":
        return _joint_truth
    return ROW_FUNCTIONS.get(msgtype)
