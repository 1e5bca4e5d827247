"""Static figures of a report (matplotlib, Agg), returned as ``data:image/png;base64`` URIs.

For pictures an analyst looks at whole (paths from above, per-cycle figures, the gait
diagram, bars); time series worth zooming into are in :mod:`cobra_twin.reports.interactive`.
Every function draws data it is given and computes nothing but plot geometry and the
summary statistics it names. Labels that may come from a log pass through :func:`plain`
(pixels cannot run code, but a ``$`` would start matplotlib's mathtext).
"""

from __future__ import annotations

import base64
import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.reports.envelope import any_per_bin

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

F64 = NDArray[np.float64]
SOURCE_COLOURS = {"mocap": "black", "estimate": "tab:red", "twin": "tab:blue"}
TERRAIN_COLOURS = {"rigid": "tab:green", "sand": "tab:orange"}


def plain(text: str) -> str:
    """``text`` as literal figure text: a ``$`` would otherwise start matplotlib's mathtext."""
    return text.replace("$", r"\$")


def new_figure(w_in: float, h_in: float) -> Figure:
    """A figure on the Agg canvas (no global pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w_in, h_in), dpi=96)
    FigureCanvasAgg(fig)
    return fig


def tight(fig: Figure) -> None:
    """``fig.tight_layout()``, the figure then left with no layout engine at all.

    After ``tight_layout`` matplotlib keeps a placeholder engine on the figure, and for any
    engine ``savefig`` runs a whole draw pass (text layout, ticks, every artist, nothing
    rendered) before the draw it renders: with the layout already done, that pass changes
    nothing but costs about a quarter of the save (the PNGs are byte-identical without it).
    """
    from matplotlib import rc_context

    fig.tight_layout()
    with rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        fig.set_layout_engine(None)  # None under these rc values: no engine


def png_uri(fig: Figure) -> str:
    """The figure as a ``data:`` URI (PNG, base64), so the page needs no other file."""
    buf = io.BytesIO()
    tight(fig)
    fig.savefig(buf, format="png")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def save_png(fig: Figure, path: str | Path, dpi: float = 110) -> Path:
    """Write the figure to ``path`` as a PNG file (laid out once, drawn once); returns the path."""
    tight(fig)
    out = Path(path)
    fig.savefig(out, format="png", dpi=dpi)
    return out


class PathXY(NamedTuple):
    """One head path from above: ``label`` (the report's words), ``xy_m`` (N, 2), ``colour``."""

    label: str
    xy_m: F64
    colour: str


def head_paths(paths: Sequence[PathXY], frame: str) -> str:
    """Head paths from above with start (o) and end (square) marks, in the frame ``frame`` names."""
    fig = new_figure(6.4, 5.0)
    ax = fig.add_subplot(1, 1, 1)
    for p in paths:
        ax.plot(p.xy_m[:, 0], p.xy_m[:, 1], "-", color=p.colour, lw=1.2, label=p.label)
        ax.plot(p.xy_m[0, 0], p.xy_m[0, 1], "o", color=p.colour, ms=6)
        ax.plot(p.xy_m[-1, 0], p.xy_m[-1, 1], "s", color=p.colour, ms=6)
    ax.set(xlabel=f"x [m] ({frame})", ylabel="y [m]", title="head path from above (o start, \u25a0 end)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return png_uri(fig)


class Interval(NamedTuple):
    """Mean of per-cycle values with a 95 % Student-t interval (``lo``/``hi`` NaN for one cycle)."""

    mean: float
    lo: float
    hi: float
    n: int


def t_interval(x: F64) -> Interval:
    """Mean and 95 % t-interval of the mean of ``x`` (finite values only)."""
    from scipy.stats import t as student_t

    v = x[np.isfinite(x)]
    if v.size == 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0)
    m = float(v.mean())
    if v.size < 2:
        return Interval(m, float("nan"), float("nan"), 1)
    half = float(student_t.ppf(0.975, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))
    return Interval(m, m - half, m + half, int(v.size))


def _interval_marks(ax: Axes, x: float, iv: Interval, colour: str) -> None:
    ax.plot([x - 0.25, x + 0.25], [iv.mean, iv.mean], "-", color=colour, lw=2)
    if np.isfinite(iv.lo):
        ax.errorbar([x + 0.3], [iv.mean], yerr=[[iv.mean - iv.lo], [iv.hi - iv.mean]], color=colour, capsize=4)


def advance_per_cycle(cycles: pd.DataFrame) -> str:
    """Per-cycle advance (centre of mass and head along the travel axis) per head source:
    every cycle a point, the mean a bar, the 95 % t-interval a whisker."""
    fig = new_figure(6.4, 3.8)
    ax = fig.add_subplot(1, 1, 1)
    labels = []
    for k, (src, part) in enumerate(cycles.groupby("pose_source", sort=False)):
        for j, (col, what) in enumerate((("com_advance_m", "centre of mass"), ("head_advance_m", "head (Fig. D)"))):
            x = 2 * k + j
            v = part[col].to_numpy(np.float64)
            colour = SOURCE_COLOURS.get(str(src), "tab:grey")
            ax.plot(np.full(v.size, x) + np.linspace(-0.12, 0.12, v.size), v, "o", color=colour, alpha=0.6, ms=5)
            _interval_marks(ax, x, t_interval(v), colour)
            labels.append(f"{what}\n{plain(str(src))}")
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set(ylabel="advance per gait cycle [m]", title="advance per cycle: cycles (o), mean (\u2014), 95 % t-interval")
    ax.grid(True, axis="y", alpha=0.3)
    return png_uri(fig)


def fig_d(curves: pd.DataFrame) -> str:
    """The paper's Fig. D: head advance along the travel axis against gait phase, every cycle
    thin, the mean over cycles thick, per head source."""
    fig = new_figure(6.4, 3.8)
    ax = fig.add_subplot(1, 1, 1)
    for src, part in curves.groupby("pose_source", sort=False):
        colour = SOURCE_COLOURS.get(str(src), "tab:grey")
        for _, cyc in part.groupby("cycle"):
            ax.plot(cyc["phase"], cyc["head_advance_m"], "-", color=colour, lw=0.6, alpha=0.4)
        mean = part.groupby("phase")["head_advance_m"].mean()
        ax.plot(mean.index, mean.to_numpy(), "-", color=colour, lw=2.0,
                label=f"{plain(str(src))}: mean of {part['cycle'].nunique()} cycles")
    ax.set(xlabel="gait phase [cycles]", ylabel="head advance along travel axis [m]",
           title="head displacement per cycle (paper's Fig. D)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return png_uri(fig)


#: Time columns the gait diagram's images keep at most (over twice the plot's width in pixels):
#: a longer trial is drawn with each column the OR of its bin of samples (``envelope.any_per_bin``:
#: a contact shorter than a bin still shows), so the images' size (and the memory the renderer
#: takes) does not grow with it.
MAX_DIAGRAM_COLUMNS = 2000


def gait_diagram_figure(t_s: F64, state: NDArray[np.bool_], truth: NDArray[np.bool_] | None,
                        link_labels: Sequence[str], title: str = "gait diagram: links in contact") -> Figure:
    """Contact state per link over time: inferred (dark bars) in front of the truth (light
    band, where the log has it). ``state``/``truth`` (N, L) on the stamps ``t_s`` (N,)."""
    from matplotlib.patches import Patch

    fig = new_figure(9.0, 0.28 * state.shape[1] + 1.4)
    ax = fig.add_subplot(1, 1, 1)
    extent = (float(t_s[0]), float(t_s[-1]), state.shape[1] - 0.5, -0.5)
    state = any_per_bin(state, MAX_DIAGRAM_COLUMNS)
    truth = any_per_bin(truth, MAX_DIAGRAM_COLUMNS) if truth is not None else None
    handles = [Patch(color="tab:blue", label="inferred (torque residuals)")]
    if truth is not None:
        ax.imshow(truth.T, aspect="auto", extent=extent, cmap="Greys", vmin=0, vmax=2.5, interpolation="nearest")
        handles.append(Patch(color="0.6", label="truth (simulated log)"))
    rgba = np.zeros((*state.T.shape, 4))
    rgba[state.T] = (0.12, 0.47, 0.71, 0.85)
    ax.imshow(rgba, aspect="auto", extent=(extent[0], extent[1], extent[2] - 0.2, extent[3] + 0.2),
              interpolation="nearest")
    ax.set_ylim(state.shape[1] - 0.5, -0.5)
    ax.set_yticks(range(state.shape[1]), list(link_labels), fontsize=7)
    ax.set(xlabel="time since t0 [s]", title=plain(title))
    ax.legend(handles=handles, fontsize=8, loc="upper right", ncol=2)
    return fig


def gait_diagram(t_s: F64, state: NDArray[np.bool_], truth: NDArray[np.bool_] | None,
                 link_labels: Sequence[str]) -> str:
    """The report's gait diagram (:func:`gait_diagram_figure`) as a ``data:`` URI."""
    return png_uri(gait_diagram_figure(t_s, state, truth, link_labels))


class TrialBar(NamedTuple):
    """One trial's cost of transport for the set's bars (``label`` is the report's own index)."""

    label: str
    terrain: str
    cot_mech: float | None
    cot_elec: float | None
    degraded: bool


def cot_bars(trials: Sequence[TrialBar]) -> str:
    """Mechanical and electrical cost of transport per trial, degraded trials hatched."""
    fig = new_figure(max(8.0, 1.2 * len(trials) + 3.0), 3.8)
    ax_m, ax_e = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    x = np.arange(len(trials))
    for ax, attr, what in ((ax_m, "cot_mech", "mechanical"), (ax_e, "cot_elec", "electrical")):
        vals = [getattr(t, attr) or 0.0 for t in trials]
        bars = ax.bar(x, vals, color=[TERRAIN_COLOURS.get(t.terrain, "tab:grey") for t in trials])
        for bar, t in zip(bars, trials, strict=True):
            if t.degraded:
                bar.set_hatch("//")
        ax.set_xticks(x, [plain(t.label) for t in trials], fontsize=8)
        ax.set(ylabel="cost of transport [J/(kg m)]", title=f"{what} (green rigid, orange sand)")
        ax.grid(True, axis="y", alpha=0.3)
    return png_uri(fig)


class FigDCurve(NamedTuple):
    """One trial's mean Fig. D curve for the set page."""

    label: str
    terrain: str
    gait: str
    phase: F64
    head_advance_m: F64


def fig_d_set(curves: Sequence[FigDCurve]) -> str:
    """Mean Fig. D curve per trial: colour by terrain, line style by gait."""
    fig = new_figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    styles = ["-", "--", ":", "-."]
    gaits = sorted({c.gait for c in curves})
    for c in curves:
        ax.plot(c.phase, c.head_advance_m, styles[gaits.index(c.gait) % len(styles)],
                color=TERRAIN_COLOURS.get(c.terrain, "tab:grey"), lw=1.5, label=plain(c.label))
    ax.set(xlabel="gait phase [cycles]", ylabel="head advance along travel axis [m]",
           title="Fig. D across trials (colour terrain, line style gait)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return png_uri(fig)
