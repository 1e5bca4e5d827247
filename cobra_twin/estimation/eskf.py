"""Error-state EKF driven by the IMU: nominal p, v, q, accel bias, gyro bias; 15 error states.

The IMU is the process input (propagation at the IMU rate, Sola 2017, "Quaternion kinematics
for the error-state Kalman filter", sec. 5); everything else is a measurement plug-in from
:mod:`cobra_twin.estimation.measurements`. Relative poses (VO) use stochastic cloning: the
filter appends a copy of the pose error (6 states) at the time a relative measurement starts.

Where filterpy fits and where not: the *update* of the error state is a plain linear KF update
about a zero mean, so it goes through ``filterpy.kalman.update`` (Joseph form). The nominal
state lives on a manifold (SO(3)): filterpy's additive ``x + K y`` cannot hold a rotation,
and its ``predict`` knows only ``x' = F x``; so the nominal propagation, the injection of the
error into the nominal state (``R <- R exp(dtheta)``) and the reset of the covariance after it
are done here. The covariance prediction ``F P F^T + Q`` is inlined, because it runs 200
times a second and filterpy's generic ``predict`` would re-propagate a zero error mean.

The output is RTS-smoothed by default (:mod:`cobra_twin.estimation.smoother`): the forward pass
writes a tape of its steps, updates and clones, and a backward sweep corrects every recorded pose
with the measurements after it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd
from filterpy.kalman import update as kf_update
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from cobra_twin.errors import EstimationError
from cobra_twin.estimation import so3
from cobra_twin.estimation.eskf_config import EskfConfig, ImuArrays, ImuNoise
from cobra_twin.estimation.imu_propagation import FilterState, PropagatedBlock, Propagator
from cobra_twin.estimation.measurements import (
    BA_, BG_, N_ERR, P_, TH_, V_, Linearized, Measurement,
)
from cobra_twin.estimation.smoother import SmootherTape, apply_corrections
from cobra_twin.estimation.still_start import level_attitude, still_start, still_updates
from cobra_twin.estimation.trajectory import Trajectory

F64 = NDArray[np.float64]

__all__ = ["EskfConfig", "EskfResult", "ForwardPass", "ImuArrays", "ImuNoise", "forward_pass", "level_attitude",
           "run_eskf", "still_start"]


@dataclass(frozen=True)
class EskfResult:
    """Filter output. States are at the recorded IMU stamps, world frame z up, body = IMU frame;
    p, v and the attitude smoothed when ``EskfConfig.smooth`` (biases, sigma and P: the forward filter's).

    ``sigma`` (M, 15) are the 1-sigma of the error states; ``updates`` has one row per
    measurement (t_s, kind, nis, dof, accepted, reason); ``imu_gaps`` are (t_start, t_end) s.
    """

    t_s: F64
    p_m: F64
    v_mps: F64
    quat_xyzw: F64
    ba_mps2: F64
    bg_radps: F64
    sigma: F64
    updates: pd.DataFrame
    imu_gaps: list[tuple[float, float]]
    init: dict[str, object]
    P: F64 | None = None

    def trajectory(self, name: str = "eskf") -> Trajectory:
        """The body trajectory as a :class:`Trajectory`."""
        return Trajectory(self.t_s, self.p_m, self.quat_xyzw, name)

    def summary(self) -> dict[str, object]:
        """Diagnostics for metrics.json: counts, mean NIS per measurement kind, gaps, init."""
        out: dict[str, object] = {"n_states": len(self.t_s), "imu_gaps": self.imu_gaps,
                                  "init": self.init, "measurements": {}}
        for kind, g in self.updates.groupby("kind"):
            acc = g[g["accepted"]]
            out["measurements"][kind] = {  # type: ignore[index]
                "n": len(g), "accepted": len(acc), "rejected_gate": int((g["reason"] == "gate").sum()),
                "not_applicable": int((~g["accepted"] & (g["reason"] != "gate")).sum()),
                "mean_nis": float(acc["nis"].mean()) if len(acc) else None,
                "dof": int(g["dof"].max()) if len(g) else 0,
            }
        return out


def _initial_P(cfg: EskfConfig, R0: F64) -> F64:
    """Initial covariance; the attitude sigmas are about the world axes (roll, pitch, yaw), so a
    tight yaw prior stays on yaw whatever way the IMU is mounted."""
    d = np.concatenate([
        np.full(3, cfg.init_sigma_p_m), np.full(3, cfg.init_sigma_v_mps), np.zeros(3),
        np.full(3, cfg.init_sigma_ba_mps2), np.full(3, cfg.init_sigma_bg_radps),
    ])
    P = np.diag(d**2)
    att = np.diag(np.asarray(cfg.init_sigma_att_rad, dtype=float) ** 2)
    P[TH_, TH_] = R0.T @ att @ R0  # local error: dtheta_world = R0 dtheta
    return P


def _inject(x: FilterState, dx: F64) -> None:
    """Add the error estimate to the nominal state and reset the covariance (Sola eq. 287)."""
    x.p = x.p + dx[P_]
    x.v = x.v + dx[V_]
    x.R = x.R @ so3.exp(dx[TH_])
    x.ba = x.ba + dx[BA_]
    x.bg = x.bg + dx[BG_]
    G = np.eye(x.n)
    G[TH_, TH_] -= so3.skew(0.5 * dx[TH_])
    if x.n > N_ERR:
        x.clone_p = x.clone_p + dx[15:18]
        x.clone_R = x.clone_R @ so3.exp(dx[18:21])
        G[18:21, 18:21] -= so3.skew(0.5 * dx[18:21])
    P = G @ x.P @ G.T
    x.P = 0.5 * (P + P.T)


def _make_clone(x: FilterState, t_s: float) -> None:
    """Replace any clone by a copy of the current pose (p, theta) at ``t_s``."""
    Pc = x.P[:N_ERR, :N_ERR]
    J = np.zeros((21, N_ERR))
    J[:N_ERR] = np.eye(N_ERR)
    J[15:18, P_] = np.eye(3)
    J[18:21, TH_] = np.eye(3)
    x.P = J @ Pc @ J.T
    x.clone_t_s, x.clone_p, x.clone_R = t_s, x.p.copy(), x.R.copy()


def _update(x: FilterState, m: Measurement, cfg: EskfConfig, n_rejected: int = 0,
            tape: SmootherTape | None = None) -> tuple[float, int, bool, str]:
    """One measurement: linearize, gate on the NIS, Joseph-form update via filterpy, inject
    (and, with a ``tape``, what the smoother needs of it)."""
    lin = m.linearize(x)
    if isinstance(lin, str):
        return math.nan, 0, False, lin
    y, H, Rm = lin if isinstance(lin, Linearized) else Linearized(*lin)
    if H.shape[1] != x.n:
        return math.nan, len(y), False, f"H has {H.shape[1]} columns, state has {x.n}"
    S = H @ x.P @ H.T + Rm
    try:
        nis = float(y @ np.linalg.solve(S, y))
    except np.linalg.LinAlgError:
        return math.nan, len(y), False, "singular innovation covariance"
    gate_on = (cfg.gate_probability < 1.0 and n_rejected < cfg.gate_max_rejections
               and m.kind not in cfg.ungated_kinds)
    if gate_on and nis > _gate(cfg.gate_probability, len(y)):
        return nis, len(y), False, "gate"
    dx, P = kf_update(np.zeros(x.n), x.P, y, Rm, H)
    dx = np.asarray(dx, dtype=np.float64).ravel()
    if tape is not None:
        tape.update(y, H, S, x.P, dx)
    x.P = P
    _inject(x, dx)
    return nis, len(y), True, ""


@functools.lru_cache(maxsize=64)
def _gate(probability: float, dof: int) -> float:
    """The chi-square NIS gate (scipy's ppf costs more than the rest of an update: asked once)."""
    return float(chi2.ppf(probability, dof))


def _check_imu(imu: ImuArrays) -> None:
    t = np.asarray(imu.t_s)
    if t.ndim != 1 or len(t) < 2:
        raise EstimationError(f"IMU needs at least 2 samples, got {np.shape(t)}")
    if np.shape(imu.accel_mps2) != (len(t), 3) or np.shape(imu.gyro_radps) != (len(t), 3):
        raise EstimationError("IMU accel_mps2 and gyro_radps must be (N, 3) like t_s (N,)")
    if np.any(np.diff(t) <= 0):
        raise EstimationError("IMU stamps must increase strictly; sort and de-duplicate the table first")
    if not (np.all(np.isfinite(imu.accel_mps2)) and np.all(np.isfinite(imu.gyro_radps))):
        raise EstimationError("IMU samples contain NaN/inf; drop them before filtering")


def run_eskf(
    imu: ImuArrays,
    measurements: Iterable[Measurement] = (),
    config: EskfConfig | None = None,
    *,
    R0: F64 | None = None,
    p0: F64 | None = None,
    v0: F64 | None = None,
    T_body_imu: F64 | None = None,
    still_until_s: float | None = None,
) -> EskfResult:
    """Run the filter over a whole IMU stream and a set of measurements.

    Parameters
    ----------
    imu : ImuArrays
        Body-frame IMU, strictly increasing stamps (s).
    measurements : iterable of Measurement
        Any order; processed in time order between IMU samples. Relative measurements make the
        filter clone the pose at their ``t_from_s``.
    R0, p0, v0 : optional
        Initial attitude (IMU -> world), position, velocity. Default: gravity-aligned attitude
        from the still start (:func:`still_start`), zero position and velocity.
    T_body_imu : (4, 4), optional
        Mount of the IMU in the body: the default initial state puts the *body* (not the IMU)
        at the origin, with yaw 0 (its x axis along world x).
    still_until_s : optional
        The body is known to move from here (e.g. the first joint command): the still start
        ends before it.

    Raises
    ------
    EstimationError
        On malformed IMU input.
    """
    return forward_pass(imu, measurements, config, R0=R0, p0=p0, v0=v0, T_body_imu=T_body_imu,
                        still_until_s=still_until_s).finish()


class ForwardPass:
    """The filter's forward pass over a log, before the smoother: its ``updates`` (one row per
    measurement: t_s, kind, nis, dof, accepted, reason) are final, and :meth:`finish` smooths
    (when configured) and returns the :class:`EskfResult`. A caller that only needs the
    innovations of a pass (to decide whether to filter again) skips the smoother's cost."""

    def __init__(self, rec: _Recorder, tape: SmootherTape | None, n_end: int, updates: pd.DataFrame,
                 gaps: list[tuple[float, float]], info: dict[str, object]) -> None:
        self._rec, self._tape, self._n_end = rec, tape, n_end
        self.updates, self._gaps, self._info = updates, gaps, info

    def finish(self) -> EskfResult:
        """The result: the RTS-smoothed states when the config smooths, else the forward ones."""
        if self._tape is not None:
            self._rec.smooth(self._tape, self._n_end)
            self._tape = None
        return self._rec.result(self.updates, self._gaps, self._info)


def forward_pass(
    imu: ImuArrays,
    measurements: Iterable[Measurement] = (),
    config: EskfConfig | None = None,
    *,
    R0: F64 | None = None,
    p0: F64 | None = None,
    v0: F64 | None = None,
    T_body_imu: F64 | None = None,
    still_until_s: float | None = None,
) -> ForwardPass:
    """:func:`run_eskf`'s forward pass (same arguments): call :meth:`ForwardPass.finish` for its result."""
    cfg = config or EskfConfig()
    _check_imu(imu)
    t = np.asarray(imu.t_s, dtype=np.float64)
    acc = np.asarray(imu.accel_mps2, dtype=np.float64)
    gyr = np.asarray(imu.gyro_radps, dtype=np.float64)
    still = still_start(imu, cfg, still_until_s)
    T_bi = np.eye(4) if T_body_imu is None else np.asarray(T_body_imu, dtype=np.float64)
    R_init = level_attitude(still.f_mean_mps2, T_bi[:3, :3])
    bg0 = still.gyro_mean_radps if still.static else np.zeros(3)
    info = still.info()
    R_start = R_init if R0 is None else np.asarray(R0, float)
    # the body at the origin: p_imu = R_wi R_ib t_bi
    x = FilterState(R_start @ T_bi[:3, :3].T @ T_bi[:3, 3] if p0 is None else np.asarray(p0, float),
               np.zeros(3) if v0 is None else np.asarray(v0, float),
               R_start, np.zeros(3), bg0, _initial_P(cfg, R_start))
    events = _schedule([*measurements, *still_updates(still, t, cfg)], t[0], t[-1])
    rows: list[tuple[float, str, float, int, bool, str]] = list(events.dropped)
    prop = Propagator(cfg)
    rec = _Recorder(len(t), cfg)
    gaps: list[tuple[float, float]] = []
    nominal_dt = float(np.median(np.diff(t)))
    ei = 0
    ev = events.items
    rejected: dict[str, int] = {}
    tape = SmootherTape() if cfg.smooth else None
    prop.tape = tape
    rec.add(t[0], x, tape)
    plain = _PlainSteps(t, [e[0] for e in ev], cfg.max_imu_dt_s)
    k = 0
    while k < len(t) - 1:
        end = plain.until(k, ei)
        if end - k >= 2:  # whole IMU intervals without an event or gap: one block
            block = prop.run(x, acc[k:end], gyr[k:end], plain.dt[k:end])
            rec.add_block(t, k, block, x, tape)
            k = end
            continue
        t_now, t_next = t[k], t[k + 1]
        if t_next - t_now > cfg.max_imu_dt_s:
            gaps.append((float(t_now), float(t_next)))
        while ei < len(ev) and ev[ei][0] <= t_next:
            t_ev, is_clone, m = ev[ei]
            _advance(prop, x, acc[k], gyr[k], t_ev - t_now, nominal_dt, cfg, t_next - t[k])
            t_now = t_ev
            if is_clone or m is None:  # clone events carry no measurement
                if tape is not None:
                    tape.clone(x.n)
                _make_clone(x, t_ev)
            else:
                nis, dof, ok, why = _update(x, m, cfg, rejected.get(m.kind, 0), tape)
                rejected[m.kind] = rejected.get(m.kind, 0) + 1 if why == "gate" else 0
                rows.append((float(t_ev), m.kind, nis, dof, ok, why))
            ei += 1
        _advance(prop, x, acc[k], gyr[k], t_next - t_now, nominal_dt, cfg, t_next - t[k])
        if (k + 1) % cfg.record_every == 0:
            rec.add(t_next, x, tape)
        k += 1
    info = {**info, "imu_samples": int(len(t)), "t0_s": float(t[0]), "smoothed": tape is not None}
    updates = pd.DataFrame(rows, columns=["t_s", "kind", "nis", "dof", "accepted", "reason"])
    return ForwardPass(rec, tape, x.n, updates.sort_values("t_s", kind="stable").reset_index(drop=True),
                       gaps, info)


def _advance(prop: Propagator, x: FilterState, a: F64, w: F64, dt: float, nominal_dt: float,
             cfg: EskfConfig, interval_s: float) -> None:
    """Propagate by ``dt`` with the IMU sample held; across a gap (IMU ``interval_s`` longer than
    ``max_imu_dt_s``) in sub-steps of ``nominal_dt`` with the held-input error added to Q."""
    if dt <= 0.0:
        return
    if interval_s <= cfg.max_imu_dt_s:
        prop.step(x, a, w, dt)
        return
    n = int(math.ceil(dt / nominal_dt))
    h = dt / n
    q = np.zeros(N_ERR)
    q[V_] = cfg.gap_accel_sigma_mps2**2 * h * interval_s
    q[TH_] = cfg.gap_gyro_sigma_radps**2 * h * interval_s
    for _ in range(n):
        prop.step(x, a, w, h, q)


class _PlainSteps:
    """Which IMU intervals hold no event and no gap (:meth:`Propagator.run` takes them whole)."""

    def __init__(self, t: F64, event_t: list[float], max_dt_s: float) -> None:
        self.t = t
        self.dt = np.diff(t)
        self.event_t = np.asarray(event_t, dtype=np.float64)
        self.gaps = np.flatnonzero(self.dt > max_dt_s)

    def until(self, k: int, ei: int) -> int:
        """End (exclusive) of the plain intervals from ``k``, the next event being ``ei``."""
        end = len(self.t) - 1
        if ei < len(self.event_t):  # interval j holds the event when t[j + 1] >= its stamp
            end = min(end, int(np.searchsorted(self.t, self.event_t[ei], side="left")) - 1)
        g = int(np.searchsorted(self.gaps, k))
        if g < len(self.gaps):
            end = min(end, int(self.gaps[g]))
        return end


class _Events(NamedTuple):
    items: list[tuple[float, bool, Measurement | None]]
    dropped: list[tuple[float, str, float, int, bool, str]]


def _schedule(measurements: Iterable[Measurement], t0: float, t1: float) -> _Events:
    """Time-ordered updates and clone requests; measurements outside the IMU span are dropped."""
    items: list[tuple[float, bool, Measurement | None]] = []
    dropped = []
    clone_times: set[float] = set()
    for m in measurements:
        if not (t0 < m.t_s <= t1):
            dropped.append((float(m.t_s), m.kind, math.nan, 0, False, "outside IMU span"))
            continue
        items.append((float(m.t_s), False, m))
        t_from = getattr(m, "t_from_s", None)
        if t_from is not None and t0 <= t_from <= t1:
            clone_times.add(float(t_from))
    items.extend((tc, True, None) for tc in clone_times)
    # at equal stamps: updates first (they may use the old clone), then the new clone
    items.sort(key=lambda e: (e[0], e[1]))
    return _Events(items, dropped)


class _Recorder:
    def __init__(self, n: int, cfg: EskfConfig) -> None:
        m = n // cfg.record_every + 2
        self.t = np.empty(m)
        self.X = np.empty((m, 21))  # p, v, R (row-major 9), ba, bg
        self.S = np.empty((m, N_ERR))
        self.P = np.empty((m, N_ERR, N_ERR)) if cfg.record_covariance else None
        self.i = 0
        self.record_every = cfg.record_every

    def add(self, t: float, x: FilterState, tape: SmootherTape | None = None) -> None:
        i = self.i
        if tape is not None:
            tape.record(i, x.P)
        self.t[i] = t
        row = self.X[i]
        row[0:3], row[3:6], row[6:15], row[15:18], row[18:21] = x.p, x.v, x.R.ravel(), x.ba, x.bg
        self.S[i] = x.P.diagonal()[:N_ERR]
        if self.P is not None:
            self.P[i] = x.P[:N_ERR, :N_ERR]
        self.i += 1

    def add_block(self, t: F64, k0: int, b: PropagatedBlock, x: FilterState, tape: SmootherTape | None = None) -> None:
        """The states of a block that started at IMU sample ``k0`` (every ``record_every``-th)."""
        k = np.arange(k0 + 1, k0 + 1 + len(b.p))
        keep = np.flatnonzero(k % self.record_every == 0)
        i, m = self.i, len(keep)
        if tape is not None:
            rows = np.full(len(k), -1, np.int64)
            rows[keep] = np.arange(i, i + m)
            tape.steps(b.dt, b.FA, b.FR, b.dRT, rows, b.P)
        self.t[i : i + m] = t[k[keep]]
        X = self.X[i : i + m]
        X[:, 0:3], X[:, 3:6], X[:, 6:15] = b.p[keep], b.v[keep], b.R[keep].reshape(m, 9)
        X[:, 15:18], X[:, 18:21] = x.ba, x.bg
        P = b.P[keep]
        self.S[i : i + m] = np.diagonal(P, axis1=1, axis2=2)[:, :N_ERR]
        if self.P is not None:
            self.P[i : i + m] = P[:, :N_ERR, :N_ERR]
        self.i += m

    def smooth(self, tape: SmootherTape, n_end: int) -> None:
        """Replace the recorded p, v and attitude by the RTS-smoothed ones."""
        apply_corrections(self.X[: self.i], tape.corrections(self.i, n_end))

    def result(self, updates: pd.DataFrame, gaps: list[tuple[float, float]], info: dict[str, object]) -> EskfResult:
        n = self.i
        X = self.X[:n]
        quat = Rotation.from_matrix(X[:, 6:15].reshape(-1, 3, 3)).as_quat()  # scipy: xyzw, like ours
        quat *= np.where(quat[:, 3:4] < 0, -1.0, 1.0)
        sigma = np.sqrt(np.maximum(self.S[:n], 0.0))
        return EskfResult(self.t[:n].copy(), X[:, 0:3].copy(), X[:, 3:6].copy(), quat,
                          X[:, 15:18].copy(), X[:, 18:21].copy(), sigma, updates, gaps, info,
                          None if self.P is None else self.P[:n].copy())


