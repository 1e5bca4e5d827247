"""A result folder's tables are read once per page; plots and the gait diagram stay bounded."""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cobra_twin.reports import interactive, static
from cobra_twin.reports.envelope import MAX_TRACE_POINTS, any_per_bin, envelope_for, envelope_rows
from cobra_twin.reports.folder import TrialResults


def _res(results: Path) -> TrialResults:
    return TrialResults.open(next(p for p in results.iterdir() if p.is_dir()))


def test_each_table_is_read_once_and_presence_needs_no_read(rigid_results: Path) -> None:
    res = _res(rigid_results)
    assert res.has_table("contact_timeline") and not res.has_table("no_such_table")
    first = res.table("contact_timeline")
    assert first is not None and res.table("contact_timeline") is first
    assert res.table("no_such_table") is None


def test_the_envelope_is_bounded_and_draws_each_bin_s_extremes() -> None:
    rng = np.random.default_rng(4)
    for n in (10, MAX_TRACE_POINTS, MAX_TRACE_POINTS + 1, int(1.5 * MAX_TRACE_POINTS), 7 * MAX_TRACE_POINTS + 13):
        y = rng.normal(size=n)
        y[rng.integers(n, size=3)] = np.nan
        env = envelope_for(n)
        rows = envelope_rows(y, env)
        assert len(rows) <= MAX_TRACE_POINTS and rows[0] == 0 and rows[-1] == n - 1
        assert np.all(np.diff(rows) > 0)
        if n <= MAX_TRACE_POINTS:
            assert not env.decimated and len(rows) == n and env.note() == ""
            continue
        assert env.decimated and f"of its {n} samples" in env.note()
        for start in range(0, n, env.bin_size):  # every bin's min and max, as a loop over the bins finds them
            part = y[start:start + env.bin_size]
            mine = y[rows[(rows >= start) & (rows < start + env.bin_size)]]
            assert np.nanmin(part) == np.nanmin(mine) and np.nanmax(part) == np.nanmax(mine)


def _values(a: Any) -> np.ndarray:
    """A plotly spec's array: a list, or plotly's typed array ({"dtype", "bdata": base64})."""
    if isinstance(a, dict):
        return np.frombuffer(base64.b64decode(a["bdata"]), dtype=a["dtype"])
    return np.asarray(a)


def test_a_one_sample_spike_in_a_long_plot_is_drawn() -> None:
    n = 20 * MAX_TRACE_POINTS + 3
    t = np.arange(n) * 0.01
    power = pd.DataFrame({"t_s": t, "p_mech_w": np.sin(t), "p_elec_w": np.cos(t)})
    power.loc[12_345, "p_elec_w"] = 50.0  # one sample: every k-th sample would almost surely miss it
    spec = interactive.power_plot(power)
    x, y = _values(spec["data"][1]["x"]), _values(spec["data"][1]["y"])
    assert len(y) <= MAX_TRACE_POINTS and y.max() == 50.0 and x[int(np.argmax(y))] == t[12_345]
    assert any(f"of its {n} samples" in a["text"] for a in spec["layout"]["annotations"])
    short = interactive.power_plot(power.iloc[:100])
    np.testing.assert_array_equal(_values(short["data"][0]["y"]), np.sin(t[:100]))
    assert "annotations" not in short["layout"]


def test_a_gait_diagram_bin_is_in_contact_when_any_of_its_samples_is() -> None:
    state = np.zeros((10 * 7 + 3, 2), bool)
    state[15, 0] = True  # one sample
    out = any_per_bin(state, 10)
    assert out.shape == (10, 2) and np.flatnonzero(out[:, 0]).tolist() == [15 // 8]  # bins of ceil(73 / 10) rows
    assert not out[:, 1].any() and any_per_bin(state, 1000) is state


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
