"""Hysteresis, debouncing, events and duty factors on signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.events import (
    HysteresisConfig,
    contact_state,
    dominant_period_s,
    duty_factors,
    events_table,
    hysteresis,
    remove_short,
    signal_noise_floor,
)

T = np.arange(0, 4.0, 0.01)


def test_hysteresis_switches_at_on_and_off() -> None:
    x = np.r_[np.linspace(0, 10, 11), np.linspace(9, 0, 10)][:, None]
    s = hysteresis(x, on=5.0, off=2.0)[:, 0]
    assert np.flatnonzero(s)[0] == 6  # first sample above 5
    assert np.flatnonzero(s)[-1] == 17  # last sample above 2 on the way down (x = 3)
    assert s[17] and not s[18]  # x = 2 is not above off
    assert s[18:].sum() == 0


def test_remove_short_fills_gaps_and_drops_blips() -> None:
    s = np.zeros((100, 1), bool)
    s[10:50] = True
    s[30:33] = False  # 30 ms gap
    s[70:72] = True  # 20 ms blip
    out = remove_short(s, T[:100], 0.05)[:, 0]
    assert out[10:50].all() and not out[70:72].any() and out.sum() == 40


def test_noise_floor_of_white_noise() -> None:
    rng = np.random.default_rng(0)
    x = 10.0 + rng.normal(0, 0.5, (5000, 3))
    assert signal_noise_floor(x) == pytest.approx(0.5, rel=0.05)


def test_contact_state_uses_the_floor_not_the_noise_when_quiet() -> None:
    x = np.zeros((400, 2))
    x[100:200, 0] = 8.0
    st, sigma, on, off = contact_state(x, T, HysteresisConfig(min_dwell_s=0.0))
    assert (on, off) == (HysteresisConfig().f_on_n, HysteresisConfig().f_off_n)
    assert st[:, 0].sum() == 100 and st[:, 1].sum() == 0


def test_events_and_duty_per_cycle() -> None:
    st = np.zeros((400, 2), bool)
    st[50:150, 0] = True  # 1 s in contact in cycle 0 (period 2 s)
    st[250:260, 1] = True
    ev = events_table(st, T, st.astype(float), ("link_00", "link_01"))
    assert ev["event"].tolist() == ["onset", "liftoff", "onset", "liftoff"]
    assert ev["t_s"].tolist() == pytest.approx([0.5, 1.5, 2.5, 2.6])
    per_link, per_cycle = duty_factors(st, T, 2.0)
    assert per_link.tolist() == pytest.approx([0.25, 0.025])
    assert per_cycle["duty_00"].tolist() == pytest.approx([0.5, 0.0])
    assert per_cycle["duty"].tolist() == pytest.approx([0.25, 0.025])


def test_dominant_period_of_a_gait() -> None:
    t = np.arange(0, 20, 0.01)
    q = np.sin(2 * np.pi * 0.3 * t[:, None] + np.arange(11) * 0.5)
    assert dominant_period_s(q, t) == pytest.approx(1 / 0.3, rel=0.02)


def test_bad_thresholds_are_refused() -> None:
    with pytest.raises(ContactError, match="off <= on"):
        HysteresisConfig(k_on=1.0, k_off=2.0)


def test_remove_short_with_a_separate_gap_limit() -> None:
    s = np.zeros((100, 1), bool)
    s[10:50] = True
    s[30:36] = False  # 60 ms gap: kept with min_gap 0.03, filled with the default (dwell 0.08)
    assert remove_short(s, T[:100], 0.08, min_gap_s=0.03)[:, 0].sum() == 34
    assert remove_short(s, T[:100], 0.08)[:, 0].sum() == 40


def test_viterbi_switches_only_where_the_evidence_pays_for_it() -> None:
    """Evidence -1 everywhere except +1 blips: a blip of k samples is worth k, two switches
    cost 2 C, so with C = 10 a 15-sample blip is ignored and a 25-sample one is taken, exactly."""
    from cobra_twin.estimation.contacts.events import viterbi_two_state

    ev = -np.ones((200, 2))
    ev[40:55, 0] = 1.0
    ev[100:125, 1] = 1.0
    st = viterbi_two_state(ev, 10.0)
    assert not st[:, 0].any()
    assert st[100:125, 1].all() and st[:, 1].sum() == 25
    np.testing.assert_array_equal(viterbi_two_state(ev, 0.0), ev > 0)  # free switching: sign


def test_rigid_ground_fusion_needs_force_and_a_small_gap() -> None:
    """The same force (twice the off threshold) is contact at zero gap and not at 3 cm: on
    rigid ground a link above the surface cannot carry load."""
    from cobra_twin.estimation.contacts.events import GAP_FUSION, GapFusion, fused_contact_state

    n = 300
    fn = np.zeros((n, 3))
    fn[100:200] = 2.0  # off threshold 1 N (the floor: a noiseless signal)
    gap = np.full((n, 3), 0.05)
    gap[:, 0] = 0.0  # link 0 at the ground throughout
    gap[100:200, 1] = 0.0  # link 1 at the ground while loaded
    state, _, _, off = fused_contact_state(fn, gap, HysteresisConfig(), GAP_FUSION["rigid"])
    assert off == pytest.approx(1.0)
    assert state[100:200, 1].all() and not state[:100, 1].any() and not state[200:, 1].any()
    assert not state[:, 2].any()  # loaded but 5 cm up
    # at the ground and unloaded: the gap alone (+3) against no force (-1) says contact
    assert state[:, 0].all()
    # on sand a link 3 cm above the deepest ones is still sunk: loaded, it is in contact
    gap_sand = np.full((n, 1), 0.03)
    sand, *_ = fused_contact_state(fn[:, :1], gap_sand, HysteresisConfig(), GAP_FUSION["deformable"])
    assert sand[100:200, 0].all()
    with pytest.raises(ContactError, match="fusion"):
        GapFusion(gap_mid_m=0.01, gap_scale_m=0.0)


def test_fusion_force_term_at_a_share_of_the_weight_and_gap_evidence_capped() -> None:
    """With the force mid-point at 5 % of a 70.6 N weight (3.5 N), 2 N is no longer load; with
    the gap's evidence capped at 0.5, an unloaded link at the ground is not in contact."""
    from cobra_twin.estimation.contacts.events import GapFusion, fused_contact_state

    n = 300
    fn = np.zeros((n, 2))
    fn[100:200] = 2.0
    gap = np.zeros((n, 2))
    base = GapFusion(gap_mid_m=0.01, gap_scale_m=0.008, switch_cost=5.0)
    plain, _, _, off = fused_contact_state(fn, gap, HysteresisConfig(), base)
    assert off == pytest.approx(1.0) and plain.all()  # at the ground: contact, loaded or not
    weighted = GapFusion(gap_mid_m=0.01, gap_scale_m=0.008, switch_cost=5.0, force_weight_fraction=0.05,
                         gap_clip_on=0.5)
    state, _, _, off = fused_contact_state(fn, gap, HysteresisConfig(), weighted, weight_n=70.6)
    assert off == pytest.approx(0.05 * 70.6)
    assert not state.any()  # 2 N < 3.5 N: the force says no (-0.43) more than the capped gap says yes
    fn[100:200] = 10.0
    state, *_ = fused_contact_state(fn, gap, HysteresisConfig(), weighted, weight_n=70.6)
    assert state[100:200].all() and not state[:100].any() and not state[200:].any()
    with pytest.raises(ContactError, match="weight"):
        fused_contact_state(fn, gap, HysteresisConfig(), weighted)
    with pytest.raises(ContactError, match="force_weight_fraction"):
        GapFusion(gap_mid_m=0.01, gap_scale_m=0.008, force_weight_fraction=1.5)
    with pytest.raises(ContactError, match="gap_clip_on"):
        GapFusion(gap_mid_m=0.01, gap_scale_m=0.008, gap_clip_on=4.0)
    from dataclasses import replace

    deep = replace(weighted, depth_fraction=0.8).at_depth(0.05)  # a trial's depth keeps the force term
    assert deep.gap_mid_m == pytest.approx(0.04) and deep.force_weight_fraction == 0.05 and deep.gap_clip_on == 0.5
