"""Analyze one trial end to end (``analysis``), write its results with one schema (``results``,
``output``); the CLI verbs and the campaign engine are thin callers of these."""

from __future__ import annotations

from cobra_twin.pipeline.analysis import (
    AnalysisConfig,
    TrialAnalysis,
    analyze,
    analyze_trial,
    terrain_comparisons,
    trial_cycles,
)
from cobra_twin.pipeline.job import TrialJob, analyze_into
from cobra_twin.pipeline.output import analysis_metrics, write_analysis
from cobra_twin.pipeline.results import ResultWriter, check_cache_dir, check_out_dir
from cobra_twin.pipeline.verdict import Verdict, input_verdict

__all__ = ["AnalysisConfig", "ResultWriter", "TrialAnalysis", "TrialJob", "analyze_into", "Verdict", "analysis_metrics", "analyze",
           "analyze_trial", "check_cache_dir", "check_out_dir", "input_verdict", "terrain_comparisons", "trial_cycles",
           "write_analysis"]
