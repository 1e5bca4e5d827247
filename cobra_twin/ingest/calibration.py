"""Calibration: the stereo rig from ``camera_info`` and ``/tf_static``, and calibration as data.

Intrinsics ``K`` from each CameraInfo, the baseline from the right camera's projection
matrix (``P[3] = -fx * baseline``, field-log contract), and the extrinsics from the
static transform tree: ``T_head_cam`` maps points in the left optical frame to
``head_link``; ``T_head_imu`` likewise for the IMU frame.

:class:`RigCalibration` is the whole sensor rig of any robot (body frame, ``T_body_imu``,
``T_body_odom``, cameras, time offsets, noise densities) as a value: read from a YAML file
(:mod:`cobra_twin.ingest.calibration_file`), inferred from a log under whatever frame names it
uses (:func:`resolve_calibration`), and written back as a starting file.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.spatial.transform import Rotation

from cobra_twin.errors import MissingRoleError

HEAD_FRAME = "head_link"
CAM_FRAME = "camera_infra1_optical_frame"
IMU_FRAME = "camera_imu_optical_frame"

Mat = npt.NDArray[np.float64]
F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Calibration:
    """Stereo rig calibration. K (3, 3) pixels; T (4, 4) homogeneous, metres.

    ``T_head_cam`` / ``T_head_imu`` are None when ``/tf_static`` does not link the frames.
    """

    width: int
    height: int
    K_left: Mat
    K_right: Mat
    baseline_m: float
    T_head_cam: Mat | None
    T_head_imu: Mat | None
    cam_frame: str = CAM_FRAME
    imu_frame: str = IMU_FRAME


def transform_matrix(x: float, y: float, z: float, qx: float, qy: float, qz: float,
                     qw: float) -> Mat:
    """4x4 from a translation (m) and a unit quaternion (x, y, z, w order, as ROS)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()  # scipy: scalar-last too
    T[:3, 3] = (x, y, z)
    return T


def lookup(tf: pd.DataFrame, target: str, source: str) -> Mat | None:
    """``T_target_source`` composed along the static tree (edges usable both ways)."""
    if target == source:
        return np.eye(4)
    edges: dict[str, list[tuple[str, Mat]]] = {}
    poses = tf[["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    for parent, child, (x, y, z, qx, qy, qz, qw) in zip(tf["parent"], tf["child"], poses, strict=True):
        T = transform_matrix(x, y, z, qx, qy, qz, qw)  # T_parent_child
        edges.setdefault(str(parent), []).append((str(child), T))
        # the inverse of a float64 matrix is float64; numpy's stubs only promise floating[Any]
        edges.setdefault(str(child), []).append((str(parent), cast(Mat, np.linalg.inv(T))))
    seen = {target: np.eye(4)}
    todo = deque([target])
    while todo:
        a = todo.popleft()
        for b, T_ab in edges.get(a, []):
            if b not in seen:
                seen[b] = seen[a] @ T_ab
                todo.append(b)
    return seen.get(source)


def _k(info: pd.DataFrame) -> Mat:
    r = info.iloc[-1]
    return np.array([float(r[f"k_{i}"]) for i in range(9)]).reshape(3, 3)


def calibration_from(
    left_info: pd.DataFrame | None,
    right_info: pd.DataFrame | None,
    tf_static: pd.DataFrame | None,
    imu_frame: str | None = None,
) -> Calibration | None:
    """Calibration, or None without a left camera_info."""
    if left_info is None or not len(left_info):
        return None
    K_l = _k(left_info)
    K_r = _k(right_info) if right_info is not None and len(right_info) else K_l
    baseline = 0.0
    if right_info is not None and len(right_info) and "p_3" in right_info:
        fx = float(right_info.iloc[-1]["p_0"]) or K_r[0, 0]
        baseline = -float(right_info.iloc[-1]["p_3"]) / fx if fx else 0.0
    cam = str(left_info.iloc[-1].get("frame_id", "") or CAM_FRAME)
    imu = imu_frame or IMU_FRAME
    T_hc = T_hi = None
    if tf_static is not None and len(tf_static):
        T_hc = lookup(tf_static, HEAD_FRAME, cam)
        T_hi = lookup(tf_static, HEAD_FRAME, imu)
        if baseline == 0.0 and right_info is not None and len(right_info):
            right_frame = str(right_info.iloc[-1].get("frame_id", ""))
            T_lr = lookup(tf_static, cam, right_frame) if right_frame else None
            if T_lr is not None:
                baseline = float(np.linalg.norm(T_lr[:3, 3]))
    r = left_info.iloc[-1]
    return Calibration(int(r["width"]), int(r["height"]), K_l, K_r, baseline, T_hc, T_hi, cam, imu)


# --------------------------------------------------------------------------- calibration as data

Vec3 = tuple[float, float, float]
CALIBRATION_SCHEMA = "cobra-twin/calibration/1"
#: The source of an IMU noise density read from the messages' covariance: a sensor's white noise,
#: which the estimator takes as a floor for its process noise, not as the process noise itself.
FROM_IMU_COVARIANCE = "from the IMU messages' covariance"


@dataclass(frozen=True)
class ImuCalibration:
    """The IMU as mounted: its frame, pose in the body and noise (None: not known here).

    ``T_body_imu`` (4, 4) maps points in the IMU frame to the body frame. Noise densities are
    continuous-time, Kalibr's convention: white noise per sqrt(Hz) and bias random walks.
    ``orientation_sigma_rad``: 1-sigma of the IMU's own orientation about the world axes
    (roll, pitch, yaw), where the IMU reports one.
    """

    frame: str | None = None
    T_body_imu: Mat | None = None
    accel_noise_density: float | None = None  # m/s^2/sqrt(Hz)
    gyro_noise_density: float | None = None  # rad/s/sqrt(Hz)
    accel_random_walk: float | None = None  # m/s^3/sqrt(Hz)
    gyro_random_walk: float | None = None  # rad/s^2/sqrt(Hz)
    orientation_sigma_rad: Vec3 | None = None


@dataclass(frozen=True)
class OdomCalibration:
    """Wheel odometry: the frame its twist is in (``child_frame_id``), that frame's pose in the
    body, its clock offset (``t_imu = t_odom + time_offset_s``) and its twist 1-sigma (m/s)."""

    frame: str | None = None
    T_body_odom: Mat | None = None
    time_offset_s: float | None = None
    twist_sigma_mps: Vec3 | None = None


@dataclass(frozen=True)
class CameraModel:
    """One rectified camera: frame, image size (px), K (3, 3) px, pose in the body (4, 4)."""

    frame: str | None = None
    width: int | None = None
    height: int | None = None
    K: Mat | None = None
    T_body_cam: Mat | None = None


@dataclass(frozen=True)
class RigCalibration:
    """Calibration as data: what a YAML file (``--calibration``) or the log itself says.

    Every field may be None (not known from this source). ``camera_time_offset_s``:
    ``t_imu = t_cam + offset``; None lets the estimator measure it (gyro against VO).
    ``sources`` names where each known value came from (``"imu.T_body_imu": "/tf_static"``);
    ``notes`` say what could not be found and what was assumed.
    """

    body_frame: str | None = None
    imu: ImuCalibration = field(default_factory=ImuCalibration)
    odom: OdomCalibration = field(default_factory=OdomCalibration)
    left: CameraModel | None = None
    right: CameraModel | None = None
    baseline_m: float | None = None
    camera_time_offset_s: float | None = None
    sources: Mapping[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


# --------------------------------------------------------------------------- what the log implies


class LogTables(Protocol):
    """What :func:`resolve_calibration` reads of a log (a :class:`~cobra_twin.ingest.Trial`)."""

    @property
    def source(self) -> str: ...

    @property
    def calibration(self) -> Calibration | None: ...

    def table(self, role: str) -> pd.DataFrame: ...


def _role_table(log: LogTables, role: str) -> pd.DataFrame | None:
    try:
        tab = log.table(role)
    except MissingRoleError:
        return None
    return tab if len(tab) else None


def _mode(tab: pd.DataFrame | None, column: str) -> str | None:
    if tab is None or column not in tab:
        return None
    names = tab[column].astype(str)
    names = names[names != ""]
    return str(names.mode().iloc[0]) if len(names) else None


def _tree_root(tf: pd.DataFrame, frame: str) -> str | None:
    """The top of the static tree above ``frame`` (following child -> parent), if any."""
    parent_of = {str(c): str(p) for p, c in zip(tf["parent"], tf["child"], strict=True)}
    seen, f = {frame}, frame
    while f in parent_of and parent_of[f] not in seen:
        f = parent_of[f]
        seen.add(f)
    return f if f != frame else None


def _first(*candidates: tuple[str | None, str]) -> tuple[Any, str]:
    """The first candidate value that is set, with its source."""
    for value, src in candidates:
        if value:
            return value, src
    return None, ""


def _choose_body(option: str | None, file: RigCalibration | None, tf: pd.DataFrame | None,
                 imu_frame: str, odom_frame: str | None, stereo: Calibration | None) -> tuple[str, str]:
    """The body frame and why it was chosen."""
    if option:
        return option, "--body-frame"
    if file is not None and file.body_frame:
        return file.body_frame, file.sources.get("body_frame", "from the calibration file")
    frames = set() if tf is None else set(tf["parent"].astype(str)) | set(tf["child"].astype(str))
    if HEAD_FRAME in frames:
        return HEAD_FRAME, f"COBRA's {HEAD_FRAME} is in /tf_static"
    if odom_frame and (odom_frame == imu_frame or (
            tf is not None and odom_frame in frames and lookup(tf, odom_frame, imu_frame) is not None)):
        return odom_frame, "the odometry's child frame"
    root = None if tf is None else _tree_root(tf, imu_frame)
    if root is not None:
        return root, "the top of the /tf_static tree above the IMU frame"
    if stereo is not None and stereo.T_head_imu is not None:
        return HEAD_FRAME, "the body of the log's sensor calibration"
    return imu_frame, "no transform links the IMU to another frame"


def _imu_noise(imu: pd.DataFrame | None, sources: dict[str, str]) -> dict[str, Any]:
    """Noise densities from the IMU messages' covariances (where positive), as Kalibr's densities."""
    out: dict[str, Any] = {}
    if imu is None or len(imu) < 2:
        return out
    dt = float(np.median(np.diff(np.sort(imu["t_ns"].to_numpy(np.int64))))) * 1e-9
    for key, stem in (("accel_noise_density", "var_a"), ("gyro_noise_density", "var_w")):
        var = _positive_median(imu, [f"{stem}{ax}_{'m2ps4' if stem == 'var_a' else 'rad2ps2'}" for ax in "xyz"])
        if var is not None and dt > 0:
            out[key] = float(np.sqrt(float(np.max(var)) * dt))  # discrete sigma * sqrt(dt)
            sources[f"imu.{key}"] = FROM_IMU_COVARIANCE
    var = _positive_median(imu, [f"var_r{ax}_rad2" for ax in "xyz"])
    if var is not None:
        out["orientation_sigma_rad"] = tuple(float(s) for s in np.sqrt(var))
        sources["imu.orientation_sigma_rad"] = "from the IMU messages' orientation covariance"
    return out


def _positive_median(tab: pd.DataFrame, cols: list[str]) -> F64 | None:
    if any(c not in tab for c in cols):
        return None
    var = tab[cols].to_numpy(np.float64)
    ok = np.all(var > 0, axis=1) & np.all(np.isfinite(var), axis=1)
    if not ok.any():
        return None
    result: F64 = np.median(var[ok], axis=0)
    return result


def _log_transform(tf: pd.DataFrame | None, body: str, frame: str | None, stereo_T: Mat | None,
                   key: str, sources: dict[str, str]) -> Mat | None:
    if frame is None:
        return None
    if frame == body:
        sources[key] = "identity: the same frame as the body"
        return np.eye(4)
    T = lookup(tf, body, frame) if tf is not None else None
    if T is not None:
        sources[key] = "from /tf_static"
        return T
    if stereo_T is not None and body == HEAD_FRAME:
        sources[key] = "from the log's sensor calibration"
        return stereo_T
    return None


def _pick(file_T: Mat | None, log_T: Mat | None, key: str, file_src: str, sources: dict[str, str],
          notes: list[str]) -> Mat | None:
    """The file's transform over the log's, with a note where the two disagree."""
    if file_T is None:
        return log_T
    if log_T is not None:
        dt = float(np.linalg.norm(file_T[:3, 3] - log_T[:3, 3]))
        dr = float(np.degrees(Rotation.from_matrix(file_T[:3, :3].T @ log_T[:3, :3]).magnitude()))
        if dt > 1e-3 or dr > 0.1:
            notes.append(f"{key}: the calibration file's differs from the log's ({sources.get(key)}) by "
                         f"{dt * 1e3:.1f} mm and {dr:.2f} deg; the file's is used")
    sources[key] = file_src
    return file_T


def resolve_calibration(log: LogTables, file: RigCalibration | None = None,
                        body_frame: str | None = None) -> RigCalibration:
    """The calibration in force for one log: the file's values over what the log implies.

    (Noise per message is the estimator's business: it takes each message's own covariance
    first, and these values only for messages without one.)

    Frames come from the messages (IMU ``frame_id``, odometry ``child_frame_id``, camera_info
    ``frame_id``) unless the file names them; transforms from the file, else ``/tf_static``
    (any frame names), else the log's own sensor calibration (EuRoC ``sensor.yaml``). The body
    frame is ``body_frame`` (an option), else the file's, else ``head_link`` where the static
    tree has it, else the odometry's child frame, else the top of the tree above the IMU.
    Values no source gives stay None; ``notes`` say which.
    """
    file = file or RigCalibration()
    tf = _role_table(log, "tf_static")
    imu_tab, odom_tab = _role_table(log, "imu"), _role_table(log, "odometry")
    stereo = log.calibration
    sources: dict[str, str] = {}
    notes: list[str] = []
    imu_frame, sources["imu.frame"] = _first(
        (file.imu.frame, file.sources.get("imu.frame", "")), (_mode(imu_tab, "frame_id"), "from the IMU messages' frame_id"),
        (stereo.imu_frame if stereo else None, "from the log's sensor calibration"),
        (IMU_FRAME, "the contract's IMU frame (the IMU messages name none)"))
    odom_frame, sources["odom.frame"] = _first(
        (file.odom.frame, file.sources.get("odom.frame", "")),
        (_mode(odom_tab, "child_frame_id"), "from the odometry's child_frame_id"), (None, ""))
    body, why = _choose_body(body_frame, file, tf, imu_frame, odom_frame, stereo)
    if why not in ("--body-frame",) and not file.body_frame:
        notes.append(f"body frame {body}: {why} (choose another with --body-frame or body_frame in a "
                     f"calibration file)")
    sources["body_frame"] = why
    fsrc = "from the calibration file"
    T_bi = _pick(file.imu.T_body_imu, _log_transform(tf, body, imu_frame, stereo.T_head_imu if stereo else None,
                                                     "imu.T_body_imu", sources),
                 "imu.T_body_imu", file.sources.get("imu.T_body_imu", fsrc), sources, notes)
    T_bo = _pick(file.odom.T_body_odom, _log_transform(tf, body, odom_frame, None, "odom.T_body_odom", sources),
                 "odom.T_body_odom", file.sources.get("odom.T_body_odom", fsrc), sources, notes)
    right_frame = _mode(_role_table(log, "right_camera_info"), "frame_id")
    left, right, baseline = _cameras(file, stereo, tf, body, right_frame, sources, notes)
    # noise: the file's values where it gives them, else what the messages' covariances say. The
    # estimator still takes each message's own covariance first; these are for the messages that
    # have none, and for the IMU's process noise (where the log's value is a floor)
    noise = _imu_noise(imu_tab, sources)
    for k in ("accel_noise_density", "gyro_noise_density", "accel_random_walk", "gyro_random_walk",
              "orientation_sigma_rad"):
        v = getattr(file.imu, k)
        if v is not None:
            noise[k] = v
            sources[f"imu.{k}"] = file.sources.get(f"imu.{k}", fsrc)
    twist: tuple[float, float, float] | None = file.odom.twist_sigma_mps
    if twist is not None:
        sources["odom.twist_sigma_mps"] = file.sources.get("odom.twist_sigma_mps", fsrc)
    else:
        var = _positive_median(odom_tab, [f"var_v{ax}_m2ps2" for ax in "xyz"]) if odom_tab is not None else None
        if var is not None:
            twist = (float(np.sqrt(var[0])), float(np.sqrt(var[1])), float(np.sqrt(var[2])))
            sources["odom.twist_sigma_mps"] = "from the odometry messages' twist covariance"
    for k in ("odom.time_offset_s", "cameras.time_offset_s"):
        if k in file.sources:
            sources[k] = file.sources[k]
    return RigCalibration(
        body_frame=body,
        imu=ImuCalibration(frame=imu_frame, T_body_imu=T_bi, **noise),
        odom=OdomCalibration(frame=odom_frame, T_body_odom=T_bo, time_offset_s=file.odom.time_offset_s,
                             twist_sigma_mps=twist),
        left=left, right=right, baseline_m=baseline, camera_time_offset_s=file.camera_time_offset_s,
        sources=sources, notes=tuple(notes))


def _cameras(file: RigCalibration, stereo: Calibration | None, tf: pd.DataFrame | None, body: str,
             right_frame: str | None, sources: dict[str, str],
             notes: list[str]) -> tuple[CameraModel | None, CameraModel | None, float | None]:
    fsrc = "from the calibration file"
    fl, fr = file.left or CameraModel(), file.right or CameraModel()
    if stereo is None and file.left is None:
        return None, file.right, file.baseline_m
    lf = fl.frame or (stereo.cam_frame if stereo else None)
    T_log = _log_transform(tf, body, lf, stereo.T_head_cam if stereo else None, "cameras.left.T_body_cam", sources)
    T_bc = _pick(fl.T_body_cam, T_log, "cameras.left.T_body_cam", file.sources.get("cameras.left", fsrc),
                 sources, notes)
    left = CameraModel(lf, fl.width or (stereo.width if stereo else None), fl.height or (stereo.height if stereo else None),
                       fl.K if fl.K is not None else (stereo.K_left if stereo else None), T_bc)
    rf = fr.frame or right_frame
    T_br = fr.T_body_cam if fr.T_body_cam is not None else _log_transform(
        tf, body, rf, None, "cameras.right.T_body_cam", sources)
    right = CameraModel(rf, fr.width or left.width, fr.height or left.height,
                        fr.K if fr.K is not None else (stereo.K_right if stereo else None), T_br)
    baseline = file.baseline_m
    if baseline is None and fr.T_body_cam is not None and T_bc is not None:  # the file's own pair
        baseline = float(np.linalg.norm((np.linalg.inv(T_bc) @ fr.T_body_cam)[:3, 3]))
    if baseline is None and stereo is not None and stereo.baseline_m > 0:
        baseline = stereo.baseline_m
        sources["cameras.baseline_m"] = "from the right camera_info's P[3] (or /tf_static)"
    elif baseline is not None:
        sources["cameras.baseline_m"] = file.sources.get("cameras.baseline_m", fsrc)
    return left, right, baseline
