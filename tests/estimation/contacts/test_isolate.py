"""Force isolation: a known load is recovered; on PyBullet contact truth the links are found."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from cobra_twin.estimation.contacts.detect import make_detector
from cobra_twin.estimation.contacts.dual_nnls import DualSolution
from cobra_twin.estimation.contacts.dynamics import ChainModel, point_jacobian
from cobra_twin.estimation.contacts.isolate import (
    IsolationConfig,
    candidate_points,
    isolate,
    kinematic_gap,
)
from cobra_twin.estimation.contacts.residual import MotionInput, Residual, prepare
from cobra_twin.estimation.contacts.score import ContactTruth, score_estimate
from cobra_twin.model.spec import COBRA
from cobra_twin.model.urdf import write_urdf

from .pb_snake import simulate_snake


@pytest.fixture(scope="module")
def model() -> ChainModel:
    return ChainModel.from_spec(COBRA)


def _flat_motion(n: int, q: np.ndarray) -> MotionInput:
    z = np.zeros((n, 3))
    return MotionInput(np.arange(n) * 0.01, np.tile(q, (n, 1)), np.zeros((n, 11)), np.zeros((n, 11)),
                       np.tile(np.eye(3), (n, 1, 1)), z, z)


def test_load_on_the_lowest_links_is_recovered(model: ChainModel) -> None:
    """A bent body (random angles) rests on its lowest link, the others 4.5 cm and more above
    the ground; a load there (residual synthesised through the contact Jacobian) is found
    there. (Spread over several links at one height, loads are not identifiable from 17
    residual rows: that is what the gap prior is for.)"""
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.3, 0.3, 11)
    prep = prepare(model, _flat_motion(3, q))
    pts = candidate_points(model, prep, IsolationConfig())
    lowest = pts[0, :, :, 2].min(axis=1)
    loaded = np.argsort(lowest)[:1]
    assert np.sort(lowest)[1] - lowest.min() > 0.04
    loads = {int(loaded[0]): np.array([3.0, -5.0, 40.0])}
    r = np.zeros((3, 17))
    for link, f in loads.items():
        j = int(np.argmin(pts[0, link, :, 2]))
        Jv, _, _, _ = point_jacobian(model, prep.state, link, pts[:, link, j])
        r += np.einsum("nji,j->ni", Jv, f)
    fe = isolate(model, prep, Residual(prep.motion.t_s, r, "synthetic"), IsolationConfig())
    for link, f in loads.items():
        assert fe.fn_n[0, link] == pytest.approx(f[2], rel=0.1)
    assert np.delete(fe.fn_n[0], loaded).max() < 2.0
    assert fe.fit_rms[0] < 0.5
    assert fe.f_world_n[0, int(loaded[0])] == pytest.approx([3.0, -5.0, 40.0], abs=2.0)


@pytest.mark.parametrize("roll_deg", [0.0, 10.0, 35.0, -60.0])
def test_candidate_points_sit_on_the_flat_bottomed_shell(model: ChainModel, roll_deg: float) -> None:
    """A straight body rolled about its axis: each link's support point is the lowest point of
    the shell's cross-section, i.e. the centre of the flat (4 cm below the axis) when level
    and the lowest rotated profile vertex otherwise (closed form: z = y sin(roll) + z cos(roll))."""
    from scipy.spatial.transform import Rotation

    from cobra_twin.model.urdf import shell_profile_yz

    roll = np.radians(roll_deg)
    n = 3
    z = np.zeros((n, 3))
    R = np.tile(Rotation.from_euler("x", roll).as_matrix(), (n, 1, 1))
    motion = MotionInput(np.arange(n) * 0.01, np.zeros((n, 11)), np.zeros((n, 11)), np.zeros((n, 11)), R, z, z)
    prep = prepare(model, motion)
    pts = candidate_points(model, prep, IsolationConfig(points_per_link=2))
    prof = shell_profile_yz(COBRA)
    lowest = (prof[:, 0] * np.sin(roll) + prof[:, 1] * np.cos(roll)).min()
    if roll_deg == 0.0:
        assert lowest == pytest.approx(-(COBRA.radius_m - COBRA.flat_bottom_cut_m))
        np.testing.assert_allclose(pts[..., 1], 0.0, atol=1e-9)  # the middle of the flat
    # within 1 mm: the support point is a soft minimum over vertices within a millimetre
    np.testing.assert_allclose(pts[..., 2], lowest, atol=1e-3)
    assert np.ptp(pts[0, :, :, 0]) > 1.5  # stations spread along the whole body


def test_kinematic_gap_recovers_a_tilted_ground() -> None:
    """Points on a 3-degree plane (IMU attitude off by that much), two lifted by 4 and 8 cm."""
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.8, 0.8, (1, 12, 2))
    z = np.tan(np.radians(3.0)) * xy[..., 0]
    z[0, 3] += 0.04
    z[0, 7] += 0.08
    gap = kinematic_gap(np.concatenate([xy, z[..., None]], axis=-1), tilt_prior_rad=0.2, iterations=10)
    expected = np.zeros(12)
    expected[[3, 7]] = [0.04, 0.08]
    np.testing.assert_allclose(gap[0], expected, atol=0.004)


@pytest.fixture(scope="module")
def snake_run(tmp_path_factory):
    path = write_urdf(COBRA, tmp_path_factory.mktemp("cobra") / "cobra.urdf")
    return simulate_snake(path, "sidewinding", duration_s=3.0)


@pytest.mark.parametrize("method", ["observer", "inverse-dynamics"])
def test_finds_the_links_pybullet_says_touch(snake_run, model: ChainModel, method: str) -> None:
    """End to end on a PyBullet run (no noise): state F1 against its contact points."""
    run = snake_run
    est = make_detector(method, model, backlash_rad=None).detect(run.motion, 2.0)  # PyBullet: no play
    truth = ContactTruth(run.motion.t_s, run.fn_true_n > 0.5, run.fn_true_n)
    s = score_estimate(est, truth, t_from_s=0.8)
    assert s.state_f1 > 0.85
    assert s.force_corr > 0.6
    base = score_estimate(make_detector("threshold", model).detect(run.motion, 2.0), truth, t_from_s=0.8)
    assert s.state_f1 > base.state_f1 + 0.2


def test_warm_started_nnls_matches_scipy() -> None:
    from scipy.optimize import nnls

    from cobra_twin.estimation.contacts.isolate import nnls_warm

    rng = np.random.default_rng(0)
    for _ in range(50):
        A = rng.normal(size=(17, 48))
        d = rng.uniform(0.01, 1.0, 48)
        b = rng.normal(size=17) * 10
        x_ref, _ = nnls(np.vstack([A, np.diag(d)]), np.r_[b, np.zeros(48)])
        out = nnls_warm(A.T @ A + np.diag(d**2), A.T @ b, rng.random(48) < 0.3, max_iter=200)
        assert out is not None
        np.testing.assert_allclose(out[0], x_ref, atol=1e-7)


def _loaded_chain(model: ChainModel, n: int, seed: int) -> tuple[Any, Residual]:
    """A time-varying still chain of ``n`` samples and a random residual with 40 N of load."""
    rng = np.random.default_rng(seed)
    q = 0.3 * np.sin(np.linspace(0, 3, n)[:, None] + rng.uniform(0, 6, 11)[None, :])
    z = np.zeros((n, 3))
    motion = MotionInput(np.arange(n) * 0.01, q, np.zeros((n, 11)), np.zeros((n, 11)),
                         np.tile(np.eye(3), (n, 1, 1)), z, z)
    res = Residual(motion.t_s, rng.normal(0.0, 1.0, (n, 17)) + np.r_[0, 0, 40.0, np.zeros(14)], "synthetic")
    return prepare(model, motion), res


@pytest.mark.parametrize("smooth", [None, 20.0])
def test_blocks_do_not_change_the_fit(model: ChainModel, monkeypatch: pytest.MonkeyPatch, smooth: float | None) -> None:
    """The fit runs in blocks of CHUNK_SAMPLES (memory flat in trial length), carrying the
    warm start (and the smoothing prior) from block to block: blocks of 7 samples give the
    forces and misfits of one block over the whole (time-varying) motion, bit for bit."""
    import cobra_twin.estimation.contacts.isolate as iso

    prep, res = _loaded_chain(model, 40, seed=2)
    cfg = IsolationConfig(smooth_force_n=smooth)
    whole = isolate(model, prep, res, cfg)
    monkeypatch.setattr(iso, "CHUNK_SAMPLES", 7)
    blocked = isolate(model, prep, res, cfg)
    np.testing.assert_array_equal(blocked.fn_n, whole.fn_n)
    np.testing.assert_array_equal(blocked.fit_rms, whole.fit_rms)
    np.testing.assert_array_equal(blocked.gap_m, whole.gap_m)
    assert whole.fn_n.sum(axis=1).mean() > 10.0  # the load is there to be fitted


def test_samples_the_dual_leaves_unsettled_are_solved_alone(model: ChainModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the batched dual's Newton iteration does not settle (here: cut to one step), the
    sample falls back to the per-sample active-set solve and gets the same forces."""
    import cobra_twin.estimation.contacts.isolate as iso

    prep, res = _loaded_chain(model, 24, seed=3)
    whole = isolate(model, prep, res)
    batched = iso.scaled_dual_nnls
    unsettled = []

    def one_step(*args: object, **kw: object) -> DualSolution:
        sol = batched(*args, **kw, max_iter=1)  # type: ignore[arg-type]
        unsettled.append(int((~sol.converged).sum()))
        return sol

    monkeypatch.setattr(iso, "scaled_dual_nnls", one_step)
    alone = isolate(model, prep, res)
    assert sum(unsettled) > len(res.t_s) // 2  # most samples took the fallback
    np.testing.assert_allclose(alone.fn_n, whole.fn_n, atol=1e-6)
    assert whole.fn_n.sum(axis=1).mean() > 10.0
