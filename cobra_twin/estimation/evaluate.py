"""Trajectory evaluation against a reference with evo: association, alignment, APE / RPE.

Everything numerical goes through evo (``evo.core.sync``, ``PosePath3D.align``,
``evo.main_ape`` / ``evo.main_rpe``), so that ``evo_ape tum ref.txt est.txt -a`` on the files
:func:`export_tum_pair` writes gives the same APE. Only the clock offset estimate is ours:
cross-correlation of the angular-speed magnitude of both trajectories, which needs no
alignment of the frames. The path length that the APE is divided by is ours too
(:func:`path_length_m`): evo's ``path_length`` sums every increment, and white noise
inflates that sum without bound (1 mm at 120 Hz turns a 2.3 m walk into 6.1 m).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from cobra_twin.errors import EstimationError
from cobra_twin.estimation.timesync import signal_offset
from cobra_twin.estimation.trajectory import Trajectory, evo_copy, to_evo, with_evo_poses, write_tum

F64 = NDArray[np.float64]

AlignMode = Literal["se3", "sim3", "none"]

#: The reference path is measured in steps of at least this many position-noise sigmas...
PATH_STEP_NOISE_SIGMAS = 20.0
#: ... and never finer than 1 mm (a mocap system's resolution) nor coarser than 10 cm (m).
PATH_STEP_MIN_M = 0.001
PATH_STEP_MAX_M = 0.10


@dataclass(frozen=True)
class Evaluation:
    """Result of comparing an estimate to a reference (units in the names).

    ``clock_offset_s`` was added to the estimate's stamps before association
    (``t_ref = t_est + clock_offset_s``). ``n_associated`` of ``n_est`` estimate poses (and of
    ``n_ref`` reference poses) found a partner within ``max_diff_s``. ``path_length_ref_m``
    is the reference's path (all its poses from the first to the last associated stamp)
    measured in steps of at least ``path_length_step_m`` (:func:`path_length_m`); the APE
    percentage divides by it.
    """

    ape_rmse_m: float
    ape_mean_m: float
    ape_median_m: float
    ape_max_m: float
    ape_std_m: float
    n_associated: int
    n_est: int
    n_ref: int
    max_diff_s: float
    clock_offset_s: float
    clock_offset_estimated: bool
    align: str
    scale: float
    path_length_ref_m: float
    path_length_step_m: float
    ape_rmse_percent_of_distance: float
    rpe_per_m_rmse_m: float | None
    rpe_per_cycle_rmse_m: float | None
    T_ref_est: list[list[float]] = field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dictionary."""
        return asdict(self)


def angular_speed(traj: Trajectory) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(t_mid_s, |omega| rad/s) of a trajectory from consecutive orientations."""
    rot = Rotation.from_quat(traj.quat_xyzw)
    dt = np.diff(traj.t_s)
    keep = dt > 1e-9
    rel = np.asarray((rot[:-1].inv() * rot[1:]).magnitude())  # (N-1,): several rotations
    t_mid = 0.5 * (traj.t_s[:-1] + traj.t_s[1:])
    return t_mid[keep], rel[keep] / dt[keep]


def position_noise_sigma_m(p_xyz_m: NDArray[np.float64]) -> float:
    """Per-axis sigma (m) of white noise on a sampled position track, from its second differences.

    ``x[k+1] - 2 x[k] + x[k-1]`` carries ``6 sigma^2`` of white noise but only ``a dt^2`` of
    smooth motion (0.07 mm at 1 m/s^2 and 120 Hz), so its median absolute deviation over
    the three axes, scaled to a normal sigma, measures the noise. Motion sampled coarsely
    reads as noise: the estimate is then an upper bound, which only makes the path steps
    of :func:`path_length_m` coarser (they are capped). 0 for fewer than 3 positions.

    Parameters
    ----------
    p_xyz_m : (N, 3) float64
        Positions in time order, m.
    """
    p = np.asarray(p_xyz_m, dtype=np.float64)
    if len(p) < 3:
        return 0.0
    d2 = p[2:] - 2.0 * p[1:-1] + p[:-2]
    mad = float(np.median(np.abs(d2 - np.median(d2, axis=0))))
    return 1.4826 * mad / math.sqrt(6.0)


def path_step_m(p_xyz_m: NDArray[np.float64]) -> float:
    """The smallest step (m) at which :func:`path_length_m` measures this track.

    ``PATH_STEP_NOISE_SIGMAS`` sigmas of :func:`position_noise_sigma_m`, clipped to
    [``PATH_STEP_MIN_M``, ``PATH_STEP_MAX_M``]: 2 cm for 1 mm mocap noise, 1 mm for a clean
    track sampled fast enough (a clean track at 30 Hz reads 0.1-0.2 mm of "noise": 2-4 mm).
    """
    sigma = position_noise_sigma_m(p_xyz_m)
    return float(np.clip(PATH_STEP_NOISE_SIGMAS * sigma, PATH_STEP_MIN_M, PATH_STEP_MAX_M))


def path_length_m(p_xyz_m: NDArray[np.float64], min_step_m: float | None = None) -> float:
    """Length (m) of a position track that white noise cannot inflate.

    A step is counted only once the track has moved ``min_step_m`` from the last counted
    point (then that point moves there); the rest to the last point is added at the end.
    Noise of sigma per axis adds about ``2 sigma^2 / step^2`` of the length (the along-track
    parts of the noise telescope; the across-track parts add in quadrature), 0.5 % at the
    default 20 sigmas, where summing every increment of a 1 mm-noisy track at 120 Hz adds
    about 2.3 mm per sample and nothing caps it; a track standing still measures ~0 instead
    of growing with time. The price: a bend is cut by a chord of ``min_step_m``, about
    ``step^2 / (24 R^2)`` of the length at radius R (0.04 % for 2 cm on a 0.5 m radius), and
    motion finer than the step is not counted. The twin's sidewinding head (gaits 1 and 2,
    0.3 Hz, rigid and sand) bobs and backs up by millimetres to centimetres: its clean track
    measures 0.2-0.5 % shorter at the 1 mm floor than every increment summed, 3.5-6 % at 1 cm
    and 5-11 % at 2 cm, the step that 1 mm of noise calls for; below the noise, that motion
    cannot be told from it.

    Parameters
    ----------
    p_xyz_m : (N, 3) float64
        Positions in time order, m.
    min_step_m : float, optional
        Smallest counted step, m; :func:`path_step_m` of the track if None.

    Raises
    ------
    EstimationError
        ``min_step_m`` is not a positive finite number.
    """
    p = np.asarray(p_xyz_m, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    step = path_step_m(p) if min_step_m is None else float(min_step_m)
    if not (math.isfinite(step) and step > 0):
        raise EstimationError(f"path length: min_step_m must be a positive number of metres, got {min_step_m}")
    pts = p.tolist()
    anchor, total = pts[0], 0.0
    for x in pts[1:]:
        d = math.dist(anchor, x)
        if d >= step:
            total += d
            anchor = x
    return total + math.dist(anchor, pts[-1])


def estimate_clock_offset(
    est: Trajectory,
    ref: Trajectory,
    *,
    max_offset_s: float = 0.2,
    method: Literal["ape", "xcorr"] = "ape",
    rate_hz: float = 200.0,
) -> float:
    """Estimate ``dt`` with ``t_ref = t_est + dt``.

    ``"xcorr"``: cross-correlation of the angular speed (frame-independent, fast; needs
    rotation with sharp features). ``"ape"``: the offset minimising the SE(3)-aligned APE with
    evo's interpolating association, a 10 ms grid over +-``max_offset_s`` then a bounded
    scalar search; if that improves the APE at zero offset by less than 2 %, the offset is
    not observable from the motion and 0 is returned.

    Raises
    ------
    EstimationError
        If the trajectories overlap too little (or, for xcorr, do not rotate).
    """
    if len(est) < 3 or len(ref) < 3:
        raise EstimationError("cannot estimate a clock offset from fewer than 3 poses")
    if method == "xcorr":
        ta, xa = angular_speed(est)
        tb, xb = angular_speed(ref)
        return signal_offset(ta, xa, tb, xb, max_offset_s=max_offset_s, rate_hz=rate_hz)
    return _ape_offset(est, ref, max_offset_s)


def match_time_indices(t_1: F64, t_2: F64, max_diff: float, offset_2: float = 0.0) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """evo's ``sync.matching_time_indices`` for sorted ``t_2``, vectorised: for each stamp of
    ``t_1`` the nearest of ``t_2 + offset_2`` within ``max_diff`` (ties to the earlier one).

    Returns the matched indices into ``t_1`` and into ``t_2`` (same length).
    """
    s2 = t_2 + offset_2
    inside = (t_1 >= s2[0] - max_diff) & (t_1 <= s2[-1] + max_diff)
    i2 = np.minimum(np.searchsorted(s2, t_1, side="right"), len(s2) - 1)
    ub = s2[i2] - t_1
    lb = np.where(i2 > 0, t_1 - s2[np.maximum(i2 - 1, 0)], np.inf)
    take_ub = (ub <= max_diff) & (ub < lb)
    take_lb = ~take_ub & (lb <= max_diff) & (lb <= ub)
    ok = inside & (take_ub | take_lb)
    return np.flatnonzero(ok), np.where(take_ub, i2, i2 - 1)[ok]


def rigid_fit(x: F64, y: F64) -> tuple[F64, F64]:
    """Umeyama's least-squares rotation and translation (no scale) with ``y ~ R x + t``.

    ``x``, ``y`` (N, 3) paired points. evo's ``geometry.umeyama_alignment`` with the
    covariance summed as one matrix product instead of N outer products.

    Raises
    ------
    EstimationError
        Degenerate point sets (rank < 2), where no rotation is defined.
    """
    mx, my = x.mean(axis=0), y.mean(axis=0)
    cov = (y - my).T @ (x - mx) / len(x)
    u, d, v = np.linalg.svd(cov)
    if np.count_nonzero(d > np.finfo(d.dtype).eps) < 2:
        raise EstimationError("degenerate covariance rank: the positions do not span a plane; no alignment")
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(v) < 0.0:
        s[2, 2] = -1.0
    r: F64 = u @ s @ v
    return r, my - r @ mx


def _interp_clamped(t: F64, t_src: F64, p_src: F64) -> F64:
    """evo's ``PoseTrajectory3D.interpolate`` positions (no extrapolation: clamped ends)."""
    idx = np.clip(np.searchsorted(t_src, t, side="left"), 1, len(t_src) - 1)
    t0, t1 = t_src[idx - 1], t_src[idx]
    dt = t1 - t0
    frac = np.where(dt > 0.0, (t - t0) / np.where(dt > 0.0, dt, 1.0), 0.0)
    frac = np.clip(frac, 0.0, 1.0)
    out: F64 = p_src[idx - 1] + frac[:, None] * (p_src[idx] - p_src[idx - 1])
    return out


def aligned_ape_rmse(est: Trajectory, ref: Trajectory, offset_s: float, max_diff_s: float) -> float:
    """RMSE of the SE(3)-aligned positions with ``t_ref = t_est + offset_s``, the sparser track
    matched within ``max_diff_s`` and the denser one interpolated at its stamps (what evo's
    ``associate_trajectories(..., SyncMethod.interpolation)`` then ``align`` compute); inf
    with fewer than 3 pairs or no alignment."""
    ref_longer = len(ref) > len(est)
    short, long_ = (est, ref) if ref_longer else (ref, est)
    off = offset_s if ref_longer else -offset_s  # the long track's stamps are moved by it
    i_s, _ = match_time_indices(short.t_s, long_.t_s, max_diff_s, -off)
    if len(i_s) < 3:
        return float("inf")
    p_short = short.p_xyz_m[i_s]
    p_long = _interp_clamped(short.t_s[i_s] + off, long_.t_s, long_.p_xyz_m)
    p_est, p_ref = (p_short, p_long) if ref_longer else (p_long, p_short)
    try:
        r, t = rigid_fit(p_est, p_ref)
    except EstimationError:
        return float("inf")
    return float(np.sqrt(np.mean(np.sum((p_est @ r.T + t - p_ref) ** 2, axis=1))))


def _ape_offset(est: Trajectory, ref: Trajectory, max_offset_s: float) -> float:
    from scipy.optimize import minimize_scalar

    stride = max(1, len(est) // 1500)
    sub = Trajectory(np.asarray(est.t_s[::stride], np.float64), np.asarray(est.p_xyz_m[::stride], np.float64),
                     est.quat_xyzw[::stride], est.name)
    ref64 = Trajectory(np.asarray(ref.t_s, np.float64), np.asarray(ref.p_xyz_m, np.float64), ref.quat_xyzw,
                       ref.name)
    max_diff = 2.0 * float(np.median(np.diff(ref.t_s)))

    def cost(o: float) -> float:
        return aligned_ape_rmse(sub, ref64, float(o), max_diff)

    grid = np.arange(-max_offset_s, max_offset_s + 1e-9, 0.01)
    costs = np.array([cost(o) for o in grid])
    if not np.isfinite(costs).any():
        raise EstimationError(f"cannot estimate a clock offset: no overlap within +-{max_offset_s} s")
    i = int(np.argmin(costs))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    best = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 5e-4})
    c0 = cost(0.0)
    if not np.isfinite(c0) or best.fun < 0.98 * c0:
        return float(best.x)
    return 0.0


def associate(est: Trajectory, ref: Trajectory, *, max_diff_s: float, offset_s: float) -> tuple[Any, Any]:
    """evo nearest-time association; returns (ref_sync, est_sync) evo trajectories, their SE(3)
    poses filled in (``trajectory.with_evo_poses``: evo's own, in whole-array steps)."""
    from evo.core import sync

    try:
        ref_sync, est_sync = sync.associate_trajectories(
            to_evo(ref), to_evo(est), max_diff=max_diff_s, offset_2=offset_s
        )
        return with_evo_poses(ref_sync), with_evo_poses(est_sync)
    except sync.SyncException as err:
        raise EstimationError(f"association failed: {err}") from err


def _rpe_rmse(ref_sync: Any, est_sync: Any, *, delta: float, unit: str) -> float | None:
    from evo import main_rpe
    from evo.core import metrics
    from evo.core.units import Unit

    try:
        res = main_rpe.rpe(
            evo_copy(ref_sync),
            evo_copy(est_sync),
            metrics.PoseRelation.translation_part,
            delta=delta,
            delta_unit=Unit.meters if unit == "m" else Unit.frames,
            all_pairs=False,
        )
    except Exception:  # noqa: BLE001 - evo raises bare exceptions for too-short paths
        return None
    return float(res.stats["rmse"])


def evaluate(
    est: Trajectory,
    ref: Trajectory,
    *,
    max_diff_s: float = 0.01,
    align: AlignMode = "se3",
    clock_offset_s: float | Literal["auto"] = 0.0,
    max_offset_s: float = 0.2,
    rpe_delta_m: float = 1.0,
    gait_cycle_s: float | None = None,
) -> Evaluation:
    """APE (after SE(3)/Sim(3)/no alignment) and RPE of ``est`` against ``ref`` with evo.

    Parameters
    ----------
    est, ref : Trajectory
        Estimate and reference; stamps in seconds on (nearly) the same clock.
    max_diff_s : float
        Largest stamp difference for a pair (evo ``--t_max_diff``), s.
    align : {"se3", "sim3", "none"}
        Umeyama alignment of the estimate onto the reference (evo ``-a`` / ``-as``).
    clock_offset_s : float or "auto"
        Offset added to the estimate's stamps (evo ``--t_offset``); "auto" estimates it
        with :func:`estimate_clock_offset`.
    rpe_delta_m : float
        Segment length of the per-metre RPE, m.
    gait_cycle_s : float, optional
        Gait period; if given, RPE over one period (in associated frames) is also reported.
    """
    from evo import main_ape
    from evo.core import metrics

    estimated = clock_offset_s == "auto"
    offset = (
        estimate_clock_offset(est, ref, max_offset_s=max_offset_s)
        if estimated
        else float(clock_offset_s)
    )
    ref_sync, est_sync = associate(est, ref, max_diff_s=max_diff_s, offset_s=offset)
    if ref_sync.num_poses < 3:
        raise EstimationError(
            f"only {ref_sync.num_poses} poses associated (max diff {max_diff_s} s, offset "
            f"{offset:.4f} s); check the clocks or raise max_diff_s"
        )
    res = main_ape.ape(
        evo_copy(ref_sync),
        evo_copy(est_sync),
        metrics.PoseRelation.translation_part,
        align=align != "none",
        correct_scale=align == "sim3",
    )
    T = res.np_arrays.get("alignment_transformation_sim3", np.eye(4))
    scale = float(np.cbrt(np.linalg.det(T[:3, :3]))) if align != "none" else 1.0
    rpe_m = _rpe_rmse(ref_sync, est_sync, delta=rpe_delta_m, unit="m")
    rpe_cycle = None
    if gait_cycle_s is not None:
        dt = float(np.median(np.diff(est_sync.timestamps)))
        n_frames = max(1, int(round(gait_cycle_s / dt)))
        rpe_cycle = _rpe_rmse(ref_sync, est_sync, delta=n_frames, unit="frames")
    # the distance travelled over the evaluated span, on the reference at its own rate (not
    # only the poses paired with the estimate): the noise estimate needs the full rate
    t_ref0, t_ref1 = float(ref_sync.timestamps[0]), float(ref_sync.timestamps[-1])
    span = ref.p_xyz_m[(ref.t_s >= t_ref0) & (ref.t_s <= t_ref1)]
    step = path_step_m(span)
    length = path_length_m(span, step)
    rmse = float(res.stats["rmse"])
    return Evaluation(
        ape_rmse_m=rmse,
        ape_mean_m=float(res.stats["mean"]),
        ape_median_m=float(res.stats["median"]),
        ape_max_m=float(res.stats["max"]),
        ape_std_m=float(res.stats["std"]),
        n_associated=int(ref_sync.num_poses),
        n_est=len(est),
        n_ref=len(ref),
        max_diff_s=max_diff_s,
        clock_offset_s=offset,
        clock_offset_estimated=estimated,
        align=align,
        scale=scale,
        path_length_ref_m=length,
        path_length_step_m=step,
        ape_rmse_percent_of_distance=100.0 * rmse / length if length > 0 else float("nan"),
        rpe_per_m_rmse_m=rpe_m,
        rpe_per_cycle_rmse_m=rpe_cycle,
        T_ref_est=np.asarray(T, dtype=float).tolist(),
    )


def export_tum_pair(
    est: Trajectory, ref: Trajectory, out_dir: str | Path, *, clock_offset_s: float = 0.0
) -> tuple[Path, Path]:
    """Write ``ref.txt`` and ``est.txt`` (estimate stamps shifted by ``clock_offset_s``).

    ``evo_ape tum ref.txt est.txt -a --t_max_diff <max_diff_s>`` on them reproduces
    :func:`evaluate`'s APE with the same alignment.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ref_path = write_tum(out / "ref.txt", ref)
    est_path = write_tum(out / "est.txt", est.shifted(clock_offset_s))
    return ref_path, est_path


class TrialTables(Protocol):
    """What reference lookup needs of a trial (``cobra_twin.ingest.Trial`` has it)."""

    def table(self, role: str) -> pd.DataFrame:
        """The decoded table of ``role``; raises ``MissingRoleError`` when the log lacks it."""
        ...


REFERENCE_ROLES = {"mocap": "mocap", "groundtruth": "groundtruth_head_pose"}


def reference_from_trial(trial: TrialTables, which: str) -> Trajectory:
    """The reference head trajectory of a Trial: ``"mocap"`` or ``"groundtruth"`` (scoring only).

    This is the one place in estimation that reads ``/groundtruth/*`` (hence this module's name).

    Raises
    ------
    EstimationError
        ``which`` is not a known reference, or the log has no such stream.
    """
    from cobra_twin.errors import MissingRoleError

    role = REFERENCE_ROLES.get(which)
    if role is None:
        raise EstimationError(f"unknown reference {which!r}; use one of {sorted(REFERENCE_ROLES)} or a TUM file")
    try:
        table = trial.table(role)
    except MissingRoleError as err:
        raise EstimationError(f"reference {which!r} not in the log ({err}); pick another --reference") from err
    table = table.sort_values("t_ns").drop_duplicates("t_ns")
    return Trajectory.from_table(table, name=which)


def resolve_reference(trial: TrialTables, reference: str) -> Trajectory | None:
    """The reference trajectory a user asked for: ``auto`` (mocap, else the simulated log's
    exact pose, for scoring only, else none), ``mocap``, ``groundtruth``, ``none``, or a TUM file.

    Raises
    ------
    EstimationError
        A named reference the log lacks, or a path that is not a readable TUM file.
    """
    from cobra_twin.estimation.trajectory import read_tum

    if reference == "none":
        return None
    if reference == "auto":
        for which in REFERENCE_ROLES:
            try:
                return reference_from_trial(trial, which)
            except EstimationError:
                continue
        return None
    if reference in REFERENCE_ROLES:
        return reference_from_trial(trial, reference)
    path = Path(reference)
    if not path.is_file():
        raise EstimationError(f"reference {reference!r} is not mocap, groundtruth, none, auto, "
                              f"or an existing TUM file")
    return read_tum(path, name="reference")
