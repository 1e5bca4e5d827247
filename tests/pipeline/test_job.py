"""The job's extras: the report, then the recording, as planned; Arrow's own pool given back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa


class _Stages:
    def __init__(self) -> None:
        self.seen: list[str] = []

    def stage(self, name: str, units: int | None = None) -> None:
        self.seen.append(name)

    def update(self, n: int = 1) -> None:
        pass


def test_the_extras_come_in_the_planned_order_and_leave_arrow_its_pool(rigid_analysis: Any,
                                                                       tmp_path: Path) -> None:
    from cobra_twin.pipeline.job import write_trial_folder
    from cobra_twin.pipeline.progress import ANALYSIS_STAGES, planned_stages

    before = pa.default_memory_pool().backend_name
    stages = _Stages()
    job = write_trial_folder(rigid_analysis, tmp_path / "trial", progress=stages)
    # the folder is written from the analysis given (the "write" stage), then its extras as planned
    assert stages.seen == ["write", *planned_stages(report=True, recording=True)[len(ANALYSIS_STAGES):]]
    assert stages.seen[-2:] == ["report", "recording"]
    assert not job.notes, job.notes
    assert job.report is not None and job.report.is_file() and job.recording is not None
    assert (job.folder / "trial.rrd").stat().st_size > 0
    assert pa.default_memory_pool().backend_name == before  # the C heap's pool only inside the extras
