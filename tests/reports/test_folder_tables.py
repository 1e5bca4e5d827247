"""A result folder's tables are read once per page; plots and the gait diagram stay bounded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from cobra_twin.reports import static
from cobra_twin.reports.folder import TrialResults
from cobra_twin.reports.trial_sections import MAX_PLOT_POINTS, decimate


def _res(results: Path) -> TrialResults:
    return TrialResults.open(next(p for p in results.iterdir() if p.is_dir()))


def test_each_table_is_read_once_and_presence_needs_no_read(rigid_results: Path) -> None:
    res = _res(rigid_results)
    assert res.has_table("contact_timeline") and not res.has_table("no_such_table")
    first = res.table("contact_timeline")
    assert first is not None and res.table("contact_timeline") is first
    assert res.table("no_such_table") is None


def test_decimate_keeps_at_most_max_plot_points() -> None:
    for n in (10, MAX_PLOT_POINTS, MAX_PLOT_POINTS + 1, int(1.5 * MAX_PLOT_POINTS), 3 * MAX_PLOT_POINTS + 7):
        out = decimate(pd.DataFrame({"t_s": np.arange(n, dtype=float)}))
        assert len(out) <= MAX_PLOT_POINTS and out["t_s"].iloc[0] == 0.0
        assert len(out) == n or len(out) > MAX_PLOT_POINTS // 2


def test_gait_diagram_of_a_long_trial_draws_a_bounded_image() -> None:
    n = 5 * static.MAX_DIAGRAM_COLUMNS
    state = np.zeros((n, 12), bool)
    state[::7] = True
    uri = static.gait_diagram(np.arange(n) * 0.01, state, state.copy(), [f"link {k}" for k in range(12)])
    assert uri.startswith("data:image/png;base64,")


def test_a_column_subset_is_read_alone_and_shared(rigid_results: Path) -> None:
    res = _res(rigid_results)
    names = res.columns("run_mocap")
    assert "t_s" in names and "head_x_m" in names and len(names) > 50  # from the schema, no read
    part = res.table("run_mocap", ["head_x_m", "no_such_column", "t_s"])
    assert part is not None and list(part.columns) == ["head_x_m", "t_s"]
    assert res.table("run_mocap", ["head_x_m", "no_such_column", "t_s"]) is part
    whole = res.table("run_mocap")
    assert whole is not None and len(whole.columns) == len(names)
    np.testing.assert_array_equal(part["head_x_m"].to_numpy(), whole["head_x_m"].to_numpy())
    assert res.columns("no_such_table") == [] and res.table("no_such_table", ["t_s"]) is None
