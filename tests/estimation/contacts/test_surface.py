"""The sand surface level: water filling in closed form, the compliance fit on synthetic supports
whose stiffness is known, and the gap at the force's stance events."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.surface import (
    MIN_SINKAGE_M,
    N_STIFFNESSES,
    event_gap,
    fit_compliance,
    predicted_forces,
    water_level,
)

WEIGHT_N = 70.0


def test_water_level_closed_form() -> None:
    gaps = np.array([[0.0, 0.01, 0.02, 0.05],  # two links under: (0.03 + 0 + 0.01) / 2
                     [0.0, 0.01, 0.02, 0.05],  # a tiny volume: the lowest link alone, V above it
                     [0.0, 0.01, 0.02, 0.05]])  # a large volume: every link under, (V + sum g) / 4
    level = water_level(gaps, np.array([0.03, 0.001, 1.0]))
    np.testing.assert_allclose(level, [0.02, 0.001, (1.0 + 0.08) / 4])
    # the level carries the volume exactly
    np.testing.assert_allclose(np.maximum(level[:, None] - gaps, 0).sum(axis=1), [0.03, 0.001, 1.0])


def test_water_level_ignores_link_order_and_rejects_empty_volume() -> None:
    rng = np.random.default_rng(0)
    g = rng.uniform(0, 0.06, (50, 12))
    np.testing.assert_allclose(water_level(g, 0.05), water_level(g[:, ::-1], 0.05))
    with pytest.raises(ContactError, match="positive volume"):
        water_level(g, 0.0)


def _synthetic(k: float, n: int = 400, noise_n: float = 0.5, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Gaps of a body whose links rise and fall, and the forces of a linear support of stiffness k."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 10, n)[:, None]
    phase = np.linspace(0, 2 * np.pi, 12)[None, :]
    gaps = 0.03 * (1 + np.sin(2 * np.pi * 0.3 * t + phase)) + rng.uniform(0, 0.002, (n, 12))
    gaps -= gaps.min(axis=1, keepdims=True)  # heights above the deepest link, as the kinematic gap is
    fn, _ = predicted_forces(gaps, k, WEIGHT_N)
    return fn + rng.normal(0, noise_n, fn.shape).clip(min=-fn), gaps


@pytest.mark.parametrize("k", [300.0, 1500.0])
def test_fit_compliance_recovers_a_known_stiffness(k: float) -> None:
    fn, gaps = _synthetic(k)
    fit = fit_compliance(fn, gaps, WEIGHT_N, max_sinkage_m=1.2)
    step = (1.2 / MIN_SINKAGE_M) ** (1.0 / (N_STIFFNESSES - 1))  # ratio of neighbouring stiffnesses searched
    assert fit.identified
    assert 1.0 / step <= fit.stiffness_n_per_m / k <= step
    # the level it returns carries the weight at that stiffness
    carried = fit.stiffness_n_per_m * np.maximum(fit.level_m[:, None] - gaps, 0).sum(axis=1)
    np.testing.assert_allclose(carried, WEIGHT_N, rtol=1e-9)


def test_fit_compliance_softer_support_higher_surface() -> None:
    soft = fit_compliance(*_synthetic(300.0), WEIGHT_N, max_sinkage_m=1.2)
    firm = fit_compliance(*_synthetic(1500.0), WEIGHT_N, max_sinkage_m=1.2)
    assert np.median(soft.level_m) > np.median(firm.level_m)


def test_fit_compliance_without_load_is_not_identified() -> None:
    _, gaps = _synthetic(500.0)
    fit = fit_compliance(np.zeros_like(gaps), gaps, WEIGHT_N, max_sinkage_m=1.2)
    assert not fit.identified and np.isnan(fit.level_m).all()


def test_fit_compliance_uses_only_the_samples_given() -> None:
    fn, gaps = _synthetic(1500.0)
    use = np.zeros(len(gaps), bool)
    use[len(gaps) // 2:] = True
    fn_spoilt = fn.copy()
    fn_spoilt[~use] = 0.0  # samples outside ``use`` carry nothing the fit may read
    a = fit_compliance(fn, gaps, WEIGHT_N, 1.2, use)
    b = fit_compliance(fn_spoilt, gaps, WEIGHT_N, 1.2, use)
    assert a.stiffness_n_per_m == b.stiffness_n_per_m
    with pytest.raises(ContactError, match="largest sinkage"):
        fit_compliance(fn, gaps, WEIGHT_N, MIN_SINKAGE_M)


def test_event_gap_median_at_onsets_and_liftoffs() -> None:
    t = np.arange(100, dtype=np.float64) * 0.01
    fn = np.zeros((100, 2))
    gaps = np.tile(np.linspace(0.05, 0.0, 100)[:, None], (1, 2))
    fn[20:60, 0] = 10.0  # an episode of 0.4 s: onset at sample 20, lift-off at sample 60
    fn[70:72, 1] = 10.0  # a 20 ms blip: shorter than the dwell, not an event
    expected = np.median([gaps[20, 0], gaps[60, 0]])
    assert event_gap(fn, gaps, t, 1.0, 0.2) == pytest.approx(expected)
    only_late = t >= 0.5  # the onset before the samples used is left out
    assert event_gap(fn, gaps, t, 1.0, 0.2, only_late) == pytest.approx(gaps[60, 0])
    assert np.isnan(event_gap(np.zeros_like(fn), gaps, t, 1.0, 0.2))
