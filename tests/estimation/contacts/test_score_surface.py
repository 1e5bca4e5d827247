"""The cross-validated sand mid-point study: fusions in units of a per-trial length, the
families' grids, and candidate rows routed to the fit each candidate decides from."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts import score_study as ss
from cobra_twin.estimation.contacts import score_surface as su
from cobra_twin.estimation.contacts.detect import ForceFit
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.score_folds import KindChoice, stability


@dataclass(frozen=True)
class _Forces:
    gap_m: np.ndarray
    fn_n: np.ndarray


def test_a_unit_fusion_decides_at_its_fraction_or_at_its_fallback() -> None:
    u = su.UnitFusion(gap_mid_m=0.03, gap_scale_m=0.018, switch_cost=5.0, force_weight_fraction=0.02,
                      gap_clip_on=1.0, unit="events", unit_fraction=2.5)
    plain = u.in_units()
    assert plain.gap_scale_m == pytest.approx(1.5)  # in the mid-point's ratio, 0.6
    assert plain == GapFusion(gap_mid_m=2.5, gap_scale_m=plain.gap_scale_m, switch_cost=5.0,
                              force_weight_fraction=0.02, gap_clip_on=1.0)
    assert u.fallback() == GapFusion(gap_mid_m=0.03, gap_scale_m=0.018, switch_cost=5.0, force_weight_fraction=0.02,
                                     gap_clip_on=1.0)
    assert type(u.in_units()) is GapFusion and u != u.fallback()  # a unit candidate is its own row
    for bad in ({"unit": "depth"}, {"unit_fraction": 0.0}, {"depth_fraction": 0.8}):
        with pytest.raises(ContactError):
            su.UnitFusion(gap_mid_m=0.03, gap_scale_m=0.018, **bad)


def _fit(gap: np.ndarray, depth: object = None) -> ForceFit:
    # a force fit of which only the gaps and normal forces are read
    return ForceFit(None, None, None, _Forces(gap, np.ones_like(gap)), depth)  # type: ignore[arg-type]


def test_gaps_in_units_of_a_length_per_sample_or_per_trial() -> None:
    gap = np.array([[0.01, 0.04], [0.02, 0.06], [0.0, 0.03]])
    fit = _fit(gap, "found")
    per_sample = su.in_units(fit, np.array([0.01, 0.02, 0.03]))
    np.testing.assert_allclose(per_sample.forces.gap_m, [[1, 4], [1, 3], [0, 1]])
    assert per_sample.depth is None and per_sample.forces.fn_n is fit.forces.fn_n
    np.testing.assert_allclose(su.in_units(fit, np.asarray(0.02)).forces.gap_m, gap / 0.02)
    np.testing.assert_allclose(fit.forces.gap_m, gap)  # the member's own fit is left as it was


def test_lengths_found_only_where_finite_and_positive() -> None:
    lens = su.MemberLengths(0.04, 400.0, np.array([0.03, 0.02, np.nan]), 0.017, 0.0)
    assert lens.unit_m("surface") is None  # one sample's level missing: the trial's level is not found
    assert float(lens.unit_m("events")) == 0.017  # type: ignore[arg-type]
    assert lens._replace(event_gap_m=float("nan")).unit_m("events") is None
    assert lens._replace(level_m=np.array([0.03, 0.02])).unit_m("surface") is not None
    assert lens.to_dict()["level_median_m"] == pytest.approx(0.025)


def test_each_family_offers_the_fixed_mid_points_then_its_own_lengths() -> None:
    n_unit = {u: len(su.unit_candidates(u, 0.03)) for u in su.UNITS}
    depth = sf.depth_candidates("deformable", 0.03)
    for family, labels in (("depth", {"depth"}), ("surface", {"surface"}), ("events", {"events"}),
                           ("all", {"depth", "surface", "events"})):
        grid = su.family_grid(family)
        assert list(grid.fixed) == sf.fixed_candidates() and grid.depth_kinds == sf.DEPTH_GROUNDS
        cands = grid.depth("deformable", 0.03)
        assert {su.label(f) for f in cands} == labels
        want = (len(depth) if "depth" in labels else 0) + sum(n_unit[u] for u in su.UNITS if u in labels)
        assert len(cands) == want and len(set(cands)) == want
        assert all(f.gap_mid_m == 0.03 for f in cands)  # the fallback: the best fixed mid-point
    assert list(su.family_grid("depth").depth("deformable", 0.03)) == depth  # the leave-out study's own
    assert {su.label(f) for f in sf.fixed_candidates()} == {"fixed"}
    with pytest.raises(ContactError):
        su.family_grid("oracle").depth("deformable", 0.03)


def test_rows_decide_each_candidate_from_its_own_fit(monkeypatch: pytest.MonkeyPatch) -> None:
    """A unit candidate decides from the fit in units of the member's length at its fraction,
    or, where the length is missing, at its fallback, sharing the fixed fusion's row."""
    gap = np.full((4, 2), 0.02)
    fits: list[str] = []

    def fake_fit(run: SimpleNamespace) -> ForceFit:
        fits.append(run.member.name)
        return _fit(gap)

    levels = {"a": np.full(4, 0.04), "b": np.full(4, np.nan)}
    monkeypatch.setattr(sf, "force_fit", fake_fit)
    monkeypatch.setattr(su, "member_lengths", lambda run, fit: su.MemberLengths(
        0.05, 1.0, levels[run.member.name], 0.01, 0.0))
    decided: list[tuple[str, float, float]] = []

    def fake_detect(run: SimpleNamespace, method: str, fusion: GapFusion, play: float | None,
                    fit: ForceFit, blend: float | None = None) -> tuple[SimpleNamespace, float]:
        decided.append((run.member.name, fusion.gap_mid_m, float(fit.forces.gap_m[0, 0])))
        return SimpleNamespace(t_s=np.zeros(3), mid=fusion.gap_mid_m), 0.0

    monkeypatch.setattr(ss, "detect", fake_detect)
    monkeypatch.setattr(ss, "true_stance", lambda *a: None)
    monkeypatch.setattr(ss, "objective_figures", lambda run, est, true, hold: {
        "state_f1_2pct": est.mid, "onset_f1_5pct_2pct": 0.0, "liftoff_f1_5pct_2pct": 0.0, "duty_error_2pct": 0.0})
    runs = [SimpleNamespace(member=SimpleNamespace(name=n), truth=None, mass_kg=1.0) for n in ("a", "b")]
    rows = su.FamilyRows(runs)  # type: ignore[arg-type]
    fixed = GapFusion(gap_mid_m=0.03, gap_scale_m=0.018)
    unit = su.UnitFusion(gap_mid_m=0.03, gap_scale_m=0.018, unit="surface", unit_fraction=0.8)
    got = {(n, f): rows(n, f, None) for n in ("a", "b") for f in (fixed, unit)}
    assert fits == ["a", "b"]  # one force fit per member, shared by the plain and the unit rows
    # a: the fixed fusion on the plain gaps, the unit one at 0.8 of its level on gaps in units of it;
    # b (no level): the unit candidate at its fallback, the fixed fusion's row
    assert decided == [("a", 0.03, 0.02), ("a", 0.8, 0.5), ("b", 0.03, 0.02)]
    assert got[("a", unit)] == 0.8 and got[("b", unit)] == got[("b", fixed)] == 0.03 and rows.rows == 3


def test_stability_counts_a_unit_constant_on_every_fold() -> None:
    plain = GapFusion(gap_mid_m=0.03, gap_scale_m=0.018)
    unit = su.UnitFusion(gap_mid_m=0.03, gap_scale_m=0.018, unit="events", unit_fraction=2.0)
    st = stability([("deformable", KindChoice(("a",), f, 1.0, {})) for f in (unit, plain, plain)])["deformable"]
    assert st["distinct"] == 2 and st["same_as_most_common"] == 2
    assert st["per_constant"]["unit"] == {"events": 1, "None": 2}
    assert st["per_constant"]["gap_mid_m"] == {"0.03": 3}


def test_a_family_ceiling_is_its_best_candidate_on_the_member_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    """The ceiling reads only the member's own rows, and may pick a length the folds did not."""
    # every fixed fusion ties, so the lengths' fallback is the first fixed mid-point
    best = su.unit_candidates("events", sf.fixed_candidates()[0].gap_mid_m)[5]
    asked: set[str] = set()

    def rows(name: str, fusion: GapFusion, play: float | None) -> float:
        asked.add(name)
        return (1.0 if fusion == best else 0.0) + (0.0 if play is None else -abs(play - 1.5))

    monkeypatch.setattr(su, "score_choice", lambda r, run, c: {"objective": rows(run.member.name, c.fusion, None),
                                                               "play": c.play_fraction})
    run = SimpleNamespace(member=SimpleNamespace(name="a"), params={"ground": "deformable"})
    got = su.family_ceiling("all", run, rows)  # type: ignore[arg-type]
    assert asked == {"a"} and got["objective"] == 1.0 and got["play"] == 1.5
    assert got["chosen"]["mid_point"] == "events" and got["chosen"]["unit_fraction"] == best.unit_fraction
    assert su.family_ceiling("depth", run, rows)["objective"] == 0.0  # type: ignore[arg-type]
