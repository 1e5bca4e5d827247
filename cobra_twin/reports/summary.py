"""One-page figure of analysed trials: head paths from above and advance per gait cycle.

Draws what :mod:`cobra_twin.pipeline` measured; computes nothing but the plot geometry.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ReportError
from cobra_twin.reports.static import tight


class TrialPlot(NamedTuple):
    """What the figure draws of one analysed trial (built by the pipeline; computed nothing here).

    ``xy_m`` (N, 2) the head path from above; ``frame`` says which frame it is in (the
    reference's world frame, or the estimate's own frame started at the origin heading +x);
    ``advance_m`` the advance per cycle, from ``source`` over ``n_cycles`` whole cycles.
    """

    trial_id: str
    terrain: str
    xy_m: NDArray[np.float64]
    frame: str
    advance_m: float | None
    n_cycles: int
    source: str
    degraded: bool


_COLOURS = {"rigid": "tab:green", "sand": "tab:orange"}


def summary_figure(trials: Sequence[TrialPlot], path: str | os.PathLike[str], title: str) -> Path:
    """Write a PNG: left, each trial's head path from above (in the frame each names); right,
    advance per gait cycle per trial with its source and number of cycles, degraded trials
    hatched and marked. Raises ReportError when it cannot be written."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.8), dpi=100)
    FigureCanvasAgg(fig)
    ax_xy, ax_bar = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for tr in trials:
        p = tr.xy_m
        line = ax_xy.plot(p[:, 0], p[:, 1], color=_COLOURS.get(tr.terrain, "tab:blue"), lw=1.2,
                          ls="--" if tr.degraded else "-", label=f"{tr.trial_id} ({tr.source}; {tr.frame})")
        ax_xy.plot(p[0, 0], p[0, 1], "o", color=line[0].get_color(), ms=4)
        ax_xy.plot(p[-1, 0], p[-1, 1], "s", color=line[0].get_color(), ms=4)
    ax_xy.set(xlabel="x [m]", ylabel="y [m]", title="head path from above (o start, \u25a0 end)")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.grid(True, alpha=0.3)
    ax_xy.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1, frameon=False)
    names = [tr.trial_id for tr in trials]
    values = [tr.advance_m or 0.0 for tr in trials]
    bars = ax_bar.bar(range(len(trials)), values, color=[_COLOURS.get(tr.terrain, "tab:blue") for tr in trials],
                      hatch=None)
    for bar, tr, v in zip(bars, trials, values, strict=True):
        if tr.degraded:
            bar.set_hatch("//")
        text = f"{v:.3f} m\n{tr.source}, {tr.n_cycles} cycles" + ("\nDEGRADED" if tr.degraded else "")
        ax_bar.annotate(text, (bar.get_x() + bar.get_width() / 2, v), ha="center", va="bottom", fontsize=8)
    ax_bar.set_xticks(range(len(trials)), names, rotation=15, fontsize=8)
    ax_bar.set(ylabel="centre-of-mass advance per gait cycle [m]", title="advance per gait cycle",
               ylim=(0.0, 1.3 * max(values + [0.01])))
    ax_bar.grid(True, axis="y", alpha=0.3)
    fig.suptitle(title, fontsize=10)
    tight(fig)
    out = Path(path)
    try:
        fig.savefig(out)
    except OSError as err:
        raise ReportError(f"cannot write the summary figure {out}: {err}") from err
    return out
