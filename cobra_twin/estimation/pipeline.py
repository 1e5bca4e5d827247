"""One trial's head-trajectory estimate: Trial tables -> measurements -> ESKF (or VO alone).

The filter body is the IMU frame (``camera_imu_optical_frame`` on COBRA); head poses are
obtained with ``T_head_imu`` from the calibration. Sensors: ``imu`` (process input), ``vo``
(stereo relative poses), ``contacts`` (contact-aided kinematics from the joint encoders),
``mocap`` (absolute poses, for ablations), ``odom`` (body velocity), ``ahrs`` (IMU quaternion).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import EstimationError, IngestError, MissingRoleError
from cobra_twin.estimation import so3
from cobra_twin.estimation.eskf import EskfConfig, EskfResult, ImuArrays, run_eskf
from cobra_twin.estimation.measurements import (
    AbsolutePose, BodyVelocity, ContactKinematics, Measurement, Orientation, RelativePose,
)
from cobra_twin.estimation.timesync import signal_offset
from cobra_twin.estimation.trajectory import Trajectory
from cobra_twin.estimation.vo import StereoRig, VoConfig, VoResult, run_vo

F64 = NDArray[np.float64]
SENSORS = ("imu", "vo", "contacts", "mocap", "odom", "ahrs")


@dataclass(frozen=True)
class EstimateConfig:
    """Which sensors to fuse and how much to trust them (1-sigma, SI units)."""

    sensors: tuple[str, ...] = ("imu", "vo")
    eskf: EskfConfig = field(default_factory=EskfConfig)
    vo: VoConfig = field(default_factory=VoConfig)
    cam_imu_offset_s: float | None = None  # None: estimated from gyro vs VO rotation speed
    max_cam_imu_offset_s: float = 0.1
    contact_rate_hz: float = 20.0
    contact_sigma_mps: float = 0.2  # link next to the head (tuned on the 4 benchmark trials)
    contact_sigma_growth_mps: float = 0.1  # per link further down the chain (backlash adds up)
    mocap_rate_hz: float = 20.0
    mocap_sigma_m: float = 0.003
    mocap_sigma_rad: float = 0.01
    odom_sigma_mps: float = 0.05
    ahrs_sigma_rad: float = 0.02


@dataclass(frozen=True)
class EstimateResult:
    """Head trajectory (world, z up), filter output (body = IMU frame) and diagnostics."""

    head: Trajectory
    eskf: EskfResult | None
    vo: VoResult | None
    sensors: tuple[str, ...]
    cam_imu_offset_s: float | None
    cam_imu_offset_estimated: bool
    notes: tuple[str, ...] = ()

    def diagnostics(self) -> dict[str, Any]:
        """JSON-ready diagnostics: filter updates/NIS, IMU gaps, VO gaps, offsets, notes."""
        out: dict[str, Any] = {"sensors": list(self.sensors), "notes": list(self.notes),
                               "cam_imu_offset_s": self.cam_imu_offset_s,
                               "cam_imu_offset_estimated": self.cam_imu_offset_estimated}
        if self.eskf is not None:
            out["filter"] = self.eskf.summary()
        if self.vo is not None:
            f = self.vo.frames
            out["vo"] = {"frames": len(f), "steps": len(self.vo.steps), "dropped_frames": self.vo.dropped_frames,
                         "gaps": [g._asdict() for g in self.vo.gaps],
                         "median_inliers": float(f["n_inliers"].median()) if len(f) else None}
        return out


def _T(cal: Any, name: str, notes: list[str]) -> F64:
    T = None if cal is None else getattr(cal, name)
    if T is None:
        notes.append(f"calibration lacks {name}; identity used")
        return np.eye(4)
    return np.asarray(T, dtype=np.float64)


def imu_from_trial(trial: Any, t0_ns: int | None = None) -> tuple[ImuArrays, int, pd.DataFrame]:
    """IMU arrays (seconds since ``t0_ns``), ``t0_ns``, and the sorted table (duplicates dropped)."""
    tab = trial.table("imu").sort_values("t_ns").drop_duplicates("t_ns")
    cols = ["ax_mps2", "ay_mps2", "az_mps2", "wx_radps", "wy_radps", "wz_radps"]
    tab = tab[np.isfinite(tab[cols].to_numpy()).all(axis=1)]
    t_ns = tab["t_ns"].to_numpy(np.int64)
    t0 = int(t_ns[0]) if t0_ns is None else int(t0_ns)
    a = tab[cols].to_numpy(np.float64)
    return ImuArrays((t_ns - t0) * 1e-9, a[:, :3], a[:, 3:]), t0, tab


def vo_from_trial(trial: Any, cfg: VoConfig, t0_ns: int, progress: Any = None) -> VoResult:
    """Run VO over the Trial's lazily decoded rectified pairs (stamps in s since ``t0_ns``)."""
    cal, images = trial.calibration, trial.images
    if images is None or cal is None:
        raise EstimationError(
            f"{trial.source}: VO needs left/right images and camera_info; "
            f"images={'yes' if images is not None else 'no'}, calibration={'yes' if cal is not None else 'no'}; "
            "drop 'vo' from --sensors or fix the topic map"
        )
    rig = StereoRig.from_K(np.asarray(cal.K_left), float(cal.baseline_m), int(cal.width), int(cal.height))

    def frames() -> Iterator[tuple[float, NDArray[np.uint8], NDArray[np.uint8]]]:
        for i in range(len(images)):
            try:
                left, right = images.left(i), images.right(i)
            except (IngestError, IndexError):
                continue  # an undecodable frame is a dropped frame; VoResult counts it
            yield (int(images.t_ns[i]) - t0_ns) * 1e-9, _mono(left), _mono(right)

    return run_vo(frames(), rig, cfg, progress=progress)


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


def contact_measurements(trial: Any, imu: ImuArrays, t0_ns: int, T_head_imu: F64, cfg: EstimateConfig,
                         stance: pd.DataFrame | None = None) -> list[Measurement]:
    """Contact-aided kinematics from joint encoders (FK of the COBRA model), at ``contact_rate_hz``.

    ``stance``: optional table ``t_ns, contact_00..contact_11`` from contact inference; without it
    the lowest-links heuristic of :class:`ContactKinematics` decides.
    """
    from cobra_twin.model.kinematics import link_poses
    from cobra_twin.model.spec import COBRA, joint_names

    js = trial.table("joint_states").sort_values("t_ns").drop_duplicates("t_ns")
    qcols = [f"q_{n.split('_')[1]}_rad" for n in joint_names()]
    missing = [c for c in qcols if c not in js]
    if missing:
        raise EstimationError(f"joint_states lack {missing[:3]}...; contact kinematics needs all COBRA joints")
    t = (js["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9
    T_hl = link_poses(COBRA, js[qcols].to_numpy(np.float64))  # (N, 12, 4, 4) links in the head frame
    T_ih = np.linalg.inv(T_head_imu)
    r = np.einsum("ij,nlj->nli", T_ih[:3, :3], T_hl[:, :, :3, 3]) + T_ih[:3, 3]
    rdot = np.gradient(r, t, axis=0)
    step = max(1, int(round((1.0 / cfg.contact_rate_hz) / np.median(np.diff(t)))))
    gyro = np.column_stack([np.interp(t, imu.t_s, imu.gyro_radps[:, k]) for k in range(3)])
    st = None
    if stance is not None:
        scols = [f"contact_{i:02d}" for i in range(COBRA.n_modules)]
        s_t = (stance["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9
        idx = np.clip(np.searchsorted(s_t, t), 0, len(s_t) - 1)
        st = stance[scols].to_numpy(bool)[idx]
    sigma = cfg.contact_sigma_mps + cfg.contact_sigma_growth_mps * np.arange(COBRA.n_modules, dtype=np.float64)
    return [ContactKinematics(float(t[i]), r[i], rdot[i], gyro[i], None if st is None else st[i],
                              sigma_mps=sigma) for i in range(0, len(t), step)]


def mocap_measurements(trial: Any, t0_ns: int, T_head_imu: F64, cfg: EstimateConfig) -> list[Measurement]:
    """Motion-capture head poses as IMU-frame absolute poses, decimated to ``mocap_rate_hz``."""
    tab = trial.table("mocap").sort_values("t_ns").drop_duplicates("t_ns")
    t = (tab["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9
    step = max(1, int(round((1.0 / cfg.mocap_rate_hz) / np.median(np.diff(t))))) if len(t) > 1 else 1
    P = tab[["x_m", "y_m", "z_m"]].to_numpy(np.float64)
    Q = tab[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    cov = np.diag([cfg.mocap_sigma_m**2] * 3 + [cfg.mocap_sigma_rad**2] * 3)
    out: list[Measurement] = []
    for i in range(0, len(t), step):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = so3.quat_to_matrix(Q[i]), P[i]
        T_wi = T @ T_head_imu
        out.append(AbsolutePose(float(t[i]), T_wi[:3, 3], so3.matrix_to_quat(T_wi[:3, :3]), cov))
    return out


def _odom_measurements(trial: Any, t0_ns: int, cfg: EstimateConfig) -> list[Measurement]:
    tab = trial.table("odometry").sort_values("t_ns")
    t = (tab["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9
    v = tab[["vx_mps", "vy_mps", "vz_mps"]].to_numpy(np.float64)
    cov = np.eye(3) * cfg.odom_sigma_mps**2
    return [BodyVelocity(float(ti), vi, cov) for ti, vi in zip(t, v)]


def _ahrs_measurements(imu_tab: pd.DataFrame, t0_ns: int, cfg: EstimateConfig) -> list[Measurement]:
    if "qw" not in imu_tab:
        raise EstimationError("sensor 'ahrs' needs the IMU orientation (qx..qw), which this log does not fill")
    t = (imu_tab["t_ns"].to_numpy(np.int64) - t0_ns) * 1e-9
    q = imu_tab[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
    cov = np.eye(3) * cfg.ahrs_sigma_rad**2
    return [Orientation(float(ti), qi, cov) for ti, qi in zip(t, q)]


def _head_track(t_s: F64, T_w_b: F64, T_head_b: F64, t0_ns: int, name: str) -> Trajectory:
    T_b_head = np.linalg.inv(T_head_b)
    T = T_w_b @ T_b_head
    q = np.array([so3.matrix_to_quat(R) for R in T[:, :3, :3]])
    return Trajectory(t_s + t0_ns * 1e-9, T[:, :3, 3].copy(), q, name)


def _check_sensors(sensors: Sequence[str]) -> tuple[str, ...]:
    bad = [s for s in sensors if s not in SENSORS]
    if bad:
        raise EstimationError(f"unknown sensor(s) {bad}; choose from {', '.join(SENSORS)}")
    if "imu" not in sensors and tuple(sensors) != ("vo",):
        raise EstimationError(
            f"sensors {list(sensors)}: the filter is driven by the IMU; include 'imu', or use 'vo' alone"
        )
    return tuple(sensors)


def _measurements(trial: Any, cfg: EstimateConfig, sensors: tuple[str, ...], imu: ImuArrays,
                  imu_tab: pd.DataFrame, t0_ns: int, T_head_imu: F64, vo: VoResult | None,
                  offset_s: float, stance: pd.DataFrame | None) -> list[Measurement]:
    """All measurements of the chosen sensors (body = IMU frame, IMU clock)."""
    ms: list[Measurement] = []
    if vo is not None:
        T_head_cam = _T(trial.calibration, "T_head_cam", [])
        ms += vo_measurements(vo, np.linalg.inv(T_head_imu) @ T_head_cam, offset_s)
    if "contacts" in sensors:
        ms += contact_measurements(trial, imu, t0_ns, T_head_imu, cfg, stance)
    if "mocap" in sensors:
        ms += mocap_measurements(trial, t0_ns, T_head_imu, cfg)
    if "odom" in sensors:
        ms += _odom_measurements(trial, t0_ns, cfg)
    if "ahrs" in sensors:
        ms += _ahrs_measurements(imu_tab, t0_ns, cfg)
    return ms


def estimate_trial(trial: Any, config: EstimateConfig | None = None, *, stance: pd.DataFrame | None = None,
                   vo: VoResult | None = None, progress: Any = None) -> EstimateResult:
    """Estimate the head trajectory of one Trial with the configured sensors.

    ``vo``: a :class:`VoResult` of this trial from :func:`vo_from_trial` (same ``t0_ns``, the
    first IMU stamp) to reuse across sensor sets; computed here when None.

    Raises
    ------
    EstimationError
        Unknown sensors, or a sensor whose data the log does not have.
    """
    cfg = config or EstimateConfig()
    sensors = _check_sensors(cfg.sensors)
    notes: list[str] = []
    try:
        imu, t0_ns, imu_tab = imu_from_trial(trial)
    except MissingRoleError as err:
        raise EstimationError(f"no IMU in {trial.source}: {err}") from err
    cal = trial.calibration
    T_head_imu = _T(cal, "T_head_imu", notes)
    offset, estimated = cfg.cam_imu_offset_s, False
    if "vo" not in sensors:
        vo = None
    else:
        vo = vo if vo is not None else vo_from_trial(trial, cfg.vo, t0_ns, progress)
        T_head_cam = _T(cal, "T_head_cam", notes)
        if sensors == ("vo",):
            head = _head_track(vo.t_s, vo.T_world_cam, T_head_cam, t0_ns, "vo")
            return EstimateResult(head, None, vo, sensors, None, False, tuple(notes))
        if offset is None:
            try:
                R_ic = (np.linalg.inv(T_head_imu) @ T_head_cam)[:3, :3]
                offset, estimated = cam_imu_offset(vo, imu, cfg.max_cam_imu_offset_s, R_ic), True
            except EstimationError as err:
                offset = 0.0
                notes.append(f"camera-IMU offset not estimated ({err}); 0 used")
    try:
        ms = _measurements(trial, cfg, sensors, imu, imu_tab, t0_ns, T_head_imu, vo, offset or 0.0, stance)
    except MissingRoleError as err:
        raise EstimationError(f"sensors {list(sensors)} need data this log lacks: {err}") from err
    R0 = p0 = None
    first_abs = min((m for m in ms if isinstance(m, AbsolutePose)), key=lambda m: m.t_s, default=None)
    if first_abs is not None:  # absolute poses define the world: start there, not at the origin
        R0, p0 = so3.quat_to_matrix(first_abs.quat_xyzw), first_abs.p_world_m
        notes.append(f"initial pose from the first absolute pose at t={first_abs.t_s:.3f} s")
    res = run_eskf(imu, ms, cfg.eskf, R0=R0, p0=p0)
    T_w_b = np.zeros((len(res.t_s), 4, 4))
    T_w_b[:, 3, 3] = 1.0
    T_w_b[:, :3, :3] = [so3.quat_to_matrix(q) for q in res.quat_xyzw]
    T_w_b[:, :3, 3] = res.p_m
    head = _head_track(res.t_s, T_w_b, T_head_imu, t0_ns, "+".join(sensors))
    return EstimateResult(head, res, vo, sensors, offset, estimated, tuple(notes))
