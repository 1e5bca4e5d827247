"""A re-analysis with a cache folder reads the trial's VO back instead of running it again, and
the estimate built on it is the one computed; the analysis hands its cache folder down."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobra_twin.estimation import from_log
from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial
from cobra_twin.ingest import open_trial
from cobra_twin.pipeline import analysis


def test_a_second_estimate_with_the_cache_runs_no_vo_and_gives_the_same_head(
        rigid_trial: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    trial = open_trial(rigid_trial)
    cfg = EstimateConfig(sensors=("imu", "vo"))
    first = estimate_trial(trial, cfg, cache_dir=tmp_path)
    assert list((tmp_path / "vo").glob("*.npz")), "the first estimate stored no VO result"

    def no_vo(*_: Any, **__: Any) -> None:
        raise AssertionError("VO ran again although the cache holds this trial's result")

    monkeypatch.setattr(from_log, "run_vo", no_vo)
    again = estimate_trial(trial, cfg, cache_dir=tmp_path)
    np.testing.assert_array_equal(again.head.p_xyz_m, first.head.p_xyz_m)
    np.testing.assert_array_equal(again.head.quat_xyzw, first.head.quat_xyzw)
    assert again.notes == first.notes


class _Stop(Exception):
    pass


def test_the_analysis_hands_its_cache_folder_to_the_estimate(
        rigid_trial: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    def spy(*_: Any, **kw: Any) -> None:
        seen.update(kw)
        raise _Stop

    monkeypatch.setattr(analysis, "estimate_trial", spy)
    with pytest.raises(_Stop):
        analysis.analyze_trial(rigid_trial, cache_dir=tmp_path)
    assert seen.get("cache_dir") == tmp_path
