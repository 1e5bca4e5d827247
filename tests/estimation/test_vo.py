"""Stereo VO: real EuRoC pair (rectification, depth, relative pose) and exact synthetic planes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cobra_twin.errors import EstimationError
from cobra_twin.estimation import so3, vo_pose
from cobra_twin.estimation.vo import (
    RelativePoseEstimate, StereoRig, StereoVO, VoConfig, VoGap, run_vo, stereo_rectification,
)

from .simulate import plane_sequence


def _euroc(data_dir):
    from cobra_twin.ingest.readers.euroc import T_BS, read_sensor_yaml

    d = data_dir / "euroc_stereo_pair"
    L, R = read_sensor_yaml(d / "sensorLeft.yaml"), read_sensor_yaml(d / "sensorRight.yaml")

    def K(y):
        fu, fv, cu, cv = y["intrinsics"]
        return np.array([[fu, 0, cu], [0, fv, cv], [0, 0, 1.0]])

    T_lr = np.linalg.inv(T_BS(L)) @ T_BS(R)
    rect = stereo_rectification(K(L), np.array(L["distortion_coefficients"]), K(R),
                                np.array(R["distortion_coefficients"]), T_lr, tuple(L["resolution"]))
    imgs = [cv2.imread(str(d / f), cv2.IMREAD_GRAYSCALE)
            for f in ("left_img_0.png", "right_img_0.png", "left_img_1.png", "right_img_1.png")]
    return rect, imgs


def _row_error_px(a, b):
    orb = cv2.ORB_create(1000)
    k1, d1 = orb.detectAndCompute(a, None)
    k2, d2 = orb.detectAndCompute(b, None)
    m = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2)
    dy = np.array([k1[x.queryIdx].pt[1] - k2[x.trainIdx].pt[1] for x in m])
    return float(np.median(np.abs(dy[np.abs(dy) < 10])))


def test_euroc_rectification_and_relative_pose(data_dir) -> None:
    rect, (l0, r0, l1, r1) = _euroc(data_dir)
    # EuRoC cam0-cam1 baseline is 11.0 cm
    assert rect.rig.baseline_m == pytest.approx(0.110, abs=0.002)
    a0, b0 = rect.apply(l0, r0)
    assert _row_error_px(l0, r0) > 3.0  # raw pair: rows disagree by pixels
    assert _row_error_px(a0, b0) < 0.7  # rectified: same row
    vo = StereoVO(rect.rig)
    assert vo.process(0.0, a0, b0) is None
    X = vo._prev[3]
    assert len(X) > 150
    assert 2.0 < np.median(X[:, 2]) < 7.0  # Vicon room: walls a few metres away
    step = vo.process(0.05, *rect.apply(l1, r1))
    assert isinstance(step, RelativePoseEstimate)
    assert step.n_inliers > 100
    # consecutive 20 Hz frames of a hand-flown MAV: cm and sub-degree motion
    assert np.linalg.norm(step.T_prev_cur[:3, 3]) < 0.1
    assert np.degrees(np.linalg.norm(so3.log(step.T_prev_cur[:3, :3]))) < 3.0
    sig = np.sqrt(np.diag(step.cov))
    assert np.all(sig > 0) and np.all(sig[:3] < 0.02)


@pytest.fixture(scope="module")
def plane_frames(data_dir):
    tex = cv2.imread(str(data_dir / "euroc_stereo_pair" / "left_img_0.png"), cv2.IMREAD_GRAYSCALE)
    tex = cv2.resize(tex, (424, 240), interpolation=cv2.INTER_AREA)
    K = np.array([[215.0, 0, 212.0], [0, 215.0, 120.0], [0, 0, 1]])
    frames, poses = plane_sequence(tex, K, 0.05, 16)
    return StereoRig.from_K(K, 0.05, 424, 240), frames, poses


# the tracker's two ways to its stereo points and its outlier checks: the default, and the
# fast one (stereo KLT of tracked points from their previous disparity, no backward KLT)
CONFIGS = {"bm-every-frame": VoConfig(stereo_from_track=False, fb_check=True),
           "from-track": VoConfig(stereo_from_track=True, fb_check=False)}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_synthetic_plane_relative_poses_exact(plane_frames, name) -> None:
    rig, frames, poses = plane_frames
    res = run_vo(frames, rig, CONFIGS[name])
    assert len(res.steps) == len(frames) - 1 and not res.gaps
    for s, k in zip(res.steps, range(1, len(frames))):
        T_true = np.linalg.inv(poses[k - 1]) @ poses[k]
        dt = np.linalg.norm(s.T_prev_cur[:3, 3] - T_true[:3, 3])
        dth = np.linalg.norm(so3.log(T_true[:3, :3].T @ s.T_prev_cur[:3, :3]))
        assert dt < 2e-3 and dth < 1e-3, (k, dt, dth)
    # the chained track ends where the camera went (15 steps of ~1.2 cm)
    end_err = np.linalg.norm(res.T_world_cam[-1][:3, 3] - poses[-1][:3, 3])
    assert end_err < 0.01


def test_block_matching_only_for_new_corners(plane_frames, monkeypatch) -> None:
    """From tracks: block matching runs on the frames that detect corners, for those alone."""
    rig, frames, _ = plane_frames
    calls: list[int] = []
    search = StereoVO._row_search

    def counted(self, left, right, pts):
        calls.append(len(pts))
        return search(self, left, right, pts)

    monkeypatch.setattr(StereoVO, "_row_search", counted)
    vo = StereoVO(rig, VoConfig(stereo_from_track=True, redetect_below=50))
    n_stereo = []
    for t, left, right in frames:
        vo.process(t, left, right)
        n_stereo.append(vo.last_stats["n_stereo"])
    assert calls[0] > 100  # the first frame: all its corners
    assert len(calls) < len(frames)  # later frames keep their tracks' disparities
    assert min(n_stereo[1:]) >= 50


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_dropped_frames_and_tracking_loss_are_reported(plane_frames, name) -> None:
    rig, frames, _ = plane_frames
    seq = [f for i, f in enumerate(frames) if i not in (5, 6)]  # two dropped frames
    blank = np.zeros_like(frames[0][1])
    t_b = seq[9][0] + 1e-3
    seq = seq[:10] + [(t_b, blank, blank)] + seq[10:]  # a frame with nothing to track
    res = run_vo(seq, rig, CONFIGS[name])
    assert res.dropped_frames == 2
    assert len(res.gaps) >= 1 and res.gaps[0].t_s == pytest.approx(t_b)
    assert "tracked" in res.gaps[0].reason or "stereo" in res.gaps[0].reason
    # tracking resumes after the loss
    assert any(s.t_from_s > t_b for s in res.steps)


def test_wrong_image_size_is_a_clear_error(plane_frames) -> None:
    rig, frames, _ = plane_frames
    with pytest.raises(EstimationError, match="rig is 240x424"):
        StereoVO(rig).process(0.0, np.zeros((10, 10), np.uint8), np.zeros((10, 10), np.uint8))


def test_zero_baseline_rejected() -> None:
    with pytest.raises(EstimationError, match="baseline"):
        StereoRig.from_K(np.eye(3), 0.0, 10, 10)


@pytest.mark.slow
@pytest.mark.parametrize("motion", ["forward", "yaw"])
def test_vo_on_rendered_424x240_pairs(motion) -> None:
    """The project's own D435i renderer (concrete ground, rocks, walls): VO vs the true motion.

    Rotation is checked to 0.15 deg per step. Forward, five 1 cm steps end 2 % short (49.0 of
    50 mm, 1 mm off in all); with the 21 px KLT window they ended 9 % short (45.6 mm, 1.5 mm
    lateral): the windows of the near rocks' corners reach over the far ground and walls, and
    their blended motion shows less parallax than the rocks' depth gives.
    """
    from cobra_twin.datasets.render import SceneConfig, d435i_rig, stereo_frames
    from cobra_twin.model.spec import COBRA

    rig = d435i_rig("424x240")
    n = 6
    t = np.arange(n) / 15.0
    T = np.tile(np.eye(4), (n, 1, 1))
    if motion == "forward":
        T[:, 0, 3] = 0.15 * t
    else:
        yaw = 0.3 * t
        T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = np.cos(yaw), -np.sin(yaw), np.sin(yaw), np.cos(yaw)
    T[:, 2, 3] = COBRA.radius_m
    frames = [(f.t_ns * 1e-9, f.left, f.right) for f in stereo_frames(
        rig, SceneConfig(seed=3), (t * 1e9).astype(np.int64) + 1, T, None, None, COBRA.radius_m,
        COBRA.module_length_m)]
    cal = rig.calibration
    res = run_vo(frames, StereoRig.from_K(cal.K, cal.baseline_m, cal.width, cal.height))
    assert len(res.steps) == n - 1 and not res.gaps
    T_wc = T @ rig.T_head_left
    for k, s in enumerate(res.steps, start=1):
        T_true = np.linalg.inv(T_wc[k - 1]) @ T_wc[k]
        rot_err = np.linalg.norm(so3.log(T_true[:3, :3].T @ s.T_prev_cur[:3, :3]))
        assert rot_err < np.radians(0.15), (k, np.degrees(rot_err))
    if motion == "forward":  # five 1 cm steps along the optical axis: single steps scatter by mm
        end_true = (np.linalg.inv(T_wc[0]) @ T_wc[-1])[:3, 3]
        end = res.T_world_cam[-1][:3, 3]
        assert abs(end[2] - end_true[2]) < 0.05 * end_true[2], (end, end_true)  # 2 % seen (9 % before)
        assert np.linalg.norm(end - end_true) < 0.06 * np.linalg.norm(end_true), (end, end_true)


def test_vo_is_repeatable(plane_frames) -> None:
    rig, frames, _ = plane_frames
    a, b = run_vo(frames[:6], rig), run_vo(frames[:6], rig)
    assert all(np.array_equal(s.T_prev_cur, t.T_prev_cur) for s, t in zip(a.steps, b.steps))


def _occluder_sequence(n: int, step_m: float, seed: int = 0):
    """Exact stereo frames of a near textured square (0.6 m) in front of a far wall (6 m).

    The camera moves 2 mm per frame along its x axis (0.7 px of parallax on the square, 0.07 px
    on the wall, as for a slow gait) and yaws 1 mrad. Each plane is warped by its closed-form
    homography and the square composited over the wall with an anti-aliased mask: its corners
    and edges are the near features, and their KLT windows reach over the wall. Read noise
    1.5 grey levels. Returns (frames [(t_s, left, right)], T_c0_c (n, 4, 4), K).
    """
    W, H, B = 424, 240, 0.05
    K = np.array([[215.0, 0, 212.0], [0, 215.0, 120.0], [0, 0, 1]])
    rng = np.random.default_rng(seed)
    wall = np.full((H, W), 128, np.uint8)
    for _ in range(150):  # grey rectangles: corners everywhere
        x, y, w, h = rng.integers(0, W), rng.integers(0, H), *rng.integers(10, 60, 2)
        cv2.rectangle(wall, (int(x), int(y)), (int(x + w), int(y + h)), int(rng.integers(40, 220)), -1)
    wall = cv2.GaussianBlur(wall, (0, 0), 1.0).astype(np.float32)
    rock = cv2.GaussianBlur(rng.normal(0, 1, (H, W)).astype(np.float32), (0, 0), 1.5)
    rock = np.clip(128 + rock / rock.std() * 50, 0, 255).astype(np.float32)
    mask = np.zeros((H, W), np.float32)
    mask[120:215, 40:140] = 1.0
    Kinv, nz = np.linalg.inv(K), np.array([0.0, 0.0, 1.0])
    frames, poses = [], []
    for k in range(n):
        T_c0_c = np.eye(4)
        T_c0_c[:3, :3] = so3.exp(np.array([0.0, 0.001, 0.0]) * k)
        T_c0_c[0, 3] = step_m * k
        T_c_c0 = np.linalg.inv(T_c0_c)
        pair = []
        for tx in (0.0, -B):  # right camera: X_r = X_l - [B, 0, 0]
            t = T_c_c0[:3, 3] + np.array([tx, 0.0, 0.0])

            def warp(img, d_m):
                return cv2.warpPerspective(img, K @ (T_c_c0[:3, :3] + np.outer(t, nz) / d_m) @ Kinv, (W, H),
                                           flags=cv2.INTER_LINEAR)

            a = warp(mask, 0.6)
            img = a * warp(rock, 0.6) + (1.0 - a) * warp(wall, 6.0) + rng.normal(0, 1.5, (H, W))
            pair.append(np.clip(img, 0, 255).astype(np.uint8))
        frames.append((k / 15.0, pair[0], pair[1]))
        poses.append(T_c0_c)
    return frames, np.asarray(poses), K


def test_slow_lateral_motion_past_a_near_occluder_is_not_short() -> None:
    """Regression: slow gaits came out 8 % short (Sim(3) scale 1.08, gait1 0.2 Hz).

    With the 21 px KLT window the near square's features moved with a blend of its motion and
    the wall's behind it: this sequence ended 6 % short (20.6 of 22.0 mm, 1.6 mm off along the
    optical axis). The 9 px window gives 22.0 mm.
    """
    frames, poses, K = _occluder_sequence(12, 0.002)
    res = run_vo(frames, StereoRig.from_K(K, 0.05, 424, 240))
    assert len(res.steps) == len(frames) - 1 and not res.gaps
    end, end_true = res.T_world_cam[-1][:3, 3], poses[-1][:3, 3]
    assert end[0] / end_true[0] == pytest.approx(1.0, abs=0.03), (end, end_true)
    assert np.linalg.norm(end - end_true) < 0.05 * np.linalg.norm(end_true), (end, end_true)


def test_refinement_recovers_the_near_points_ransac_left_out() -> None:
    """Far points (8-10 m) fit a translation 6 mm off within 1 px; the 8 near ones (0.5 m) do
    not, so RANSAC's inliers are the far points alone, and an LM on them keeps the 6 mm error
    (translation and yaw are nearly the same thing at one depth). Re-gating after the LM brings
    the near points in and the translation to about 1 mm (pixel noise 0.3 px)."""
    K = np.array([[215.0, 0, 212.0], [0, 215.0, 120.0], [0, 0, 1]])
    rng = np.random.default_rng(0)

    def points(n, z_m, box):
        uv = rng.uniform(box[:2], box[2:], (n, 2))
        return (np.linalg.inv(K) @ np.c_[uv, np.ones(n)].T).T * rng.uniform(*z_m, n)[:, None]

    X = np.vstack([points(200, (8.0, 10.0), np.array([0, 0, 424, 240])),
                   points(8, (0.4, 0.6), np.array([40, 140, 140, 230]))])
    near = np.arange(200, 208)
    rvec, tvec = np.array([[0.0], [0.002], [0.0]]), np.array([[-0.003], [0.0], [0.0]])  # T_cur_prev
    uv, _ = cv2.projectPoints(X, rvec, tvec, K, None)
    uv = uv.reshape(-1, 2) + rng.normal(0, 0.3, (len(X), 2))
    vo = StereoVO(StereoRig.from_K(K, 0.05, 424, 240))
    t0 = tvec + np.array([[0.006], [0.0], [0.0]])
    inl0 = np.flatnonzero(vo._reprojection_px(X, uv, rvec, t0) < 1.0)
    assert not np.isin(near, inl0).any() and len(inl0) > 190  # the situation RANSAC leaves
    _, t_far = vo._lm(X[inl0], uv[inl0], rvec, t0)
    assert np.linalg.norm(t_far - tvec) > 0.004  # the far points alone do not fix it
    _, t, inl = vo._refine(X, uv, rvec, t0, inl0)
    assert np.isin(near, inl).all() and len(inl) > len(inl0)
    assert np.linalg.norm(t - tvec) < 0.002


def test_pose_cov_translation_block_matches_finite_differences() -> None:
    """The covariance of T_prev_cur: its tvec columns are exact (-R^T), the same as differencing."""
    from cobra_twin.estimation.vo import _inv_pose, _pose_cov

    rng = np.random.default_rng(4)
    X = np.column_stack([rng.uniform(-1, 1, 60), rng.uniform(-0.5, 0.5, 60), rng.uniform(1, 4, 60)])
    rvec, tvec = np.array([0.02, -0.05, 0.01]), np.array([0.03, -0.01, 0.02])
    K = np.array([[215.0, 0, 212.0], [0, 215.0, 120.0], [0, 0, 1]])
    cfg = VoConfig()
    _, J = cv2.projectPoints(X, rvec, tvec, K, None)
    cov_rt = np.linalg.inv(J[:, :6].T @ J[:, :6] / cfg.pixel_sigma_px**2 + 1e-9 * np.eye(6)) * cfg.cov_inflation
    base, G, eps = _inv_pose(rvec, tvec), np.zeros((6, 6)), 1e-6
    for j in range(6):  # every column by differences, as the covariance was first computed
        d = np.zeros(6)
        d[j] = eps
        Tj = _inv_pose(rvec + d[:3], tvec + d[3:])
        G[0:3, j] = (Tj[:3, 3] - base[:3, 3]) / eps
        G[3:6, j] = so3.log(base[:3, :3].T @ Tj[:3, :3]) / eps
    want = G @ cov_rt @ G.T
    got = _pose_cov(X, rvec, tvec, K, cfg)
    np.testing.assert_allclose(got, 0.5 * (want + want.T), rtol=1e-5, atol=1e-12)


def test_step_covariance_uses_the_residuals_sigma() -> None:
    """The a-posteriori reprojection sigma of a fitted step (residuals over 2N - 6 dof) recovers the
    pixel noise the points were observed with; the covariance scales with its square."""
    from cobra_twin.estimation.vo import _pose_cov

    rng = np.random.default_rng(5)
    rig = StereoRig(215.0, 215.0, 212.0, 120.0, 0.05, 424, 240)
    X = np.column_stack([rng.uniform(-1, 1, 300), rng.uniform(-0.5, 0.5, 300), rng.uniform(1, 4, 300)])
    rvec, tvec = np.array([[0.02], [-0.05], [0.01]]), np.array([[0.03], [-0.01], [0.02]])
    uv0, _ = cv2.projectPoints(X, rvec, tvec, rig.K, None)
    vo = StereoVO(rig, VoConfig(pixel_sigma_from_residuals=True))
    for sigma in (0.05, 0.4):
        uv = uv0.reshape(-1, 2) + rng.normal(0, sigma, (len(X), 2))
        _, r, t = cv2.solvePnP(X, uv, rig.K, None, rvec.copy(), tvec.copy(), useExtrinsicGuess=True,
                               flags=cv2.SOLVEPNP_ITERATIVE)
        got = vo._residual_sigma_px(X, uv, r, t)
        assert got == pytest.approx(sigma, rel=0.1)
        np.testing.assert_allclose(_pose_cov(X, r, t, rig.K, vo.cfg, got),
                                   _pose_cov(X, r, t, rig.K, vo.cfg) * got**2, rtol=1e-9)
    assert StereoVO(rig)._residual_sigma_px(X, uv, r, t) is None  # the default: a fixed pixel_sigma_px


def test_reprojection_px_is_that_of_cv2_project_points() -> None:
    """The numpy pinhole of ``vo_pose.reprojection_px`` against ``cv2.projectPoints``."""
    rng = np.random.default_rng(4)
    K = np.array([[213.0, 0.0, 211.5], [0.0, 214.0, 119.5], [0.0, 0.0, 1.0]])
    X = np.column_stack([rng.uniform(-3, 3, 300), rng.uniform(-1, 1, 300), rng.uniform(0.2, 20, 300)])
    uv = rng.uniform(0, 424, (300, 2))
    rvec, tvec = rng.normal(0, 0.05, (3, 1)), rng.normal(0, 0.02, (3, 1))
    proj, _ = cv2.projectPoints(X, rvec, tvec, K, None)
    want = np.linalg.norm(proj.reshape(-1, 2) - uv, axis=1)
    got = vo_pose.reprojection_px(X, uv, rvec, tvec, K)
    assert got.shape == (300,)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
