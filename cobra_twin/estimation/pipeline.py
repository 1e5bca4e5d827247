"""One trial's body-trajectory estimate: Trial tables -> measurements -> ESKF (or VO alone).

The filter body is the IMU frame; the output is the pose of the *body frame* (COBRA's
``head_link``; any robot's ``base_link``, chosen by option, calibration file or the log's
own frames: :func:`cobra_twin.estimation.from_log.rig_for`). Sensors: ``imu`` (process input,
and the IMU's own orientation where the driver fills one, as robot_localization's ``imu0``
fuses it), ``vo`` (stereo relative poses), ``contacts`` (contact-aided kinematics from the
joint encoders), ``mocap`` (absolute poses, for ablations), ``odom`` (wheel odometry twist),
``ahrs`` (the IMU orientation, required). The output is marked where it is dead reckoning
(:mod:`cobra_twin.estimation.aiding`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import EstimationError, MissingRoleError
from cobra_twin.estimation import so3
from cobra_twin.estimation.aiding import Aiding, aiding_notes, assess_aiding
from cobra_twin.estimation.eskf import EskfConfig, EskfResult, ImuArrays, forward_pass, run_eskf
from cobra_twin.estimation.from_log import (
    Rig, cam_imu_offset, commands_start_s, has_orientation, imu_from_trial, imu_noise, mocap_measurements,
    odom_measurements, orientation_measurements, rig_for, vo_from_trial, vo_measurements,
)
from cobra_twin.estimation.measurements import (
    AbsolutePose, ContactKinematics, Measurement, Orientation, RelativePose,
)
from cobra_twin.estimation.trajectory import Trajectory
from cobra_twin.estimation.vo import VoConfig, VoResult
from cobra_twin.estimation.vo_cache import vo_from_trial_cached
from cobra_twin.ingest.calibration import HEAD_FRAME, RigCalibration

__all__ = ["SENSORS", "EstimateConfig", "EstimateResult", "cam_imu_offset", "contact_measurements",
           "estimate_trial", "imu_from_trial", "vo_from_trial", "vo_measurements"]

F64 = NDArray[np.float64]
SENSORS = ("imu", "vo", "contacts", "mocap", "odom", "ahrs")


@dataclass(frozen=True)
class EstimateConfig:
    """Which sensors to fuse, the calibration, and the generic noise (1-sigma, SI units).

    The generic sigmas are used only where neither the log's messages nor ``calibration``
    say (a note says so). ``max_unaided_s``: a stretch longer than this without an aiding
    measurement is dead reckoning (marked in :attr:`EstimateResult.aiding`).
    """

    sensors: tuple[str, ...] = ("imu", "vo")
    eskf: EskfConfig = field(default_factory=EskfConfig)
    vo: VoConfig = field(default_factory=VoConfig)
    calibration: RigCalibration | None = None  # a calibration file's values, over the log's
    body_frame: str | None = None  # the frame whose pose is estimated; None: the calibration's, or the log's
    fuse_imu_orientation: bool = True  # the IMU's own orientation with "imu", where the log fills it
    cam_imu_offset_s: float | None = None  # None: the calibration's, else estimated from gyro vs VO
    max_cam_imu_offset_s: float = 0.1
    max_unaided_s: float = 0.5
    vo_nis_tighten_below: float = 0.25  # VO's mean NIS / dof under this: its covariance is matched (0: never)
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
    """Body trajectory (world, z up), filter output (body = IMU frame) and diagnostics.

    ``head`` is the body frame's track (``body_frame``: COBRA's ``head_link``, or the log's
    own) at every filter state, aided or not; ``aiding`` says which poses an aiding measurement
    bounds, and :meth:`aided_head` is the track with the dead reckoning left out.
    """

    head: Trajectory
    eskf: EskfResult | None
    vo: VoResult | None
    sensors: tuple[str, ...]
    cam_imu_offset_s: float | None
    cam_imu_offset_estimated: bool
    notes: tuple[str, ...] = ()
    aiding: Aiding | None = None
    body_frame: str = HEAD_FRAME
    calibration: RigCalibration | None = None

    def aided_head(self) -> Trajectory:
        """``head`` where it is aided: stops at the last aiding measurement, gaps left out."""
        if self.aiding is None:
            return self.head
        k = self.aiding.aided
        h = self.head
        return Trajectory(h.t_s[k], h.p_xyz_m[k], h.quat_xyzw[k], h.name)

    def diagnostics(self) -> dict[str, Any]:
        """JSON-ready diagnostics: filter updates/NIS, IMU gaps, VO gaps, offsets, aiding, notes."""
        out: dict[str, Any] = {"sensors": list(self.sensors), "notes": list(self.notes),
                               "body_frame": self.body_frame,
                               "cam_imu_offset_s": self.cam_imu_offset_s,
                               "cam_imu_offset_estimated": self.cam_imu_offset_estimated}
        if self.aiding is not None:  # its stamps count from the first IMU sample (the head's first pose)
            a = self.aiding
            out["aiding"] = {"n_poses": int(a.aided.size), "n_aided": int(a.aided.sum()),
                             "last_aiding_s": a.last_aiding_s, "last_aiding_kind": a.last_kind,
                             "dead_reckoning_s": [[s0, s1] for s0, s1 in a.unaided],
                             "t0_s": float(self.head.t_s[0]) if len(self.head) else None}
        if self.eskf is not None:
            out["filter"] = self.eskf.summary()
        if self.vo is not None:
            f = self.vo.frames
            out["vo"] = {"frames": len(f), "steps": len(self.vo.steps), "dropped_frames": self.vo.dropped_frames,
                         "gaps": [g._asdict() for g in self.vo.gaps],
                         "median_inliers": float(f["n_inliers"].median()) if len(f) else None}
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




def _body_track(t_s: F64, T_w_x: F64, T_body_x: F64, t0_ns: int, name: str) -> Trajectory:
    """Poses of the body from poses of a sensor frame x (``T_body_x`` its mount)."""
    T = T_w_x @ np.linalg.inv(T_body_x)
    q = so3.matrix_to_quat_many(T[:, :3, :3])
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
                  imu_tab: pd.DataFrame, t0_ns: int, rig: Rig, vo: VoResult | None,
                  offset_s: float, stance: pd.DataFrame | None, notes: list[str]) -> list[Measurement]:
    """All measurements of the chosen sensors (body = IMU frame, IMU clock)."""
    ms: list[Measurement] = []
    if vo is not None and rig.T_body_cam is not None:
        ms += vo_measurements(vo, rig.T_imu_body @ rig.T_body_cam, offset_s)
    if "contacts" in sensors:
        if rig.body_frame != HEAD_FRAME:
            raise EstimationError(f"sensor 'contacts' is COBRA's kinematics from {HEAD_FRAME}; the body frame is "
                                  f"{rig.body_frame}: pass --body-frame {HEAD_FRAME} or drop 'contacts'")
        ms += contact_measurements(trial, imu, t0_ns, rig.T_body_imu, cfg, stance)
    if "mocap" in sensors:
        ms += mocap_measurements(trial, t0_ns, rig.T_body_imu, cfg.mocap_rate_hz, cfg.mocap_sigma_m,
                                 cfg.mocap_sigma_rad)
    if "odom" in sensors:
        m, n = odom_measurements(trial, t0_ns, rig, imu, cfg.odom_sigma_mps)
        ms += m
        notes += n
    if "ahrs" in sensors or (cfg.fuse_imu_orientation and has_orientation(imu_tab)):
        m, n = orientation_measurements(imu_tab, t0_ns, rig, cfg.ahrs_sigma_rad)
        ms += m
        notes += n if "ahrs" in sensors else [f"{n[0]}; the IMU's own orientation is fused (as robot_localization's "
                                              f"imu0 does), {len(m)} messages"]
    return ms


def _initial_pose(ms: list[Measurement], notes: list[str]) -> tuple[F64 | None, F64 | None]:
    """Where absolute poses exist, the world is theirs; where only attitudes, the attitude is."""
    first_abs = min((m for m in ms if isinstance(m, AbsolutePose)), key=lambda m: m.t_s, default=None)
    if first_abs is not None:  # absolute poses define the world: start there, not at the origin
        notes.append(f"initial pose from the first absolute pose at t={first_abs.t_s:.3f} s")
        return so3.quat_to_matrix(first_abs.quat_xyzw), first_abs.p_world_m
    first_att = min((m for m in ms if isinstance(m, Orientation)), key=lambda m: m.t_s, default=None)
    if first_att is not None:  # the orientation's world frame (its yaw too), so the two agree
        notes.append(f"initial attitude from the first IMU orientation at t={first_att.t_s:.3f} s")
        return so3.quat_to_matrix(first_att.quat_xyzw), None
    return None, None


def _camera_offset(cfg: EstimateConfig, rig: Rig, vo: VoResult, imu: ImuArrays,
                   notes: list[str]) -> tuple[float, bool]:
    if cfg.cam_imu_offset_s is not None:
        return cfg.cam_imu_offset_s, False
    if rig.calibration.camera_time_offset_s is not None:
        return rig.calibration.camera_time_offset_s, False
    try:
        R_ic = (rig.T_imu_body @ (rig.T_body_cam if rig.T_body_cam is not None else np.eye(4)))[:3, :3]
        return cam_imu_offset(vo, imu, cfg.max_cam_imu_offset_s, R_ic), True
    except EstimationError as err:
        notes.append(f"camera-IMU offset not estimated ({err}); 0 used")
        return 0.0, False


def estimate_trial(trial: Any, config: EstimateConfig | None = None, *, stance: pd.DataFrame | None = None,
                   vo: VoResult | None = None, progress: Any = None,
                   cache_dir: str | os.PathLike[str] | None = None) -> EstimateResult:
    """Estimate the body trajectory of one Trial with the configured sensors.

    ``vo``: a :class:`VoResult` of this trial from :func:`vo_from_trial` (same ``t0_ns``, the
    first IMU stamp) to reuse across sensor sets; computed here when None, or read from
    ``cache_dir`` where an earlier analysis of the same log and tracker stored it
    (:mod:`~cobra_twin.estimation.vo_cache`).

    Raises
    ------
    EstimationError
        Unknown sensors, or a sensor whose data the log does not have.
    """
    cfg = config or EstimateConfig()
    sensors = _check_sensors(cfg.sensors)
    try:
        imu, t0_ns, imu_tab = imu_from_trial(trial)
    except MissingRoleError as err:
        raise EstimationError(f"no IMU in {trial.source}: {err}") from err
    rig = rig_for(trial, cfg.calibration, cfg.body_frame, need_camera="vo" in sensors)
    notes = list(rig.notes)
    offset, estimated = None, False
    if "vo" not in sensors:
        vo = None
    else:
        vo = vo if vo is not None else vo_from_trial_cached(trial, cfg.vo, t0_ns, progress, rig, cache_dir)
        if sensors == ("vo",):
            head = _body_track(vo.t_s, vo.T_world_cam, np.asarray(rig.T_body_cam), t0_ns, "vo")
            return EstimateResult(head, None, vo, sensors, None, False, tuple(notes), None, rig.body_frame,
                                  rig.calibration)
        offset, estimated = _camera_offset(cfg, rig, vo, imu, notes)
    try:
        ms = _measurements(trial, cfg, sensors, imu, imu_tab, t0_ns, rig, vo, offset or 0.0, stance, notes)
    except MissingRoleError as err:
        raise EstimationError(f"sensors {list(sensors)} need data this log lacks: {err}") from err
    R0, p0 = _initial_pose(ms, notes)
    noise, noise_notes = imu_noise(rig, cfg.eskf.noise)
    notes += noise_notes
    eskf_cfg = replace(cfg.eskf, noise=noise)
    still_until = commands_start_s(trial, t0_ns)
    first = forward_pass(imu, ms, eskf_cfg, R0=R0, p0=p0, T_body_imu=rig.T_body_imu, still_until_s=still_until)
    scaled = _consistent_vo(ms, first.updates, cfg.vo_nis_tighten_below)
    if scaled is None:
        res = first.finish()
    else:  # the first pass is only read for its innovations: it is never smoothed
        del first
        ms, scale = scaled
        notes.append(f"VO covariance x{scale:.3g}: its innovations were {scale:.3g} of what it claimed on a "
                     f"first pass (mean NIS {scale * 6:.2f} for 6 dof); refiltered with it")
        res = run_eskf(imu, ms, eskf_cfg, R0=R0, p0=p0, T_body_imu=rig.T_body_imu, still_until_s=still_until)
    notes += _still_note(res)
    T_w_i = np.zeros((len(res.t_s), 4, 4))
    T_w_i[:, 3, 3] = 1.0
    T_w_i[:, :3, :3] = so3.quat_to_matrix_many(res.quat_xyzw)
    T_w_i[:, :3, 3] = res.p_m
    head = _body_track(res.t_s, T_w_i, rig.T_body_imu, t0_ns, "+".join(sensors))
    rel = {float(m.t_s): float(getattr(m, "t_from_s")) for m in ms if hasattr(m, "t_from_s")}
    aiding = assess_aiding(res.t_s, res.updates, rel, cfg.max_unaided_s)
    notes += aiding_notes(aiding, float(res.t_s[-1]), 0.0)
    return EstimateResult(head, res, vo, sensors, offset, estimated, tuple(notes), aiding, rig.body_frame,
                          rig.calibration)


def _consistent_vo(ms: list[Measurement], u: pd.DataFrame,
                   below: float) -> tuple[list[Measurement], float] | None:
    """VO relative poses with their covariance scaled to what the filter saw (covariance matching),
    when VO claimed far less accuracy than it had: its mean NIS below ``below`` x its dof.

    Only ever tightened: a VO that claims too much is the gate's business. None: no change.
    ``u``: the first pass's updates (:attr:`EskfResult.updates`).
    """
    acc = u[(u["kind"] == "relative_pose") & u["accepted"].astype(bool)]
    if len(acc) < 20 or below <= 0:
        return None
    ratio = float(acc["nis"].mean()) / float(acc["dof"].max())
    if not ratio < below:
        return None
    scale = max(ratio, 1e-3)
    out = [replace(m, cov=m.cov * scale) if isinstance(m, RelativePose) else m for m in ms]
    return out, scale


def _still_note(res: EskfResult) -> list[str]:
    i: dict[str, Any] = dict(res.init)
    if i.get("static"):
        return [f"still start: {i['n_samples']} IMU samples to t={i['still_until_s']:.2f} s (gyro spread "
                f"{float(i['gyro_spread_radps']):.3g} rad/s); gyro bias "
                f"{np.round(np.asarray(i['gyro_bias_radps'], float), 4).tolist()} rad/s estimated there"]
    return [f"no still start (gyro spread {float(i['gyro_spread_radps']):.3g} rad/s over the first "
            f"{float(i['still_until_s']):.2f} s): gyro bias starts at 0"]
