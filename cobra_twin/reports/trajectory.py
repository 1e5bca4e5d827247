"""The head path from above: the estimate (aligned onto the reference where there is one) and the reference."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cobra_twin.errors import ReportError


def top_view_figure(path: Path, est: Any, ref: Any, T_ref_est: Any, title: str) -> None:
    """Write a PNG of the estimate ``est`` (moved by ``T_ref_est`` (4, 4) onto ``ref`` when given)
    and the reference ``ref`` (or None), both ``Trajectory``-like (``p_xyz_m``, ``name``).

    Without a reference the estimate is drawn in its own world frame, and the axes say so.

    Raises
    ------
    ReportError if the file cannot be written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    p = est.p_xyz_m
    if T_ref_est is not None:
        T = np.asarray(T_ref_est)
        p = p @ T[:3, :3].T + T[:3, 3]
    if ref is not None:
        ax.plot(ref.p_xyz_m[:, 0], ref.p_xyz_m[:, 1], "k-", lw=1.5, label=f"reference ({ref.name})")
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:red", lw=1.0, label=f"estimate ({est.name})")
    ax.plot(p[0, 0], p[0, 1], "o", color="tab:red")
    frame = "reference frame" if ref is not None else "estimate's own frame (start at its origin)"
    ax.set_xlabel(f"x [m], {frame}")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=9)
    try:
        fig.savefig(path)
    except OSError as err:
        raise ReportError(f"cannot write {path}: {err}") from err
