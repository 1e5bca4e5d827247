"""Calibration: parameter coordinates, the residuals a replay gives, and (slow) a small fit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cobra_twin.replay.calibrate import FITTED, PROBED, CalibrationConfig, ParamSpec, default_specs, residuals
from cobra_twin.replay.profile import NOMINAL


def test_param_coordinates_invert() -> None:
    for spec in FITTED + PROBED:
        for u in (0.0, 0.3, 1.0):
            assert spec.coord(spec.value(u)) == pytest.approx(u, abs=1e-12)
    log = ParamSpec("coulomb_nm", 0.01, 1.0, log=True)
    assert log.value(0.5) == pytest.approx(0.1)
    assert log.dvalue_du(0.5) == pytest.approx(0.1 * math.log(100.0))


def test_terrain_specific_parameters_only_for_their_trials() -> None:
    rigid = {s.name for s in default_specs({"rigid"}, FITTED)}
    assert "rigid_mu" in rigid and "sand_zeta" not in rigid and "backlash_deg" in rigid
    both = {s.name for s in default_specs({"rigid", "sand"}, FITTED)}
    assert {"rigid_mu", "sand_zeta", "sand_mu"} <= both


def test_residuals_of_the_nominal_trial_are_small(nominal_trial: Path) -> None:
    from cobra_twin.pipeline.replay_stage import open_case

    case, _, _ = open_case(nominal_trial, contacts=False)
    r = residuals(case, NOMINAL)
    n = case.segmentation.n_cycles
    assert r.shape == (2 * n + 3,)
    assert np.all(np.abs(r[:n]) < 1.0)  # per-cycle advance gap under its 2 % tolerance
    assert np.all(np.isfinite(r))


def test_config_refuses_bad_budgets() -> None:
    from cobra_twin.errors import ConfigError

    with pytest.raises(ConfigError):
        CalibrationConfig(max_evals=0)


@pytest.mark.slow
def test_cli_calibrate_writes_a_profile_replay_accepts(nominal_trial: Path, rigid_trial: Path, tmp_path: Path) -> None:
    from cobra_twin.cli import main
    from cobra_twin.replay.profile import load_profile

    out = tmp_path / "lab.yaml"
    assert main(["calibrate", str(rigid_trial), str(nominal_trial), "--out", str(out), "--holdout-every", "2",
                 "--max-evals", "6", "--workers", "2"]) == 0
    prof = load_profile(out)
    assert prof.name == "lab" and prof.servo == "geared"
    assert prof.fit["holdout"] and prof.fit["trials"]
    assert {p["name"] for p in prof.fit["params"]} >= {"backlash_deg", "rigid_mu", "kp"}
    assert main(["replay", str(nominal_trial), "--out", str(tmp_path / "r"), "--terrain-profile", str(out)]) == 0
