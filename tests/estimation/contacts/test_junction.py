"""The junction model of a round shell: which points at a joint may carry load, its scope (round
shells only) and the force fit with it off, out of scope or never engaged bit-identical to without."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.isolate import IsolationConfig, candidate_points, isolate, link_gaps
from cobra_twin.estimation.contacts.junction import flat_chord_m, is_round_shell, junction_keep, junction_pairs
from cobra_twin.estimation.contacts.residual import MotionInput, Residual, prepare
from cobra_twin.model.spec import COBRA
from cobra_twin.model.urdf import shell_profile_yz
from cobra_twin.model.urdf_read import ROUND_SHELL_CUT_M


@pytest.fixture(scope="module")
def flat_model() -> ChainModel:
    return ChainModel.from_spec(COBRA)


@pytest.fixture(scope="module")
def round_model(flat_model: ChainModel) -> ChainModel:
    return replace(flat_model, shell_profile_yz=shell_profile_yz(replace(COBRA, flat_bottom_cut_m=ROUND_SHELL_CUT_M)))


def test_flat_chord_of_closed_form_profiles() -> None:
    box = np.array([[-0.03, -0.05], [0.03, -0.05], [0.05, 0.0], [0.0, 0.05], [-0.05, 0.0]])
    assert flat_chord_m(box) == pytest.approx(0.06)
    diamond = np.array([[0.0, -0.05], [0.05, 0.0], [0.0, 0.05], [-0.05, 0.0]])
    assert flat_chord_m(diamond) == 0.0
    with pytest.raises(ContactError, match="shell profile"):
        flat_chord_m(np.zeros((2, 2)))


def test_the_paper_shell_is_flat_and_the_family_round_shell_round(flat_model: ChainModel,
                                                                   round_model: ChainModel) -> None:
    assert flat_chord_m(flat_model.shell_profile_yz) == pytest.approx(0.06, abs=1e-9)  # type: ignore[arg-type]
    assert not is_round_shell(flat_model)
    assert flat_chord_m(round_model.shell_profile_yz) < 0.02  # type: ignore[arg-type]
    assert is_round_shell(round_model)
    assert is_round_shell(replace(flat_model, shell_profile_yz=None))  # a round shell of radius_m


def _chain_points(z: np.ndarray) -> np.ndarray:
    """Points (1, L, 2, 3) of links of length 1 laid along -x (link k's station 0 at its end
    towards link k + 1, station 1 at the other), heights ``z`` (L, 2)."""
    L = len(z)
    pts = np.zeros((1, L, 2, 3))
    for k in range(L):
        pts[0, k, 0, 0], pts[0, k, 1, 0] = -k - 0.85, -k - 0.15
    pts[0, :, :, 2] = z
    return pts


def test_pairs_are_the_stations_nearest_each_joint() -> None:
    pairs = junction_pairs(_chain_points(np.zeros((4, 2))))
    np.testing.assert_array_equal(pairs, [[0, 1], [0, 1], [0, 1]])


def test_the_higher_point_at_a_joint_loses_its_load_beyond_the_margin() -> None:
    # link 1's end at the joint with link 0 lies 1 mm above link 0's end there; elsewhere level
    z = np.zeros((3, 2))
    z[1, 1] = 0.001
    pts = _chain_points(z)
    gap = link_gaps(pts, fit_ground_plane=False)  # every link's lowest point at 0
    keep = junction_keep(pts, gap, 0.0005)
    expected = np.ones((1, 3, 2), bool)
    expected[0, 1, 1] = False
    np.testing.assert_array_equal(keep, expected)
    np.testing.assert_array_equal(junction_keep(pts, gap, 0.002), np.ones((1, 3, 2), bool))  # within the margin
    # a point's gap is its link's gap plus its height above the link's lowest point: raising
    # link 0 as a whole by 2 mm puts its end at the joint above link 1's
    keep = junction_keep(pts, gap + np.array([[0.002, 0.0, 0.0]]), 0.0005)
    assert not keep[0, 0, 0] and keep[0, 1, 1]
    with pytest.raises(ContactError, match="junction margin"):
        junction_keep(pts, gap, -0.001)


def test_a_negative_margin_is_refused_by_the_fit_config() -> None:
    with pytest.raises(ContactError, match="junction_margin_m"):
        IsolationConfig(junction_margin_m=-0.001)
    assert IsolationConfig().junction_margin_m is None  # off by default


def _bent_chain(n: int = 30, seed: int = 3) -> tuple[MotionInput, Residual]:
    rng = np.random.default_rng(seed)
    q = 0.3 * np.sin(np.linspace(0, 3, n)[:, None] + rng.uniform(0, 6, 11)[None, :])
    z = np.zeros((n, 3))
    motion = MotionInput(np.arange(n) * 0.01, q, np.zeros((n, 11)), np.zeros((n, 11)),
                         np.tile(np.eye(3), (n, 1, 1)), z, z)
    return motion, Residual(motion.t_s, rng.normal(0.0, 1.0, (n, 17)) + np.r_[0, 0, 40.0, np.zeros(14)], "synthetic")


def test_the_fit_is_unchanged_off_on_a_flat_shell_and_where_no_point_is_dropped(flat_model: ChainModel,
                                                                                round_model: ChainModel) -> None:
    motion, res = _bent_chain()
    for model, margin in ((flat_model, 0.0), (round_model, 1.0)):  # out of scope; a margin no joint exceeds
        prep = prepare(model, motion)
        off = isolate(model, prep, res, IsolationConfig())
        on = isolate(model, prep, res, IsolationConfig(junction_margin_m=margin))
        np.testing.assert_array_equal(on.fn_n, off.fn_n)
        np.testing.assert_array_equal(on.fit_rms, off.fit_rms)


def test_on_a_round_shell_a_link_whose_points_all_lose_carries_nothing(round_model: ChainModel) -> None:
    motion, res = _bent_chain()
    prep = prepare(round_model, motion)
    cfg = IsolationConfig(junction_margin_m=0.0)
    pts = candidate_points(round_model, prep, cfg)
    keep = junction_keep(pts, link_gaps(pts, cfg.fit_ground_plane), 0.0)
    dropped = ~keep.any(axis=2)  # (n, L) links with no point left
    assert dropped.any()
    on = isolate(round_model, prep, res, cfg)
    assert np.all(on.fn_n[dropped] == 0.0)
    off = isolate(round_model, prep, res, IsolationConfig())
    assert off.fn_n[dropped].max() > 0.0  # without the model those links took load


def test_the_detector_says_where_the_junction_model_acts(flat_model: ChainModel, round_model: ChainModel) -> None:
    """``thresholds`` name the margin only on a round shell, the shell the model acts on."""
    from cobra_twin.estimation.contacts.detect import make_detector

    motion, _ = _bent_chain()
    cfg = IsolationConfig(junction_margin_m=0.002)
    for model, acts in ((flat_model, False), (round_model, True)):
        thr = make_detector("observer", model, isolation=cfg, backlash_rad=None).detect(motion).thresholds
        assert thr.get("junction_margin_m") == (0.002 if acts else None)
