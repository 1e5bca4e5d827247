"""The mode study's figure: cost of transport of sidewinding and hex-ring tumbling against slope."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from cobra_twin.errors import ReportError

if TYPE_CHECKING:
    from cobra_twin.sim.crossover import CrossoverResult

_COLOURS = {"sidewinding": "tab:blue", "hex_ring": "tab:red"}
_LABELS = {"sidewinding": "sidewinding (down the slope)", "hex_ring": "hex-ring tumbling"}


def crossover_figure(path: Path, result: CrossoverResult) -> None:
    """Write a PNG of the study: cost of transport (log scale) against slope, one line per mode
    and seed, stalled rings as crosses on the top edge, the crossing and its interval, the
    paper's ~8 deg.

    Raises
    ------
    ReportError if the file cannot be written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from cobra_twin.sim.crossover import MODES, PAPER_CROSSOVER_DEG, cot_of

    fig = Figure(figsize=(7, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    finite = [cot_of(c, result.cot) for c in result.costs if math.isfinite(cot_of(c, result.cot))]
    top = max(finite) * 2.0 if finite else 100.0
    for mode in MODES:
        for k, seed in enumerate(result.config.seeds):
            pts = sorted((c.slope_deg, cot_of(c, result.cot)) for c in result.costs
                         if c.mode == mode and c.seed == seed)
            xs = [s for s, v in pts if math.isfinite(v)]
            ys = [v for _, v in pts if math.isfinite(v)]
            label = _LABELS[mode] if k == 0 else None
            ax.plot(xs, ys, "o-", color=_COLOURS[mode], lw=1.2, ms=4, alpha=0.85, label=label)
            stall = [s for s, v in pts if not math.isfinite(v)]
            if stall:
                ax.plot(stall, [top] * len(stall), "x", color=_COLOURS[mode], ms=7,
                        label="ring stalls (no steady cost)" if k == 0 else None)
    cross, iv = result.slope_deg, result.interval_deg
    if iv is not None and iv[1] > iv[0]:
        ax.axvspan(iv[0], iv[1], color="tab:green", alpha=0.15, label=f"crossing interval {iv[0]:.2f}-{iv[1]:.2f} deg")
    if cross is not None:
        ax.axvline(cross, color="tab:green", lw=1.5, label=f"twin crossing {cross:.2f} deg")
    ax.axvline(PAPER_CROSSOVER_DEG, color="k", ls="--", lw=1.0, label=f"paper ~{PAPER_CROSSOVER_DEG:g} deg")
    ax.set_yscale("log")
    ax.set_xlabel("downhill slope [deg]")
    what = "electrical (servo model, standby included)" if result.cot == "elec" else "mechanical |tau dq|"
    ax.set_ylabel(f"cost of transport [J/kg/m], {what}", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(f"COBRA twin: sidewinding vs hex-ring tumbling, seeds {list(result.config.seeds)}", fontsize=9)
    try:
        fig.savefig(path)
    except OSError as err:
        raise ReportError(f"cannot write {path}: {err}") from err
