"""Interactive time series of a report (plotly), as plain JSON specs for the page to draw.

The page embeds plotly.js inline and draws each spec with ``Plotly.newPlot``; the spec goes
into the page through the template engine's JSON filter (``<``, ``>``, ``&`` escaped), so
no string in it can close its script block. Trace names and titles are the report's own
words; nothing from a log is put in a spec.

Each plot is given its series whole and draws each trace as its min/max envelope
(:mod:`cobra_twin.reports.envelope`) when it is longer than
:data:`~cobra_twin.reports.envelope.MAX_TRACE_POINTS`; the figure then says so, and from how
many samples, in a note under its title.

The specs are written as plotly.js JSON directly, the spec ``plotly.io.to_json`` gives of the
same ``plotly.graph_objects`` figure (tests/reports/test_interactive.py holds them equal): the
few fields used here, the ``plotly_white`` template as plotly ships it (its package data, read
once), and each array as a plotly.js typed array (``{"dtype": "f8", "bdata": base64}``, as
plotly encodes a float64 array). Building and validating the figure objects took some 0.1 s
per plot (each ``update_layout`` re-validates the whole template), for the same JSON.
"""

from __future__ import annotations

import base64
import json
from collections.abc import Sequence
from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np
import pandas as pd

from cobra_twin.reports.envelope import Envelope, envelope_for, envelope_rows

Spec = dict[str, Any]
TEMPLATE = "plotly_white"

#: Joints drawn by default in the torque panels (the rest are one click away in the legend).
SHOWN_JOINTS = (1, 4, 6, 8, 11)


@lru_cache(maxsize=1)
def _template() -> str:
    """The ``plotly_white`` template's JSON as plotly ships it (what its figures carry)."""
    return resources.files("plotly").joinpath(f"package_data/templates/{TEMPLATE}.json").read_text("utf-8")


def _typed(x: Any) -> Any:
    """A float64 array as plotly.js's typed-array spec, as ``plotly.io.to_json`` encodes it
    (an empty array stays a plain list)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.size == 0:
        return []
    return {"dtype": "f8", "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def _spec(traces: Sequence[Spec], title: str, y_title: str, env: Envelope,
          x_title: str = "time since t0 [s]") -> Spec:
    layout: Spec = {"template": json.loads(_template()), "title": {"font": {"size": 14}, "text": title},
                    "margin": {"l": 60, "r": 20, "t": 40 + 14 * env.decimated, "b": 45},
                    "legend": {"font": {"size": 10}}, "xaxis": {"title": {"text": x_title}},
                    "yaxis": {"title": {"text": y_title}}, "height": 340}
    if env.decimated:
        layout["annotations"] = [{"font": {"color": "#666", "size": 10}, "showarrow": False, "text": env.note(),
                                  "x": 0.0, "xanchor": "left", "xref": "paper", "y": 1.02, "yanchor": "bottom",
                                  "yref": "paper"}]
    return {"data": list(traces), "layout": layout}


def _line(x: Any, y: Any, name: str, env: Envelope, visible: bool | str = True, dash: str | None = None) -> Spec:
    """One scatter trace (lines), drawn whole or as its envelope ``env`` (extremes kept)."""
    xs, ys = np.asarray(x, np.float64), np.asarray(y, np.float64)
    rows = envelope_rows(ys, env)
    line: Spec = {"width": 1.2} if dash is None else {"dash": dash, "width": 1.2}
    return {"line": line, "mode": "lines", "name": name, "visible": visible, "x": _typed(xs[rows]),
            "y": _typed(ys[rows]), "type": "scatter"}


def power_plot(power: pd.DataFrame) -> Spec:
    """Mechanical (gait band) and electrical power over time, W."""
    env = envelope_for(len(power))
    traces = [_line(power["t_s"], power["p_mech_w"], "mechanical |tau dq| (gait band)", env)]
    if "p_elec_w" in power.columns:
        traces.append(_line(power["t_s"], power["p_elec_w"], "electrical (servo model, logged currents)", env))
    return _spec(traces, "power of all joints", "power [W]", env)


def joint_columns(run: pd.DataFrame, fmt: str) -> list[tuple[int, str]]:
    """(joint number, column) for the joints whose ``fmt`` column the run has."""
    out = []
    k = 1
    while (col := fmt.format(k)) in run.columns:
        out.append((k, col))
        k += 1
    return out


def torque_plot(run: pd.DataFrame) -> Spec | None:
    """Joint torque over time (from the logged currents through the servo model), N m."""
    cols = joint_columns(run, "tau_{:02d}_nm")
    if not cols:
        return None
    env = envelope_for(len(run))
    traces = [_line(run["t_s"], run[c], f"joint {k:02d}", env, True if k in SHOWN_JOINTS else "legendonly")
              for k, c in cols]
    return _spec(traces, "joint torque (click the legend for more joints)", "torque [N m]", env)


def residual_plot(hw: pd.DataFrame, twin: pd.DataFrame) -> Spec | None:
    """Hardware minus twin joint torque for a few joints, the twin resampled onto the
    hardware's stamps (both runs on the log's clock, ``t_ns``)."""
    cols = [(k, c) for k, c in joint_columns(hw, "tau_{:02d}_nm") if c in twin.columns]
    if not cols or len(twin) < 2:
        return None
    t_hw = hw["t_ns"].to_numpy(np.float64)
    t_tw = twin["t_ns"].to_numpy(np.float64)
    inside = (t_hw >= t_tw[0]) & (t_hw <= t_tw[-1])
    if inside.sum() < 2:
        return None
    env = envelope_for(int(inside.sum()))
    t_s = hw["t_s"].to_numpy(np.float64)[inside]
    traces = [_line(t_s, hw[c].to_numpy(np.float64)[inside] - np.interp(t_hw[inside], t_tw,
                                                                          twin[c].to_numpy(np.float64)),
                    f"joint {k:02d}", env, True if k in SHOWN_JOINTS else "legendonly") for k, c in cols]
    return _spec(traces, "torque residual: hardware minus twin", "residual torque [N m]", env)


def estimate_error_plot(err: pd.DataFrame) -> Spec:
    """The aligned estimate's position error against its reference, per axis and its norm, m."""
    env = envelope_for(len(err))
    traces = [_line(err["t_s"], err["err_m"], "|error|", env)]
    traces += [_line(err["t_s"], err[f"err_{a}_m"], f"{a} error", env, dash="dot") for a in ("x", "y", "z")]
    return _spec(traces, "head position error of the estimate against its reference", "error [m]", env)


def contact_force_plot(timeline: pd.DataFrame) -> Spec | None:
    """The contact detector's signal per link (estimated normal force, N; or a unitless score)."""
    force = [c for c in timeline.columns if c.startswith("fn_") and c.endswith("_n")]
    score = [c for c in timeline.columns if c.startswith("score_")]
    cols, unit = (force, "estimated normal force [N]") if force else (score, "detector score")
    if not cols:
        return None
    env = envelope_for(len(timeline))
    traces = [_line(timeline["t_s"], timeline[c], f"link {c.split('_')[1]}", env,
                    True if k in (0, 5, 11) else "legendonly") for k, c in enumerate(cols)]
    return _spec(traces, "contact detector signal per link", unit, env)
