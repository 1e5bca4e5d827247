"""Sand against rigid: the loss and its bootstrap interval."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.locomotion import TrialCycles, compare_terrains


def _trial(terrain: str, adv: list[float], gait: str = "gait1", freq: float = 0.3,
           e_elec: float = 10.0) -> TrialCycles:
    a = np.asarray(adv)
    return TrialCycles(f"{gait}_{terrain}", gait, terrain, freq, a, np.full(a.size, e_elec),
                       np.full(a.size, e_elec / 4), 7.2)


def test_loss_is_one_minus_sand_over_rigid_of_trial_means() -> None:
    trials = [_trial("rigid", [0.30, 0.30]), _trial("rigid", [0.26, 0.26, 0.26, 0.26]),
              _trial("sand", [0.21, 0.21]), _trial("sand", [0.23])]
    (c,) = compare_terrains(trials, n_boot=500)
    assert c.rigid_advance_m == pytest.approx(0.28)  # every trial weighs the same
    assert c.sand_advance_m == pytest.approx(0.22)
    assert c.loss_fraction == pytest.approx(1 - 0.22 / 0.28)
    lo, hi = c.loss_ci
    assert lo <= c.loss_fraction <= hi
    assert (c.n_trials, c.n_cycles) == ({"rigid": 2, "sand": 2}, {"rigid": 6, "sand": 3})


def test_cot_ratio_uses_energy_over_distance() -> None:
    trials = [_trial("rigid", [0.3] * 3, e_elec=10.0), _trial("sand", [0.2] * 3, e_elec=12.0)]
    (c,) = compare_terrains(trials, n_boot=100)
    assert c.cot_ratio_elec == pytest.approx((12.0 / 0.2) / (10.0 / 0.3))
    assert c.cot_ratio_elec_ci == pytest.approx((c.cot_ratio_elec, c.cot_ratio_elec))  # no spread at all


def test_interval_widens_with_the_spread_between_trials() -> None:
    rng = np.random.default_rng(1)
    tight = [_trial("rigid", list(0.3 + 0.001 * rng.standard_normal(4))) for _ in range(3)]
    tight += [_trial("sand", list(0.2 + 0.001 * rng.standard_normal(4))) for _ in range(3)]
    loose = [_trial("rigid", [x] * 4) for x in (0.25, 0.30, 0.35)] + [_trial("sand", [x] * 4) for x in (0.15, 0.2, 0.25)]
    (a,), (b,) = compare_terrains(tight, n_boot=400), compare_terrains(loose, n_boot=400)
    assert (b.loss_ci[1] - b.loss_ci[0]) > 5 * (a.loss_ci[1] - a.loss_ci[0])


def test_groups_need_both_terrains_and_are_seeded() -> None:
    trials = [_trial("rigid", [0.3, 0.31]), _trial("sand", [0.2, 0.22]), _trial("rigid", [0.3], gait="gait2")]
    first, second = compare_terrains(trials, seed=4), compare_terrains(trials, seed=4)
    assert [c.gait for c in first] == ["gait1"]
    assert first[0].loss_ci == second[0].loss_ci


def test_a_comparison_names_the_degraded_trials_it_rests_on() -> None:
    ok, bad = _trial("rigid", [0.3, 0.3]), _trial("sand", [0.2, 0.2])
    bad = TrialCycles(bad.trial_id, bad.gait, bad.terrain, bad.freq_hz, bad.advance_m, bad.elec_energy_j,
                      bad.mech_energy_j, bad.mass_kg, degraded=True)
    (c,) = compare_terrains([ok, bad], n_boot=50)
    assert c.degraded_trials == ("gait1_sand",)
    (clean,) = compare_terrains([ok, _trial("sand", [0.2, 0.2])], n_boot=50)
    assert clean.degraded_trials == ()
