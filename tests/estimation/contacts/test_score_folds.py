"""The leave-out study's folds and the choice made in each, from fake candidate rows."""

from __future__ import annotations

from collections.abc import Mapping

import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS
from cobra_twin.estimation.contacts.score_folds import (
    Fold,
    Grid,
    KindChoice,
    all_members_fold,
    choose_fold,
    choose_kind,
    folds_for,
    leave_one_out_folds,
    single_train_fold,
    stability,
)

F1, F2, F3 = (GapFusion(gap_mid_m=m, gap_scale_m=0.6 * m) for m in (0.01, 0.02, 0.03))
MEMBERS = [("a", "rigid"), ("b", "rigid"), ("c", "rigid"), ("d", "sand"), ("e", "sand")]


def _depth(kind: str, mid: float) -> list[GapFusion]:
    return [GapFusion(gap_mid_m=mid, gap_scale_m=0.6 * mid, depth_fraction=0.8)]


GRID = Grid([F1, F2, F3], _depth, ("sand",), (0.0, 1.0, 1.5), 1.0)


class FakeRows:
    """Objectives per (member, fusion) and hold objectives per (member, play fraction);
    records which members were read."""

    def __init__(self, obj: Mapping[tuple[str, GapFusion], float], hold: Mapping[tuple[str, float], float]) -> None:
        self.obj, self.hold = obj, hold
        self.read: set[str] = set()

    def __call__(self, name: str, fusion: GapFusion, play: float | None) -> float:
        self.read.add(name)
        return self.obj.get((name, fusion), 0.0) if play is None else self.hold.get((name, play), 0.0)


def test_leave_one_out_holds_each_member_out_once_and_trains_on_the_rest_of_its_kind() -> None:
    folds = leave_one_out_folds(MEMBERS)
    assert [f.held_out for f in folds] == [("a",), ("b",), ("c",), ("d",), ("e",)]
    assert folds[1].train == {"rigid": ("a", "c")}  # the others of its kind, in the family's order
    assert folds[3].train == {"sand": ("e",)}
    for fold in folds:
        assert not set(fold.held_out) & {n for names in fold.train.values() for n in names}


def test_a_member_alone_of_its_kind_is_scored_on_no_choice_and_names_must_differ() -> None:
    assert leave_one_out_folds([("a", "rigid"), ("z", "slope")])[1] == Fold(("z",), {})
    with pytest.raises(ContactError, match="repeat"):
        leave_one_out_folds([("a", "rigid"), ("a", "sand")])


def test_single_train_fold_and_protocol_names() -> None:
    marked = [(n, k, n in ("a", "d")) for n, k in MEMBERS]
    assert single_train_fold(marked) == [Fold(("b", "c", "e"), {"rigid": ("a",), "sand": ("d",)})]
    assert folds_for("single-train", marked) == single_train_fold(marked)
    assert len(folds_for("leave-one-out", marked)) == 5
    assert all_members_fold(MEMBERS) == Fold((), {"rigid": ("a", "b", "c"), "sand": ("d", "e")})
    with pytest.raises(ContactError, match="protocol"):
        folds_for("k-fold", marked)


def test_each_fold_chooses_the_best_mean_and_never_reads_its_held_out_member() -> None:
    # a alone would pick F1; b and c favour F2 a little; so a's fold (b, c) picks F2, and
    # b's fold (a, c) picks F1 (mean 0.55 against 0.5)
    obj = {("a", F1): 1.0, ("a", F2): 0.3, ("b", F2): 0.6, ("b", F1): 0.2, ("c", F2): 0.7, ("c", F1): 0.1}
    picks = {}
    for fold in leave_one_out_folds(MEMBERS[:3]):
        rows = FakeRows(obj, {})
        (kind, choice), = choose_fold(fold, GRID, rows).items()
        assert kind == "rigid" and rows.read == set(fold.train["rigid"])
        picks[fold.held_out[0]] = choice.fusion
        assert choice.chosen["objective"] == pytest.approx(
            sum(obj.get((n, choice.fusion), 0.0) for n in choice.members) / 2)
    assert picks == {"a": F2, "b": F1, "c": F1}
    with pytest.raises(ContactError, match="held-out"):
        choose_fold(Fold(("a",), {"rigid": ("a", "b")}), GRID, FakeRows(obj, {}))


def test_ties_go_to_the_grid_order_and_the_hold_tie_to_the_default() -> None:
    tie = FakeRows({("a", F2): 0.5, ("a", F3): 0.5}, {("a", 0.0): 0.4, ("a", 1.0): 0.4})
    c = choose_kind("rigid", ["a"], GRID, tie)
    assert c.fusion == F2 and c.play_fraction == 1.0
    assert c.chosen["still_play_fraction"] == 1.0 and c.chosen["hold_objective"] == 0.4
    no_default = FakeRows({}, {("a", 0.0): 0.4, ("a", 1.5): 0.4})
    c = choose_kind("rigid", ["a"], GRID, no_default)
    assert c.fusion == F1 and c.play_fraction == 0.0  # all fusions tie: the first; holds: the first top


def test_depth_candidates_take_the_best_fixed_mid_point_on_their_kinds_only() -> None:
    deep = _depth("sand", 0.03)[0]
    rows = FakeRows({("d", F3): 0.5, ("d", deep): 0.9, ("a", deep): 0.9}, {})
    assert choose_kind("sand", ["d"], GRID, rows).fusion == deep
    assert choose_kind("rigid", ["a"], GRID, rows).fusion == F1  # no depth candidates on rigid ground
    with pytest.raises(ContactError, match="no member"):
        choose_kind("sand", [], GRID, rows)


def test_stability_counts_the_folds_that_agree() -> None:
    def pick(fusion: GapFusion, play: float) -> KindChoice:
        return choose_kind("rigid", ["a"], Grid([fusion], _depth, (), (play,), play), FakeRows({}, {}))

    choices = [("rigid", pick(F1, 1.0)), ("rigid", pick(F2, 1.0)), ("rigid", pick(F1, 1.0)),
               ("sand", pick(F3, 0.5))]
    st = stability(choices)
    assert st["rigid"]["folds"] == 3 and st["rigid"]["distinct"] == 2 and st["rigid"]["same_as_most_common"] == 2
    assert st["rigid"]["most_common"]["gap_mid_m"] == 0.01
    assert st["rigid"]["per_constant"]["gap_mid_m"] == {"0.01": 2, "0.02": 1}
    assert st["rigid"]["per_constant"]["still_play_fraction"] == {"1.0": 3}
    assert st["sand"] == {**st["sand"], "folds": 1, "distinct": 1, "same_as_most_common": 1}


class BlendRows:
    """Fake rows with the play operator's hand-over: the fusion's objective per (member,
    fusion) where the hold is None, and per (member, hold, hand-over) the hold objective;
    records every (member, hand-over) read."""

    def __init__(self, obj: Mapping[tuple[str, GapFusion], float],
                 hold: Mapping[tuple[str, float, float | None], float]) -> None:
        self.obj, self.hold = obj, hold
        self.read: set[tuple[str, float | None]] = set()

    def __call__(self, name: str, fusion: GapFusion, play: float | None, blend: float | None) -> float:
        self.read.add((name, blend))
        return self.obj.get((name, fusion), 0.0) if play is None else self.hold.get((name, play, blend), 0.0)


BLENDS = GRID._replace(blends=(None, 0.25, 1.0 / 3.0, 1.0), default_blend=1.0 / 3.0)


def test_each_fold_chooses_the_hand_over_on_its_training_members_only() -> None:
    # a alone favours a whole period, b and c no operator; so a's fold (b, c) chooses None,
    # the folds holding out b or c a whole period (a's 0.9 against the other's 0.3 at None)
    hold = {("a", 1.0, 1.0): 0.9, ("a", 1.0, None): 0.1, ("b", 1.0, None): 0.5, ("b", 1.0, 1.0): 0.4,
            ("c", 1.0, None): 0.5, ("c", 1.0, 1.0): 0.4}
    picks = {}
    for fold in leave_one_out_folds(MEMBERS[:3]):
        rows = BlendRows({}, hold)
        choice = choose_fold(fold, BLENDS, rows)["rigid"]
        assert {n for n, _ in rows.read} == set(fold.train["rigid"])  # the held-out member is never read
        picks[fold.held_out[0]] = choice.blend_periods
        assert choice.chosen["still_play_blend_periods"] == choice.blend_periods
        assert choice.chosen["hold_objective"] == pytest.approx(
            sum(hold.get((n, 1.0, choice.blend_periods), 0.0) for n in choice.members) / 2)
    assert picks == {"a": None, "b": 1.0, "c": 1.0}
    st = stability([("rigid", choose_fold(f, BLENDS, BlendRows({}, hold))["rigid"])
                    for f in leave_one_out_folds(MEMBERS[:3])])["rigid"]
    assert st["same_as_most_common"] == 2 and st["most_common"]["still_play_blend_periods"] == 1.0
    assert st["per_constant"]["still_play_blend_periods"] == {"None": 1, "1.0": 2}


def test_the_fusion_is_chosen_without_the_operator_and_the_hold_with_the_hand_over() -> None:
    # the fusions are compared on the torque-sign model's rows alone (hand-over None); the hold
    # and the hand-over together: 0.0 wins with 1/4 though 1.0 is best without the operator
    rows = BlendRows({("a", F2): 0.7}, {("a", 1.0, None): 0.6, ("a", 0.0, 0.25): 0.8, ("a", 0.0, None): 0.2})
    c = choose_kind("rigid", ["a"], BLENDS, rows)
    assert c.fusion == F2 and (c.play_fraction, c.blend_periods) == (0.0, 0.25)
    assert {b for n, b in rows.read} == set(BLENDS.blends)
    tie = choose_kind("rigid", ["a"], BLENDS, BlendRows({}, {}))  # every pair ties: the defaults' pair
    assert (tie.play_fraction, tie.blend_periods) == (1.0, 1.0 / 3.0)
    plain = choose_kind("rigid", ["a"], GRID, FakeRows({}, {}))  # no blends: no hand-over chosen
    assert "still_play_blend_periods" not in plain.chosen and plain.blend_periods == PLAY_BLEND_PERIODS


class FittedRows:
    """Objectives that depend on the contact constraint's gap scatter alone (the fifth
    argument, given only where a play fit is set); records the settings read."""

    def __init__(self, by_fit: Mapping[float | None, float]) -> None:
        self.by_fit = by_fit
        self.settings: set[tuple[float | None, ...]] = set()

    def __call__(self, name: str, fusion: GapFusion, play: float | None, blend: float | None = None,
                 *more: float | None) -> float:
        self.settings.add(more)
        return self.by_fit[more[0] if more else None]


def test_the_play_fits_compete_on_their_hold_objective_and_a_tie_keeps_them_off() -> None:
    grid = GRID._replace(blends=(None, PLAY_BLEND_PERIODS), play_fits=(None, 0.005, 0.01))
    rows = FittedRows({None: 0.5, 0.005: 0.7, 0.01: 0.6})
    c = choose_kind("rigid", ("a", "b"), grid, rows)
    assert (c.play_fit, c.chosen["play_fit_gap_m"]) == (0.005, 0.005)
    assert c.blend_periods == PLAY_BLEND_PERIODS  # with a play fit the hand-over is still chosen
    assert rows.settings == {(), (0.005,), (0.01,)}  # off: read without a scatter
    tie = choose_kind("rigid", ("a",), grid, FittedRows({None: 0.5, 0.005: 0.5, 0.01: 0.5}))
    assert tie.play_fit is None and tie.chosen["play_fit_gap_m"] is None
    st = stability([("rigid", c), ("rigid", tie)])["rigid"]
    assert st["per_constant"]["play_fit_gap_m"] == {"0.005": 1, "None": 1} and st["distinct"] == 2
    plain = choose_kind("rigid", ("a",), GRID, FakeRows({}, {}))
    assert plain.play_fit is None and "play_fit_gap_m" not in plain.chosen


class GuardedRows:
    """Objectives of (gap scatter, guard) settings (the fifth and sixth arguments, each given
    only where set); records the settings read."""

    def __init__(self, by_setting: Mapping[tuple[float | None, float | None], float]) -> None:
        self.by_setting = by_setting
        self.settings: set[tuple[float | None, ...]] = set()

    def __call__(self, name: str, fusion: GapFusion, play: float | None, blend: float | None = None,
                 *more: float | None) -> float:
        self.settings.add(more)
        fit, guard = (more[0] if more else None), (more[1] if len(more) > 1 else None)
        return self.by_setting[(fit, guard)]


def test_the_play_fits_guards_compete_a_tie_keeps_the_guard_and_none_wins_only_when_better() -> None:
    grid = GRID._replace(blends=(None, PLAY_BLEND_PERIODS), play_fits=(None, 0.005), fit_guards=(0.6, 1.0, None))
    tie = GuardedRows({(None, None): 0.5, (0.005, 0.6): 0.6, (0.005, 1.0): 0.7, (0.005, None): 0.7})
    c = choose_kind("rigid", ("a",), grid, tie)
    assert (c.play_fit, c.play_fit_guard, c.chosen["play_fit_guard"]) == (0.005, 1.0, 1.0)
    assert tie.settings == {(), (0.005, 0.6), (0.005, 1.0), (0.005,)}  # no guard without a fit
    better = choose_kind("rigid", ("a",), grid, GuardedRows({(None, None): 0.5, (0.005, 0.6): 0.6,
                                                             (0.005, 1.0): 0.7, (0.005, None): 0.71}))
    assert better.play_fit_guard is None and better.chosen["play_fit_guard"] is None
    st = stability([("rigid", c), ("rigid", better)])["rigid"]
    assert st["per_constant"]["play_fit_guard"] == {"1.0": 1, "None": 1} and st["distinct"] == 2
    plain = choose_kind("rigid", ("a",), GRID._replace(play_fits=(None, 0.005)), FittedRows({None: 0.5, 0.005: 0.7}))
    assert plain.play_fit_guard is None and "play_fit_guard" not in plain.chosen
