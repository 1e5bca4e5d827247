"""The contact constraint's plane tilted as the trial shows (``play_fit.plane_tilt``, ``plane="trial"``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel, chain_state
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.play_fit import fit_play, height_jacobian, lowest_points, plane_tilt, up_jacobian
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.model.spec import COBRA

PLAY = math.radians(6.0)
SLOPE = math.radians(8.0)


def _rot_y(a: float) -> np.ndarray:
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


def _rot_z(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _bent(n: int) -> np.ndarray:
    """(n, 11) joint angles of a chain lying in its body plane: pitch joints straight, yaw
    joints bent in an S (so the links' points span the plane, not one line)."""
    q = np.zeros((n, 11))
    q[:, 1::2] = 0.35 * np.sin(np.arange(5) * 1.3 + 0.8)[None, :]
    return q


def _on_incline(q: np.ndarray, slope_rad: float, heading_rad: float = 0.6) -> MotionInput:
    """A still robot whose head lies on a plane descending toward world +x by ``slope_rad``
    (head attitude: that tilt after the heading), torques zero, joint angles ``q``."""
    n = len(q)
    R = _rot_y(slope_rad) @ _rot_z(heading_rad)
    z = np.zeros((n, 3))
    return MotionInput(np.arange(n, dtype=np.float64) * 0.01, q, np.zeros_like(q), np.zeros_like(q), np.tile(R, (n, 1, 1)), z, z)


def _lowest(model: ChainModel, motion: MotionInput) -> np.ndarray:
    return lowest_points(model, chain_state(model, motion.R_world_head, np.zeros((len(motion.t_s), 3)), motion.q_rad),
                         IsolationConfig())


def test_the_tilt_of_a_chain_lying_on_an_incline_is_recovered() -> None:
    model = ChainModel.from_spec(COBRA)
    motion = _on_incline(_bent(20), SLOPE)
    points = _lowest(model, motion)
    loaded = np.ones((20, 12), bool)
    np.testing.assert_allclose(plane_tilt(points, loaded), [-math.tan(SLOPE), 0.0], atol=2e-3)
    # a link wrongly taken as loaded, 3 cm above the others, is left out of the second pass
    lifted = points.copy()
    lifted[:, 5, 2] += 0.03
    np.testing.assert_allclose(plane_tilt(lifted, loaded), [-math.tan(SLOPE), 0.0], atol=2e-3)
    # a level chain has no tilt; a sample with fewer than 3 loaded links, or points on one line, gives none
    level = _lowest(model, _on_incline(_bent(20), 0.0))
    np.testing.assert_allclose(plane_tilt(level, loaded), 0.0, atol=2e-3)
    two = np.zeros((20, 12), bool)
    two[:, [0, 7]] = True
    np.testing.assert_array_equal(plane_tilt(points, two), [0.0, 0.0])
    straight = _lowest(model, _on_incline(np.zeros((20, 11)), SLOPE))
    np.testing.assert_array_equal(plane_tilt(straight, loaded), [0.0, 0.0])


def test_the_up_jacobian_matches_finite_differences_and_is_the_height_jacobian_when_level() -> None:
    model = ChainModel.from_spec(COBRA)
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.3, 0.3, (4, 11))
    R = np.tile(_rot_y(SLOPE) @ _rot_z(0.3), (4, 1, 1))
    st = chain_state(model, R, np.zeros((4, 3)), q)
    low = lowest_points(model, st, IsolationConfig())
    tilt = np.array([-math.tan(SLOPE), 0.05])
    jac = up_jacobian(model, st, low, tilt)
    np.testing.assert_allclose(up_jacobian(model, st, low, np.zeros(2)), height_jacobian(model, st, low), atol=1e-12)
    # each point held fixed to its link, moved by a small turn of joint k
    local = np.einsum("nlji,nlj->nli", st.R_world_link, low - st.p_world_link)
    h = 1e-6
    for k in (0, 3, 6):
        dq = np.zeros(11)
        dq[k] = h
        moved = chain_state(model, R, np.zeros((4, 3)), q + dq)
        up = moved.p_world_link + np.einsum("nlij,nlj->nli", moved.R_world_link, local)
        fd = ((up[..., 2] - up[..., :2] @ tilt) - (low[..., 2] - low[..., :2] @ tilt)) / h
        np.testing.assert_allclose(fd, jac[..., k], atol=1e-5)


def test_on_an_incline_the_trial_plane_keeps_a_true_chain_that_the_level_plane_bends() -> None:
    """The shafts read the true link angles of a chain lying on an 8 deg incline, every link
    loaded, no torque (the prior unsure across the whole play): the level plane bends the
    pitch joints toward level, the trial's plane finds the incline and keeps them."""
    model = ChainModel.from_spec(COBRA)
    q = _bent(30)
    motion = _on_incline(q, SLOPE)
    loaded = np.ones((30, 12), bool)
    level = fit_play(model, motion, q, loaded, PLAY, IsolationConfig(), None, 0.005)
    trial = fit_play(model, motion, q, loaded, PLAY, IsolationConfig(), None, 0.005, plane="trial")
    assert np.abs(np.degrees(level.offset_rad[:, 0::2])).max() > 1.0
    assert np.abs(np.degrees(trial.offset_rad)).max() < 0.1
    np.testing.assert_allclose(trial.tilt, [-math.tan(SLOPE), 0.0], atol=2e-3)
    np.testing.assert_array_equal(level.tilt, [0.0, 0.0])
    with pytest.raises(ContactError, match="plane"):
        fit_play(model, motion, q, loaded, PLAY, IsolationConfig(), None, 0.005, plane="tilted")


def test_the_joint_plane_corrects_a_tilt_the_prior_angles_bias() -> None:
    """Pitch joint 4's shaft reads 1.5 deg off its straight link (no torque: the prior unsure),
    so the tail rises and the loaded links' points on the prior's angles tilt the trial's
    plane off the 8 deg incline; fitting the slopes with the offsets brings it back."""
    model = ChainModel.from_spec(COBRA)
    q = _bent(30)
    shaft = q.copy()
    shaft[:, 4] = math.radians(1.5)
    motion = _on_incline(shaft, SLOPE)
    loaded = np.ones((30, 12), bool)
    trial = fit_play(model, motion, shaft, loaded, PLAY, IsolationConfig(), None, 0.005, plane="trial")
    joint = fit_play(model, motion, shaft, loaded, PLAY, IsolationConfig(), None, 0.005, plane="joint")
    truth = np.array([-math.tan(SLOPE), 0.0])
    off = np.abs(trial.tilt - truth).max()
    assert off > 3e-3 and np.abs(joint.tilt - truth).max() < 0.5 * off
    assert np.abs(np.degrees(joint.q_link_rad[:, 4])).max() < np.abs(np.degrees(trial.q_link_rad[:, 4])).max()


def test_the_detectors_level_default_is_the_level_plane_and_the_trial_plane_is_reported() -> None:
    model = ChainModel.from_spec(COBRA)
    motion = _on_incline(_bent(200), SLOPE)
    kw = {"backlash_rad": PLAY, "still_start": False, "play_fit_gap_m": 0.005}
    default = make_detector("observer", model, **kw)
    level = make_detector("observer", model, play_fit_plane="level", **kw)
    trial = make_detector("observer", model, play_fit_plane="trial", **kw)
    a, b = default.fit(motion), level.fit(motion)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(a.forces.fn_n, b.forces.fn_n)
    np.testing.assert_array_equal(a.prep.motion.q_rad, b.prep.motion.q_rad)
    assert a.play_tilt is None and "play_fit_tilt" not in default.decide(a).thresholds  # type: ignore[attr-defined]
    t = trial.fit(motion)  # type: ignore[attr-defined]
    gx, gy = trial.decide(t).thresholds["play_fit_tilt"]  # type: ignore[attr-defined]
    assert gx == pytest.approx(-math.tan(SLOPE), abs=0.01) and gy == pytest.approx(0.0, abs=0.01)
    with pytest.raises(ContactError, match="plane"):
        make_detector("observer", model, play_fit_plane="tilted")
