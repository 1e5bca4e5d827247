"""The leave-out study's candidate rows: computed once per member and candidate, shared by the
folds, a fusion's objective equal to the objective of every figure."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts import score_study as ss
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import shipped_junction, shipped_play_fit
from cobra_twin.estimation.contacts.events import GapFusion


def _grid_rows(monkeypatch: pytest.MonkeyPatch, fake_fit: Callable[..., SimpleNamespace],
               fake_detect: Callable[..., tuple[SimpleNamespace, float]]) -> tuple[ss.GridRows, list[SimpleNamespace]]:
    """The study's grid rows over members ``a`` and ``b`` (and those members' runs) with the fit
    and the decision faked and every row's objective its fusion's gap mid-point."""
    monkeypatch.setattr(ss, "force_fit", fake_fit)
    monkeypatch.setattr(ss, "detect", fake_detect)
    monkeypatch.setattr(ss, "true_stance", lambda *a: None)
    monkeypatch.setattr(ss, "objective_figures", lambda run, est, true, hold: {
        "state_f1_2pct": est.mid, "onset_f1_5pct_2pct": 0.0, "liftoff_f1_5pct_2pct": 0.0, "duty_error_2pct": 0.0,
        "first_liftoff_error_s": 0.0})
    runs = [SimpleNamespace(member=SimpleNamespace(name=n), truth=None, mass_kg=1.0) for n in ("a", "b")]
    return ss.GridRows(runs), runs  # type: ignore[arg-type]


def test_grid_rows_fit_each_member_once_and_decide_each_candidate_once(monkeypatch: pytest.MonkeyPatch) -> None:
    fits: list[str] = []
    decided: list[tuple[str, float, float | None]] = []
    depth = {"a": SimpleNamespace(depth_m=0.05), "b": None}  # a's stance depth is found, b's is not

    def fake_fit(run: SimpleNamespace, play: float | None, blend: float | None, sigma: bool) -> SimpleNamespace:
        assert not sigma  # the gaps' play uncertainty is computed only where the grid offers it
        fits.append(run.member.name)
        return SimpleNamespace(name=run.member.name, depth=depth[run.member.name])

    def fake_detect(run: SimpleNamespace, method: str, fusion: GapFusion, play: float | None,
                    fit: SimpleNamespace, blend: float | None) -> tuple[SimpleNamespace, float]:
        assert method == sf.MAIN and fit.name == run.member.name  # decided from the member's own fit
        decided.append((run.member.name, fusion.gap_mid_m, play))
        return SimpleNamespace(t_s=np.zeros(3), mid=fusion.gap_mid_m), 0.0

    def fake_figures(est: SimpleNamespace) -> dict[str, float]:
        return {"state_f1_2pct": est.mid, "onset_f1_5pct_2pct": 0.5, "liftoff_f1_5pct_2pct": 0.25,
                "duty_error_2pct": 0.1, "first_liftoff_error_s": float("nan")}

    monkeypatch.setattr(ss, "force_fit", fake_fit)
    monkeypatch.setattr(ss, "detect", fake_detect)
    monkeypatch.setattr(ss, "true_stance", lambda *a: "true stance")
    monkeypatch.setattr(ss, "objective_figures", lambda run, est, true, hold: fake_figures(est))
    runs = [SimpleNamespace(member=SimpleNamespace(name=n), truth=None, mass_kg=1.0) for n in ("a", "b")]
    rows = ss.GridRows(runs)  # type: ignore[arg-type]
    f1, f2 = GapFusion(gap_mid_m=0.01, gap_scale_m=0.006), GapFusion(gap_mid_m=0.02, gap_scale_m=0.012)
    d1, d2 = (GapFusion(gap_mid_m=m, gap_scale_m=0.6 * m, depth_fraction=0.8) for m in (0.01, 0.02))
    asked = [("a", f1, None), ("b", f1, None), ("a", f2, None), ("a", f1, None), ("a", f1, 1.0), ("b", f1, None),
             ("a", d1, None), ("a", d2, None), ("b", d1, None), ("b", d2, None)]
    got = [rows(name, fusion, play) for name, fusion, play in asked]
    assert fits == ["a", "b"] and rows.counts == {"fits": 2, "rows": 7}
    # a's two depth fusions decide alike at its depth (one row); b's fall back to their own mid-points
    assert decided == [("a", 0.01, None), ("b", 0.01, None), ("a", 0.02, None), ("a", 0.01, 1.0),
                       ("a", 0.01, None), ("b", 0.01, None), ("b", 0.02, None)]
    # objective: 0.01 + 0.5 + 0.25 - 2 * 0.1; the hold's: a missed lift-off costs 1 s
    assert got[0] == pytest.approx(0.56) and got[4] == pytest.approx(-0.44) and got[7] == got[6]


def test_grid_rows_fit_once_per_member_hold_and_hand_over(monkeypatch: pytest.MonkeyPatch) -> None:
    """The play operator's hand-over changes the force fit, and with the operator so does the
    hold (it runs until the hold ends): a fit per (member, hold, hand-over), shared by every
    fusion; without the operator (None) one fit per member for every hold."""
    fits: list[tuple[str, float | None, float | None]] = []
    decided: list[tuple[str, float | None, float | None, tuple[str, float | None, float | None]]] = []

    def fake_fit(run: SimpleNamespace, play: float | None, blend: float | None, sigma: bool) -> SimpleNamespace:
        assert not sigma
        fits.append((run.member.name, play, blend))
        return SimpleNamespace(key=fits[-1], depth=None)

    def fake_detect(run: SimpleNamespace, method: str, fusion: GapFusion, play: float | None,
                    fit: SimpleNamespace, blend: float | None) -> tuple[SimpleNamespace, float]:
        decided.append((run.member.name, play, blend, fit.key))
        return SimpleNamespace(t_s=np.zeros(3), mid=fusion.gap_mid_m), 0.0

    rows, runs = _grid_rows(monkeypatch, fake_fit, fake_detect)
    f1, f2 = GapFusion(gap_mid_m=0.01, gap_scale_m=0.006), GapFusion(gap_mid_m=0.02, gap_scale_m=0.012)
    for name, fusion, play, blend in [("a", f1, None, None), ("a", f2, None, None), ("a", f1, 0.0, None),
                                      ("a", f1, 1.0, 0.5), ("a", f2, 1.0, 0.5), ("a", f1, 0.0, 0.5),
                                      ("a", f1, 1.0, 0.25), ("b", f1, None, 0.5), ("a", f1, 1.0, 0.5)]:
        rows(name, fusion, play, blend)
    # None: one fit for every hold; 0.5: one per hold (the default hold None is 1.0); 0.25 its own
    assert fits == [("a", None, None), ("a", 1.0, 0.5), ("a", 0.0, 0.5), ("a", 1.0, 0.25), ("b", 1.0, 0.5)]
    assert rows.counts == {"fits": 5, "rows": 8}
    assert [d[3] for d in decided] == [fits[0], fits[0], fits[0], fits[1], fits[1], fits[2], fits[3], fits[4]]
    # another study's own fit serves the detector's default hand-over only
    own = ss.GridRows(runs, fit_of=lambda run: SimpleNamespace(key=("own",), depth=None))  # type: ignore[arg-type]
    own("a", f1, 0.0)
    with pytest.raises(ContactError, match="hand-over"):
        own("a", f1, 1.0, 0.5)


def test_a_row_is_the_objective_of_every_figure(rigid_trial: Path) -> None:
    member = sf.FamilyLog("fixture", "rigid", 0.4, 1.0, True, rigid_trial, {})
    run = sf.read_member(member)
    fit = sf.force_fit(run)
    rows = ss.GridRows([run])
    sample = sf.fixed_candidates()[::40]
    for fusion in sample:
        est, _ = sf.detect(run, sf.MAIN, fusion, None, fit)
        assert rows("fixture", fusion, None) == sf.objective(sf.scores(run, est, 1.0))
    for play in (0.0, 1.5):  # with the play operator (the default hand-over) a hold has its own fit
        est, _ = sf.detect(run, sf.MAIN, fusion, play, sf.force_fit(run, play))
        assert rows("fixture", fusion, play) == sf.hold_objective(sf.scores(run, est, 1.0))
    assert rows.counts == {"fits": 3, "rows": len(sample) + 2}  # each fusion once, the last's two holds


def test_the_shipped_row_is_the_detector_analyze_runs(rigid_trial: Path) -> None:
    """The study's options (here its rigid calibration) stay out of the shipped constants' row:
    it is the built-in detector's, as a plain read of the member runs it."""
    member = sf.FamilyLog("fixture", "rigid", 0.4, 1.0, True, rigid_trial, {})
    plain, calibrated = sf.read_member(member), sf.read_member(member, rigid_calibration=True)
    assert calibrated.params["rigid_calibration"] is True and "rigid_calibration" not in plain.params
    shipped = ss.score_shipped([calibrated], {})
    # analyze's detector: the plain read's parameters with the play fit and the junction model as
    # shipped (ContactConfig())
    shipped_params = {**plain.params, **shipped_play_fit(), **shipped_junction(plain.params.get("ground"))}
    est, _ = sf.detect(replace(plain, params=shipped_params), sf.MAIN)
    want = sf.scores(plain, est, 1.0)
    got = shipped["per_member"]["fixture"]
    assert {k: got[k] for k in ss.SHIPPED_FIGURES if k != "rtf_cpu"} == \
        {k: want[k] for k in ss.SHIPPED_FIGURES if k != "rtf_cpu"}
    assert set(got["checks"]) >= {"state_f1_2pct", "duty_error", "beats_baseline"}
    assert shipped["constants"]["rigid"]["gap_mid_m"] == sf.GAP_FUSION["rigid"].gap_mid_m


def test_a_guarded_play_fits_row_decides_from_the_fit_or_its_first_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    """With a guard, a member's fit is its play fit where the still start's misfit is within the
    guard, else the fit without the play fit (its first pass): no fit of its own, and the guard
    passed to the decision."""
    misfit = {"a": 0.004, "b": 0.02}  # a on one plane, b off it (m)
    fits: list[tuple[str, float | None]] = []
    decided: list[tuple[str, str, float | None]] = []

    def fake_fit(run: SimpleNamespace, play: float | None, blend: float | None, sigma: bool,
                 play_fit: float | None = None, first: SimpleNamespace | None = None) -> SimpleNamespace:
        fits.append((run.member.name, play_fit))
        kind = "first" if play_fit is None else "fitted"
        return SimpleNamespace(kind=kind, depth=None, play_misfit=None if play_fit is None else misfit[run.member.name])

    def fake_detect(run: SimpleNamespace, method: str, fusion: GapFusion, play: float | None,
                    fit: SimpleNamespace, blend: float | None, **more: float) -> tuple[SimpleNamespace, float]:
        decided.append((run.member.name, fit.kind, more.get("play_fit_guard")))
        return SimpleNamespace(t_s=np.zeros(3), mid=fusion.gap_mid_m), 0.0

    rows, runs = _grid_rows(monkeypatch, fake_fit, fake_detect)
    f1 = GapFusion(gap_mid_m=0.01, gap_scale_m=0.006)
    for name in ("a", "b"):
        rows(name, f1, None, 0.5, 0.005, 0.012)
        rows(name, f1, None, 0.5, 0.005)
    assert fits == [("a", None), ("a", 0.005), ("b", None), ("b", 0.005)]  # the guard fits nothing of its own
    assert decided == [("a", "fitted", 0.012), ("a", "fitted", None), ("b", "first", 0.012), ("b", "fitted", None)]
