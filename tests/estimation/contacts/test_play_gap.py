"""The gaps' uncertainty from the gear play, and the fusion that weighs the gap by it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.events import GapFusion, HysteresisConfig, fused_contact_state
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.play_gap import angle_uncertainty, gap_play_sigma
from cobra_twin.estimation.contacts.residual import MotionInput, prepare
from cobra_twin.model.spec import COBRA


def _lying(tau: np.ndarray) -> MotionInput:
    n = len(tau)
    z = np.zeros((n, 3))
    return MotionInput(np.arange(n) * 0.01, np.zeros((n, 11)), np.zeros((n, 11)), tau,
                       np.tile(np.eye(3), (n, 1, 1)), z, z)


def test_angle_uncertainty_is_half_the_play_at_zero_torque_and_none_past_the_take_up() -> None:
    b = math.radians(6.0)
    u = angle_uncertainty(np.array([[0.0, 0.3, -3.0]]), b)
    assert u[0, 0] == pytest.approx(0.5 * b)
    assert u[0, 1] == pytest.approx(0.5 * b * (1 - math.tanh(1.0)))
    assert u[0, 2] < 1e-4 * b


def test_a_straight_robot_with_slack_joints_has_uncertain_gaps_and_a_loaded_one_none() -> None:
    """Lying straight, torques zero: every joint may sit anywhere in its play, and a pitch
    joint's play lifts the links beyond it off the plane; torques well past the take-up pin
    the play (no uncertainty); no play, no uncertainty."""
    model = ChainModel.from_spec(COBRA)
    b = math.radians(6.0)
    slack = gap_play_sigma(prepare(model, _lying(np.zeros((50, 11)))), IsolationConfig(), b)
    assert slack.shape == (50, 12)
    # a 3 deg tilt at a joint lifts a link a module (0.14 m) beyond it by 7 mm: some link is that uncertain
    assert 0.005 < slack.max() < 0.2 and np.all(slack >= 0)
    loaded = gap_play_sigma(prepare(model, _lying(np.full((50, 11), 5.0))), IsolationConfig(), b)
    assert loaded.max() < 1e-6
    assert not gap_play_sigma(prepare(model, _lying(np.zeros((50, 11)))), IsolationConfig(), None).any()


def test_play_sigma_lets_the_force_decide_where_the_gap_is_uncertain() -> None:
    """A loaded link 2 cm up: not in contact on rigid ground when its gap is sure, in contact
    when the play leaves the gap 5 cm uncertain; an uncertain gap is needed to decide so."""
    n = 300
    fn = np.zeros((n, 1))
    fn[100:200] = 3.0  # three times the 1 N floor: force evidence +2
    gap = np.full((n, 1), 0.02)
    fusion = GapFusion(gap_mid_m=0.004, gap_scale_m=0.0024, switch_cost=5.0)
    sure, *_ = fused_contact_state(fn, gap, HysteresisConfig(), fusion)
    assert not sure.any()
    from dataclasses import replace

    weighed = replace(fusion, play_sigma=True)
    same, *_ = fused_contact_state(fn, gap, HysteresisConfig(), weighed, gap_sigma_m=np.zeros((n, 1)))
    assert not same.any()  # no uncertainty: the same decision
    loose, *_ = fused_contact_state(fn, gap, HysteresisConfig(), weighed, gap_sigma_m=np.full((n, 1), 0.05))
    assert loose[100:200].all() and not loose[:100].any() and not loose[200:].any()
    with pytest.raises(ContactError, match="play_sigma"):
        fused_contact_state(fn, gap, HysteresisConfig(), weighed)


def test_the_detector_reads_the_play_uncertainty_only_where_its_fusion_asks() -> None:
    from cobra_twin.estimation.contacts.detect import ResidualDetector

    model = ChainModel.from_spec(COBRA)
    motion = _lying(np.zeros((120, 11)))
    plain = ResidualDetector(model, ground="rigid", still_start=False)
    assert plain.fit(motion).gap_sigma_m is None
    fusion = GapFusion(gap_mid_m=0.004, gap_scale_m=0.0024, play_sigma=True)
    asks = ResidualDetector(model, ground="rigid", fusion=fusion, still_start=False)
    fit = asks.fit(motion)
    assert fit.gap_sigma_m is not None and fit.gap_sigma_m.shape == (120, 12)
    est = asks.decide(fit)
    assert est.thresholds["gap_fusion"]["play_sigma"] is True
    # a fit made without it (a study's shared fit) is given it at decision time
    assert (asks.decide(plain.fit(motion)).state == est.state).all()


def test_derivatives_every_few_samples_follow_a_moving_posture() -> None:
    """A pitch joint bending slowly: the gaps' uncertainty from derivatives taken every 4th
    sample and interpolated is that of derivatives at every sample at most samples (the plane
    fit's choice of links makes the derivatives jump where links tie), and per link over the
    motion within 3 %; a 3-sample motion is taken whole."""
    from cobra_twin.estimation.contacts import play_gap

    model = ChainModel.from_spec(COBRA)
    n = 200
    m = _lying(np.zeros((n, 11)))
    from dataclasses import replace

    q = np.zeros((n, 11))
    q[:, 4] = np.linspace(0.0, 0.4, n)  # joint 5, a pitch joint (see COBRA.joint_axes)
    m = replace(m, q_rad=q)
    b = math.radians(6.0)
    strided = gap_play_sigma(prepare(model, m), IsolationConfig(), b)
    every = np.sqrt(np.einsum("nlk,nk->nl", play_gap.gap_derivatives(prepare(model, m), IsolationConfig()) ** 2,
                              angle_uncertainty(m.tau_nm, b) ** 2))
    rel = np.abs(strided - every) / np.maximum(every, 1e-4)
    assert np.median(rel) < 0.01
    assert strided.mean(axis=0) == pytest.approx(every.mean(axis=0), rel=0.03)
    short = replace(m, t_s=m.t_s[:3], q_rad=q[:3], dq_radps=m.dq_radps[:3], tau_nm=m.tau_nm[:3],
                    R_world_head=m.R_world_head[:3], w_world_radps=m.w_world_radps[:3],
                    v_world_mps=m.v_world_mps[:3])
    assert gap_play_sigma(prepare(model, short), IsolationConfig(), b).shape == (3, 12)
