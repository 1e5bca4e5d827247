"""Progress of one trial's analysis, stage by stage, for a bar with a total.

:func:`cobra_twin.pipeline.job.analyze_into` announces each stage it enters, in the order of
:func:`planned_stages`, so a front end knows the total before the work starts. Within a
stage, ``update`` counts the stage's own units where it has them (stereo pairs for the
estimate's visual odometry); the other stages are one unit each.
"""

from __future__ import annotations

from cobra_twin.ingest.progress import NoProgress, StageProgress, reporting_to

__all__ = ["ANALYSIS_STAGES", "NoProgress", "StageProgress", "planned_stages", "reporting_to"]

#: the stages every analysis runs, in order (the replay is entered even when it is skipped)
ANALYSIS_STAGES = ("read", "estimate", "contacts", "locomotion", "replay", "write")


def planned_stages(report: bool, recording: bool) -> tuple[str, ...]:
    """The stages :func:`~cobra_twin.pipeline.job.analyze_into` enters, in order (the report
    before the recording: see ``pipeline.job._write_extras``)."""
    return ANALYSIS_STAGES + (("report",) if report else ()) + (("recording",) if recording else ())
