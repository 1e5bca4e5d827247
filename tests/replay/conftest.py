"""A trial the nominal robot generated, once per session for the replay tests (10 s, no images)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def nominal_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """gait1 at 0.4 Hz on rigid ground, 10 s, by ``HardwareConfig.nominal()`` (no play, lag or spread;
    per-trial ground friction spread off), with mocap; black frames (replay needs no images)."""
    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.datasets.hardware import HardwareConfig
    from cobra_twin.datasets.trial import TrialConfig, generate_trial

    cfg = TrialConfig(gait="gait1", terrain="rigid", freq_hz=0.4, duration_s=10.0, seed=11, images=False,
                      hardware=HardwareConfig.nominal(), ground_mu_trial_spread=0.0, trial_id="nominal_gait1_rigid")
    out = tmp_path_factory.mktemp("replay_trials")
    return Path(write_trial(generate_trial(cfg).recording, out / "nominal.mcap", "mcap"))
