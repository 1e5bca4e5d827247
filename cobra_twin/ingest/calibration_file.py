"""Calibration files: :class:`~cobra_twin.ingest.calibration.RigCalibration` from and to YAML.

The format (``schema: cobra-twin/calibration/1``): ``body_frame``; ``imu`` (frame, T_body_imu,
noise densities, orientation sigma); ``odom`` (frame, T_body_odom, time offset, twist sigma);
``cameras`` (time offset, baseline, ``left`` / ``right`` with frame, size, K and T_body_cam).
:func:`calibration_yaml` writes it commented with units and where each value came from, so
that ``cobra-twin calibration LOG`` gives a file to edit and pass back with ``--calibration``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from cobra_twin.errors import ConfigError
from cobra_twin.ingest.calibration import (
    CALIBRATION_SCHEMA, FROM_IMU_COVARIANCE, CameraModel, ImuCalibration, Mat, OdomCalibration, RigCalibration,
    transform_matrix,
)

_SECTIONS: dict[str, type] = {"imu": ImuCalibration, "odom": OdomCalibration}
_CAMERA_KEYS = ("frame", "width", "height", "K", "T_body_cam")
_TOP_KEYS = ("schema", "body_frame", "imu", "odom", "cameras")
_CAMERAS_KEYS = ("left", "right", "baseline_m", "time_offset_s")


def load_calibration(path: str | Path) -> RigCalibration:
    """Read a calibration YAML file (the format :func:`calibration_yaml` writes).

    Transforms are ``{translation_m: [x, y, z], quat_xyzw: [x, y, z, w]}`` or a 4x4 matrix
    (nested rows, 16 numbers row-major, or EuRoC's ``{data: [16 numbers]}``); ``K`` is
    ``[fx, fy, cx, cy]`` or a 3x3 matrix.

    Raises
    ------
    ConfigError
        The file is unreadable, has unknown keys, or a value of the wrong shape (the message
        names the key and the form expected).
    """
    name = str(path)
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ConfigError(f"calibration {name}: cannot read ({' '.join(str(err).split())})") from err
    if not isinstance(data, dict):
        raise ConfigError(f"calibration {name}: expected a mapping with keys {', '.join(_TOP_KEYS)}")
    _known(data, _TOP_KEYS, name, "")
    sources: dict[str, str] = {}
    body = data.get("body_frame")
    sections: dict[str, Any] = {}
    for sec, cls in _SECTIONS.items():
        raw = data.get(sec) or {}
        if not isinstance(raw, dict):
            raise ConfigError(f"calibration {name}: '{sec}' must be a mapping")
        _known(raw, tuple(f.name for f in fields(cls)), name, f"{sec}.")
        values = {k: _value(v, f"{sec}.{k}", name) for k, v in raw.items() if v is not None}
        sections[sec] = cls(**values)
        sources.update({f"{sec}.{k}": f"from {name}" for k in values})
    cams = data.get("cameras") or {}
    if not isinstance(cams, dict):
        raise ConfigError(f"calibration {name}: 'cameras' must be a mapping")
    _known(cams, _CAMERAS_KEYS, name, "cameras.")
    left, right = (_camera(cams.get(side), f"cameras.{side}", name) for side in ("left", "right"))
    for key in ("baseline_m", "time_offset_s"):
        if cams.get(key) is not None:
            sources[f"cameras.{key}"] = f"from {name}"
    sources.update({f"cameras.{s}": f"from {name}" for s, c in (("left", left), ("right", right)) if c is not None})
    if body is not None:
        sources["body_frame"] = f"from {name}"
    return RigCalibration(
        body_frame=None if body is None else str(body), imu=sections["imu"], odom=sections["odom"],
        left=left, right=right, baseline_m=_opt_float(cams.get("baseline_m"), "cameras.baseline_m", name),
        camera_time_offset_s=_opt_float(cams.get("time_offset_s"), "cameras.time_offset_s", name),
        sources=sources)


def _known(data: Mapping[str, Any], keys: tuple[str, ...], name: str, prefix: str) -> None:
    bad = [str(k) for k in data if k not in keys]
    if bad:
        raise ConfigError(f"calibration {name}: unknown key(s) {', '.join(prefix + b for b in bad)}; "
                          f"known: {', '.join(prefix + k for k in keys)}")


def _opt_float(v: Any, key: str, name: str) -> float | None:
    if v is None:
        return None
    try:
        out = float(v)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"calibration {name}: {key} = {v!r} is not a number") from err
    if not np.isfinite(out):
        raise ConfigError(f"calibration {name}: {key} = {v!r} is not finite")
    return out


def _value(v: Any, key: str, name: str) -> Any:
    leaf = key.rsplit(".", 1)[-1]
    if leaf.startswith("T_"):
        return _transform(v, key, name)
    if leaf == "frame":
        return str(v)
    if leaf.endswith("sigma_rad") or leaf.endswith("sigma_mps"):
        arr = np.broadcast_to(np.asarray(v, dtype=np.float64), (3,)) if _numeric(v) else None
        if arr is None or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ConfigError(f"calibration {name}: {key} = {v!r}: give one positive number or three")
        return (float(arr[0]), float(arr[1]), float(arr[2]))
    out = _opt_float(v, key, name)
    if out is not None and leaf != "time_offset_s" and out <= 0:
        raise ConfigError(f"calibration {name}: {key} = {v!r} must be positive")
    return out


def _numeric(v: Any) -> bool:
    try:
        arr = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return arr.ndim == 0 or arr.shape == (3,)


def _transform(v: Any, key: str, name: str) -> Mat:
    """A 4x4 from ``{translation_m, quat_xyzw}``, a 4x4 / 16-number matrix or ``{data: [16]}``."""
    hint = ("give {translation_m: [x, y, z], quat_xyzw: [x, y, z, w]} or a 4x4 matrix "
            "(rows, or 16 numbers row-major)")
    try:
        if isinstance(v, dict) and "data" in v:
            v = v["data"]
        if isinstance(v, dict):
            _known(v, ("translation_m", "quat_xyzw"), name, f"{key}.")
            t = np.asarray(v.get("translation_m", [0.0, 0.0, 0.0]), dtype=np.float64).reshape(3)
            q = np.asarray(v.get("quat_xyzw", [0.0, 0.0, 0.0, 1.0]), dtype=np.float64).reshape(4)
            if not (np.all(np.isfinite(q)) and abs(np.linalg.norm(q) - 1.0) < 1e-3):
                raise ConfigError(f"calibration {name}: {key}.quat_xyzw {q.tolist()} is not a unit quaternion")
            return transform_matrix(*t.tolist(), *q.tolist())
        T = np.asarray(v, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"calibration {name}: {key}: {hint}") from err
    R = T[:3, :3]
    if not (np.all(np.isfinite(T)) and np.allclose(R @ R.T, np.eye(3), atol=1e-3)
            and np.linalg.det(R) > 0 and np.allclose(T[3], [0, 0, 0, 1])):
        raise ConfigError(f"calibration {name}: {key} is not a rigid transform (rotation not orthonormal "
                          f"or last row not 0 0 0 1); {hint}")
    return T


def _camera(v: Any, key: str, name: str) -> CameraModel | None:
    if v is None:
        return None
    if not isinstance(v, dict):
        raise ConfigError(f"calibration {name}: {key} must be a mapping of {', '.join(_CAMERA_KEYS)}")
    _known(v, _CAMERA_KEYS, name, f"{key}.")
    K = None
    if v.get("K") is not None:
        arr = np.asarray(v["K"], dtype=np.float64)
        if arr.shape == (4,):
            K = np.array([[arr[0], 0.0, arr[2]], [0.0, arr[1], arr[3]], [0.0, 0.0, 1.0]])
        elif arr.shape in ((3, 3), (9,)):
            K = arr.reshape(3, 3)
        else:
            raise ConfigError(f"calibration {name}: {key}.K: give [fx, fy, cx, cy] or a 3x3 matrix")
    size = [None if v.get(k) is None else int(v[k]) for k in ("width", "height")]
    T = None if v.get("T_body_cam") is None else _transform(v["T_body_cam"], f"{key}.T_body_cam", name)
    return CameraModel(None if v.get("frame") is None else str(v["frame"]), size[0], size[1], K, T)



# --------------------------------------------------------------------------- YAML out

_UNITS = {"accel_noise_density": "m/s^2/sqrt(Hz)", "gyro_noise_density": "rad/s/sqrt(Hz)",
          "accel_random_walk": "m/s^3/sqrt(Hz)", "gyro_random_walk": "rad/s^2/sqrt(Hz)",
          "orientation_sigma_rad": "rad, roll pitch yaw", "twist_sigma_mps": "m/s, x y z",
          "time_offset_s": "s, t_imu = t_sensor + offset", "baseline_m": "m"}


def _num(x: float) -> str:
    return f"{x:.9g}"


def _tf_yaml(T: Mat) -> str:
    q = Rotation.from_matrix(T[:3, :3]).as_quat()  # scipy: x, y, z, w (as ROS)
    q = q if q[3] >= 0 else -q
    return (f"{{translation_m: [{', '.join(_num(v) for v in T[:3, 3])}], "
            f"quat_xyzw: [{', '.join(_num(v) for v in q)}]}}")


def _line(key: str, value: Any, src: str | None, indent: int) -> str:
    if value is None:
        text = "null"
    elif isinstance(value, np.ndarray) and value.shape == (4, 4):
        text = _tf_yaml(value)
    elif isinstance(value, tuple | list):
        text = f"[{', '.join(_num(float(v)) for v in value)}]"
    elif isinstance(value, float):
        text = _num(value)
    else:
        text = json.dumps(value) if isinstance(value, str) else str(value)
    comment = [c for c in (_UNITS.get(key), src or "not in the log") if c]
    return f"{' ' * indent}{key}: {text}  # {'; '.join(comment)}"


def calibration_yaml(cal: RigCalibration, header: str = "") -> str:
    """``cal`` as a calibration file :func:`load_calibration` reads back, commented with units
    and where each value came from ("not in the log": fill it in, or the estimator's generic
    value is used)."""
    src = cal.sources
    out = [f"# {h}" for h in header.splitlines()] + [
        "# Transforms T_a_b map points in frame b into frame a.", f"schema: {CALIBRATION_SCHEMA}",
        _line("body_frame", cal.body_frame, src.get("body_frame"), 0), "imu:"]
    for f in fields(ImuCalibration):
        v, where = getattr(cal.imu, f.name), src.get(f"imu.{f.name}")
        if where == FROM_IMU_COVARIANCE:  # a sensor's white noise: read back, it would replace the floor
            where = (f"the messages' covariance says {_num(float(v))}: a sensor's white noise, a floor for the "
                     f"process noise (the generic value is used when larger); give the value to use, or leave null")
            v = None
        out.append(_line(f.name, v, where, 2))
    out.append("odom:")
    for f in fields(OdomCalibration):
        out.append(_line(f.name, getattr(cal.odom, f.name), src.get(f"odom.{f.name}"), 2))
    out.append("cameras:")
    out.append(_line("time_offset_s", cal.camera_time_offset_s,
                     src.get("cameras.time_offset_s") or "null: measured at run time (gyro against VO)", 2))
    out.append(_line("baseline_m", cal.baseline_m, src.get("cameras.baseline_m"), 2))
    for side, cam in (("left", cal.left), ("right", cal.right)):
        if cam is None:
            out.append(f"  {side}: null  # no camera in the log")
            continue
        out.append(f"  {side}:")
        for key in _CAMERA_KEYS:
            v = getattr(cam, key)
            if key == "K" and v is not None:
                v = (float(v[0, 0]), float(v[1, 1]), float(v[0, 2]), float(v[1, 2]))
                out.append(_line(key, v, src.get(f"cameras.{side}", "fx, fy, cx, cy from camera_info"), 4))
                continue
            where = src.get(f"cameras.{side}.{key}") or src.get(f"cameras.{side}") or (
                "from camera_info" if v is not None else None)
            out.append(_line(key, v, where, 4))
    for n in cal.notes:
        out.append(f"# note: {n}")
    return "\n".join(out) + "\n"
