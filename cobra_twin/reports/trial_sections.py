"""The figure sections of a trial's page, each drawn from the tables of its result folder.

Each builder returns a :class:`Section`: a picture, an interactive plot, or the reason the
folder cannot give it (a table not written, no twin run, no truth in the log).

Each figure reads the columns it draws, and no others, for itself (``TrialResults.read``):
they are freed when its section is built, the plots keeping a bounded envelope of each series
(``interactive``, ``envelope``), so the page's memory does not grow with the trial's length.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from dataclasses import dataclass

import numpy as np
import pandas as pd

from cobra_twin.reports import interactive, static
from cobra_twin.reports.folder import RUN_SOURCES, TrialResults


@dataclass(frozen=True)
class Section:
    """One figure of a page: ``image`` (data URI) or ``plot`` (plotly spec), or ``missing`` (why not)."""

    title: str
    caption: str
    image: str | None = None
    plot: interactive.Spec | None = None
    missing: str | None = None


#: the columns of a run the head paths are drawn from, and of the estimate's error table
_HEAD_XY = ("head_x_m", "head_y_m")
_ERROR_XY = ("est_x_m", "est_y_m", "ref_x_m", "ref_y_m")
_ERROR_PLOT = ("t_s", "err_m", "err_x_m", "err_y_m", "err_z_m")


def _joint_cols(res: TrialResults, table: str, fmt: str = "tau_{:02d}_nm") -> list[str]:
    """The columns ``fmt`` names for joints 1, 2, ... that ``table`` has (from its schema)."""
    have = set(res.columns(table))
    out: list[str] = []
    while (col := fmt.format(len(out) + 1)) in have:
        out.append(col)
    return out


def _xy(df: pd.DataFrame, prefix: str) -> static.F64:
    xy: static.F64 = df[[f"{prefix}_x_m", f"{prefix}_y_m"]].to_numpy(np.float64)
    return xy


def _reference(res: TrialResults) -> str:
    """What the estimate's error is taken against (the table's ``reference``, the same every row)."""
    ref = res.first("estimate_error", "reference")
    return "reference" if ref is None else str(ref)


def head_path_section(res: TrialResults) -> Section:
    title = "Head path from above"
    mocap = res.read("run_mocap", _HEAD_XY)
    err = res.read("estimate_error", _ERROR_XY)
    paths: list[static.PathXY] = []
    frames: list[str] = []
    if mocap is not None:
        paths.append(static.PathXY("motion capture (lab world frame)", _xy(mocap, "head"), "black"))
        frames.append("world frame of the motion capture")
    if err is not None and len(err):
        ref = _reference(res)
        if mocap is None:
            paths.append(static.PathXY(f"reference ({'simulated truth' if ref == 'groundtruth' else 'reference'})",
                                       _xy(err, "ref"), "0.45"))
            frames.append("world frame of the reference")
        paths.append(static.PathXY("hardware estimate, IMU + VO (aligned onto the reference)", _xy(err, "est"),
                                   "tab:red"))
    elif (estimate := res.read("run_estimate", _HEAD_XY)) is not None:  # read only when no aligned one
        paths.append(static.PathXY("hardware estimate, IMU + VO (its own world frame)", _xy(estimate, "head"),
                                   "tab:red"))
        frames.append("the estimate's own world frame")
    twin = res.read("run_twin", _HEAD_XY)
    if twin is not None:
        paths.append(static.PathXY("twin replay (the twin's world frame)", _xy(twin, "head"), "tab:blue"))
    if not paths:
        return Section(title, "", missing="no run and no head estimate in the result folder")
    frame = frames[0] if frames else "twin world frame"
    caption = (f"Head position from above in the {frame}; the estimate is moved onto the reference by the "
               f"evaluation's SE(3) alignment where there is one. Sources: run_*.parquet, estimate_error.parquet."
               + ("" if twin is not None else " Twin: replay not run."))
    return Section(title, caption, image=static.head_paths(paths, frame))


def advance_section(res: TrialResults) -> Section:
    title = "Advance per gait cycle"
    cycles = res.table("cycles")
    if cycles is None or not len(cycles):
        return Section(title, "", missing="no whole steady gait cycle was measured (see the verdict)")
    return Section(title, "Centre-of-mass advance (the headline) and the head's advance along the travel axis "
                          "(the paper's Fig. D quantity), each cycle a point, per head source. Source: cycles.parquet.",
                   image=static.advance_per_cycle(cycles))


def fig_d_section(res: TrialResults) -> Section:
    title = "Head displacement per cycle (Fig. D)"
    curves = res.table("head_advance")
    if curves is None or not len(curves):
        return Section(title, "", missing="head_advance.parquet not in the result folder (no steady cycles, or "
                                          "written by an older version: rerun analyze)")
    return Section(title, "The head's advance along each cycle's centre-of-mass travel axis against gait phase, as "
                          "the paper's Fig. D. Source: head_advance.parquet.", image=static.fig_d(curves))


def power_section(res: TrialResults) -> Section:
    title = "Power over time"
    power = res.read("power", ["t_s", "p_mech_w", "p_elec_w"])
    if power is None or not len(power):
        return Section(title, "", missing="power.parquet not in the result folder (the run has no torques, or "
                                          "written by an older version)")
    return Section(title, "Sum over joints; mechanical in the gait band (locomotion.energy), electrical from the "
                          "logged currents through the servo model. Source: power.parquet.",
                   plot=interactive.power_plot(power))


def _headline_source(res: TrialResults) -> str | None:
    """The run the page draws for the hardware: the headline source's, else the first hardware one."""
    have = [src for src in RUN_SOURCES if res.has_table(f"run_{src}")]
    src = str(res.section("locomotion").get("pose_source", ""))
    return src if src in have else next((s for s in have if s != "twin"), None)


def _headline_run(res: TrialResults, columns: Sequence[str]) -> pd.DataFrame | None:
    src = _headline_source(res)
    return None if src is None else res.read(f"run_{src}", columns)


def torque_section(res: TrialResults) -> Section:
    title = "Joint torque over time"
    src = _headline_source(res)
    run = _headline_run(res, ["t_s", *_joint_cols(res, f"run_{src}")]) if src is not None else None
    spec = interactive.torque_plot(run) if run is not None else None
    if spec is None:
        return Section(title, "", missing="the run has no joint torques")
    return Section(title, "From the logged servo currents through the servo model. Source: run_*.parquet.", plot=spec)


def residual_section(res: TrialResults) -> Section:
    title = "Torque residuals"
    src = _headline_source(res)
    if not res.has_table("run_twin") or src is None:
        return Section(title, "", missing="replay not run: the torque residual against the twin needs "
                                          "run_twin.parquet (the contact stage's own residual is not kept)")
    hw = _headline_run(res, ["t_ns", "t_s", *_joint_cols(res, f"run_{src}")])
    twin = res.read("run_twin", ["t_ns", *_joint_cols(res, "run_twin")])
    spec = interactive.residual_plot(hw, twin) if hw is not None and twin is not None else None
    if spec is None:
        return Section(title, "", missing="the twin run and the hardware share no torque columns or no time span")
    return Section(title, "Hardware joint torque minus the twin's at the same instants. Sources: run_*.parquet, "
                          "run_twin.parquet.", plot=spec)


def contact_signal_section(res: TrialResults) -> Section:
    title = "Contact detector signal"
    tl = res.read("contact_timeline", [c for c in res.columns("contact_timeline")
                                       if c == "t_s" or c.startswith(("fn_", "score_"))])
    spec = interactive.contact_force_plot(tl) if tl is not None and len(tl) else None
    if spec is None:
        return Section(title, "", missing="contact_timeline.parquet not in the result folder")
    return Section(title, "Per-link normal force explaining the joint-torque residual (the detector's input to its "
                          "hysteresis). Source: contact_timeline.parquet.", plot=spec)


def _is_state(column: str) -> bool:
    return column.startswith("contact_")


def _state(df: pd.DataFrame) -> tuple[list[str], np.ndarray]:
    cols = sorted(c for c in df.columns if _is_state(c))
    return cols, df[cols].to_numpy(bool)


def gait_section(res: TrialResults) -> Section:
    title = "Gait diagram"
    tl = res.read("contact_timeline", [c for c in res.columns("contact_timeline") if c == "t_s" or _is_state(c)])
    if tl is None or not len(tl):
        return Section(title, "", missing="contact_timeline.parquet not in the result folder")
    cols, state = _state(tl)
    truth = res.read("contact_truth", [c for c in res.columns("contact_truth") if _is_state(c)])
    truth_state = None
    if truth is not None and len(truth) == len(tl):
        tcols, truth_state = _state(truth)
        if tcols != cols:
            truth_state = None
    caption = ("Links in contact inferred from joint-torque residuals" +
               (", in front of the simulated log's contact truth (grey)" if truth_state is not None
                else "; the log carries no contact truth") + ". Sources: contact_timeline.parquet"
               + (", contact_truth.parquet." if truth_state is not None else "."))
    labels = [f"link {c.split('_')[1]}" for c in cols]
    return Section(title, caption, image=static.gait_diagram(tl["t_s"].to_numpy(np.float64), state, truth_state,
                                                             labels))


def estimate_error_section(res: TrialResults) -> Section:
    title = "Estimator error against its reference"
    err = res.read("estimate_error", _ERROR_PLOT)
    if err is None or not len(err):
        if "estimate" not in res.metrics:
            why = f"the '{res.metrics.get('verb')}' verb runs no head estimate"
        elif not res.section("estimate").get("evaluation"):
            why = "the log has no reference (mocap or simulated truth)"
        else:
            why = "estimate_error.parquet not in the result folder (written by an older version: rerun analyze)"
        return Section(title, "", missing=why)
    ref = _reference(res)
    return Section(title, f"IMU + VO estimate, SE(3)-aligned onto the reference ({ref}), minus the reference at its "
                          f"stamps, world frame of the reference. Source: estimate_error.parquet.",
                   plot=interactive.estimate_error_plot(err))


SECTIONS: tuple[Callable[[TrialResults], Section], ...] = (
    head_path_section, advance_section, fig_d_section, power_section, torque_section, gait_section,
    residual_section, contact_signal_section, estimate_error_section)


def trial_sections(res: TrialResults) -> tuple[Section, ...]:
    """Every figure section of the trial page, in page order."""
    return tuple(build(res) for build in SECTIONS)
