"""The twin's speed set-ups (issue 13, "Must show" 4): the fast profile keeps the gait's figures,
and the sand drag's per-link totals, computed once per drag update, are the forces' sums."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.errors import ConfigError
from cobra_twin.sim.ground import LinkForces
from cobra_twin.sim.sand import hold_link_forces
from cobra_twin.sim.twin import SPEED_PROFILES, SimConfig


def test_profiles_and_overrides() -> None:
    fast = SimConfig.profile("fast", seed=3)
    assert fast.dt_s == SPEED_PROFILES["fast"]["dt_s"] and fast.seed == 3
    assert SimConfig.profile("paper") == SimConfig()
    with pytest.raises(ConfigError):
        SimConfig.profile("turbo")


def test_held_forces_sum_per_link_at_weighted_points() -> None:
    rng = np.random.default_rng(4)
    links = np.array([0, 3, 3, 5, 0, 3])
    force = rng.normal(size=(6, 3))
    point = rng.normal(size=(6, 3))
    held = hold_link_forces(LinkForces(links, point, force))
    assert [h[0] for h in held] == [-1, 2, 4]  # link 0 (head) is PyBullet's base, -1
    for pb_link, f, pt in held:
        sel = links == pb_link + 1
        mag = np.linalg.norm(force[sel], axis=1) + 1e-12
        np.testing.assert_allclose(f, force[sel].sum(axis=0), atol=1e-12)
        np.testing.assert_allclose(pt, (point[sel] * mag[:, None]).sum(axis=0) / mag.sum(), atol=1e-12)
    assert hold_link_forces(LinkForces(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)))) == []


def test_fast_profile_keeps_sidewinding_speed_and_power() -> None:
    from cobra_twin.sim.gaits import make_gait
    from cobra_twin.sim.metrics import summarize
    from cobra_twin.sim.twin import Twin

    gait = make_gait("sidewinding")
    base = summarize(Twin(config=SimConfig()).run(gait, 8.0))
    fast = summarize(Twin(config=SimConfig.profile("fast")).run(gait, 8.0))
    # the paper table's targets are +-35 % on speed and x2 on power: the fast step must stay well inside
    assert fast.speed_mps == pytest.approx(base.speed_mps, rel=0.08)
    assert fast.mean_mech_power_w == pytest.approx(base.mean_mech_power_w, rel=0.08)
