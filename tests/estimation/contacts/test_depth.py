"""Stance depth of a deformable ground from loaded links and their gaps."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.depth import agreement_depth
from cobra_twin.estimation.contacts.events import GapFusion


@pytest.mark.parametrize("depth_m", [0.008, 0.02, 0.05])
def test_the_depth_below_which_links_are_loaded_is_found(depth_m: float) -> None:
    """Links sunk less than ``depth_m`` above the deepest carry load (a few mislabelled
    samples aside); the gap threshold that agrees best with the loads is that depth."""
    rng = np.random.default_rng(4)
    gap = rng.uniform(0.0, 0.1, (2000, 12))
    fn = np.where(gap < depth_m, rng.uniform(3.0, 20.0, gap.shape), rng.uniform(0.0, 1.0, gap.shape))
    flip = rng.random(gap.shape) < 0.02
    fn[flip] = 10.0 - fn[flip]
    use = np.ones(2000, bool)
    d = agreement_depth(fn, gap, 2.0, 0.1, use)
    assert d.depth_m == pytest.approx(depth_m, rel=0.1)
    assert d.agreement_f1 > 0.8
    assert d.loaded_fraction == pytest.approx(depth_m / 0.1, abs=0.03)


def test_no_load_gives_no_depth_and_the_fusion_keeps_its_mid_point() -> None:
    gap = np.full((10, 3), 0.01)
    d = agreement_depth(np.zeros((10, 3)), gap, 2.0, 0.1, np.ones(10, bool))
    assert np.isnan(d.depth_m)
    fusion = GapFusion(gap_mid_m=1.0, gap_scale_m=0.5, depth_fraction=0.8)
    assert fusion.at_depth(d.depth_m) is fusion
    at = fusion.at_depth(0.05)
    assert (at.gap_mid_m, at.gap_scale_m, at.depth_fraction) == pytest.approx((0.04, 0.02, None))
    with pytest.raises(ContactError, match="depth search"):
        agreement_depth(np.zeros((10, 3)), gap, 2.0, 0.001, np.ones(10, bool))
    with pytest.raises(ContactError, match="depth_fraction"):
        GapFusion(gap_mid_m=1.0, gap_scale_m=0.5, depth_fraction=0.0)


def test_agreement_that_grows_to_the_top_of_the_search_is_no_depth() -> None:
    """Every link loaded wherever it is: "gap below d" agrees best with d above every gap or
    at the search's top, which says nothing about the sand; the depth is not found."""
    rng = np.random.default_rng(1)
    for top in (0.08, 0.15):  # all gaps under the search's top, and some above it
        gap = rng.uniform(0.0, top, (500, 12))
        d = agreement_depth(np.full(gap.shape, 10.0), gap, 2.0, 0.1, np.ones(500, bool))
        assert np.isnan(d.depth_m) and d.loaded_fraction == 1.0


def _mostly_loaded(rng: np.random.Generator, depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Soft sand's case, closed form: 80 % of the link-samples loaded, of which 70 % sit below
    ``depth_m`` and 30 % anywhere up to the search's top (load at gaps the gait gives links
    over the surface); the unloaded 20 % all above ``depth_m``. F1 of "gap below d" is then
    2 * 0.56 / (0.8 + 0.56) = 0.82 at ``depth_m`` against 2 * 0.8 / 1.8 = 0.89 with every link
    counted down; the unloaded class's F1 is 0 there and 0.62 at ``depth_m``."""
    n, top = (4000, 12), 0.1
    loaded = rng.random(n) < 0.8
    low = rng.random(n) < 0.7
    gap = np.where(loaded & low, rng.uniform(0.0, depth_m, n), rng.uniform(depth_m, top, n))
    gap = np.where(loaded & ~low, rng.uniform(0.0, top, n), gap)
    return np.where(loaded, 10.0, 0.0), gap


def test_mostly_loaded_links_defeat_f1_but_not_an_agreement_of_both_classes() -> None:
    rng = np.random.default_rng(7)
    fn, gap = _mostly_loaded(rng, 0.03)
    use = np.ones(len(gap), bool)
    assert np.isnan(agreement_depth(fn, gap, 2.0, 0.1, use).depth_m)  # the detector's F1: no depth
    for criterion in ("macro-f1", "balanced"):
        d = agreement_depth(fn, gap, 2.0, 0.1, use, criterion)
        assert d.depth_m == pytest.approx(0.03, rel=0.1), criterion
        assert d.loaded_fraction == pytest.approx(0.8, abs=0.01)
    # the loaded fraction's gap quantile: 80 % of the link-samples lie below it
    q = agreement_depth(fn, gap, 2.0, 0.1, use, "quantile")
    assert float(np.mean(gap < q.depth_m)) == pytest.approx(0.8, abs=0.005)
    with pytest.raises(ContactError, match="criterion"):
        agreement_depth(fn, gap, 2.0, 0.1, use, "accuracy")


def test_the_decisive_agreement_leaves_the_ambiguous_forces_out() -> None:
    """Light loads (between 1 % and 5 % of the weight at a 2 % threshold) on links far over
    the surface spoil F1 everywhere; left out, the depth under the firm loads is found."""
    rng = np.random.default_rng(5)
    gap = rng.uniform(0.0, 0.1, (3000, 12))
    fn = np.where(gap < 0.03, 10.0, 0.0)
    light = (gap >= 0.03) & (rng.random(gap.shape) < 0.6)
    fn[light] = 3.0  # above the 2 N threshold, under 2.5 x it
    use = np.ones(3000, bool)
    assert np.isnan(agreement_depth(fn, gap, 2.0, 0.1, use).depth_m)
    assert agreement_depth(fn, gap, 2.0, 0.1, use, "decisive").depth_m == pytest.approx(0.03, rel=0.06)


@pytest.mark.parametrize("criterion", ["f1", "macro-f1", "balanced", "decisive", "quantile"])
def test_every_criterion_finds_a_clean_depth_and_none_without_load(criterion: str) -> None:
    rng = np.random.default_rng(3)
    gap = rng.uniform(0.0, 0.1, (2000, 12))
    fn = np.where(gap < 0.04, 10.0, 0.0)
    use = np.ones(2000, bool)
    assert agreement_depth(fn, gap, 2.0, 0.1, use, criterion).depth_m == pytest.approx(0.04, rel=0.06)
    assert np.isnan(agreement_depth(np.zeros_like(gap), gap, 2.0, 0.1, use, criterion).depth_m)
    every = agreement_depth(np.full(gap.shape, 10.0), gap, 2.0, 0.1, use, criterion)
    assert np.isnan(every.depth_m) and every.loaded_fraction == 1.0
