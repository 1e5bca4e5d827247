"""A log's tables as filter inputs: IMU arrays, and measurements in the filter body (IMU frame).

Frames and transforms come from the calibration in force (:class:`Rig`, built on
:func:`cobra_twin.ingest.calibration.resolve_calibration`: a calibration file over what the
log implies, ``/tf_static`` under any frame names). Noise comes from the messages where they
say (covariances, as robot_localization reads them), else from the calibration file, else
the estimator's generic values, and a note says which.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import EstimationError, IngestError, MissingRoleError
from cobra_twin.estimation import so3
from cobra_twin.estimation.eskf import ImuArrays, ImuNoise
from cobra_twin.estimation.measurements import AbsolutePose, BodyVelocity, Measurement, Orientation, RelativePose
from cobra_twin.estimation.timesync import signal_offset
from cobra_twin.estimation.vo import StereoRig, VoConfig, VoResult, run_vo
from cobra_twin.ingest.calibration import FROM_IMU_COVARIANCE, RigCalibration, resolve_calibration

F64 = NDArray[np.float64]
IMU_COLUMNS = ["ax_mps2", "ay_mps2", "az_mps2", "wx_radps", "wy_radps", "wz_radps"]


@dataclass(frozen=True)
class Rig:
    """The calibration an estimate uses. ``T_body_*`` (4, 4) map points of a sensor frame into
    the body frame; None where nothing gave one (the caller decides: identity with a note, or an
    error). ``calibration`` is the resolved whole, with where each value came from."""

    body_frame: str
    imu_frame: str
    T_body_imu: F64
    T_body_cam: F64 | None
    T_body_odom: F64 | None
    calibration: RigCalibration
    notes: tuple[str, ...] = ()

    @property
    def T_imu_body(self) -> F64:
        return np.asarray(np.linalg.inv(self.T_body_imu), dtype=np.float64)


def rig_for(trial: Any, calibration: RigCalibration | None = None, body_frame: str | None = None,
            need_camera: bool = False) -> Rig:
    """The :class:`Rig` of ``trial`` with ``calibration`` (a file's values) over what the log implies.

    A missing ``T_body_imu`` becomes the identity, with the note ``... identity used`` (the
    verdict marks figures that rest on it); so does a missing camera pose when ``need_camera``.
    """
    cal = resolve_calibration(trial, calibration, body_frame)
    notes = list(cal.notes)
    T_bi = cal.imu.T_body_imu
    if T_bi is None:
        notes.append(f"calibration lacks T_body_imu ({cal.body_frame} <- {cal.imu.frame}: not in /tf_static "
                     f"nor a calibration file); identity used")
        T_bi = np.eye(4)
    T_bc = cal.left.T_body_cam if cal.left is not None else None
    if need_camera and T_bc is None:
        notes.append(f"calibration lacks T_body_cam ({cal.body_frame} <- "
                     f"{cal.left.frame if cal.left else 'left camera'}); identity used")
        T_bc = np.eye(4)
    return Rig(str(cal.body_frame), str(cal.imu.frame), np.asarray(T_bi, np.float64), T_bc,
               cal.odom.T_body_odom, cal, tuple(notes))


def imu_from_trial(trial: Any, t0_ns: int | None = None) -> tuple[ImuArrays, int, pd.DataFrame]:
    """IMU arrays (seconds since ``t0_ns``), ``t0_ns``, and the sorted table (duplicates dropped)."""
    tab = trial.table("imu").sort_values("t_ns").drop_duplicates("t_ns")
    tab = tab[np.isfinite(tab[IMU_COLUMNS].to_numpy(np.float64)).all(axis=1)]
    t_ns = tab["t_ns"].to_numpy(np.int64)
    t0 = int(t_ns[0]) if t0_ns is None else int(t0_ns)
    a = tab[IMU_COLUMNS].to_numpy(np.float64)
    return ImuArrays((t_ns - t0) * 1e-9, a[:, :3], a[:, 3:]), t0, tab


def imu_noise(rig: Rig, generic: ImuNoise) -> tuple[ImuNoise, list[str]]:
    """The filter's IMU process noise: the calibration file's densities, else the generic ones,
    never below what the messages' covariance says.

    The messages give the sensor's white noise, a floor: the process noise of the filter also
    carries vibration and model error (with the BMI055's own densities the COBRA estimates get
    worse, and robot_localization's test bag drifts), so a lower log value does not replace a
    generic one; a note says which was used.
    """
    cal, src = rig.calibration.imu, rig.calibration.sources
    values: dict[str, float] = {}
    said: list[str] = []
    generic_used: list[str] = []
    for field, key in (("accel_noise", "accel_noise_density"), ("gyro_noise", "gyro_noise_density"),
                       ("accel_bias_walk", "accel_random_walk"), ("gyro_bias_walk", "gyro_random_walk")):
        v = getattr(cal, key)
        g = float(getattr(generic, field))
        if v is None:
            values[field] = g
            generic_used.append(key)
        elif src.get(f"imu.{key}") == FROM_IMU_COVARIANCE:
            values[field] = max(float(v), g)
            said.append(f"{key} {v:.2g} from the messages' covariance" +
                        (f" is below the generic {g:.2g}, which is used (a sensor's white noise is a floor)"
                         if v < g else ""))
        else:
            values[field] = float(v)
    notes = [f"IMU noise: {'; '.join(said)}"] if said else []
    if generic_used:
        notes.append(f"IMU noise: generic {', '.join(f'{k} {values[_FIELD[k]]:.2g}' for k in generic_used)} "
                     f"(neither the log nor a calibration file gives them)")
    return ImuNoise(**values), notes


_FIELD = {"accel_noise_density": "accel_noise", "gyro_noise_density": "gyro_noise",
          "accel_random_walk": "accel_bias_walk", "gyro_random_walk": "gyro_bias_walk"}


def _per_message_variances(tab: pd.DataFrame, cols: list[str], fallback_sigma: F64) -> tuple[F64, int]:
    """(N, 3) variances: the message's where all three are positive, else ``fallback_sigma**2``."""
    n = len(tab)
    var = np.tile(np.asarray(fallback_sigma, np.float64) ** 2, (n, 1))
    if all(c in tab for c in cols):
        logged = tab[cols].to_numpy(np.float64)
        ok = np.all(logged > 0, axis=1) & np.all(np.isfinite(logged), axis=1)
        var[ok] = logged[ok]
        return var, int(ok.sum())
    return var, 0


def _noise_note(what: str, n_logged: int, n: int, fallback: str) -> str:
    if n_logged == n:
        return f"{what} noise: the messages' covariance"
    if n_logged:
        return f"{what} noise: the messages' covariance ({n_logged} of {n}), {fallback} for the rest"
    return f"{what} noise: {fallback} (the messages give no covariance)"


def _fallback(value: tuple[float, float, float] | None, generic: float, source: str | None) -> tuple[F64, str]:
    """Sigma (3,) for messages without a covariance: the calibration's (file or log median), else generic."""
    if value is not None:
        shown = ", ".join(f"{float(v):.3g}" for v in value)
        return np.asarray(value, np.float64), f"[{shown}] {source or ''}".strip()
    return np.full(3, generic), f"the generic {generic:g}"


def odom_measurements(trial: Any, t0_ns: int, rig: Rig, imu: ImuArrays,
                      generic_sigma_mps: float) -> tuple[list[Measurement], list[str]]:
    """Odometry twists as velocities of the odometry frame's origin, in IMU axes.

    The twist is in the odometry's child frame (REP 105); rotated into the IMU frame with
    ``T_imu_odom``, its lever arm from the IMU modelled, its stamps moved by the calibration's
    ``odom.time_offset_s``; covariance from each message (twist covariance), else the file's
    ``twist_sigma_mps``, else ``generic_sigma_mps``.
    """
    tab = trial.table("odometry").sort_values("t_ns").drop_duplicates("t_ns")
    notes: list[str] = []
    T_bo = rig.T_body_odom
    if T_bo is None:
        notes.append(f"calibration lacks T_body_odom ({rig.body_frame} <- {rig.calibration.odom.frame}); "
                     f"identity used")
        T_bo = np.eye(4)
    T_io = rig.T_imu_body @ T_bo
    R_io, r_io = T_io[:3, :3], T_io[:3, 3]
    offset = rig.calibration.odom.time_offset_s or 0.0
    t = (tab["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9 + offset
    v = tab[["vx_mps", "vy_mps", "vz_mps"]].to_numpy(np.float64) @ R_io.T
    sig, why = _fallback(rig.calibration.odom.twist_sigma_mps, generic_sigma_mps,
                         rig.calibration.sources.get("odom.twist_sigma_mps"))
    var, n_logged = _per_message_variances(tab, [f"var_v{a}_m2ps2" for a in "xyz"], sig)
    notes.append(_noise_note("odometry", n_logged, len(tab), why))
    lever = np.linalg.norm(r_io) > 1e-6
    gyro = np.column_stack([np.interp(t, imu.t_s, imu.gyro_radps[:, k]) for k in range(3)]) if lever else None
    out: list[Measurement] = []
    for i in range(len(t)):
        cov = R_io @ np.diag(var[i]) @ R_io.T
        out.append(BodyVelocity(float(t[i]), v[i], cov, r_io if lever else None,
                                None if gyro is None else gyro[i]))
    return out, notes


def has_orientation(imu_tab: pd.DataFrame) -> bool:
    """True when the IMU messages fill an orientation (REP 145: covariance[0] != -1)."""
    return "qw" in imu_tab and bool(np.isfinite(imu_tab["qw"].to_numpy(np.float64)).any())


def orientation_measurements(imu_tab: pd.DataFrame, t0_ns: int, rig: Rig,
                             generic_sigma_rad: float) -> tuple[list[Measurement], list[str]]:
    """The IMU's own orientation (of the IMU frame, REP 145) as attitude measurements.

    REP 145 gives the orientation covariance about the fixed (world) axes; the filter's
    attitude error is local, so each is turned into IMU axes (``R^T C R``), which also makes
    the same physical uncertainty read the same whatever the mount.
    """
    if not has_orientation(imu_tab):
        raise EstimationError("sensor 'ahrs' needs the IMU orientation (qx..qw), which this log does not fill")
    tab = imu_tab[np.isfinite(imu_tab["qw"].to_numpy(np.float64))]
    t = (tab["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9
    q = tab[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    sig, why = _fallback(rig.calibration.imu.orientation_sigma_rad, generic_sigma_rad,
                         rig.calibration.sources.get("imu.orientation_sigma_rad"))
    var, n_logged = _per_message_variances(tab, [f"var_r{a}_rad2" for a in "xyz"], sig)
    R = np.array([so3.quat_to_matrix(qi) for qi in q])
    C = np.einsum("nji,nj,njk->nik", R, var, R)  # R^T diag(var) R
    return ([Orientation(float(ti), qi, ci) for ti, qi, ci in zip(t, q, C, strict=True)],
            [_noise_note("IMU orientation", n_logged, len(tab), why)])


def mocap_measurements(trial: Any, t0_ns: int, T_body_imu: F64, rate_hz: float, sigma_m: float,
                       sigma_rad: float) -> list[Measurement]:
    """Motion-capture body poses as IMU-frame absolute poses, decimated to ``rate_hz``."""
    tab = trial.table("mocap").sort_values("t_ns").drop_duplicates("t_ns")
    t = (tab["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9
    step = max(1, int(round((1.0 / rate_hz) / np.median(np.diff(t))))) if len(t) > 1 else 1
    P = tab[["x_m", "y_m", "z_m"]].to_numpy(np.float64)
    Q = tab[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    cov = np.diag([sigma_m**2] * 3 + [sigma_rad**2] * 3)
    out: list[Measurement] = []
    for i in range(0, len(t), step):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = so3.quat_to_matrix(Q[i]), P[i]
        T_wi = T @ T_body_imu
        out.append(AbsolutePose(float(t[i]), T_wi[:3, 3], so3.matrix_to_quat(T_wi[:3, :3]), cov))
    return out


def commands_start_s(trial: Any, t0_ns: int, threshold_rad: float = 1e-3) -> float | None:
    """When the joint commands first move (s since ``t0_ns``), or None without commands."""
    try:
        cmd = trial.table("joint_commands").sort_values("t_ns")
    except MissingRoleError:
        return None
    cols = [c for c in cmd.columns if c.startswith("qcmd_")]
    if not cols or len(cmd) < 2:
        return None
    q = cmd[cols].to_numpy(np.float64)
    moved = np.nanmax(np.abs(q - q[0]), axis=1) > threshold_rad
    if not moved.any():
        return None
    return float((int(cmd["t_ns"].to_numpy(np.int64)[int(np.argmax(moved))]) - t0_ns) * 1e-9)


# --------------------------------------------------------------------------- stereo VO


def stereo_rig(trial: Any, rig: Rig | None) -> StereoRig:
    """Intrinsics and baseline: the calibration in force (a file's over the log's camera_info)."""
    cal = rig.calibration if rig is not None else None
    left = cal.left if cal is not None else None
    if left is not None and left.K is not None and left.width and left.height and cal is not None:
        return StereoRig.from_K(np.asarray(left.K), float(cal.baseline_m or 0.0), int(left.width),
                                int(left.height))
    c = trial.calibration
    if c is None:
        raise EstimationError(f"{trial.source}: VO needs camera_info (or cameras in a calibration file); "
                              "drop 'vo' from --sensors or fix the topic map")
    return StereoRig.from_K(np.asarray(c.K_left), float(c.baseline_m), int(c.width), int(c.height))


def vo_from_trial(trial: Any, cfg: VoConfig, t0_ns: int, progress: Any = None, rig: Rig | None = None) -> VoResult:
    """Run VO over the Trial's lazily decoded rectified pairs (stamps in s since ``t0_ns``)."""
    images = trial.images
    if images is None:
        raise EstimationError(f"{trial.source}: VO needs left/right images; drop 'vo' from --sensors or fix "
                              "the topic map")
    srig = stereo_rig(trial, rig)

    def frames() -> Iterator[tuple[float, NDArray[np.uint8], NDArray[np.uint8]]]:
        for i in range(len(images)):
            try:
                left, right = images.left(i), images.right(i)
            except (IngestError, IndexError):
                continue  # an undecodable frame is a dropped frame; VoResult counts it
            yield (int(images.t_ns[i]) - t0_ns) * 1e-9, _mono(left), _mono(right)

    return run_vo(frames(), srig, cfg, progress=progress)


def _mono(img: NDArray[Any]) -> NDArray[np.uint8]:
    import cv2

    img = np.asarray(img)
    if img.ndim == 3:
        img = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
    if img.dtype != np.uint8:
        img = np.asarray(cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0)))
    return np.asarray(img, np.uint8)  # already uint8 here: no copy


def cam_imu_offset(vo: VoResult, imu: ImuArrays, max_offset_s: float, R_imu_cam: F64 | None = None) -> float:
    """``dt`` with ``t_imu = t_cam + dt``: VO angular velocity against the gyro.

    With ``R_imu_cam`` the three components are correlated (VO rates rotated into the IMU
    frame); without it, the magnitudes.
    """
    if len(vo.steps) < 10:
        raise EstimationError(f"only {len(vo.steps)} VO steps")
    dt = np.array([s.t_s - s.t_from_s for s in vo.steps])
    keep = dt <= 1.5 * np.median(dt)  # steps across dropped frames blur the signal
    steps = [s for s, k in zip(vo.steps, keep) if k]
    t_mid = np.array([0.5 * (s.t_from_s + s.t_s) for s in steps])
    w = np.array([so3.log(s.T_prev_cur[:3, :3]) / (s.t_s - s.t_from_s) for s in steps])
    if R_imu_cam is None:
        return signal_offset(t_mid, np.linalg.norm(w, axis=1), imu.t_s, np.linalg.norm(imu.gyro_radps, axis=1),
                             max_offset_s=max_offset_s)
    return signal_offset(t_mid, w @ np.asarray(R_imu_cam).T, imu.t_s, imu.gyro_radps, max_offset_s=max_offset_s)


def vo_measurements(vo: VoResult, T_imu_cam: F64, offset_s: float) -> list[Measurement]:
    """VO steps as body(IMU)-frame relative poses; stamps moved onto the IMU clock."""
    R_ic, t_ic = T_imu_cam[:3, :3], T_imu_cam[:3, 3]
    T_ci = np.linalg.inv(T_imu_cam)
    out: list[Measurement] = []
    for s in vo.steps:
        T_b = T_imu_cam @ s.T_prev_cur @ T_ci
        # [dp, dth] of T_c -> of T_b = A T_c A^-1 (A = T_imu_cam), first order
        G = np.zeros((6, 6))
        G[0:3, 0:3] = R_ic
        G[0:3, 3:6] = T_b[:3, :3] @ so3.skew(t_ic) @ R_ic
        G[3:6, 3:6] = R_ic
        out.append(RelativePose(s.t_s + offset_s, s.t_from_s + offset_s, T_b[:3, 3].copy(),
                                T_b[:3, :3].copy(), G @ s.cov @ G.T))
    return out
