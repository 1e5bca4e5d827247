"""Build a :class:`MotionInput` from plain tables: twin-style tables or a log's joint/IMU tables.

- :func:`motion_from_tables`: joint table (``q_XX_rad``, ``dq_XX_radps``, ``tau_XX_nm``) and a
  head table with attitude and twist (``qx..qw``, ``vx_mps..``, ``wx_radps..``, world), as
  the twin's ``SimRun`` or an estimator gives them, optionally decimated to a log rate
  (torques averaged over the sample's interval, as a current sensor's filter would).
- :func:`motion_from_imu`: joint table plus the head IMU (specific force and rate in the
  IMU frame, ``T_head_imu``): attitude from the IMU's orientation when filled, else a
  complementary filter (gyro integration, accelerometer tilt correction); head acceleration
  from the specific force with the lever arm removed; velocity by integrating it (a constant
  velocity error changes no residual).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.signal import butter, filtfilt
from scipy.spatial.transform import Rotation, Slerp

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.dynamics import G_WORLD_MPS2, quat_xyzw_to_matrix
from cobra_twin.estimation.contacts.residual import MotionInput

FloatArray = NDArray[np.float64]


def _cols(df: pd.DataFrame, names: list[str], what: str) -> FloatArray:
    missing = [c for c in names if c not in df.columns]
    if missing:
        raise ContactError(f"{what} table lacks columns {missing[:4]}{'...' if len(missing) > 4 else ''}")
    return df[names].to_numpy(dtype=float)


#: the IMU columns the estimator-fed motion reads (:func:`motion_from_estimate`)
IMU_RATE_COLUMNS = ("t_ns", "wx_radps", "wy_radps", "wz_radps")


def joint_columns(n_joints: int) -> tuple[list[str], list[str], list[str]]:
    """Names of the joint angle, rate and torque columns of COBRA's joint table."""
    ids = [f"{k:02d}" for k in range(1, n_joints + 1)]
    return [f"q_{i}_rad" for i in ids], [f"dq_{i}_radps" for i in ids], [f"tau_{i}_nm" for i in ids]


def only_columns(df: pd.DataFrame, names: list[str] | tuple[str, ...]) -> pd.DataFrame:
    """A copy of the columns ``names`` that ``df`` has (a missing one is reported by the reader
    that needs it): the rest of the table, and ``df`` itself, can then be let go."""
    return df[[c for c in names if c in df.columns]].copy()


def joint_arrays(joints: pd.DataFrame, n_joints: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(q, dq, tau) arrays (N, J) from a joint table with COBRA's column names, each its own
    copy (in the table's memory order): a view would hold the whole table's block of floats
    (currents, commands ...) for as long as the motion lives."""

    def own(names: list[str]) -> FloatArray:
        out: FloatArray = np.array(_cols(joints, names, "joint"), order="K", copy=True)
        return out

    q, dq, tau = joint_columns(n_joints)
    return own(q), own(dq), own(tau)


def _time_s(df: pd.DataFrame) -> FloatArray:
    if "t_s" in df.columns:
        return df["t_s"].to_numpy(dtype=float)
    if "t_ns" in df.columns:
        t = df["t_ns"].to_numpy(dtype=np.int64)
        rel: FloatArray = (t - t[0]).astype(np.float64) * 1e-9
        return rel
    raise ContactError("table has neither t_s nor t_ns; cannot place its samples in time")


def centred_mean(x: FloatArray, every: int) -> FloatArray:
    """Mean of ``x`` (N, k) over the ``every`` samples centred on each multiple of ``every``."""
    if every <= 1:
        return x.copy()
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    idx = np.arange(0, len(x), every)
    lo = np.clip(idx - every // 2, 0, len(x))
    hi = np.clip(idx - every // 2 + every, 0, len(x))
    mean: FloatArray = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)[:, None]
    return mean


def motion_from_tables(joints: pd.DataFrame, head: pd.DataFrame, n_joints: int = 11,
                       rate_hz: float | None = None) -> MotionInput:
    """Motion from a joint table and a head attitude/twist table on the same clock.

    Parameters
    ----------
    rate_hz : decimate to this rate (an integer divisor of the tables' rate); None keeps all.
    """
    if len(joints) != len(head):
        raise ContactError(f"joint table has {len(joints)} rows, head table {len(head)}; "
                           "resample them to one clock first")
    t = _time_s(joints)
    q, dq, tau = joint_arrays(joints, n_joints)
    quat = _cols(head, ["qx", "qy", "qz", "qw"], "head")
    v = _cols(head, ["vx_mps", "vy_mps", "vz_mps"], "head")
    w = _cols(head, ["wx_radps", "wy_radps", "wz_radps"], "head")
    every = 1
    if rate_hz is not None:
        table_hz = 1.0 / float(np.median(np.diff(t)))
        every = max(int(round(table_hz / rate_hz)), 1)
        if abs(table_hz / every - rate_hz) > 0.01 * rate_hz:
            raise ContactError(f"cannot decimate {table_hz:.1f} Hz tables to {rate_hz} Hz; "
                               "pick an integer divisor of the table rate")
    sl = slice(None, None, every)
    return MotionInput(t_s=t[sl], q_rad=q[sl], dq_radps=dq[sl], tau_nm=centred_mean(tau, every),
                       R_world_head=quat_xyzw_to_matrix(quat[sl]), w_world_radps=w[sl],
                       v_world_mps=v[sl])


def _tilt_rotation(f_head: FloatArray) -> Rotation:
    """Rotation taking the measured specific-force direction to world +z (yaw left at 0)."""
    f = f_head / np.linalg.norm(f_head)
    roll = np.arctan2(f[1], f[2])
    pitch = np.arctan2(-f[0], np.hypot(f[1], f[2]))
    return Rotation.from_euler("ZYX", [0.0, pitch, roll])


def _resting_specific_force(t_s: FloatArray, f_head_mps2: FloatArray, window_s: float = 2.0,
                             tolerance: float = 0.05) -> FloatArray:
    """Mean specific force (3,) over the first ``window_s`` samples whose magnitude is within
    ``tolerance`` of gravity (a log that begins with a drop or a knock must not set the tilt);
    the first five samples when none is."""
    first = t_s - t_s[0] <= window_s
    g = np.linalg.norm(f_head_mps2, axis=1)
    rest = first & (np.abs(g - abs(G_WORLD_MPS2[2])) <= tolerance * abs(G_WORLD_MPS2[2]))
    out: FloatArray = f_head_mps2[rest].mean(axis=0) if rest.sum() >= 5 else f_head_mps2[:5].mean(axis=0)
    return out


def complementary_attitude(t_s: FloatArray, w_head_radps: FloatArray, f_head_mps2: FloatArray,
                           tau_s: float = 2.0) -> FloatArray:
    """World-from-head attitude (N, 3, 3) from body rate and specific force (head frame).

    Gyro integration, with the tilt pulled toward the accelerometer's gravity direction
    with time constant ``tau_s`` (yaw is free: contact inference does not depend on it).
    """
    R = _tilt_rotation(_resting_specific_force(t_s, f_head_mps2))
    out = np.empty((len(t_s), 3, 3))
    out[0] = R.as_matrix()
    for k in range(1, len(t_s)):
        dt = t_s[k] - t_s[k - 1]
        R = R * Rotation.from_rotvec(0.5 * (w_head_radps[k] + w_head_radps[k - 1]) * dt)
        f_world = R.apply(f_head_mps2[k])
        n = np.linalg.norm(f_world)
        if n > 1e-6:
            # small rotation turning the measured "up" toward world z
            err = np.cross(f_world / n, np.array([0.0, 0.0, 1.0]))
            R = Rotation.from_rotvec(err * min(dt / tau_s, 1.0)) * R
        out[k] = R.as_matrix()
    return out


def motion_from_imu(joints: pd.DataFrame, imu: pd.DataFrame, T_head_imu: FloatArray,
                    n_joints: int = 11) -> MotionInput:
    """Motion from a log's joint table and head IMU table (``t_ns`` stamps on one clock).

    The IMU (specific force ``ax..az_mps2``, rate ``wx..wz_radps`` in its own frame; optional
    ``qx..qw`` orientation) is brought to the head frame with ``T_head_imu`` (4, 4), its
    lever arm removed, and interpolated at the joint stamps.
    """
    if "t_ns" not in joints.columns or "t_ns" not in imu.columns:
        raise ContactError("joint and IMU tables need t_ns stamps to be put on one clock")
    t0 = int(joints["t_ns"].iloc[0])
    tj = (joints["t_ns"].to_numpy(np.int64) - t0) * 1e-9
    ti = (imu["t_ns"].to_numpy(np.int64) - t0) * 1e-9
    if len(ti) < 3:
        raise ContactError(f"the IMU table has {len(ti)} samples; contact inference needs the head IMU")
    R_hi = np.asarray(T_head_imu, float)[:3, :3]
    r_h = np.asarray(T_head_imu, float)[:3, 3]
    w_h = _cols(imu, ["wx_radps", "wy_radps", "wz_radps"], "imu") @ R_hi.T
    f_h = _cols(imu, ["ax_mps2", "ay_mps2", "az_mps2"], "imu") @ R_hi.T
    alpha = np.gradient(w_h, ti, axis=0)
    f_h = f_h - np.cross(alpha, r_h) - np.cross(w_h, np.cross(w_h, r_h))  # at the head origin
    if all(c in imu.columns for c in ("qx", "qy", "qz", "qw")) and imu["qw"].notna().all():
        R_wi = quat_xyzw_to_matrix(_cols(imu, ["qx", "qy", "qz", "qw"], "imu"))
        R_wh = R_wi @ R_hi.T
    else:
        R_wh = complementary_attitude(ti, w_h, f_h)
    a_w = np.einsum("nij,nj->ni", R_wh, f_h) + G_WORLD_MPS2
    w_w = np.einsum("nij,nj->ni", R_wh, w_h)
    v_w = np.vstack([np.zeros(3), np.cumsum(0.5 * (a_w[1:] + a_w[:-1]) * np.diff(ti)[:, None], axis=0)])
    v_w = v_w - _linear_trend(ti, v_w)  # IMU bias drift; a constant offset is harmless
    tq = np.clip(tj, ti[0], ti[-1])

    def interp(x: FloatArray) -> FloatArray:
        return np.stack([np.interp(tq, ti, x[:, k]) for k in range(x.shape[1])], axis=1)

    R_j = Slerp(ti, Rotation.from_matrix(R_wh))(tq).as_matrix()
    q, dq, tau = joint_arrays(joints, n_joints)
    return MotionInput(t_s=tj, q_rad=q, dq_radps=dq, tau_nm=tau, R_world_head=R_j,
                       w_world_radps=interp(w_w), v_world_mps=interp(v_w), a_world_mps2=interp(a_w))


def _linear_trend(t: FloatArray, x: FloatArray) -> FloatArray:
    """Least-squares line through each column of x (N, k) against t: the drift to remove."""
    A = np.column_stack([t, np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    trend: FloatArray = A @ coef
    return trend


def condition_motion(motion: MotionInput, cutoff_hz: float | None = 3.0) -> MotionInput:
    """Joint angles and head rates low-passed (zero-phase, 2nd-order Butterworth at
    ``cutoff_hz``); joint rates and head acceleration re-derived from the smoothed signals;
    torques unchanged. None returns ``motion``.

    Why: the encoder sits on the servo shaft, which rattles inside the gear play, so its
    rate register follows the shaft, not the link (0.26-0.53 rad/s RMS apart on the
    hardware stand-in, against link rates of 0.36-1.06 rad/s RMS, gait1 rigid 0.3 Hz),
    while the angle stays within the play; and the head's instantaneous rates
    carry impact vibration far above the gait band. The rigid-body terms need the links'
    gait-band motion; the smoothed angle's derivative is the better link rate. Offline
    analysis: the filter is non-causal and adds no lag.
    """
    if cutoff_hz is None:
        return motion
    from dataclasses import replace

    fs = 1.0 / float(np.median(np.diff(motion.t_s)))
    if not 0 < cutoff_hz < 0.5 * fs:
        raise ContactError(f"motion filter cutoff {cutoff_hz} Hz must lie in (0, {0.5 * fs:.1f}) Hz")
    b, a = butter(2, cutoff_hz / (0.5 * fs))
    if len(motion.t_s) <= 3 * max(len(a), len(b)):
        return motion
    q = filtfilt(b, a, motion.q_rad, axis=0)
    v = filtfilt(b, a, motion.v_world_mps, axis=0)
    w = filtfilt(b, a, motion.w_world_radps, axis=0)
    return replace(motion, q_rad=q, dq_radps=np.gradient(q, motion.t_s, axis=0), v_world_mps=v,
                   w_world_radps=w, a_world_mps2=np.gradient(v, motion.t_s, axis=0))


def motion_from_trial(trial: object, n_joints: int = 11) -> MotionInput:
    """Motion from an ingested ``Trial``: its joint_states and imu tables and T_head_imu.

    Raises
    ------
    ContactError
        If the trial has no joint torques, no IMU, or no head-IMU calibration.
    """
    roles = getattr(trial, "roles", {})
    for role in ("joint_states", "imu"):
        if role not in roles:
            raise ContactError(f"the log has no readable {role} topic; contact inference needs "
                               "joint torques (current) and the head IMU (map the topic with --topic-map)")
    calib = getattr(trial, "calibration", None)
    if calib is None or getattr(calib, "T_head_imu", None) is None:
        raise ContactError("the log has no head_link -> IMU transform (/tf_static); cannot place the IMU")
    joints = trial.table("joint_states")  # type: ignore[attr-defined]
    imu = trial.table("imu")  # type: ignore[attr-defined]
    return motion_from_imu(joints, imu, np.asarray(calib.T_head_imu, float), n_joints)


#: torque (N m) over which the torque-sign model of the gear play takes the play up (``tanh``)
TAKE_UP_NM = 0.3


def backlash_corrected(motion: MotionInput, backlash_rad: float | None,
                       take_up_nm: float = TAKE_UP_NM) -> MotionInput:
    """Link angles from shaft angles: ``q_link = q_shaft - (b / 2) tanh(tau / take_up)``.

    The encoder reads the servo shaft; the link lags it by half the gear play on the side
    the torque pushes (the paper, "Experiments": "up to 10 deg of servo backlash"). The
    play is taken up smoothly over ``take_up_nm``. None or 0 returns ``motion``.
    """
    if not backlash_rad:
        return motion
    from dataclasses import replace

    if not 0 < backlash_rad < np.radians(20.0):
        raise ContactError(f"backlash {np.degrees(backlash_rad):.1f} deg is outside (0, 20) deg")
    q = motion.q_rad - 0.5 * backlash_rad * np.tanh(motion.tau_nm / take_up_nm)
    return replace(motion, q_rad=q)


#: joint stamps whose head attitude is interpolated at a time, from the estimator's states
#: around them only: the rotations and their interval rotation vectors of one block exist at once
SLERP_BLOCK = 4096


def slerp_matrices(t_s: FloatArray, R: FloatArray, t_query_s: FloatArray) -> FloatArray:
    """Rotations ``R`` (M, 3, 3) at times ``t_s`` (M,) interpolated (Slerp) at the sorted times
    ``t_query_s`` (N,) within them: (N, 3, 3), :data:`SLERP_BLOCK` queries at a time, each block
    from the states that bracket it (the same intervals, so the same bits, as one Slerp over all)."""
    out = np.empty((len(t_query_s), 3, 3))
    for a in range(0, len(t_query_s), SLERP_BLOCK):
        tq = t_query_s[a:a + SLERP_BLOCK]
        # the last state before the block's first time (the interval Slerp takes for it) ...
        lo = max(int(np.searchsorted(t_s, tq[0])) - 1, 0)
        # ... to the first state at or after its last time
        hi = max(min(int(np.searchsorted(t_s, tq[-1])), len(t_s) - 1), lo + 1)
        out[a:a + len(tq)] = Slerp(t_s[lo:hi + 1], Rotation.from_matrix(R[lo:hi + 1]))(tq).as_matrix()
    return out


def motion_from_estimate(joints: pd.DataFrame, imu: pd.DataFrame, t_state_s: FloatArray, R_world_imu: FloatArray,
                         v_world_imu_mps: FloatArray, gyro_bias_radps: FloatArray, t0_imu_ns: int,
                         T_head_imu: FloatArray, n_joints: int = 11) -> MotionInput:
    """Motion from the head estimator's state instead of a second attitude filter.

    Parameters
    ----------
    joints : the log's joint table (``t_ns``, ``q_XX_rad``, ``dq_XX_radps``, ``tau_XX_nm``).
    imu : the IMU table the estimator ran on (``t_ns``, ``wx_radps``..); its rate, less the
        estimated gyro bias, gives the angular velocity.
    t_state_s : (M,) estimator state times, s since ``t0_imu_ns``.
    R_world_imu : (M, 3, 3) estimated attitude of the IMU frame (world z up).
    v_world_imu_mps : (M, 3) estimated IMU velocity, world frame.
    gyro_bias_radps : (M, 3) estimated gyro bias, IMU frame.
    T_head_imu : (4, 4) the IMU's pose in the head frame.

    Returns the motion at the joint stamps (``t_s`` since the first joint stamp, as
    :func:`motion_from_imu`), the head origin's velocity carrying the lever arm.
    """
    if "t_ns" not in joints.columns or "t_ns" not in imu.columns:
        raise ContactError("joint and IMU tables need t_ns stamps to be put on one clock")
    if len(t_state_s) < 3:
        raise ContactError(f"the head estimate has {len(t_state_s)} states; contact inference needs more")
    t0 = int(joints["t_ns"].iloc[0])
    tj = (joints["t_ns"].to_numpy(np.int64) - t0) * 1e-9
    shift = (t0_imu_ns - t0) * 1e-9
    ts = np.asarray(t_state_s, float) + shift
    ti = (imu["t_ns"].to_numpy(np.int64) - t0) * 1e-9
    tq = np.clip(tj, ts[0], ts[-1])

    def interp(t_from: FloatArray, x: FloatArray) -> FloatArray:
        return np.stack([np.interp(tq, t_from, x[:, k]) for k in range(x.shape[1])], axis=1)

    R_hi = np.asarray(T_head_imu, float)[:3, :3]
    r_ih = -R_hi.T @ np.asarray(T_head_imu, float)[:3, 3]  # head origin in the IMU frame
    R_wi = slerp_matrices(ts, R_world_imu, tq)
    w_imu = interp(ti, _cols(imu, ["wx_radps", "wy_radps", "wz_radps"], "imu")) - interp(ts, gyro_bias_radps)
    w_w = np.einsum("nij,nj->ni", R_wi, w_imu)
    v_w = interp(ts, v_world_imu_mps) + np.cross(w_w, np.einsum("nij,j->ni", R_wi, r_ih))
    q, dq, tau = joint_arrays(joints, n_joints)
    return MotionInput(t_s=tj, q_rad=q, dq_radps=dq, tau_nm=tau, R_world_head=R_wi @ R_hi.T,
                       w_world_radps=w_w, v_world_mps=v_w)
