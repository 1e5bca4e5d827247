"""The one-trial pipeline end to end on a generated trial: stages chained, figures against truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.pipeline import TrialAnalysis, write_analysis
from cobra_twin.pipeline.results import COMPLETE_MARKER


def test_both_head_sources_are_measured_and_mocap_is_the_headline(rigid_analysis: TrialAnalysis) -> None:
    a = rigid_analysis
    assert a.pose_source == "mocap"
    assert set(a.by_source) == {"mocap", "estimate"}
    loc = a.locomotion
    assert loc is not None and loc.summary.n_cycles >= 2
    assert loc.segmentation.freq_hz == pytest.approx(0.4, rel=1e-3)  # found in /joint_commands
    est = a.by_source["estimate"].summary.advance_per_cycle_m
    assert est == pytest.approx(loc.summary.advance_per_cycle_m, rel=0.05)
    assert not a.verdict.degraded, a.verdict.reasons


def test_result_folder_has_the_schema(rigid_analysis: TrialAnalysis, tmp_path: Path) -> None:
    out = write_analysis(rigid_analysis, tmp_path / "trial")
    assert (out / COMPLETE_MARKER).exists()
    m = json.loads((out / "metrics.json").read_text())
    assert m["schema"].startswith("cobra-twin/result/") and m["verb"] == "analyze"
    assert isinstance(m["t0_ns"], int) and m["t0_ns"] > 1_600_000_000 * 10**9
    assert m["advance_per_cycle_m"] == pytest.approx(rigid_analysis.displacement_per_cycle_m)
    cycles = pd.read_parquet(out / "cycles.parquet")
    assert set(cycles["pose_source"]) == {"mocap", "estimate"}
    assert cycles["t_ns"].dtype == np.int64
    np.testing.assert_allclose((cycles["t_ns"] - m["t0_ns"]) * 1e-9, cycles["t_s"], atol=1e-6)
    timeline = pd.read_parquet(out / "contact_timeline.parquet")
    assert timeline["t_ns"].dtype == np.int64 and timeline["t_ns"].iloc[0] == m["t0_ns"]


def test_rewriting_a_result_folder_replaces_it_whole(rigid_analysis: TrialAnalysis, tmp_path: Path) -> None:
    out = tmp_path / "trial"
    write_analysis(rigid_analysis, out)
    (out / "stale.txt").write_text("from an older run")
    write_analysis(rigid_analysis, out)
    assert not (out / "stale.txt").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folders left


def test_a_failed_write_leaves_the_old_results_as_they_were(tmp_path: Path) -> None:
    from cobra_twin.pipeline import ResultWriter

    out = tmp_path / "trial"
    with ResultWriter(out, verb="test", trial_id="t", source="s", t0_ns=0) as w:
        w.json("metrics", {"figure": 1})
    with pytest.raises(RuntimeError), ResultWriter(out, verb="test", trial_id="t", source="s", t0_ns=0) as w:
        w.json("metrics", {"figure": 2})
        raise RuntimeError("the analysis failed half way")
    assert json.loads((out / "metrics.json").read_text())["figure"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial"]


def test_the_analysis_keeps_the_twins_run_view_not_its_raw_run(rigid_analysis: TrialAnalysis) -> None:
    """The raw twin run (200 Hz tables of every link) is let go once the gap is measured: the
    analysis is held through the folder, the report and the recording, and its memory with it."""
    assert rigid_analysis.replay is not None and rigid_analysis.replay.result is not None
    twin = rigid_analysis.replay.result.twin
    assert twin.sim is None and len(twin.run.t_ns) > 100
