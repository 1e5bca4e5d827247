"""The analysis tells its progress stage by stage, in the order a front end planned its bar for."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cobra_twin.ingest import open_trial
from cobra_twin.ingest.ingest import declared_total
from cobra_twin.ingest.readers import open_source
from cobra_twin.pipeline import TrialAnalysis
from cobra_twin.pipeline.job import write_trial_folder
from cobra_twin.pipeline.progress import planned_stages



def test_the_analysis_announces_its_stages_with_their_units(rigid_trial: Path, rigid_analysis: TrialAnalysis,
                                                            rigid_analysis_stages: Any) -> None:
    stages = rigid_analysis_stages.stages
    assert [s[0] for s in stages] == list(planned_stages(report=False, recording=False)[:5])
    src = open_source(rigid_trial, {})
    try:
        n_messages = declared_total(src)
    finally:
        src.close()
    assert n_messages is not None and n_messages > 1000
    assert stages[0] == ["read", n_messages, n_messages]  # every message counted, none twice
    n_pairs = len(rigid_analysis.estimate.vo.frames) if rigid_analysis.estimate.vo is not None else -1
    trial = open_trial(rigid_trial)
    assert trial.images is not None
    assert stages[1] == ["estimate", len(trial.images), n_pairs]
    trial.images.close()
    assert all(s[1] is None and s[2] == 0 for s in stages[2:])


def test_writing_finishes_the_planned_stages(rigid_analysis: TrialAnalysis, rigid_analysis_stages: Any,
                                             tmp_path: Path) -> None:
    log = type(rigid_analysis_stages)()  # the conftest's StageLog
    write_trial_folder(rigid_analysis, tmp_path / "out", report=False, recording=False, progress=log)
    done = [s[0] for s in rigid_analysis_stages.stages] + [s[0] for s in log.stages]
    assert tuple(done) == planned_stages(report=False, recording=False)
