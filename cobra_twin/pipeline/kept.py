"""What an ``analyze`` over several logs keeps of each trial once its folder is written.

The set's outputs (the printed table, ``summary.json``, ``summary.png``, the sand-against-rigid
comparison) are made after the last trial. Keeping every trial's :class:`TrialAnalysis` for
them held its runs, the estimate's filter states, the contact forces and the twin's run (22 MB
per minute of log, measured on a 60 s trial) under every later trial's stages and under the
trial's own recording and report. A :class:`TrialSummary` is what those outputs read, made
from the analysis by :func:`summarize` while it is still whole: a few kB and the head path
from above (16 B per joint sample).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cobra_twin.locomotion import TerrainComparison, TrialCycles, compare_terrains
from cobra_twin.locomotion.cycles import LocomotionSummary
from cobra_twin.pipeline.analysis import TrialAnalysis, trial_cycles
from cobra_twin.pipeline.output import analysis_metrics, plot_data
from cobra_twin.pipeline.verdict import Verdict
from cobra_twin.reports.summary import TrialPlot


@dataclass(frozen=True)
class TrialSummary:
    """One analysed trial as the set's outputs see it (every figure computed by the analysis).

    Attributes
    ----------
    trial_id, source, terrain, pose_source : as :class:`TrialAnalysis` names them.
    metrics : the trial's ``metrics.json`` body (:func:`~cobra_twin.pipeline.output.analysis_metrics`),
        its entry in ``summary.json``.
    locomotion : the headline locomotion summary (None: no whole steady cycle).
    ape_percent : the estimate's APE RMSE as % of the distance (None: no reference).
    contact_f1 : per-link contact state F1 (None: no contact truth).
    twin_advance_gap : how much farther per cycle the twin went than the hardware, as a
        fraction (None: not replayed).
    verdict, verdicts : the headline verdict and every head source's.
    cycles : the headline cycles for the terrain comparison (None: none measured).
    plot : the summary figure's view of the trial.
    """

    trial_id: str
    source: str
    terrain: str
    pose_source: str
    metrics: Mapping[str, Any]
    locomotion: LocomotionSummary | None
    ape_percent: float | None
    contact_f1: float | None
    twin_advance_gap: float | None
    verdict: Verdict
    verdicts: Mapping[str, Verdict]
    cycles: TrialCycles | None
    plot: TrialPlot


def summarize(a: TrialAnalysis) -> TrialSummary:
    """What the set's outputs need of ``a`` (see the module docstring)."""
    loc = a.locomotion
    res = a.replay.result if a.replay is not None else None
    return TrialSummary(
        trial_id=a.trial_id, source=a.source, terrain=a.terrain, pose_source=a.pose_source,
        metrics=analysis_metrics(a), locomotion=loc.summary if loc is not None else None,
        ape_percent=a.evaluation.ape_rmse_percent_of_distance if a.evaluation is not None else None,
        contact_f1=a.contact_score.state_f1 if a.contact_score is not None else None,
        twin_advance_gap=res.gap.advance_gap if res is not None else None,
        verdict=a.verdict, verdicts=dict(a.verdicts), cycles=trial_cycles(a), plot=plot_data(a))


def summary_comparisons(trials: Sequence[TrialSummary], *, seed: int = 0) -> list[TerrainComparison]:
    """Sand against rigid ground for every gait and frequency among ``trials``, as
    :func:`~cobra_twin.pipeline.analysis.terrain_comparisons` gives it on their analyses."""
    return compare_terrains([t.cycles for t in trials if t.cycles is not None], seed=seed)
