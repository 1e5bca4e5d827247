"""The plot specs written as plotly.js JSON are the ones plotly's own figure objects give."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
import pytest

from cobra_twin.reports import interactive
from cobra_twin.reports.envelope import Envelope, envelope_rows


def _plotly_line(x: Any, y: Any, name: str, env: Envelope, visible: bool | str = True,
                 dash: str | None = None) -> Any:
    """A trace as the report built it through ``plotly.graph_objects`` before."""
    import plotly.graph_objects as go  # type: ignore[import-untyped]

    xs, ys = np.asarray(x, np.float64), np.asarray(y, np.float64)
    rows = envelope_rows(ys, env)
    return go.Scatter(x=xs[rows], y=ys[rows], mode="lines", name=name, visible=visible,
                      line={"width": 1.2, "dash": dash})


def _plotly_spec(traces: Sequence[Any], title: str, y_title: str, env: Envelope,
                 x_title: str = "time since t0 [s]") -> dict[str, Any]:
    """A figure as the report built it through ``plotly.graph_objects`` and ``plotly.io.to_json`` before."""
    import plotly.graph_objects as go
    import plotly.io as pio  # type: ignore[import-untyped]

    fig = go.Figure(list(traces))
    fig.update_layout(title={"text": title, "font": {"size": 14}}, xaxis_title=x_title, yaxis_title=y_title,
                      margin={"l": 60, "r": 20, "t": 40 + 14 * env.decimated, "b": 45}, height=340,
                      template="plotly_white", legend={"font": {"size": 10}})
    if env.decimated:
        fig.add_annotation(text=env.note(), xref="paper", yref="paper", x=0.0, y=1.02, xanchor="left",
                           yanchor="bottom", showarrow=False, font={"size": 10, "color": "#666"})
    spec: dict[str, Any] = json.loads(pio.to_json(fig, validate=False))
    return spec


@pytest.mark.parametrize("n", [1, 300, 25_000])
def test_specs_equal_plotly_figures(n: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(n)
    t = np.arange(n) * 0.01
    cols = {f"tau_{k:02d}_nm": rng.standard_normal(n) for k in range(1, 12)}
    run = pd.DataFrame({"t_ns": (t * 1e9).astype(np.int64), "t_s": t, **cols})
    run.loc[n // 2, "tau_03_nm"] = np.nan
    power = pd.DataFrame({"t_s": t, "p_mech_w": rng.random(n), "p_elec_w": rng.random(n)})
    err = pd.DataFrame({"t_s": t, **{c: rng.random(n) for c in ("err_m", "err_x_m", "err_y_m", "err_z_m")}})
    timeline = pd.DataFrame({"t_s": t, **{f"fn_{k:02d}_n": rng.random(n) for k in range(12)}})
    twin = run.assign(t_ns=run["t_ns"] + 3_000_000)

    def build() -> list[Any]:
        return [interactive.power_plot(power), interactive.torque_plot(run), interactive.residual_plot(run, twin),
                interactive.estimate_error_plot(err), interactive.contact_force_plot(timeline)]

    ours = build()
    monkeypatch.setattr(interactive, "_line", _plotly_line)
    monkeypatch.setattr(interactive, "_spec", _plotly_spec)
    want = build()
    for got, ref in zip(ours, want, strict=True):
        if ref is None:  # too short for a residual (no two twin samples inside)
            assert got is None
            continue
        assert got == ref
        # the page writes the spec through Jinja's tojson (keys sorted): the same text
        assert json.dumps(got, sort_keys=True) == json.dumps(ref, sort_keys=True)
