"""Stereo visual odometry on a rectified pair with OpenCV: GFTT corners tracked by KLT,
stereo matching along the rows to 3-D points (block matching for new corners, KLT from the
previous disparity for tracked ones), frame-to-frame PnP RANSAC refined with re-gated inliers,
a covariance per relative pose, and tracking loss reported as a gap.

Frames: camera optical frame (x right, y down, z forward) of the LEFT rectified camera.
``T_prev_cur`` maps points of the current camera frame into the previous one.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, TypedDict

import cv2
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import EstimationError
from cobra_twin.estimation import vo_pose

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class StereoRig:
    """A rectified pinhole stereo pair: intrinsics in px, baseline in m, image size in px."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline_m: float
    width: int
    height: int

    @property
    def K(self) -> F64:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: F64, baseline_m: float, width: int, height: int) -> StereoRig:
        if not baseline_m > 0:
            raise EstimationError(
                f"stereo baseline is {baseline_m} m; VO needs a positive baseline (right camera_info "
                "P[3] = -fx * baseline, or the infra1 -> infra2 transform in /tf_static)"
            )
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), float(baseline_m),
                   int(width), int(height))


class _LkParams(TypedDict):
    """Keyword arguments of ``cv2.calcOpticalFlowPyrLK`` shared by all tracking calls."""

    winSize: tuple[int, int]
    maxLevel: int
    criteria: tuple[int, int, float]


class Progress(Protocol):
    """A progress bar (``tqdm`` has it): ``update`` is called once per frame."""

    def update(self, n: int = 1) -> object: ...


class Rectification(NamedTuple):
    """Undistort-rectify maps for both cameras and the rectified rig."""

    map_left: tuple[NDArray[np.float32], NDArray[np.float32]]
    map_right: tuple[NDArray[np.float32], NDArray[np.float32]]
    rig: StereoRig
    R_left: F64  # (3, 3) rotation from the original to the rectified left camera

    def apply(self, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """Rectify a raw pair."""
        return (np.asarray(cv2.remap(left, *self.map_left, cv2.INTER_LINEAR), np.uint8),
                np.asarray(cv2.remap(right, *self.map_right, cv2.INTER_LINEAR), np.uint8))


def stereo_rectification(K_left: F64, dist_left: F64, K_right: F64, dist_right: F64,
                         T_left_right: F64, size_wh: tuple[int, int]) -> Rectification:
    """OpenCV ``stereoRectify`` for a calibrated raw pair (radial-tangential distortion).

    ``T_left_right`` (4, 4) maps right-camera points into the left camera frame.
    """
    T_rl = np.linalg.inv(T_left_right)
    R1, R2, P1, P2, _Q, _r1, _r2 = cv2.stereoRectify(
        K_left, np.asarray(dist_left, float), K_right, np.asarray(dist_right, float), size_wh,
        np.ascontiguousarray(T_rl[:3, :3]), np.ascontiguousarray(T_rl[:3, 3:4]),
        flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    # CV_32FC1 maps are float32 and the rectifying rotation float64: np.asarray only types them
    ml1, ml2 = cv2.initUndistortRectifyMap(K_left, dist_left, R1, P1, size_wh, cv2.CV_32FC1)
    mr1, mr2 = cv2.initUndistortRectifyMap(K_right, dist_right, R2, P2, size_wh, cv2.CV_32FC1)
    ml = (np.asarray(ml1, np.float32), np.asarray(ml2, np.float32))
    mr = (np.asarray(mr1, np.float32), np.asarray(mr2, np.float32))
    baseline = -P2[0, 3] / P2[0, 0]
    rig = StereoRig(P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2], float(baseline), size_wh[0], size_wh[1])
    return Rectification(ml, mr, rig, np.asarray(R1, np.float64))


@dataclass(frozen=True)
class VoConfig:
    """Tuning of the tracker (pixels unless named otherwise)."""

    max_features: int = 400
    min_distance_px: int = 8
    quality_level: float = 0.01
    # Small KLT window: a 21 px window around a near corner (a rock) reaches over the far
    # ground and walls behind it, and the tracked motion is their gradient-weighted blend:
    # near points showed 5 % less parallax than their true depth gives (0.945 observed /
    # predicted on re-rendered trials; 0.992 with 11 px, 1.000 with 7 px), so translation came
    # out short. The fourth pyramid level keeps the capture range of the larger window.
    klt_window_px: int = 9
    klt_levels: int = 4
    fb_max_px: float = 1.0  # forward-backward KLT consistency (when fb_check)
    # No backward KLT by default: RANSAC and the re-gated refinement reject the bad tracks it
    # caught, and without it the APE/RPE of imu+vo on the 20 s benchmark set (gait1/gait2 x
    # rigid/sand) were as good or better for one KLT call per frame less (issue 16).
    fb_check: bool = False
    row_tol_px: float = 1.5  # rectified: stereo matches lie on the same row
    min_disparity_px: float = 0.5
    max_disparity_px: int = 64  # row search range (424 px wide, 5 cm baseline: down to ~0.17 m)
    match_half_px: int = 4  # 9x9 block matching window
    match_uniqueness: int = 5  # StereoBM uniqueness ratio, %
    stereo_klt_refine: bool = True  # refine BM disparities with KLT (costs one more KLT per frame)
    stereo_klt_window_px: int = 11
    stereo_klt_levels: int = 1  # 0: full resolution only (the start is within a px or two of the match)
    stereo_half_res: bool = True  # block matching on the half-resolution pair (then KLT at full)
    # A point tracked from the previous frame starts its stereo KLT at its previous disparity
    # (the depth changes by about 1 % between frames at 15 Hz) instead of at a block match:
    # block matching then runs only on frames with new corners, and only for them. Its depth
    # is then one continued measurement rather than a fresh match each frame (fewer jumps on
    # repetitive ground texture): APE of imu+vo lower on all four benchmark trials (issue 16).
    stereo_from_track: bool = True
    max_depth_m: float = 20.0
    ransac_px: float = 1.0
    # RANSAC stops adaptively (confidence 0.999) well before 100 here: capped at 50 it took the
    # same CPU on the 60 s throughput trial (0.49 s for its 899 calls either way) and moved its
    # APE 0.06 mm. P3P samples (4 points) halve RANSAC's CPU (0.50 -> 0.21 s) but made imu+vo
    # worse on the 20 s gait1 trials (APE rigid 1.62 -> 2.17 mm, sand 4.36 -> 5.94 mm): EPnP
    # stays (issue 16)
    ransac_iterations: int = 100
    # After RANSAC, re-gate the inliers at these multiples of ransac_px, then at ransac_px, with
    # an LM refinement at each (LO-RANSAC's iterated least squares). Minimal samples are mostly
    # far points, which fit a wrong translation within 1 px: the few near points (the only ones
    # that see translation) fell outside the gate, were dropped as tracks, and the step's
    # translation was unobserved (sigma 40 mm; 20 mm errors on still frames). One wide gate
    # (3 px) does it with one LM round less than (5, 2) and held APE/RPE on the benchmark set.
    refine_gates: tuple[float, ...] = (3.0,)
    min_inliers: int = 12  # fewer: tracking lost, reported as a gap
    # The covariance's reprojection noise: pixel_sigma_px, or (True) the step's own a-posteriori
    # sigma (its inliers' residuals over 2N - 6 degrees of freedom). On the EuRoC V1_02 renders
    # of tests/estimation/euroc_partial.py a fixed 1 px claims 100x the steps' error against the
    # ground truth (4-5 mm of translation against 0.03-0.05 mm), the residuals' sigma within
    # 20 % of it; but on COBRA's renders, whose VO errors are mostly not in the residuals
    # (depth on sand, few near points), the residuals' sigma made imu+vo worse on 2 of 4
    # trials (APE +0.6 and +0.9 mm), so it is not the default
    pixel_sigma_from_residuals: bool = False
    pixel_sigma_px: float = 1.0
    cov_inflation: float = 4.0  # variance factor for what the reprojection Hessian ignores (3-D point error)
    redetect_below: int = 200
    seed: int = 0  # OpenCV's RANSAC draws from its global RNG: reseeded per sequence, for repeatable runs


class RelativePoseEstimate(NamedTuple):
    """One VO step: ``T_prev_cur`` (4, 4) and ``cov`` (6, 6) over [dp m, dtheta rad] of it."""

    t_from_s: float
    t_s: float
    T_prev_cur: F64
    cov: F64
    n_tracked: int
    n_inliers: int


class VoGap(NamedTuple):
    """Interval without a relative pose (tracking lost) and why."""

    t_from_s: float
    t_s: float
    reason: str


@dataclass(frozen=True)
class VoResult:
    """All VO steps, gaps, per-frame statistics, and the chained camera track."""

    steps: list[RelativePoseEstimate]
    gaps: list[VoGap]
    frames: pd.DataFrame  # t_s, n_features, n_stereo, n_tracked, n_inliers, ok
    dropped_frames: int  # frame intervals longer than 1.5 x the median
    t_s: F64 = field(default_factory=lambda: np.zeros(0))
    T_world_cam: F64 = field(default_factory=lambda: np.zeros((0, 4, 4)))


def _pose_cov(X: F64, rvec: F64, tvec: F64, K: F64, cfg: VoConfig, sigma_px: float | None = None) -> F64:
    """Covariance (6, 6) of T_prev_cur = inv(T_cur_prev) over [dp, dtheta] from the PnP Hessian,
    for a reprojection noise of ``sigma_px`` (default ``cfg.pixel_sigma_px``)."""
    return vo_pose.pose_cov(X, rvec, tvec, K, cfg.pixel_sigma_px if sigma_px is None else sigma_px,
                            cfg.cov_inflation)


_inv_pose = vo_pose.inv_pose


_NB_DV, _NB_DU = np.divmod(np.arange(9), 3)
_NB_DV, _NB_DU = _NB_DV - 1, _NB_DU - 1  # (9,) row and column offsets of a 3x3 neighbourhood, row-major


def _nan_median_rows(a: NDArray[np.float32]) -> NDArray[np.float32]:
    """Median of the finite values of each row of ``a`` (N, k), 0 where a row has none: the
    numbers of ``np.nanmedian`` (its dtype too), with one sort of the whole array instead of
    its per-row Python path."""
    s = np.sort(a, axis=1)  # NaN sorts last
    k = np.count_nonzero(~np.isnan(a), axis=1)
    rows = np.arange(len(a))
    two = a.dtype.type(2)
    mid = (s[rows, np.maximum((k - 1) // 2, 0)] + s[rows, k // 2]) / two
    out: NDArray[np.float32] = np.where(k > 0, mid, a.dtype.type(0)).astype(a.dtype, copy=False)
    return out


class StereoVO:
    """Frame-to-frame stereo VO (keeps the previous frame's tracks; one instance per sequence)."""

    def __init__(self, rig: StereoRig, config: VoConfig | None = None) -> None:
        self.rig = rig
        self.cfg = config or VoConfig()
        self._prev: tuple[float, NDArray[np.uint8], F64, F64] | None = None  # t, img, pts (N,2), X (N,3)
        self._prev_disp: F64 = np.zeros(0)  # (N,) disparity px of the previous frame's stereo points
        win = self.cfg.klt_window_px
        self._lk = _LkParams(winSize=(win, win), maxLevel=self.cfg.klt_levels,
                             criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        self.last_stats: dict[str, float] = {}
        self._bm: cv2.StereoBM | None = None
        self._K = rig.K  # (3, 3), built once: the property makes a new array per call

    def _detect(self, img: NDArray[np.uint8], keep: F64) -> F64:
        cfg = self.cfg
        n_new = cfg.max_features - len(keep)
        if n_new <= 0:
            return keep
        mask = np.full(img.shape, 255, np.uint8)
        circle, r = cv2.circle, cfg.min_distance_px
        for uv in keep.astype(int).tolist():  # plain ints: half the loop's cost of numpy rows
            circle(mask, uv, r, 0, -1)
        pts = cv2.goodFeaturesToTrack(img, n_new, cfg.quality_level, cfg.min_distance_px, mask=mask)
        if pts is None:
            return keep
        return np.vstack([keep, pts.reshape(-1, 2).astype(np.float64)])

    def _stereo(self, left: NDArray[np.uint8], right: NDArray[np.uint8], pts: F64,
                prior: F64 | None = None) -> tuple[F64, F64, F64]:
        """3-D points (camera frame) of the left points that match along their row in the right,
        the points themselves and their disparities (px).

        ``prior`` (N,): a disparity to start from (NaN: none, block matching finds it).
        """
        if len(pts) == 0:
            return pts, np.zeros((0, 3)), np.zeros(0)
        # Block matching along the rows first: KLT started at zero disparity locks onto a wrong
        # minimum on repetitive ground texture for near points (tens of px of disparity, depth
        # off by 2-3x on the renders); KLT may then refine the match to sub-pixel.
        d0, found = self._initial_disparity(left, right, pts, prior)
        r = self.rig
        if self.cfg.stereo_klt_refine:
            guess = pts.copy()
            guess[:, 0] -= d0
            p0 = pts.astype(np.float32).reshape(-1, 1, 2)
            p1, st, _ = cv2.calcOpticalFlowPyrLK(left, right, p0, guess.astype(np.float32).reshape(-1, 1, 2),
                                                 winSize=(self.cfg.stereo_klt_window_px,) * 2,
                                                 maxLevel=self.cfg.stereo_klt_levels, criteria=self._lk["criteria"],
                                                 flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
            p1 = p1.reshape(-1, 2)
            d = pts[:, 0] - p1[:, 0]
            ok = (st.ravel() == 1) & found & (np.abs(d - d0) < (3.0 if self.cfg.stereo_half_res else 1.5))
            ok &= (np.abs(pts[:, 1] - p1[:, 1]) < self.cfg.row_tol_px) & (d > self.cfg.min_disparity_px)
        else:  # StereoBM's own 1/16 px interpolation
            d = d0
            ok = found & (d > self.cfg.min_disparity_px)
        Z = np.where(ok, r.fx * r.baseline_m / np.maximum(d, 1e-6), np.inf)
        ok &= Z < self.cfg.max_depth_m
        Z = Z[ok]
        X = np.column_stack([(pts[ok, 0] - r.cx) * Z / r.fx, (pts[ok, 1] - r.cy) * Z / r.fy, Z])
        return pts[ok], X, np.asarray(d[ok], np.float64)

    def _initial_disparity(self, left: NDArray[np.uint8], right: NDArray[np.uint8], pts: F64,
                           prior: F64 | None) -> tuple[F64, NDArray[np.bool_]]:
        """Disparity (N,) to start the stereo KLT from and whether there is one: the prior where
        finite, block matching for the rest (not run when every point has a prior)."""
        if prior is None:
            return self._row_search(left, right, pts)
        found = ~np.isnan(prior)
        d0 = np.where(found, prior, 0.0)
        new = ~found
        if new.any():
            d0[new], found[new] = self._row_search(left, right, pts[new])
        return d0, found

    def _row_search(self, left: NDArray[np.uint8], right: NDArray[np.uint8], pts: F64) -> tuple[F64, NDArray[np.bool_]]:
        """Disparity (N,) of each point from OpenCV block matching along the rectified rows.

        ``found`` is False where StereoBM has no valid disparity (texture, uniqueness or
        left-right check failed) in the 3x3 neighbourhood of the point.
        """
        cfg = self.cfg
        scale = 2 if cfg.stereo_half_res else 1  # half resolution: 4x less work; KLT refines at full
        if self._bm is None:
            n_disp = int(np.ceil(cfg.max_disparity_px / scale / 16.0)) * 16
            self._bm = cv2.StereoBM.create(numDisparities=n_disp, blockSize=2 * cfg.match_half_px + 1)
            self._bm.setUniquenessRatio(cfg.match_uniqueness)
            self._bm.setTextureThreshold(5)
            self._bm.setDisp12MaxDiff(1)
        if scale == 2:
            left, right = np.asarray(cv2.pyrDown(left), np.uint8), np.asarray(cv2.pyrDown(right), np.uint8)
        raw = self._bm.compute(left, right)  # int16, 16 x disparity
        h, w = left.shape
        uv = np.round(pts / scale).astype(int)
        u = np.clip(uv[:, 0], 1, w - 2)
        v = np.clip(uv[:, 1], 1, h - 2)
        # the 3x3 neighbourhood of each point (rows -1, 0, 1, each columns -1, 0, 1), gathered
        # before the conversion to px: only these 9 N values are converted, not the image
        nb = raw.ravel()[(v * w + u)[:, None] + (_NB_DV * w + _NB_DU)].astype(np.float32) * np.float32(scale / 16.0)
        nb[nb <= 0] = np.nan
        d = _nan_median_rows(nb)  # 0 where a neighbourhood has no valid disparity: never NaN
        found = ~np.isnan(nb).all(axis=1) & (d > 0)
        return d.astype(np.float64), found

    def _track(self, img0: NDArray[np.uint8], img1: NDArray[np.uint8], pts: F64) -> tuple[F64, NDArray[np.bool_]]:
        # Each left image's pyramid is built twice (stereo KLT, then this call a frame later),
        # but OpenCV's Python binding takes no prebuilt pyramid (opencv/opencv#4777), and a
        # call's fixed cost is 0.1-0.2 ms of its ~1 ms: the work is per point (issue 16)
        p0 = pts.astype(np.float32).reshape(-1, 1, 2)
        p1, st, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, None, **self._lk)
        uv1 = p1.reshape(-1, 2).astype(np.float64)
        h, w = img1.shape
        inside = (uv1[:, 0] >= 0) & (uv1[:, 0] < w) & (uv1[:, 1] >= 0) & (uv1[:, 1] < h)
        ok: NDArray[np.bool_] = (st.ravel() == 1) & inside
        if self.cfg.fb_check:
            pb, stb, _ = cv2.calcOpticalFlowPyrLK(img1, img0, p1, None, **self._lk)
            fb = np.linalg.norm(pb.reshape(-1, 2) - pts, axis=1)
            ok &= (stb.ravel() == 1) & (fb < self.cfg.fb_max_px)
        return uv1, ok

    def process(self, t_s: float, left: NDArray[np.uint8], right: NDArray[np.uint8]) -> RelativePoseEstimate | VoGap | None:
        """Feed one rectified pair; returns the step from the previous frame, a gap, or None (first frame)."""
        if left.shape != (self.rig.height, self.rig.width) or right.shape != left.shape:
            raise EstimationError(
                f"stereo frame at t={t_s:.3f} s is {left.shape}/{right.shape}, the rig is "
                f"{self.rig.height}x{self.rig.width} mono8; check the image topics and camera_info"
            )
        out: RelativePoseEstimate | VoGap | None = None
        keep = np.zeros((0, 2))
        stats = {"t_s": t_s, "n_tracked": 0, "n_inliers": 0}
        kept = np.zeros(0, np.intp)  # of each kept point, its row in the previous frame's points
        if self._prev is not None:
            t0, img0, pts0, X0 = self._prev
            out, keep, kept = self._step(t0, img0, pts0, X0, t_s, left, stats)
        pts = keep if len(keep) >= self.cfg.redetect_below else self._detect(left, keep)
        prior = None
        if self.cfg.stereo_from_track:
            prior = np.full(len(pts), np.nan)
            prior[: len(kept)] = self._prev_disp[kept]  # _detect appends after the kept points
        pts, X, self._prev_disp = self._stereo(left, right, pts, prior)
        stats.update(n_features=len(pts), n_stereo=len(X), ok=isinstance(out, RelativePoseEstimate))
        self.last_stats = stats
        self._prev = (t_s, left, pts, X)
        return out

    def _step(self, t0: float, img0: NDArray[np.uint8], pts0: F64, X0: F64, t_s: float, img1: NDArray[np.uint8],
              stats: dict[str, float]) -> tuple[RelativePoseEstimate | VoGap, F64, NDArray[np.intp]]:
        """The step from the previous frame, the current positions of the points kept as tracks,
        and their rows in the previous frame's points."""
        cfg = self.cfg
        none = np.zeros(0, np.intp)
        if len(pts0) < cfg.min_inliers:
            return VoGap(t0, t_s, f"only {len(pts0)} stereo points in the previous frame"), np.zeros((0, 2)), none
        p1, ok = self._track(img0, img1, pts0)
        stats["n_tracked"] = int(ok.sum())
        if ok.sum() < cfg.min_inliers:
            return (VoGap(t0, t_s, f"only {int(ok.sum())} features tracked (< {cfg.min_inliers})"), np.zeros((0, 2)),
                    none)
        X, uv = X0[ok], p1[ok]
        found, rvec, tvec, inl = cv2.solvePnPRansac(
            X, uv, self._K, None, iterationsCount=cfg.ransac_iterations,
            reprojectionError=cfg.ransac_px, confidence=0.999, flags=cv2.SOLVEPNP_EPNP)
        n_in = 0 if inl is None else len(inl)
        stats["n_inliers"] = n_in
        if not found or n_in < cfg.min_inliers:
            return VoGap(t0, t_s, f"PnP found {n_in} inliers (< {cfg.min_inliers})"), np.zeros((0, 2)), none
        r_lm, t_lm, inl = self._refine(X, uv, np.asarray(rvec, np.float64), np.asarray(tvec, np.float64),
                                       np.asarray(inl, np.intp).ravel())
        stats["n_inliers"] = n_in = len(inl)
        cov = _pose_cov(X[inl], r_lm, t_lm, self._K, cfg, self._residual_sigma_px(X[inl], uv[inl], r_lm, t_lm))
        step = RelativePoseEstimate(t0, t_s, _inv_pose(r_lm, t_lm), cov, int(ok.sum()), n_in)
        return step, uv[inl], np.flatnonzero(ok)[inl]

    def _refine(self, X: F64, uv: F64, rvec: F64, tvec: F64,
                inl: NDArray[np.intp]) -> tuple[F64, F64, NDArray[np.intp]]:
        """LM refinement of RANSAC's pose (``T_cur_prev`` as rvec, tvec) with re-gated inliers.

        The gate widens to ``refine_gates`` x ``ransac_px`` and narrows back to ``ransac_px``,
        refining at each; the result replaces RANSAC's unless it has fewer inliers.
        """
        cfg = self.cfg
        # this first round on RANSAC's inliers is one of the three LM calls per frame; going to
        # the wide gate from RANSAC's pose without it (and RANSAC capped at 50) moved the 60 s
        # throughput trial's APE 4.63 -> 3.70 mm, past the 0.1 mm it must hold: kept (issue 16)
        r0, t0 = self._lm(X[inl], uv[inl], rvec, tvec)
        r, t = r0, t0
        for gate in (*cfg.refine_gates, 1.0):
            m = self._reprojection_px(X, uv, r, t) < gate * cfg.ransac_px
            if m.sum() < cfg.min_inliers:
                break
            r, t = self._lm(X[m], uv[m], r, t)
        again = np.flatnonzero(self._reprojection_px(X, uv, r, t) < cfg.ransac_px)
        if len(again) >= len(inl):
            return r, t, again
        return r0, t0, inl

    def _lm(self, X: F64, uv: F64, rvec: F64, tvec: F64) -> tuple[F64, F64]:
        """``solvePnPRefineLM`` from (rvec, tvec): it refines in place, so copies go in, and
        shaped (3, 1): given (3,) arrays OpenCV 5.1 returns them unchanged, with no error."""
        r, t = cv2.solvePnPRefineLM(X, uv, self._K, None, rvec.reshape(3, 1).copy(), tvec.reshape(3, 1).copy())
        return np.asarray(r, np.float64), np.asarray(t, np.float64)  # CV_64F already: no copy

    def _residual_sigma_px(self, X: F64, uv: F64, rvec: F64, tvec: F64) -> float | None:
        """A-posteriori reprojection sigma (px per coordinate) of the fitted step: residuals over
        2N - 6 degrees of freedom. None when not configured (``pixel_sigma_px`` is used)."""
        if not self.cfg.pixel_sigma_from_residuals or len(X) < 4:
            return None
        e = self._reprojection_px(X, uv, rvec, tvec)
        return float(np.sqrt(np.sum(e**2) / (2 * len(X) - 6)))

    def _reprojection_px(self, X: F64, uv: F64, rvec: F64, tvec: F64) -> F64:
        return vo_pose.reprojection_px(X, uv, rvec, tvec, self._K)


def run_vo(frames: Iterable[tuple[float, NDArray[np.uint8], NDArray[np.uint8]]], rig: StereoRig,
           config: VoConfig | None = None, progress: Progress | None = None) -> VoResult:
    """Run :class:`StereoVO` over ``(t_s, left, right)`` rectified pairs; chain the camera track.

    After a gap the chain continues from the last pose (the gap's motion is unknown and
    reported, not invented); the EKF bridges it with the IMU.
    """
    vo = StereoVO(rig, config)
    cv2.setRNGSeed(vo.cfg.seed)
    steps: list[RelativePoseEstimate] = []
    gaps: list[VoGap] = []
    rows: list[dict[str, float]] = []
    T = np.eye(4)
    ts: list[float] = []
    Ts: list[F64] = []
    for t_s, left, right in frames:
        out = vo.process(float(t_s), left, right)
        if isinstance(out, RelativePoseEstimate):
            steps.append(out)
            T = T @ out.T_prev_cur
        elif isinstance(out, VoGap):
            gaps.append(out)
        rows.append(vo.last_stats)
        ts.append(float(t_s))
        Ts.append(T.copy())
        if progress is not None:
            progress.update(1)
    frames_df = pd.DataFrame(rows, columns=["t_s", "n_features", "n_stereo", "n_tracked", "n_inliers", "ok"])
    t = np.asarray(ts)
    dropped = 0
    if len(t) > 2:
        dt = np.diff(t)
        dropped = int(np.sum(np.round(dt / np.median(dt)) - 1, where=dt > 1.5 * np.median(dt)))
    return VoResult(steps, gaps, frames_df, dropped, t, np.asarray(Ts).reshape(-1, 4, 4))
