"""The sand stance-depth criteria study: its grids, and each criterion's rows deciding at the
depth that criterion reads from one force fit per member."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts import score_depth as sd
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts import score_study as ss
from cobra_twin.estimation.contacts.depth import CRITERIA, FreeFit
from cobra_twin.estimation.contacts.detect import ForceFit
from cobra_twin.estimation.contacts.events import GapFusion


@dataclass(frozen=True)
class _Forces:
    gap_m: np.ndarray
    fn_n: np.ndarray


def test_the_wide_grid_offers_every_fraction_on_the_study_grids_constants() -> None:
    study, wide = sd.depth_grid("study"), sd.depth_grid("wide")
    assert list(study.depth("deformable", 0.03)) == sf.depth_candidates("deformable", 0.03)
    assert list(wide.fixed) == list(study.fixed) and wide.depth_kinds == study.depth_kinds
    cands = wide.depth("deformable", 0.03)
    per_fraction = len(sf.depth_candidates("deformable", 0.03)) // len(sf.grid_values("depth_fraction"))
    assert len(cands) == len(set(cands)) == per_fraction * len(sd.WIDE_FRACTIONS)
    fractions = {f.depth_fraction for f in cands}
    assert fractions == set(sd.WIDE_FRACTIONS) and fractions > set(sf.grid_values("depth_fraction"))  # it only adds
    with pytest.raises(ContactError, match="grid"):
        sd.depth_grid("oracle")


def test_each_criterion_decides_at_its_own_depth_from_one_fit_per_member(monkeypatch: pytest.MonkeyPatch) -> None:
    """Member a: 80 % of its link-samples loaded, 70 % of those under 3 cm and the rest anywhere
    (test_depth's soft-sand case): F1 finds no depth, so its depth fusion decides at the fixed
    fallback, while balanced accuracy finds 3 cm and decides at a fraction of it."""
    rng = np.random.default_rng(7)
    n = (4000, 12)
    loaded = rng.random(n) < 0.8
    low = rng.random(n) < 0.7
    gap = np.where(loaded & low, rng.uniform(0.0, 0.03, n), rng.uniform(0.03, 0.1, n))
    gap = np.where(loaded & ~low, rng.uniform(0.0, 0.1, n), gap)
    free = FreeFit(np.where(loaded, 10.0, 0.0), gap, np.ones(n[0], bool), 2.0, 0.1)
    fits: list[str] = []

    def fake_fit(run: SimpleNamespace) -> ForceFit:
        fits.append(run.member.name)
        return ForceFit(None, None, None, _Forces(gap, gap), None)  # type: ignore[arg-type]

    monkeypatch.setattr(sf, "force_fit", fake_fit)
    monkeypatch.setattr(sd, "member_free_fit", lambda run, fit: free)
    decided: list[tuple[str, float]] = []

    def fake_detect(run: SimpleNamespace, method: str, fusion: GapFusion, play: float | None,
                    fit: ForceFit, blend: float | None = None) -> tuple[SimpleNamespace, float]:
        mid = fusion.at_depth(fit.depth.depth_m).gap_mid_m if fit.depth is not None else fusion.gap_mid_m
        decided.append((run.member.name, mid))
        return SimpleNamespace(t_s=np.zeros(3), mid=mid), 0.0

    monkeypatch.setattr(ss, "detect", fake_detect)
    monkeypatch.setattr(ss, "true_stance", lambda *a: None)
    monkeypatch.setattr(ss, "objective_figures", lambda run, est, true, hold: {
        "state_f1_2pct": est.mid, "onset_f1_5pct_2pct": 0.0, "liftoff_f1_5pct_2pct": 0.0, "duty_error_2pct": 0.0})
    runs = [SimpleNamespace(member=SimpleNamespace(name="a"), truth=None, mass_kg=1.0)]
    rows = sd.DepthRows(runs)  # type: ignore[arg-type]
    fusion = GapFusion(gap_mid_m=0.04, gap_scale_m=0.012, depth_fraction=0.5)
    got = {c: rows.rows(c)("a", fusion, None) for c in ("f1", "balanced")}
    assert fits == ["a"]  # one force fit, shared by every criterion's rows
    assert np.isnan(rows.depth("f1", "a").depth_m) and got["f1"] == 0.04  # no depth: the fallback
    assert rows.depth("balanced", "a").depth_m == pytest.approx(0.03, rel=0.1)
    assert got["balanced"] == pytest.approx(0.5 * rows.depth("balanced", "a").depth_m)
    assert set(CRITERIA) >= set(got)
    with pytest.raises(ContactError, match="criterion"):
        rows.rows("knee")
