"""A trial analysis as data: the ``metrics.json`` body and the result folder (``results`` schema)."""

from __future__ import annotations

import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cobra_twin.estimation.trajectory import write_tum
from cobra_twin.locomotion.run_table import run_header
from cobra_twin.pipeline.analysis import TrialAnalysis
from cobra_twin.pipeline.replay_stage import write_replay_tables
from cobra_twin.pipeline.results import ResultWriter
from cobra_twin.pipeline.series import report_series
from cobra_twin.reports.summary import TrialPlot


def locomotion_metrics(a: TrialAnalysis) -> dict[str, Any]:
    """The locomotion section: headline source, segmentation, one summary per head source."""
    loc = a.locomotion
    run = a.run
    return {"pose_source": a.pose_source,
            "spec_source": run.spec_source if run is not None else None,
            "segmentation": loc.segmentation.to_dict() if loc is not None else None,
            "by_source": {k: {**asdict(v.summary), "verdict": a.verdicts[k].to_dict()} for k, v in a.by_source.items()},
            "verdict_by_source": {k: v.to_dict() for k, v in a.verdicts.items()}}


def contact_metrics(a: TrialAnalysis) -> dict[str, Any]:
    """The ``contacts`` section, named as the ``contacts`` verb names it; ``thresholds``: what the
    detector decided with and which of its models acted (the body model, the play fit and
    whether it fell back, the junction model's margin where it acted)."""
    c = a.contacts
    out: dict[str, Any] = {"method": c.method, "duty_factor": c.duty_factor, "n_events": int(len(c.events)),
                           "duty_per_link": dict(zip(c.link_names, map(float, c.duty_per_link), strict=True)),
                           "thresholds": c.thresholds}
    if a.contact_score is not None:
        out["score"] = a.contact_score.to_dict()
    return out


def estimate_metrics(a: TrialAnalysis) -> dict[str, Any]:
    est = a.estimate
    out: dict[str, Any] = {"sensors": list(est.sensors), "n_poses": len(est.head),
                           "path_length_m": est.head.path_length_m}
    if a.evaluation is not None:
        ev = a.evaluation.to_dict()
        ev.pop("T_ref_est", None)
        out["evaluation"] = ev
    return out


def run_headers(a: TrialAnalysis) -> dict[str, Any]:
    """The ``runs`` section: the header of every ``run_<source>.parquet`` the folder holds
    (each head source's hardware run, and the twin's when the trial was replayed)."""
    out = {k: run_header(r) for k, r in a.runs.items()}
    if a.replay is not None and a.replay.result is not None:
        out["twin"] = run_header(a.replay.result.twin.run)
    return out


def analysis_metrics(a: TrialAnalysis) -> dict[str, Any]:
    """JSON-ready figures of one trial (the body of its ``metrics.json``)."""
    loc = a.locomotion
    return {"metadata": dict(a.metadata), "terrain": a.metadata.get("terrain"), "gait": a.metadata.get("gait"),
            "freq_hz": a.freq_hz, "advance_per_cycle_m": a.displacement_per_cycle_m,
            "n_cycles": loc.summary.n_cycles if loc is not None else 0,
            "verdict": a.verdict.to_dict(), "locomotion": locomotion_metrics(a),
            "estimate": estimate_metrics(a), "contacts": contact_metrics(a),
            "runs": run_headers(a), "notes": list(a.notes),
            "replay": a.replay.to_dict() if a.replay is not None else {"status": "skipped", "reason": "not run"}}


def cycles_table(a: TrialAnalysis) -> pd.DataFrame:
    """Every head source's cycles in one table (``pose_source`` column), ``t_s`` since t0."""
    parts = [v.cycles.assign(pose_source=k).drop(columns=["t_start_ns"]).rename(columns={"t_start_s": "t_s"})
             for k, v in a.by_source.items()]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def t0_ns(a: TrialAnalysis) -> int | None:
    run = a.run or next(iter(a.runs.values()), None)
    return run.t0_ns if run is not None else None


def write_analysis(a: TrialAnalysis, out_dir: str | os.PathLike[str]) -> Path:
    """Write a trial's results (see ``results``) into ``out_dir``; returns the folder."""
    out = Path(out_dir)
    with ResultWriter(out, verb="analyze", trial_id=a.trial_id, source=a.source, t0_ns=t0_ns(a)) as w:
        w.json("metrics", analysis_metrics(a))
        w.json("diagnostics", {**a.estimate.diagnostics(), "validation": dict(a.validation)})
        write_tum(w.file("trajectory_tum.txt"), a.estimate.head)
        w.table("cycles", cycles_table(a))
        w.table("contact_events", a.contacts.events)
        w.table("contact_timeline", a.contacts.timeline())
        for source, run in a.runs.items():
            w.run(source, run)
        for name, table in report_series(a).items():
            w.table(name, table)
        if a.replay is not None:
            write_replay_tables(w, a.replay)
    return out


def plot_data(a: TrialAnalysis) -> TrialPlot:
    """The summary figure's view of a trial: the headline head path in a frame that it names.

    Motion capture is drawn in the lab's world frame; the robot's own estimate (no reference
    to place it) is moved to start at the origin with the initial heading along +x.
    """
    run = a.run
    loc = a.locomotion
    if run is None:
        xy = a.estimate.head.p_xyz_m[:, :2]
        source = "estimate"
    else:
        xy = run.head_p_m[:, :2]
        source = a.pose_source
    frame = "world frame"
    if source != "mocap":
        heading = _initial_heading_rad(a)
        c, s = np.cos(-heading), np.sin(-heading)
        xy = (xy - xy[0]) @ np.array([[c, s], [-s, c]])
        frame = "own frame, start at origin heading +x"
    return TrialPlot(a.trial_id, a.terrain, np.asarray(xy, np.float64), frame,
                     loc.summary.advance_per_cycle_m if loc is not None else None,
                     loc.summary.n_cycles if loc is not None else 0, source, a.verdict.degraded)


def _initial_heading_rad(a: TrialAnalysis) -> float:
    q = (a.run.head_quat_xyzw if a.run is not None else a.estimate.head.quat_xyzw)[0]
    x, y, z, w = (float(v) for v in q)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
