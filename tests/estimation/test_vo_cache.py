"""VO results read back from the cache are the computed ones; another tracker or a damaged
entry is computed again (issue 16: the cache across analyze runs)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.estimation import vo_cache
from cobra_twin.estimation.from_log import rig_for
from cobra_twin.estimation.pipeline import imu_from_trial
from cobra_twin.estimation.vo import VoConfig, VoResult
from cobra_twin.ingest import open_trial


def _same(a: VoResult, b: VoResult) -> None:
    assert [(s.t_from_s, s.t_s, s.n_tracked, s.n_inliers) for s in a.steps] == \
        [(s.t_from_s, s.t_s, s.n_tracked, s.n_inliers) for s in b.steps]
    assert all(np.array_equal(s.T_prev_cur, t.T_prev_cur) and np.array_equal(s.cov, t.cov)
               for s, t in zip(a.steps, b.steps, strict=True))
    assert a.gaps == b.gaps and a.dropped_frames == b.dropped_frames
    pd.testing.assert_frame_equal(a.frames, b.frames)
    assert np.array_equal(a.t_s, b.t_s) and np.array_equal(a.T_world_cam, b.T_world_cam)


def test_a_second_analysis_reads_the_same_vo_and_another_tracker_computes_its_own(
        rigid_trial: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    trial = open_trial(rigid_trial, cache_dir=tmp_path)
    _, t0_ns, _ = imu_from_trial(trial)
    rig = rig_for(trial, None, None, need_camera=True)
    cfg = VoConfig()
    first = vo_cache.vo_from_trial_cached(trial, cfg, t0_ns, None, rig, tmp_path)
    assert len(first.steps) > 100 and len(list((tmp_path / "vo").glob("*.npz"))) == 1

    computed = []
    real = vo_cache.vo_from_trial

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        computed.append(args[1])
        return real(*args, **kwargs)

    monkeypatch.setattr(vo_cache, "vo_from_trial", counted)
    _same(vo_cache.vo_from_trial_cached(trial, cfg, t0_ns, None, rig, tmp_path), first)
    assert computed == []  # read back, not recomputed

    other = replace(cfg, max_features=300)
    vo_cache.vo_from_trial_cached(trial, other, t0_ns, None, rig, tmp_path)
    assert computed == [other] and len(list((tmp_path / "vo").glob("*.npz"))) == 2

    for entry in (tmp_path / "vo").glob("*.npz"):
        entry.write_bytes(b"not an npz")  # damaged: computed again, rewritten
    _same(vo_cache.vo_from_trial_cached(trial, cfg, t0_ns, None, rig, tmp_path), first)
    assert computed[-1] == cfg
    computed.clear()
    vo_cache.vo_from_trial_cached(trial, cfg, t0_ns, None, rig, tmp_path)
    assert computed == []
