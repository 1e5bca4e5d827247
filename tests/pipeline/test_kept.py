"""What ``analyze`` over several logs keeps of each trial (``pipeline.kept``) gives the set's
outputs the analysis itself would."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from cobra_twin.jsonio import to_jsonable
from cobra_twin.pipeline import analysis_metrics, terrain_comparisons
from cobra_twin.pipeline.analysis import trial_cycles
from cobra_twin.pipeline.kept import summarize, summary_comparisons
from cobra_twin.pipeline.output import plot_data


def test_the_summary_holds_the_analysis_figures(rigid_analysis: Any) -> None:
    s = summarize(rigid_analysis)
    dump = {"default": to_jsonable, "sort_keys": True}
    assert json.dumps(s.metrics, **dump) == json.dumps(analysis_metrics(rigid_analysis), **dump)
    assert (s.trial_id, s.terrain, s.pose_source) == (rigid_analysis.trial_id, rigid_analysis.terrain,
                                                     rigid_analysis.pose_source)
    assert s.locomotion == rigid_analysis.locomotion.summary
    assert s.ape_percent == rigid_analysis.evaluation.ape_rmse_percent_of_distance
    assert s.contact_f1 == rigid_analysis.contact_score.state_f1
    assert s.verdict == rigid_analysis.verdict and dict(s.verdicts) == dict(rigid_analysis.verdicts)
    cycles, want = s.cycles, trial_cycles(rigid_analysis)
    assert cycles is not None and want is not None
    np.testing.assert_array_equal(cycles.advance_m, want.advance_m)
    np.testing.assert_array_equal(s.plot.xy_m, plot_data(rigid_analysis).xy_m)
    assert summary_comparisons([s]) == terrain_comparisons([rigid_analysis])


def test_the_summary_holds_no_per_sample_data_but_the_head_path(rigid_analysis: Any) -> None:
    import pickle

    s = summarize(rigid_analysis)
    path = s.plot.xy_m.nbytes + (s.cycles.advance_m.nbytes * 3 if s.cycles is not None else 0)
    assert len(pickle.dumps(s)) < path + 200_000  # a few hundred kB at most beside the path
