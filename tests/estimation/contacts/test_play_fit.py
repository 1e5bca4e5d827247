"""The contact constraint's link angles behind the gear play (``play_fit``)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel, chain_state
from cobra_twin.estimation.contacts.inputs import TAKE_UP_NM, backlash_corrected
from cobra_twin.estimation.contacts.isolate import IsolationConfig, candidate_points, link_gaps
from cobra_twin.estimation.contacts.play_fit import fit_play, height_jacobian, lowest_points, prior_sigma
from cobra_twin.estimation.contacts.residual import MotionInput, prepare
from cobra_twin.estimation.contacts.still import StillStart, hand_over_share
from cobra_twin.model.spec import COBRA

PLAY = math.radians(6.0)


def _lying(q: np.ndarray) -> MotionInput:
    """A robot lying level (head attitude the identity), still, torques zero, joint angles ``q``."""
    n = len(q)
    z = np.zeros((n, 3))
    return MotionInput(np.arange(n) * 0.01, q, np.zeros_like(q), np.zeros_like(q), np.tile(np.eye(3), (n, 1, 1)), z, z)


def test_a_loaded_chain_lifted_by_one_joints_play_is_put_back_on_the_ground() -> None:
    """Straight links on the ground. Every joint but pitch joint 4 pushes 1 N m (past the take-up:
    its link sure on the loaded side, where the torque-sign model puts it, straight); joint 4
    carries no torque and its shaft is turned 2.5 deg inside its play, so the torque-sign model
    keeps its link at the shaft and lifts the tail off the plane. With every link loaded the
    fit puts that link back straight and the gaps to zero."""
    model = ChainModel.from_spec(COBRA)
    tau = np.ones((40, 11))
    tau[:, 4] = 0.0
    shaft = 0.5 * PLAY * np.tanh(tau / TAKE_UP_NM)
    shaft[:, 4] = math.radians(2.5)
    motion = replace(_lying(shaft), tau_nm=tau)
    corrected = backlash_corrected(motion, PLAY)
    np.testing.assert_allclose(np.delete(corrected.q_rad, 4, axis=1), 0.0, atol=1e-15)
    iso = IsolationConfig()
    lifted = link_gaps(candidate_points(model, prepare(model, corrected), iso))
    assert lifted.max() > 0.015  # the tail is 1.7 cm off the plane
    out = fit_play(model, corrected, shaft, np.ones((40, 12), bool), PLAY, iso, 3.0, 0.005)
    assert np.abs(np.degrees(out.q_link_rad[:, 4])).max() < 0.15  # back straight, from 2.5 deg
    assert np.abs(np.degrees(out.q_link_rad[:, [0, 2, 6, 8, 10]])).max() < 0.1  # the sure pitch joints kept
    np.testing.assert_allclose(out.q_link_rad[:, 1::2], 0.0, atol=1e-12)  # yaw joints do not move the heights
    assert (np.abs(out.q_link_rad - shaft) <= 0.5 * PLAY + 1e-12).all()  # within the play
    np.testing.assert_allclose(out.offset_rad, out.q_link_rad - corrected.q_rad)
    fitted = link_gaps(candidate_points(model, prepare(model, replace(motion, q_rad=out.q_link_rad)), iso))
    assert fitted.max() < 2e-3 and (out.n_loaded == 12).all()
    # no loaded link: nothing pulls the angles from the torque-sign model
    kept = fit_play(model, corrected, shaft, np.zeros((40, 12), bool), PLAY, iso, 3.0, 0.005)
    np.testing.assert_allclose(kept.q_link_rad, corrected.q_rad, atol=1e-12)


def test_the_fit_stays_inside_the_play_and_trusts_a_taken_up_side() -> None:
    """Past the take-up the torque-sign side is sure (prior tight) and the offset stays small;
    a shaft turned beyond half the play is met only up to the play's edge."""
    sigma = prior_sigma(np.array([[0.0, 0.3, 3.0]]), PLAY)
    assert sigma[0, 0] == pytest.approx(0.5 * PLAY * 1.05) and sigma[0, 0] > sigma[0, 1] > sigma[0, 2]
    model = ChainModel.from_spec(COBRA)
    shaft = np.zeros((30, 11))
    shaft[:, 4] = math.radians(5.0)  # the straight link lies 5 deg from its shaft, past half the 6 deg play
    out = fit_play(model, _lying(shaft), shaft, np.ones((30, 12), bool), PLAY, IsolationConfig(), None, 0.005)
    np.testing.assert_allclose(out.q_link_rad[:, 4], math.radians(2.0), atol=1e-12)  # the play's edge
    with pytest.raises(ContactError, match="positive"):
        fit_play(model, _lying(shaft), shaft, np.ones((30, 12), bool), 0.0, IsolationConfig(), None, 0.005)


def test_the_height_jacobian_matches_finite_differences() -> None:
    model = ChainModel.from_spec(COBRA)
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.3, 0.3, (4, 11))
    R = np.tile(np.eye(3), (4, 1, 1))
    iso = IsolationConfig()
    st = chain_state(model, R, np.zeros((4, 3)), q)
    low = lowest_points(model, st, iso)
    jac = height_jacobian(model, st, low)
    h = 1e-6
    for k in (0, 3, 6):
        dq = np.zeros(11)
        dq[k] = h
        up = lowest_points(model, chain_state(model, R, np.zeros((4, 3)), q + dq), iso)[..., 2]
        # the soft support point of a rolled flat underside moves a little on its own (~1 %)
        np.testing.assert_allclose((up - low[..., 2]) / h, jac[..., k], atol=5e-3)  # of up to 1.4 m/rad


def test_the_detector_refits_only_with_the_option_and_play() -> None:
    model = ChainModel.from_spec(COBRA)
    shaft = np.zeros((200, 11))
    shaft[:, 4] = math.radians(2.5)
    motion = _lying(shaft)
    # no still start: its play operator would put the straight robot's links straight already
    plain = make_detector("observer", model, backlash_rad=PLAY, still_start=False)
    fitted = make_detector("observer", model, backlash_rad=PLAY, still_start=False, play_fit_gap_m=0.005)
    first = plain.fit(motion)  # type: ignore[attr-defined]
    again = fitted.fit(motion)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(fitted.fit(motion, first).forces.fn_n, again.forces.fn_n)  # type: ignore[attr-defined]
    # the fit's loaded links pull the lifted joint most of the way back (the weight lies on some links only)
    assert np.degrees(first.prep.motion.q_rad[100:, 4]) == pytest.approx(2.5)
    assert np.abs(np.degrees(again.prep.motion.q_rad[100:, 4])).max() < 1.0
    assert fitted.decide(again).thresholds["play_fit_gap_m"] == 0.005  # type: ignore[attr-defined]
    assert "play_fit_gap_m" not in plain.decide(first).thresholds  # type: ignore[attr-defined]
    # without play there is nothing to fit: the same fit as without the option
    np.testing.assert_array_equal(make_detector("observer", model, backlash_rad=None, play_fit_gap_m=0.005)
                                  .fit(motion).forces.fn_n,  # type: ignore[attr-defined]
                                  make_detector("observer", model, backlash_rad=None).fit(motion).forces.fn_n)  # type: ignore[attr-defined]
    with pytest.raises(ContactError, match="play fit"):
        make_detector("observer", model, play_fit_gap_m=0.0)


def test_the_still_starts_known_angles_hold_the_fit_and_its_share_hands_over() -> None:
    """Where the still start's play operator knows the link angles (share 1) the fit keeps
    them; after the hand-over (share 0) the contact constraint moves them."""
    still = StillStart(0.8, True, 0.01, hold_s=1.0)
    share = hand_over_share(np.array([0.5, 1.0, 1.5, 2.0, 3.0]), still, 1.0)
    np.testing.assert_allclose(share, [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(hand_over_share(np.array([0.9, 1.1]), still, 0.0), [0.0, 1.0])
    model = ChainModel.from_spec(COBRA)
    shaft = np.zeros((40, 11))
    shaft[:, 4] = math.radians(2.5)
    motion = _lying(shaft)
    known = np.r_[np.ones(20), np.zeros(20)]
    out = fit_play(model, motion, shaft, np.ones((40, 12), bool), PLAY, IsolationConfig(), None, 0.005, known=known)
    moved = np.abs(np.degrees(out.offset_rad[:, 4]))
    assert moved[:20].max() < 0.5 and moved[20:].min() > 1.5  # of the 2.5 deg the shaft lies off


def test_the_second_pass_keeps_the_first_passs_stance_depth() -> None:
    model = ChainModel.from_spec(COBRA)
    shaft = np.zeros((200, 11))
    shaft[:, 4] = math.radians(2.5)
    motion = _lying(shaft)
    plain = make_detector("observer", model, backlash_rad=PLAY, still_start=False, ground="deformable")
    fitted = make_detector("observer", model, backlash_rad=PLAY, still_start=False, ground="deformable",
                           play_fit_gap_m=0.005)
    first = plain.fit(motion)  # type: ignore[attr-defined]
    assert first.depth is not None and fitted.fit(motion, first).depth is first.depth  # type: ignore[attr-defined]
